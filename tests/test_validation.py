"""Validation: compare (fit, simulation, plot) and residual_tests (issue 5), on simulated plants with independent
references (scipy's dlsim, statsmodels' acf/ccf/OLS) and on the shipped real records."""
from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")

import control  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import scipy.signal  # noqa: E402
import scipy.stats  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from statsmodels.regression.linear_model import OLS  # noqa: E402
from statsmodels.tsa.stattools import acf, ccf  # noqa: E402

import sysid  # noqa: E402
from sysid._lti import as_statespace, simulate  # noqa: E402



def _named(G, inputs, outputs):
    G = as_statespace(G)
    return control.ss(G.A, G.B, G.C, G.D, G.dt, inputs=inputs, outputs=outputs)


def plant_siso():
    """Second-order discrete plant, poles 0.8 +- 0.4j."""
    return _named(control.tf([0.1, 0.05], [1, -1.6, 0.8], 1.0), ["u1"], ["y1"])


def plant_mimo():
    T = control.tf([[[0.2], [0.1, 0.05]], [[0.3, -0.1], [0.15]]],
                   [[[1, -0.9], [1, -1.5, 0.72]], [[1, -1.2, 0.5], [1, -0.7]]], 1.0)
    return _named(T, ["u1", "u2"], ["y1", "y2"])


def truncated_siso():
    """Under-modelled: a first-order model with the same steady-state gain as plant_siso."""
    k = 0.15 / 0.2
    return _named(control.tf([k * 0.2], [1, -0.8], 1.0), ["u1"], ["y1"])


