"""Tests of sysid.invalidate / invalidation_curve / frequency_bounds (issue 7).

Reference numbers come from outside the solver: the true perturbation used to make the data (an all-pass of
gain 0.3, so gamma_min <= 0.3 by construction), and an independent dense cvxpy SDP
(min ||T_h||_2 s.t. ||v - T_z h||_2 <= alpha) on a small record.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
import control
from hypothesis import given, settings, strategies as st

import sysid
from sysid import IOData, SolverError

B_G, A_G = [0.0, 0.1, 0.05], [1.0, -1.3, 0.45]


def gbn(n, p_sw, rng):
    flips = rng.random(n) < p_sw
    flips[0] = False
    return np.where(np.cumsum(flips) % 2 == 0, 1.0, -1.0)


def siso_case(n, seed=0, gain=0.3, rel_noise=1e-3):
    rng = np.random.default_rng(seed)
    u = gbn(n, 0.1, rng)
    z = scipy.signal.lfilter(B_G, A_G, u)
    y = z + gain * scipy.signal.lfilter([-0.5, 1.0], [1.0, -0.5], z)      # Delta = 0.3 * all-pass
    e = rng.standard_normal(n)
    alpha = rel_noise * np.linalg.norm(y)
    y = y + e * (alpha / np.linalg.norm(e))
    return control.tf(B_G, A_G, 1.0), IOData(y, u, 1.0), alpha


def dense_sdp(model, data, alpha):
    """Independent reference: the SDP of the issue, written densely in cvxpy."""
    cp = pytest.importorskip("cvxpy")
    u = np.asarray(data.u)[:, 0]
    z = scipy.signal.lfilter(B_G, A_G, u)
    v = np.asarray(data.y)[:, 0] - z
    n = len(v)
    Tz = scipy.linalg.toeplitz(z, np.zeros(n))
    h = cp.Variable(n)
    Th = sum(h[k] * np.eye(n, k=-k) for k in range(n))
    prob = cp.Problem(cp.Minimize(cp.sigma_max(Th)), [cp.norm(v - Tz @ h) <= alpha])
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == "optimal"
    return prob.value


@pytest.mark.slow
def test_gain_03_allpass_n1000():
    G, data, alpha = siso_case(1000)
    r = sysid.invalidate(G, data, noise_bound=alpha, tol=1e-3)
    assert 0.27 <= r.gamma_min <= 0.3003
    assert r.gamma_lower <= r.gamma_min
    assert r.gamma_lower > 0.27          # the certified bracket is tight here
    assert r.consistent(0.3003) is True
    assert r.consistent(0.2) is False


def test_certificate_reproduces_data():
    G, data, alpha = siso_case(120, seed=3)
    r = sysid.invalidate(G, data, noise_bound=alpha, tol=1e-3)
    c = r.certificate()
    h = c.markov[:, 0, 0]
    u = np.asarray(data.u)[:, 0]
    z = scipy.signal.lfilter(B_G, A_G, u)
    v = np.asarray(data.y)[:, 0] - z
    # Delta z + d = y - G u on the record, with ||d|| <= alpha
    np.testing.assert_allclose(np.convolve(h[:120], z)[:120] + c.noise[:, 0], v, atol=1e-9 * np.linalg.norm(v))
    assert np.linalg.norm(c.noise) <= alpha * (1 + 1e-9)
    # ||T_h|| (dense) is below the certified gamma
    Th = scipy.linalg.toeplitz(h[:120], np.zeros(120))
    assert np.linalg.norm(Th, 2) <= c.gamma * (1 + 1e-12)
    assert abs(c.gamma - r.gamma_min) < 1e-15
    w = r.certificate(0.5 * r.gamma_lower)
    assert isinstance(w, sysid.InvalidationWitness)
    with pytest.raises(ValueError):
        r.certificate(0.5 * (r.gamma_lower + r.gamma_min)) if r.gamma_lower < r.gamma_min else (_ for _ in ()).throw(
            ValueError("closed bracket"))


def test_witness_is_a_valid_lower_bound():
    """The witness inequality checked densely: for all d with ||d|| <= alpha, ||T_{v-d} x|| >= g ||T_z x||."""
    G, data, alpha = siso_case(80, seed=5)
    r = sysid.invalidate(G, data, noise_bound=alpha, tol=1e-3)
    x = r.witness_.x
    u = np.asarray(data.u)[:, 0]
    z = scipy.signal.lfilter(B_G, A_G, u)
    v = np.asarray(data.y)[:, 0] - z
    Tx = scipy.linalg.toeplitz(x, np.zeros(80))
    # worst d: the exact minimum of ||T_v x - T_x d|| over the ball is >= ||T_v x|| - alpha ||T_x||
    lhs = np.linalg.norm(Tx @ v) - alpha * np.linalg.norm(Tx, 2)
    rhs = r.gamma_lower * np.linalg.norm(Tx @ z)
    assert lhs >= rhs * (1 - 1e-9)


def test_true_model_gives_small_gamma():
    rng = np.random.default_rng(7)
    n = 300
    u = gbn(n, 0.1, rng)
    y0 = scipy.signal.lfilter(B_G, A_G, u)
    e = rng.standard_normal(n)
    alpha = 1e-3 * np.linalg.norm(y0)
    y = y0 + 0.9 * alpha * e / np.linalg.norm(e)            # noise inside the bound
    r = sysid.invalidate(control.tf(B_G, A_G, 1.0), IOData(y, u, 1.0), noise_bound=alpha, tol=1e-3)
    assert r.gamma_min <= 0.01


@pytest.mark.slow
def test_agrees_with_dense_sdp_n40():
    G, data, alpha = siso_case(40, seed=11)
    ref = dense_sdp(G, data, alpha)
    r = sysid.invalidate(G, data, noise_bound=alpha, tol=1e-5)
    assert abs(r.gamma_min - ref) <= 1e-3 * ref
    assert r.gamma_lower <= ref * (1 + 1e-6)


@pytest.mark.slow
def test_mimo_full_block_and_structures():
    rng = np.random.default_rng(2)
    n = 60
    Gd = control.ss(control.tf([[B_G, [0.0, 0.05]], [[0.0, 0.02], B_G]], [[A_G, [1.0, -0.8]], [[1.0, -0.9], A_G]],
                               1.0))
    u = np.column_stack([gbn(n, 0.1, rng), gbn(n, 0.1, rng)])
    yG = sysid._lti.simulate(Gd, u)
    c, s = np.cos(0.4), np.sin(0.4)
    Dm = 0.2 * np.array([[c, -s], [s, c]])                      # static full block, ||Delta|| = 0.2
    y = yG + yG @ Dm.T
    alpha = 1e-3 * np.linalg.norm(y)
    data = IOData(y, u, 1.0)
    r = sysid.invalidate(Gd, data, noise_bound=alpha, tol=1e-3)
    assert r.gamma_lower <= r.gamma_min <= 0.2 * (1 + 1e-3)
    assert r.gamma_min > 0.15
    ra = sysid.invalidate(Gd, data, structure="additive", noise_bound=alpha, tol=1e-3)
    assert ra.gamma_min > 0 and ra.certificate().markov.shape[1:] == (2, 2)
    ri = sysid.invalidate(Gd, data[:30], structure="input-multiplicative", noise_bound=alpha, tol=1e-3)
    assert ri.gamma_lower <= ri.gamma_min
    assert "output-multiplicative" in r.summary()
    assert list(r.to_dataframe().columns)[:3] == ["noise_bound", "gamma_min", "gamma_lower"]


def test_curve_is_monotone():
    G, data, alpha = siso_case(100, seed=4)
    curve = sysid.invalidation_curve(G, data, [0.5 * alpha, alpha, 4 * alpha])
    g = curve.gamma_min
    assert g[0] >= g[1] - 1e-4 and g[1] >= g[2] - 1e-4
    assert len(curve.to_dataframe()) == 3
    assert "noise_bound" in curve.summary()


def test_bad_input():
    G, data, alpha = siso_case(50)
    with pytest.raises(ValueError, match="noise_bound"):
        sysid.invalidate(G, data, noise_bound=-1.0)
    with pytest.raises(ValueError, match="inputs"):
        sysid.invalidate(control.tf([[[1.0], [1.0]]], [[[1.0, -0.5], [1.0, -0.5]]], 1.0), data, noise_bound=alpha)
    named = control.tf(B_G, A_G, 1.0, inputs=["reflux"], outputs=["x_MeAc"])
    with pytest.warns(UserWarning, match="do not match"):   # paired by position, with a warning
        sysid._invalidation._problem(named, data, "output-multiplicative", None)
    with pytest.raises(ValueError, match="structure"):
        sysid.invalidate(G, data, structure="multiplicative")
    with pytest.raises(ValueError, match="dt"):
        sysid.invalidate(control.tf(B_G, A_G, 2.0), data)
    with pytest.raises(TypeError):
        sysid.invalidate(G, data, noise_bond=alpha)
    with pytest.raises(SolverError, match="status"):
        sysid.invalidate(G, data, noise_bound=alpha, max_iter=3)


@settings(max_examples=5, deadline=None)
@given(gain=st.floats(0.05, 0.5), seed=st.integers(0, 1000))
def test_property_true_delta_is_consistent(gain, seed):
    """The perturbation that made the data is admissible, so gamma_min <= its norm (up to the tolerance)."""
    G, data, alpha = siso_case(60, seed=seed, gain=gain)
    r = sysid.invalidate(G, data, noise_bound=alpha)
    assert r.gamma_lower <= r.gamma_min <= gain * (1 + 2e-3)


def test_frequency_bounds_smith_doyle_and_bands():
    G, data, alpha = siso_case(400, seed=9)
    fb = sysid.frequency_bounds(G, data, noise_bound=alpha)
    ok = np.isfinite(fb.bound)
    assert ok.sum() > 10
    # the all-pass has |Delta| = 0.3 at every frequency: the estimate sits near it where z is excited
    assert 0.15 < np.nanmedian(fb.bound) < 0.5
    fbb = sysid.frequency_bounds(G, data, noise_bound=alpha, method="bands", n_bands=3, tol=1e-3)
    assert np.all(fbb.details["gamma_min"] <= 0.3 * (1 + 2e-3))
    assert np.all(fbb.details["gamma_min"] > 0.1)
    with pytest.raises(ValueError, match="estimate"):
        sysid.frequency_bounds(G, data, method="confidence", omega=[0.1])
    with pytest.raises(ValueError, match="method"):
        sysid.frequency_bounds(G, data, method="smithdoyle")


def test_cli_uncertainty_end_to_end(tmp_path, capsys):
    import json

    import matplotlib

    matplotlib.use("Agg")
    from sysid.cli import main

    G, data, alpha = siso_case(200, seed=21)
    G = control.tf(B_G, A_G, 60.0, inputs=["u1"], outputs=["y1"])
    data = IOData(np.asarray(data.y), np.asarray(data.u), 60.0, inputs=["u1"], outputs=["y1"])
    sysid.save_model(tmp_path / "m.json", G)
    sysid.write_csv(tmp_path / "d.csv", data)
    out = tmp_path / "w.json"
    rc = main(["uncertainty", str(tmp_path / "m.json"), str(tmp_path / "d.csv"), "--time", "time",
               "--delay-max", "170", "--noise-bound", str(alpha), "--method", "constant", "--order", "2",
               "-o", str(out),
               "--mat", str(tmp_path / "w.mat"), "--plot", str(tmp_path / "w.png")])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "sysid.weight/1"
    l_d = np.asarray(doc["bounds"]["l_Delta"])
    W = sysid.load_weight(out)
    om = np.asarray(doc["magnitude"]["omega"])
    assert np.all(np.abs(sysid._lti.freqresp(W, om)[:, 0, 0]) >= l_d * (1 - 1e-9))
    lm = np.asarray(doc["bounds"]["l_m"])
    assert 0.27 < lm[0] <= 0.3003                          # the certified gamma_min of the all-pass case
    assert (tmp_path / "w.mat").exists() and (tmp_path / "w.png").exists()
    # bad input: one-line errors with exit code 2
    rc = main(["uncertainty", str(tmp_path / "m.json"), str(tmp_path / "d.csv"), "--time", "time",
               "--delay-max", "-1", "-o", str(tmp_path / "x.json")])
    assert rc == 2 and "delay-max" in capsys.readouterr().err
    rc = main(["uncertainty", str(tmp_path / "m.json"), str(tmp_path / "d.csv"), "--time", "time",
               "--noise-bound", "-1", "-o", str(tmp_path / "x.json")])
    assert rc == 2 and not (tmp_path / "x.json").exists()
    rc = main(["uncertainty", str(tmp_path / "m.json"), str(tmp_path / "d.csv"), "--time", "time",
               "--informed", "0.01", "0.001", "-o", str(tmp_path / "x.json")])
    assert rc == 2 and "--informed" in capsys.readouterr().err and not (tmp_path / "x.json").exists()
    # the informed band and the rule outside it reach the weight file's provenance
    rc = main(["uncertainty", str(tmp_path / "m.json"), str(tmp_path / "d.csv"), "--time", "time",
               "--noise-bound", str(alpha), "--method", "smith-doyle", "--informed", "1e-3", "1e-2",
               "--uninformed", "grow", "-o", str(tmp_path / "g.json")])
    assert rc == 0
    prov = json.loads((tmp_path / "g.json").read_text())["provenance"]
    assert prov["informed_band_rad_s"] == [1e-3, 1e-2] and prov["uninformed"] == "grow"


def test_frequency_bounds_from_confidence_regions():
    rng = np.random.default_rng(0)
    n = 600
    u = gbn(n, 0.1, rng)
    y = scipy.signal.lfilter(B_G, A_G, u) + 0.01 * rng.standard_normal(n)
    est = sysid.estimate_obf(IOData(y, u, 1.0), poles=[[0.65 + 0.17j, 0.65 - 0.17j]])
    om = np.logspace(-2, 0.4, 8)
    fb = sysid.frequency_bounds(None, omega=om, method="confidence", estimate=est, structure="additive")
    fr = est.frequency_response(om, level=0.95)
    from scipy.stats import chi2
    radius = np.sqrt(chi2.ppf(0.95, 2) * np.linalg.eigvalsh(fr.cov[:, 0, 0])[:, -1])
    np.testing.assert_allclose(fb.bound, radius, rtol=1e-10)
    fm = sysid.frequency_bounds(None, omega=om, method="confidence", estimate=est)
    np.testing.assert_allclose(fm.bound, radius / np.abs(fr.response[:, 0, 0]), rtol=1e-10)


def test_weight_shape_scales_gamma():
    """With the shape W = 2 the same data need half the level: gamma_min(W=2) = gamma_min(W=1) / 2."""
    G, data, alpha = siso_case(80, seed=13)
    r1 = sysid.invalidate(G, data, noise_bound=alpha)
    r2 = sysid.invalidate(G, data, noise_bound=alpha, weight=control.tf([2.0], [1.0], 1.0))
    assert r2.gamma_min == pytest.approx(r1.gamma_min / 2, rel=2e-3)
    with pytest.raises(ValueError, match="SISO"):
        sysid.invalidate(G, data, weight=control.tf([[[1.0], [1.0]]], [[[1.0], [1.0]]], 1.0))


def test_results_plot_and_pickle(tmp_path):
    import pickle

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    G, data, alpha = siso_case(60, seed=8)
    r = sysid.invalidate(G, data, noise_bound=alpha)
    assert len(r.plot()) == 1
    fb = sysid.frequency_bounds(G, data, noise_bound=alpha)
    assert len(fb.plot()) == 1
    curve = sysid.invalidation_curve(G, data, [alpha, 2 * alpha])
    assert len(curve.plot()) == 2
    plt.close("all")
    back = pickle.loads(pickle.dumps(r))
    assert back.gamma_min == r.gamma_min and back.consistent(r.gamma_min) is True


def test_real_data_dryer(real_data):
    """DaISy hair dryer (Ljung 1987), real data: with the model's own residual as noise bound Delta = 0 is
    admissible, so gamma_min ~ 0; with half of it a certified, larger level is needed and the certificate
    reproduces the record (T_z of real data is far too ill-conditioned to invert)."""
    d = sysid.remove_means(sysid.read_csv(real_data / "daisy/dryer.dat", inputs=["c1"], outputs=["c2"], dt=0.08,
                                          header=None))[:400]
    G = sysid.estimate_obf(d, n_poles=3).model
    e = np.asarray(d.y) - sysid._lti.simulate(G, np.asarray(d.u))
    r1 = sysid.invalidate(G, d, noise_bound=np.linalg.norm(e))
    assert r1.gamma_min < 1e-3
    r2 = sysid.invalidate(G, d, noise_bound=0.5 * np.linalg.norm(e))
    assert r2.gamma_lower > 0.01 and r2.gamma_min > r1.gamma_min
    c = r2.certificate()
    z = sysid._lti.simulate(G, np.asarray(d.u))[:, 0]
    v = np.asarray(d.y)[:, 0] - z
    np.testing.assert_allclose(np.convolve(c.markov[:400, 0, 0], z)[:400] + c.noise[:, 0], v,
                               atol=1e-8 * np.linalg.norm(v))
    assert np.linalg.norm(c.noise) <= 0.5 * np.linalg.norm(e) * (1 + 1e-9)


def test_cli_uncertainty_replays_the_models_preprocessing(tmp_path):
    """A model fitted on prefiltered, scaled data is invalidated on the log treated the same way."""
    import json

    from sysid.cli import main

    rng = np.random.default_rng(3)
    n = 400
    u = np.repeat(rng.choice([-1.0, 1.0], size=(n // 10, 1)), 10, axis=0)
    y = scipy.signal.lfilter(B_G, A_G, u[:, 0])[:, None] + 0.01 * rng.standard_normal((n, 1))
    drift = np.linspace(0.0, 1.0, n)[:, None] ** 2 * np.abs(y).max()     # slow drift the highpass removes
    raw = IOData(5.0 + 2.0 * (y + drift), 1.0 + 0.5 * u, 60.0, inputs=["u1"], outputs=["y1"])
    # a highpass whose start-up transient (tau = 200 s) is discarded: the filtered relation y_F = G u_F is exact
    prep = sysid.highpass(sysid.scale(sysid.remove_means(raw), output_scale=0.5, input_scale=0.5), pole=5e-3,
                          zero=1e-5, order=4, discard=4000.0)
    G = control.tf(B_G, A_G, 60.0, inputs=["u1"], outputs=["y1"])
    sysid.save_model(tmp_path / "m.json", G, history=prep.history)
    sysid.write_csv(tmp_path / "d.csv", raw)
    out = tmp_path / "w.json"
    assert main(["uncertainty", str(tmp_path / "m.json"), str(tmp_path / "d.csv"), "--time", "time",
                 "--noise-bound", "0.25", "--method", "constant", "--order", "1", "-o", str(out)]) == 0
    lm = np.asarray(json.loads(out.read_text())["bounds"]["l_m"])
    # once preprocessed like the estimation data, the drift is gone: the data are the model's output plus noise
    assert lm.max() < 0.05
    # (offsets and scaling alone would leave the drift in: ADMM then needs a noise norm of about 2, far above it)


# ---------------------------------------------------------------------------------------------- initial state
def _away_from_rest_case(n, x0, seed=0, gain=0.3, rel_noise=1e-3):
    """The all-pass case of ``siso_case`` on a plant that starts from the state *x0*: ``y = (I + Delta)(G u +
    free response) + d``, ``Delta = 0.3 * all-pass`` (so the true level is 0.3)."""
    rng = np.random.default_rng(seed)
    u = gbn(n, 0.1, rng)
    G = control.ss(control.tf(B_G, A_G, 1.0))
    A, B, C, D = (np.asarray(m, float) for m in (G.A, G.B, G.C, G.D))
    x = np.asarray(x0, float)
    z = np.empty(n)
    for k in range(n):
        z[k] = (C @ x)[0] + D[0, 0] * u[k]
        x = A @ x + B[:, 0] * u[k]
    y = z + gain * scipy.signal.lfilter([-0.5, 1.0], [1.0, -0.5], z)
    e = rng.standard_normal(n)
    alpha = rel_noise * np.linalg.norm(y)
    return G, IOData(y + e * (alpha / np.linalg.norm(e)), u, 1.0), alpha


@pytest.mark.parametrize("x0", ["estimate", "auto"])
def test_record_away_from_rest_brackets_the_true_level(x0):
    G, data, alpha = _away_from_rest_case(1000, [8.0, -5.0])
    r = sysid.invalidate(G, data, noise_bound=alpha, x0=x0, tol=1e-3)
    assert r.x0 == "estimated"
    assert r.gamma_lower <= 0.3 <= r.gamma_min * (1 + 1e-3) and r.gamma_min <= 0.3 * 1.005
    assert r.gamma_lower > 0.29
    assert "initial state" in r.summary() and r.notes
    if x0 == "auto":
        assert "does not start at rest" in r.notes[0]


def test_record_away_from_rest_has_no_certificate_at_rest():
    G, data, alpha = _away_from_rest_case(300, [8.0, -5.0])
    with pytest.raises(sysid.SolverError):
        sysid.invalidate(G, data, noise_bound=alpha, x0="zero", tol=1e-3, max_iter=2000)


def test_auto_keeps_a_record_at_rest_at_rest():
    G, data, alpha = siso_case(300)
    r = sysid.invalidate(G, data, noise_bound=alpha, tol=1e-3)
    assert r.x0 == "zero" and not r.notes
    assert 0.27 <= r.gamma_min <= 0.3003


def test_noise_bound_estimate_of_white_noise():
    """With the exact model the residual is the noise: the difference estimate recovers ||d||_2 within 5 %."""
    rng = np.random.default_rng(4)
    n = 2000
    u = gbn(n, 0.1, rng)
    y0 = scipy.signal.lfilter(B_G, A_G, u)
    d = 0.05 * rng.standard_normal(n)
    data = IOData(y0 + d, u, 1.0)
    G = control.tf(B_G, A_G, 1.0)
    a = sysid.estimate_noise_bound(G, data)
    assert a == pytest.approx(np.linalg.norm(d), rel=0.05)
    r = sysid.invalidate(G, data, tol=1e-3)                       # the default: the estimated bound
    assert r.noise_bound_estimated and r.noise_bound == pytest.approx(a)
    assert "estimated from the residual" in r.summary()


def test_mimo_transfer_matrix_models_are_accepted():
    """A continuous 2x2 transfer matrix (sampled through its state-space realisation) and its state-space form
    give the same gamma_min."""
    rng = np.random.default_rng(2)
    Gc = control.tf([[[1.0], [0.5]], [[0.2], [2.0]]], [[[10.0, 1.0], [5.0, 1.0]], [[8.0, 1.0], [20.0, 1.0]]])
    Gd = control.sample_system(control.ss(Gc), 1.0, method="zoh")
    u = np.column_stack([gbn(400, 0.1, rng), gbn(400, 0.1, rng)])
    yG = sysid._lti.simulate(Gd, u)
    y = yG * 1.1 + 1e-3 * rng.standard_normal(yG.shape)
    data = IOData(y, u, 1.0)
    r1 = sysid.invalidate(Gc, data, noise_bound=0.05, tol=1e-3, x0="zero")
    r2 = sysid.invalidate(Gd, data, noise_bound=0.05, tol=1e-3, x0="zero")
    assert r1.gamma_min == pytest.approx(r2.gamma_min, rel=1e-6)
    assert r1.gamma_min <= 0.1 * 1.01
    fb = sysid.frequency_bounds(Gc, data, noise_bound=0.05)
    assert np.nanmax(fb.bound) < 0.2


def test_stored_sequence_is_not_the_extension_but_extension_is():
    """The Markov sequence read as an FIR filter exceeds gamma (what the certificate is not); the constructed
    central extension has ||Delta||_inf <= gamma, checked independently on a dense grid of its state space, and
    reproduces the record by simulation."""
    G, data, alpha = siso_case(80, seed=1)
    r = sysid.invalidate(G, data, noise_bound=alpha, x0="zero", tol=1e-3)
    c = r.certificate()
    assert c.fir_peak_gain() > c.gamma * 1.01              # the defect: the stored FIR is not within gamma
    assert "exists" in c.summary()
    ex = c.extension(dt=1.0)
    assert ex.verified and ex.delta.nstates == 79
    D = ex.delta
    # independent check of the norm: python-control's frequency response of the state space, 4000 points
    w = np.linspace(0.0, np.pi, 4000)
    mag = np.abs(np.asarray(D(np.exp(1j * w))).reshape(-1))
    assert mag.max() <= r.gamma_min * (1 + 1e-9)
    # the extension reproduces the data: Delta z + d = y - G u (z = G u), by simulating the state space
    u = np.asarray(data.u)[:, 0]
    z = scipy.signal.lfilter(B_G, A_G, u)
    v = np.asarray(data.y)[:, 0] - z
    out = np.asarray(control.forced_response(D, T=np.arange(80.0), U=z).outputs).reshape(-1)
    np.testing.assert_allclose(out + c.noise[:, 0], v, atol=1e-9 * np.linalg.norm(v))


def test_extension_of_a_mimo_certificate():
    rng = np.random.default_rng(4)
    n = 60
    u = np.column_stack([gbn(n, 0.1, rng), gbn(n, 0.15, rng)])
    G = control.ss(control.tf([[[0.1, 0.05], [0.02]], [[0.03], [0.2, 0.0]]],
                              [[[1, -1.3, 0.45], [1, -0.8]], [[1, -0.7], [1, -0.5, 0.0]]], 1.0))
    y0 = np.asarray(control.forced_response(G, T=np.arange(n, dtype=float), U=u.T).outputs).T
    y = y0 + 0.2 * np.roll(y0, 1, axis=0) * np.array([1.0, -1.0])
    y[0] = y0[0]
    data = IOData(y + 1e-3 * rng.standard_normal(y.shape), u, 1.0)
    r = sysid.invalidate(G, data, noise_bound=2e-3 * np.linalg.norm(y), x0="zero", tol=1e-3)
    ex = r.certificate().extension()
    assert ex.verified
    w = np.linspace(0.0, np.pi, 1500)
    peak = max(np.linalg.norm(np.asarray(ex.delta(np.exp(1j * x))), 2) for x in w)
    assert peak <= r.gamma_min * (1 + 1e-9)