def gbn_data(G, n, rng, noise=0.05, hold=3):
    """Random binary inputs held `hold` samples, white output noise at `noise` of each output's std."""
    u = np.repeat(np.sign(rng.standard_normal((n // hold + 1, G.ninputs))), hold, axis=0)[:n]
    y0 = simulate(G, u)
    y = y0 + noise * y0.std(axis=0) * rng.standard_normal(y0.shape)
    return sysid.IOData(y, u, float(G.dt), inputs=list(G.input_labels), outputs=list(G.output_labels))


# ---------------------------------------------------------------------------------------------- compare
def test_fit_matches_dense_reference_with_scipy_dlsim():
    G = plant_mimo()
    rng = np.random.default_rng(0)
    d = gbn_data(G, 800, rng, noise=0.2)
    r = sysid.compare(G, d)
    A, B, C, D = (np.asarray(m) for m in (G.A, G.B, G.C, G.D))
    _, yref, _ = scipy.signal.dlsim((A, B, C, D, 1.0), d.u)
    np.testing.assert_allclose(r.simulated.y, yref, atol=1e-12)
    y = d.y
    fit_ref = [100 * (1 - np.sqrt(np.sum((y[:, i] - yref[:, i]) ** 2))
                      / np.sqrt(np.sum((y[:, i] - y[:, i].mean()) ** 2))) for i in range(2)]
    np.testing.assert_allclose(r.fit_percent, fit_ref, rtol=1e-12)
    # 20 % white noise: fit = 100 (1 - 0.2 / sqrt(1 + 0.04)) = 80.4 % up to sampling error
    np.testing.assert_allclose(r.fit_percent, 100 * (1 - 0.2 / np.sqrt(1.04)), atol=1.5)
    df = r.to_dataframe()
    assert list(df["output"]) == ["y1", "y2"] and np.allclose(df["fit_percent"], r.fit_percent)
    assert "y1" in r.summary() and "fit [%]" in r.summary()


def test_perfect_model_fits_100_and_estimated_x0_recovers_initial_state():
    G = plant_siso()
    rng = np.random.default_rng(1)
    u = rng.standard_normal((300, 1))
    x0 = np.array([0.7, -1.3])
    y = simulate(G, u, x0=x0)
    d = sysid.IOData(y, u, 1.0, inputs=["u1"], outputs=["y1"])
    assert sysid.compare(G, d, x0="estimate").fit_percent[0] == pytest.approx(100, abs=1e-8)
    r = sysid.compare(G, d, x0="estimate")
    np.testing.assert_allclose(r.x0[0], x0, atol=1e-9)
    assert sysid.compare(G, d).fit_percent[0] < 99.9  # zero initial state misses the start-up transient
    assert sysid.compare(G, d, x0=x0).fit_percent[0] == pytest.approx(100, abs=1e-8)


def test_continuous_model_is_discretised_with_zoh():
    Gc = _named(control.tf([0.5], [20.0, 1.0]), ["u1"], ["y1"])
    rng = np.random.default_rng(2)
    u = np.repeat(np.sign(rng.standard_normal((60, 1))), 5, axis=0)
    # independent reference: exact ZOH of 0.5/(20 s + 1) at dt = 2: y(k+1) = a y(k) + 0.5 (1 - a) u(k)
    a = np.exp(-2.0 / 20.0)
    y = scipy.signal.lfilter([0, 0.5 * (1 - a)], [1, -a], u[:, 0])[:, None]
    d = sysid.IOData(y, u, 2.0, inputs=["u1"], outputs=["y1"])
    r = sysid.compare(Gc, d)
    assert r.fit_percent[0] == pytest.approx(100, abs=1e-8)
    assert r.model.dt == 2.0


def test_list_of_experiments_pooled_fit():
    G = plant_siso()
    rng = np.random.default_rng(3)
    d1, d2 = gbn_data(G, 400, rng, noise=0.3), gbn_data(G, 700, rng, noise=0.1)
    r = sysid.compare(G, [d1, d2])
    assert isinstance(r.simulated, list) and len(r.simulated) == 2
    f1, f2 = sysid.compare(G, d1).fit_percent[0], sysid.compare(G, d2).fit_percent[0]
    np.testing.assert_allclose(r.fit_per_experiment[:, 0], [f1, f2])
    num = np.sum((d1.y - r.simulated[0].y) ** 2) + np.sum((d2.y - r.simulated[1].y) ** 2)
    den = np.sum((d1.y - d1.y.mean()) ** 2) + np.sum((d2.y - d2.y.mean()) ** 2)
    assert r.fit_percent[0] == pytest.approx(100 * (1 - np.sqrt(num / den)), rel=1e-12)
    assert min(f1, f2) < r.fit_percent[0] < max(f1, f2)
    assert list(r.to_dataframe()["experiment"])[-1] == "all"


def test_channels_matched_by_name_reordered_and_mismatches_raise():
    G = plant_mimo()
    rng = np.random.default_rng(4)
    d = gbn_data(G, 300, rng)
    swapped = d.select(inputs=["u2", "u1"], outputs=["y2", "y1"])
    np.testing.assert_allclose(sysid.compare(G, swapped).fit_percent, sysid.compare(G, d).fit_percent)
    renamed = d.replace(inputs=["a", "b"])
    with pytest.raises(ValueError, match="missing in the data: \\['u1', 'u2'\\]"):
        sysid.compare(G, renamed)
    with pytest.raises(ValueError, match="2 outputs but the data have 1"):
        sysid.compare(G, d.select(outputs=["y1"]))
    extra = sysid.IOData(np.column_stack([d.y, d.y[:, 0]]), d.u, 1.0, inputs=["u1", "u2"],
                         outputs=["y1", "y2", "extra"])
    with pytest.raises(ValueError, match="do not match.*not in the model: \\['extra'\\]"):
        sysid.compare(G, extra)
    # default python-control names: matched by position, counts must agree
    Gp = control.ss(G.A, G.B, G.C, G.D, 1.0)
    np.testing.assert_allclose(sysid.compare(Gp, renamed).fit_percent, sysid.compare(G, d).fit_percent)
    with pytest.raises(ValueError, match="by position"):
        sysid.compare(Gp, renamed.select(inputs=["a"]))
    with pytest.raises(ValueError, match="dt = 1 s but the data have dt = 2 s"):
        sysid.compare(G, d.replace(dt=2.0))
    with pytest.raises(ValueError, match="x0 must be one of"):
        sysid.compare(G, d, x0="guess")
    with pytest.raises(ValueError, match="x0 must be"):
        sysid.compare(G, d, x0=np.zeros(99))
    with pytest.raises(TypeError, match="x0 must be 'zero', 'estimate' or a numeric array"):
        sysid.compare(G, d, x0=None)
    with pytest.raises(TypeError, match="python-control"):
        sysid.compare("G", d)
    with pytest.raises(TypeError, match="unexpected keyword"):
        sysid.compare(G, d, initial="zero")


def test_compare_plot_fig4_style():
    import matplotlib.pyplot as plt

    G = plant_mimo()
    d = gbn_data(G, 200, np.random.default_rng(5))
    r = sysid.compare(G, d)
    axes = r.plot(time_unit="min")
    assert len(axes) == 2
    for ax in axes:
        labels = [ln.get_label() for ln in ax.get_lines()]
        assert labels == ["data", "sim"]
    np.testing.assert_allclose(axes[0].get_lines()[1].get_ydata(), r.simulated.y[:, 0])
    assert axes[-1].get_xlabel() == "time [min]"
    plt.close("all")


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), gain=st.floats(0.1, 10), offset=st.floats(-5, 5))
def test_property_fit_is_invariant_to_output_scale_and_offset_free_model(seed, gain, offset):
    """Scaling y and the model's output by the same factor leaves the fit unchanged; the fit never exceeds 100."""
    G = plant_siso()
    rng = np.random.default_rng(seed)
    d = gbn_data(G, 120, rng, noise=0.3)
    Gk = control.ss(G.A, G.B, gain * G.C, gain * G.D, 1.0, inputs=["u1"], outputs=["y1"])
    f1 = sysid.compare(G, d).fit_percent[0]
    f2 = sysid.compare(Gk, d.replace(y=gain * d.y)).fit_percent[0]
    assert f1 == pytest.approx(f2, abs=1e-9)
    assert f1 <= 100
    # a constant offset c on the data: the denominator is unchanged, the error becomes e + c (dense reference)
    f3 = sysid.compare(G, d.replace(y=d.y + offset)).fit_percent[0]
    e = d.y[:, 0] - sysid.compare(G, d).simulated.y[:, 0]
    ref = 100 * (1 - np.linalg.norm(e + offset) / np.linalg.norm(d.y[:, 0] - d.y[:, 0].mean()))
    assert f3 == pytest.approx(ref, abs=1e-9)


# ---------------------------------------------------------------------------------------------- residual tests
def test_correlations_and_ljung_box_match_statsmodels_and_dense_formulas():
    G = plant_siso()
    rng = np.random.default_rng(6)
    d = gbn_data(G, 1000, rng, noise=0.3)
    rt = sysid.residual_tests(G, d, lags=20)
    e = (d.y - simulate(G, d.u))[:, 0]
    np.testing.assert_allclose(rt.autocorr[:, 0], acf(e, nlags=20, fft=False), atol=1e-12)
    u = d.u[:, 0]
    np.testing.assert_allclose(rt.crosscorr[20:, 0, 0], ccf(e, u, adjusted=False)[:21], atol=1e-12)
    np.testing.assert_allclose(rt.crosscorr[20::-1, 0, 0], ccf(u, e, adjusted=False)[:21], atol=1e-12)
    n = len(e)
    rho = acf(e, nlags=20, fft=False)[1:]
    q = n * (n + 2) * np.sum(rho ** 2 / (n - np.arange(1, 21)))
    assert rt.whiteness_stat[0] == pytest.approx(q, rel=1e-10)
    assert rt.whiteness_pvalue[0] == pytest.approx(scipy.stats.chi2.sf(q, 20), rel=1e-8)
    assert rt.autocorr_band == pytest.approx(2.5758293 / np.sqrt(n), rel=1e-6)
    # white residual: the independence test is N R^2 of e on u(t), ..., u(t - 20) (uncentred OLS)
    assert rt.prewhitening_order[0] == 0
    X = np.column_stack([(u - u.mean())[20 - k:n - k] for k in range(21)])
    ols = OLS((e - e.mean())[20:], X).fit()
    assert rt.independence_stat[0, 0] == pytest.approx(len(X) * ols.rsquared, rel=1e-9)
    assert list(rt.ljung_box.columns.get_level_values(1))[:2] == ["lb_stat", "lb_pvalue"]


def test_true_model_passes_and_truncated_model_is_flagged_fixed_models():
    """Several seeds and two plants: the true model passes every test at 99 %, a too-low order fails."""
    for seed in range(3):
        rng = np.random.default_rng(100 + seed)
        d = gbn_data(plant_siso(), 1200, rng)
        good = sysid.residual_tests(plant_siso(), d)
        bad = sysid.residual_tests(truncated_siso(), d)
        assert good.passed, good.summary()
        assert not bad.passed
        assert not bad.independence_passed[0, 0] and not bad.whiteness_passed[0]
        assert bad.independence_pvalue[0, 0] < 1e-6
        dm = gbn_data(plant_mimo(), 1200, rng)
        assert sysid.residual_tests(plant_mimo(), dm).passed


def test_obf_correct_order_passes_low_order_is_flagged_on_validation_data():
    """GOBF fits (estimate_obf, fixed poles for speed): the true poles pass on fresh validation data in most seeds
    (4 of 5 SISO, 2 of 3 MIMO; estimation error is itself a real, detectable model error on validation data), one
    pole per input always fails."""
    for G, seeds, need in ((plant_siso(), range(5), 4), (plant_mimo(), range(3), 2)):
        true_poles = [np.linalg.eigvals(control.minreal(G[:, j], verbose=False).A) for j in range(G.ninputs)]
        passed = 0
        for seed in seeds:
            rng = np.random.default_rng(seed)
            est, val = gbn_data(G, 1200, rng), gbn_data(G, 1200, rng)
            good = sysid.residual_tests(sysid.estimate_obf(est, poles=true_poles), val)
            low = sysid.residual_tests(sysid.estimate_obf(est, poles=[[0.8]] * G.ninputs), val)
            passed += good.passed
            assert not low.passed and np.any(low.independence_pvalue < 1e-6), low.summary()
        assert passed >= need, f"{G.noutputs}x{G.ninputs} plant: correct order passed only {passed} times"


@pytest.mark.slow
def test_independence_test_size_with_coloured_noise_and_held_input():
    """Monte Carlo: exact model, AR(1) (0.9) output noise, input held 5 samples, N = 400.  Over 60 records the
    independence test rejects at most 5 % at the 1 % level and 12 % at the 5 % level, is not trivially
    conservative (8-35 % at the 20 % level), the band holds about 99 % of the cross-correlations, and the
    whiteness test (which tests the noise model) rejects nearly always."""
    G = plant_siso()
    rng = np.random.default_rng(7)
    p, inside, white_rej = [], [], []
    for _ in range(60):
        u = np.repeat(np.sign(rng.standard_normal((80, 1))), 5, axis=0)
        v = scipy.signal.lfilter([1], [1, -0.9], 0.1 * rng.standard_normal(400))
        d = sysid.IOData(simulate(G, u) + v[:, None], u, 1.0, inputs=["u1"], outputs=["y1"])
        rt = sysid.residual_tests(G, d)
        p.append(rt.independence_pvalue[0, 0])
        inside.append(np.mean(np.abs(rt.crosscorr[:, 0, 0]) <= rt.crosscorr_band[0, 0]))
        white_rej.append(not rt.whiteness_passed[0])
    p = np.array(p)
    assert np.mean(p < 0.01) <= 0.05
    assert np.mean(p < 0.05) <= 0.12
    assert 0.08 <= np.mean(p < 0.20) <= 0.35
    assert 0.97 <= np.mean(inside) <= 1.0
    assert np.mean(white_rej) > 0.95


def test_residual_tests_bad_input_and_reports():
    import matplotlib.pyplot as plt

    G = plant_mimo()
    d = gbn_data(G, 400, np.random.default_rng(8))
    with pytest.raises(ValueError, match="lags must be an integer >= 1"):
        sysid.residual_tests(G, d, lags=0)
    with pytest.raises(ValueError, match="smaller than the number of samples"):
        sysid.residual_tests(G, d[:20], lags=25)
    with pytest.raises(ValueError, match="level must lie strictly between 0 and 1"):
        sysid.residual_tests(G, d, level=99)
    with pytest.raises(ValueError, match="constant"):
        sysid.residual_tests(G, d.replace(u=np.column_stack([d.u[:, 0], np.ones(400)])))
    rt = sysid.residual_tests(G, d, lags=10)
    df = rt.to_dataframe()
    assert len(df) == 2 + 4 and set(df["test"]) == {"whiteness", "independence"}
    assert df["passed"].dtype == bool
    s = rt.summary()
    assert "tests the noise model" in s and "tests the dynamics" in s
    axes = rt.plot()
    assert axes.shape == (2, 3)
    np.testing.assert_allclose(axes[1, 2].get_lines()[0].get_ydata(), rt.crosscorr[:, 1, 1])
    plt.close("all")
    rl = sysid.residual_tests(G, [d[:200], d[200:]], lags=10)
    assert rl.n_samples == 400 and isinstance(rl.residuals, list)


# ---------------------------------------------------------------------------------------------- real data
# Validation fits of GOBF models (sysid.estimate_obf) on the shipped real records, about each record's means, zero
# initial state.  The poles are those estimate_obf's automatic search chose on the estimation part (run of
# 2026-12-12, n_poles=2 per input for the evaporator and the glass furnace, automatic order otherwise); they are
# fixed here so that the test takes milliseconds and pins the least-squares fit and compare, not the search
# (plain least squares: regularization="none"; the regularised default is a different estimate).
EVAP_POLES = [[0.9185493505569876 + 0.1599996831228802j, 0.9185493505569876 - 0.1599996831228802j],
              [0.9987911754984212 + 0.002385044706445838j, 0.9987911754984212 - 0.002385044706445838j],
              [0.8905121381816896 + 0.002366416228462532j, 0.8905121381816896 - 0.002366416228462532j]]
GLASS_POLES = [[0.9936441855963379 + 0.015478356016862045j, 0.9936441855963379 - 0.015478356016862045j],
               [0.9401901474174994, 0.5437444120100421], [0.9864766531045315, 0.7623136983689234]]
EXCH_POLES = [[0.7662389294517148 + 0.1799061309475264j, 0.7662389294517148 - 0.1799061309475264j,
               0.9978439669873421 + 0.009026295903198742j, 0.9978439669873421 - 0.009026295903198742j,
               0.9983804237006153 + 0.001049399824161555j, 0.9983804237006153 - 0.001049399824161555j,
               0.9984977292776398 + 0.0026038582083801553j, 0.9984977292776398 - 0.0026038582083801553j]]
GAS_POLES = [[0.7908020777035816, 1.7831942771078948e-07, 0.9611684178771652 + 0.10149309022252562j,
              0.9611684178771652 - 0.10149309022252562j, 0.9827205376838457 + 0.027276050261519014j,
              0.9827205376838457 - 0.027276050261519014j]]


def _real(real_data, name):
    DATA = f"{real_data}/"
    if name == "evaporator":  # two experiments joined at sample 3300: first to estimate, second to validate
        ev = sysid.remove_means(sysid.read_csv(DATA + "daisy/evaporator.dat", inputs=[0, 1, 2], outputs=[3, 4, 5],
                                               dt=1.0))
        return ev[:3300], ev[3300:], EVAP_POLES
    if name == "glassfurnace":
        gf = sysid.remove_means(sysid.read_csv(DATA + "daisy/glassfurnace.dat", inputs=[1, 2, 3],
                                               outputs=[4, 5, 6, 7, 8, 9], time=0))
        return (*gf.split(0.5), GLASS_POLES)
    if name == "exchanger":
        ex = sysid.remove_means(sysid.read_csv(DATA + "daisy/exchanger.dat", inputs=[1], outputs=[2], time=0))
        return (*ex.split(0.5), EXCH_POLES)
    gas = sysid.remove_means(sysid.read_csv(DATA + "openmv/gas-furnace.csv", inputs=["InputGasRate"],
                                            outputs=["CO2"], dt=9.0))
    return (*sysid.shift(gas, 3).split(0.6), GAS_POLES)


@pytest.mark.parametrize("name, fits", [
    ("evaporator", [32.99, 41.70, 10.00]),
    ("glassfurnace", [30.87, 32.97, 33.26, 28.84, 57.88, 38.85]),
    ("exchanger", [9.84]),
    ("gasfurnace", [48.80]),
])
def test_compare_on_real_data_pinned_fits(real_data, name, fits):
    est, val, poles = _real(real_data, name)
    res = sysid.estimate_obf(est, poles=poles, regularization="none")
    on_est = sysid.compare(res, est)
    np.testing.assert_allclose(on_est.fit_percent, res.fit_percent, atol=1e-8)  # compare agrees with the fit
    r = sysid.compare(res, val)
    np.testing.assert_allclose(r.fit_percent, fits, atol=0.05)
    assert np.all(r.fit_percent < on_est.fit_percent)  # validation is harder than estimation on real plants
    rt = sysid.residual_tests(res, val)
    assert not rt.passed  # real, nonlinear, time-varying plants: linear low-order models do not pass everything


def test_gas_furnace_delay_is_three_samples(real_data):
    gas = sysid.read_csv(real_data / "openmv/gas-furnace.csv", inputs=["InputGasRate"], outputs=["CO2"], dt=9.0)
    assert np.asarray(sysid.estimate_delays(gas).delays).tolist() == [[3]]


@pytest.mark.slow
def test_gas_furnace_automatic_poles_validation_fit(real_data):
    """The full automatic search of estimate_obf on the gas furnace (delay 3 shifted out): validation fit as
    obtained on 2026-12-12 (48.8 %), with room for the search to move."""
    est, val, _ = _real(real_data, "gasfurnace")
    res = sysid.estimate_obf(est)
    assert sysid.compare(res, val).fit_percent[0] == pytest.approx(48.8, abs=3.0)


# ---------------------------------------------------------------------------------------------- CLI
def _cli(argv):
    from sysid.cli import main

    return main(argv)


def test_cli_validate_round_trip(tmp_path, capsys):
    """Plant with a 1-sample delay on input 1, estimated after sysid.shift and saved in physical units; validate
    reads the raw log, removes means, puts the delay back and reports the fit and tests."""
    G = _named(plant_mimo(), ["flow", "heat"], ["level", "temp"])
    rng = np.random.default_rng(9)
    n = 1500
    u = np.repeat(np.sign(rng.standard_normal((n // 3, 2))), 3, axis=0) * [2.0, 0.5]
    ud = u.copy()
    ud[1:, 0], ud[0, 0] = u[:-1, 0], 0.0
    y0 = simulate(G, ud)
    y = y0 + 0.05 * y0.std(axis=0) * rng.standard_normal(y0.shape)
    raw = sysid.IOData(y + [10.0, 50.0], u + [5.0, 1.0], 1.0, inputs=["flow", "heat"], outputs=["level", "temp"],
                       input_units=["m3/h", "kW"], output_units=["m", "degC"])
    pre = sysid.scale(sysid.remove_means(sysid.shift(raw, [[1, 0], [1, 0]])), output_scale=[0.5, 2.0],
                      input_scale=[2.0, 0.5])
    poles = [np.linalg.eigvals(control.minreal(G[:, j], verbose=False).A) for j in range(2)]
    res = sysid.estimate_obf(pre, poles=poles)
    sysid.save_model(tmp_path / "m.json", res, input_units=raw.input_units, output_units=raw.output_units)
    sysid.write_csv(tmp_path / "log.csv", raw)
    rc = _cli(["validate", str(tmp_path / "m.json"), str(tmp_path / "log.csv"), "--time", "time",
               "--json", str(tmp_path / "r.json"), "--plot", str(tmp_path / "fit.png"), "--x0", "estimate"])
    out = capsys.readouterr().out
    assert rc == 0, out
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["io_delay"] == [[1.0, 0.0], [1.0, 0.0]]
    # 5 % noise: fit close to 100 (1 - 0.05) = 95 %, in physical units on the raw log
    for f in rep["fit_percent"].values():
        assert 93.0 < f < 96.0
    assert {t["test"] for t in rep["residual_tests"]["tests"]} == {"whiteness", "independence"}
    assert (tmp_path / "fit.png").stat().st_size > 1000
    assert "level" in out and "fit [%]" in out
    # existing outputs are not overwritten without --force
    rc = _cli(["validate", str(tmp_path / "m.json"), str(tmp_path / "log.csv"), "--time", "time",
               "--json", str(tmp_path / "r.json")])
    assert rc == 1 and "exists" in capsys.readouterr().err
    # a bad model file is a data error (exit 1), a bad option value a usage error (exit 2)
    (tmp_path / "bad.json").write_text("{}")
    assert _cli(["validate", str(tmp_path / "bad.json"), str(tmp_path / "log.csv")]) == 1
    assert _cli(["validate", str(tmp_path / "m.json"), str(tmp_path / "log.csv"), "--time", "time",
                 "--inputs", "flow"]) == 2
    assert "must name 2 columns" in capsys.readouterr().err


def test_cli_validate_continuous_model_with_recorded_prefilter(tmp_path, capsys):
    """The paper's continuous eq. (19) plant saved with a history holding the operating point and the GF
    prefilter: validate discretises it (ZOH at the log's dt), removes the stored operating point, applies the
    recorded GF to every signal; since filter and model commute, the noise-free log is matched to rounding."""
    G = sysid.paper.plant()
    Gd = control.sample_system(as_statespace(G), 60.0, method="zoh")
    rng = np.random.default_rng(10)
    u = np.repeat(np.sign(rng.standard_normal((150, 2))), 8, axis=0) * [0.05, 0.005]
    y = simulate(Gd, u)
    raw = sysid.IOData(y + [0.4, 0.2], u + [3.0, 0.04], 60.0, inputs=list(G.input_labels),
                       outputs=list(G.output_labels))
    op = {"step": "remove_means", "kind": "constant", "y_offset": [0.4, 0.2], "u_offset": [3.0, 0.04]}
    filtered = sysid.highpass(raw.replace(y=y, u=u, step=op))
    sysid.save_model(tmp_path / "g.json", G, history=filtered.history)
    sysid.write_csv(tmp_path / "log.csv", raw)
    args = ["validate", str(tmp_path / "g.json"), str(tmp_path / "log.csv"), "--time", "time", "--detrend",
            "offsets", "--json", str(tmp_path / "r.json")]
    assert _cli(args + ["--prefilter"]) == 0
    out = capsys.readouterr().out
    assert "prefiltered" in out
    rep = json.loads((tmp_path / "r.json").read_text())
    assert min(rep["fit_percent"].values()) > 99.99
    assert _cli(args + ["--force"]) == 0  # without the prefilter: still exact (offsets known, noise-free)
    assert min(json.loads((tmp_path / "r.json").read_text())["fit_percent"].values()) > 99.99
    sysid.save_model(tmp_path / "plain.json", G)
    assert _cli(["validate", str(tmp_path / "plain.json"), str(tmp_path / "log.csv"), "--time", "time",
                 "--prefilter"]) == 2
    assert "records no highpass step" in capsys.readouterr().err


def test_log_with_gaps_is_compared_segment_by_segment():
    G = plant_siso()
    d = gbn_data(G, 600, np.random.default_rng(11), noise=0.0)
    gappy = d.replace(segments=[(0, 250, 0.0), (250, 600, 400.0)])
    # each segment starts at rest in the simulation, so compare the exact per-segment simulations
    r = sysid.compare(G, gappy)
    assert isinstance(r.simulated, list) and [s.n_samples for s in r.simulated] == [250, 350]
    np.testing.assert_allclose(r.simulated[1].y, simulate(G, d.u[250:]), atol=1e-12)
    assert r.simulated[1].time[0] == 400.0
    assert sysid.residual_tests(G, gappy, lags=10).n_samples == 600


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), ky=st.floats(0.01, 100), ku=st.floats(0.01, 100))
def test_property_residual_statistics_are_unit_free(seed, ky, ku):
    """Changing the units of input and output (and the model with them) leaves every statistic unchanged."""
    G = plant_siso()
    d = gbn_data(G, 300, np.random.default_rng(seed), noise=0.5)
    Gk = control.ss(G.A, G.B / ku, ky * G.C, ky * G.D / ku, 1.0, inputs=["u1"], outputs=["y1"])
    a = sysid.residual_tests(G, d, lags=10)
    b = sysid.residual_tests(Gk, d.replace(y=ky * d.y, u=ku * d.u), lags=10)
    for attr in ("autocorr", "crosscorr", "crosscorr_band", "whiteness_stat", "independence_stat"):
        np.testing.assert_allclose(getattr(b, attr), getattr(a, attr), rtol=1e-6, atol=1e-9)


def test_compare_several_models_side_by_side():
    rng = np.random.default_rng(0)
    G = control.tf([0.2], [1.0, -0.8], 1.0)
    u = np.sign(rng.standard_normal((400, 1)))
    y = sysid._lti.simulate(G, u) + 0.01 * rng.standard_normal((400, 1))
    d = sysid.IOData(y=y, u=u, dt=1.0)
    worse = control.tf([0.25], [1.0, -0.8], 1.0)
    cs = sysid.compare({"true": G, "gain +25 %": worse}, d)
    assert isinstance(cs, sysid.CompareSet)
    single = sysid.compare(worse, d)
    assert cs.fit_percent.loc["gain +25 %"].iloc[0] == pytest.approx(single.fit_percent[0])
    assert cs.fit_percent.loc["true"].iloc[0] > cs.fit_percent.loc["gain +25 %"].iloc[0]
    assert "true" in cs.summary() and set(cs.to_dataframe()["model"]) == {"true", "gain +25 %"}
    assert len(sysid.compare([G, worse], d).results) == 2
    with pytest.raises(ValueError, match="at least one model"):
        sysid.compare([], d)


def test_residual_summary_explains_which_test_decides():
    rng = np.random.default_rng(1)
    u = np.sign(rng.standard_normal((600, 1)))
    G = control.tf([0.2], [1.0, -0.8], 1.0)
    y = sysid._lti.simulate(control.tf([0.2, 0.05], [1.0, -0.8], 1.0), u) + 0.01 * rng.standard_normal((600, 1))
    res = sysid.residual_tests(G, sysid.IOData(y=y, u=u, dt=1.0))
    text = res.summary()
    assert "each test passes when its p-value is >=" in text
    disagree = any((int(res.crosscorr_outside[i, j]) == 0) != bool(res.independence_passed[i, j])
                   for i in range(len(res.outputs)) for j in range(len(res.inputs)))
    assert ("chi2 test (on the residual and input whitened" in text) == disagree
