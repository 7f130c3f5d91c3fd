"""Tests of sysid._freqfit: rational fitting of frequency responses and model reduction (issue 6).

Reference numbers come from outside this module: the paper's eq. (19) (``sysid.paper.EQ19``, checked against the
paper's JSON by the paper tests), exact algebra (padding with nearly cancelling pole-zero pairs, exact ZOH
sampling by scipy's matrix exponential), and an independent brute-force minimisation of the criterion on a
small case.
"""
from __future__ import annotations

import pickle

import matplotlib

matplotlib.use("Agg")

import control
import numpy as np
import pytest
import scipy.optimize
import scipy.signal
from hypothesis import given, settings, strategies as st

import sysid
from sysid import paper
from sysid._errors import IllConditionedWarning
from sysid._freqfit import default_grid
from sysid._lti import freqresp

W200 = np.logspace(-5, 0, 200)


def eq19_coefficients():
    """{(i, j): (num, den)} of eq. (19), descending powers of s."""
    return {ij: paper._element(*spec) for ij, spec in paper.EQ19.items()}


def rel_coef_error(model, ref):
    """Largest relative error over every numerator and denominator coefficient."""
    worst = 0.0
    for (i, j), (num, den) in ref.items():
        n = np.trim_zeros(np.asarray(model.num[i][j], float), "f")
        d = np.trim_zeros(np.asarray(model.den[i][j], float), "f")
        assert n.shape == num.shape and d.shape == den.shape, (i, j, n, d)
        worst = max(worst, np.max(np.abs(n - num) / np.abs(num)), np.max(np.abs(d - den) / np.abs(den)))
    return worst


def cascade(gain, zeros, poles):
    """SISO state space as a cascade of second-order sections (well conditioned, unlike a companion form)."""
    sos = scipy.signal.zpk2sos(zeros, poles, gain, analog=True)
    sys = control.ss([], [], [], [[1.0]])
    for sec in sos:
        b, a = np.trim_zeros(sec[:3], "f"), np.trim_zeros(sec[3:], "f")
        sys = control.series(sys, control.ss(control.tf(b, a)))
    return sys


def block_ss(elements, ny, nu, dt=0.0):
    """MIMO state space from SISO state spaces per element (block diagonal, non-minimal)."""
    As, Bs, Cs = [], [], []
    for (i, j), e in elements.items():
        A, B, C = np.asarray(e.A), np.asarray(e.B), np.asarray(e.C)
        Bf = np.zeros((A.shape[0], nu))
        Bf[:, j] = B[:, 0]
        Cf = np.zeros((ny, A.shape[0]))
        Cf[i, :] = C[0, :]
        As.append(A), Bs.append(Bf), Cs.append(Cf)
    import scipy.linalg
    return control.ss(scipy.linalg.block_diag(*As), np.vstack(Bs), np.hstack(Cs), np.zeros((ny, nu)), dt,
                      inputs=paper.INPUTS, outputs=paper.OUTPUTS)


def eq19_zpk():
    """{(i, j): (gain, zeros, poles)} of eq. (19)."""
    out = {}
    for ij, (k, z, facs) in paper.EQ19.items():
        poles = np.concatenate([np.roots(f) for f in facs])
        out[ij] = (k, np.asarray(z, float), poles)
    return out


PADS = np.array([2e-4, 1.5e-3, 0.03, 0.2])   # rad/s: below, inside and above the band of eq. (19)


def padded_zpk(delta=1e-5):
    """Eq. (19) with 4 nearly cancelling pole-zero pairs per element: 7th-order elements."""
    out = {}
    for (i, j), (k, z, p) in eq19_zpk().items():
        pp = -PADS * (1 + 0.1 * (i + 2 * j))
        zz = pp * (1 + delta * np.array([1, -1, 1, -1]))
        out[(i, j)] = (k, np.concatenate([zz, z]), np.concatenate([pp, p]))
    return out


def zpk_tf(zpk):
    nums = [[None, None], [None, None]]
    dens = [[None, None], [None, None]]
    for (i, j), (k, z, p) in zpk.items():
        nums[i][j] = k * np.real(np.poly(z))
        dens[i][j] = np.real(np.poly(p))
    return control.tf(nums, dens, inputs=paper.INPUTS, outputs=paper.OUTPUTS, name="padded")


# ------------------------------------------------------------------------------------------- figures of issue 6

@pytest.mark.parametrize("weight", [None, "paper"])
def test_eq19_recovered_from_its_own_response(weight):
    H = freqresp(paper.plant(), W200)
    res = sysid.fit_frequency_response(W200, H, orders=3, weight=weight)
    assert rel_coef_error(res.model, eq19_coefficients()) <= 1e-6
    assert res.max_rel_error < 1e-10
    assert res.model.dt == 0


def test_eq19_recovered_with_fixed_rhp_zero_and_factors_in_eq19_layout():
    res = sysid.reduce_model(paper.plant(), 3, omega=W200, fixed_zeros=[0.0105])
    assert rel_coef_error(res.model, eq19_coefficients()) <= 1e-6
    for ij, (k, zeros, facs) in paper.EQ19.items():
        gain, z, f = res.factors[ij]
        assert gain == pytest.approx(k, rel=1e-6)
        np.testing.assert_allclose(z, zeros, rtol=1e-6)
        assert len(f) == len(facs)
        for a, b in zip(f, facs):
            np.testing.assert_allclose(a, b, rtol=1e-6)
    assert list(res.model.input_labels) == paper.INPUTS and list(res.model.output_labels) == paper.OUTPUTS


def test_padded_20th_order_model_reduces_back_to_third_order():
    """Transfer-function input: every element 7th order, reduced with GW to 3rd order."""
    P = zpk_tf(padded_zpk())
    res = sysid.reduce_model(P, 3, omega=W200, weight="paper")   # the column's GW, given explicitly
    assert res.original_order == 7
    assert res.max_rel_error <= 1e-4
    # the reduced elements are eq. (19) again, up to the O(delta) perturbation of the padding
    for (i, j), (num, den) in eq19_coefficients().items():
        np.testing.assert_allclose(res.model.den[i][j], den, rtol=1e-3)


def test_padded_state_space_model_reduces_back_to_third_order():
    """The same padded plant as a 28-state block state space (cascade realisation of each element)."""
    P = block_ss({ij: cascade(*zpk) for ij, zpk in padded_zpk().items()}, 2, 2)
    assert P.nstates == 28
    res = sysid.reduce_model(P, 3, omega=W200, weight="paper")
    assert res.max_rel_error <= 1e-4
    assert np.all(res.orders == 3)


def test_zoh_sampled_eq19_reduces_to_eq19_through_exact_zoh_inverse():
    """Eq. (19) sampled with ZOH at 60 s (scipy's exact matrix exponential): the continuous reduction of the
    discrete model is eq. (19) again."""
    els = {}
    for ij, (k, z, p) in eq19_zpk().items():
        A, B, C, D = scipy.signal.zpk2ss(z, p, k)
        Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), 60.0, method="zoh")
        els[ij] = control.ss(Ad, Bd, Cd, Dd, 60.0)
    Gd = block_ss(els, 2, 2, dt=60.0)
    res = sysid.reduce_model(Gd, 3, weight="paper")
    assert res.d2c == "zoh"
    assert res.omega[-1] == pytest.approx(np.pi / 60)
    assert rel_coef_error(res.model, eq19_coefficients()) <= 1e-6
    # the direct fit of the response at exp(j w dt) is offered too; it cannot represent the ZOH's half-sample
    # lag with 3rd-order rational elements, so it is worse (measured: max weighted relative error 0.026)
    direct = sysid.reduce_model(Gd, 3, d2c="response", weight="paper")
    assert direct.d2c == "response"
    assert 1e-3 < direct.max_rel_error < 0.1


# ------------------------------------------------------------------------------------------- other properties

def test_matches_brute_force_minimum_on_a_small_case():
    """First-order fit b/(s + a) of 1/((s+1)(s+10)) with a weight: compare with a dense grid search refined by
    Nelder-Mead on the criterion itself (independent of the SK/LM machinery)."""
    w = np.logspace(-2, 2, 80)
    H = 1.0 / ((1j * w + 1) * (1j * w + 10))
    Wt = 1.0 / (1 + w)

    def J(p):
        a, b = np.exp(p[0]), p[1]
        return np.sum((Wt * np.abs(H - b / (1j * w + a))) ** 2)

    grid = [(la, b) for la in np.linspace(-3, 3, 121) for b in np.linspace(-1, 1, 201)]
    start = min(grid, key=J)
    ref = scipy.optimize.minimize(J, start, method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-18,
                                                                           "maxiter": 20000})
    res = sysid.fit_frequency_response(w, H, orders=1, weight=Wt)
    a_fit = res.model.den[0][0][1]
    b_fit = res.model.num[0][0][-1]
    assert a_fit == pytest.approx(np.exp(ref.x[0]), rel=1e-5)
    assert b_fit == pytest.approx(ref.x[1], rel=1e-5)
    assert res.criterion <= ref.fun * (1 + 1e-8)


@settings(max_examples=25, deadline=None)
@given(st.floats(-4, -1), st.floats(-1.5, 1.5), st.floats(0.05, 0.9), st.floats(-3, 0), st.booleans())
def test_random_second_order_systems_are_recovered(logwn, logz, zeta, logk, rhp_zero):
    """Property: any stable 2nd-order element (complex or real poles, LHP or RHP zero) is recovered from its
    noise-free response over 4 decades."""
    wn = 10 ** logwn
    z = (1 if rhp_zero else -1) * wn * 10 ** logz
    k = 10 ** logk
    num = k * np.array([1.0, -z])
    den = np.array([1.0, 2 * zeta * wn, wn ** 2])
    w = np.logspace(logwn - 2, logwn + 2, 100)
    H = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    res = sysid.fit_frequency_response(w, H, orders=2)
    np.testing.assert_allclose(res.model.den[0][0], den, rtol=1e-6, atol=1e-6 * wn ** 2)
    np.testing.assert_allclose(res.model.num[0][0], num, rtol=1e-6)


def test_common_denominator_per_output_recovers_eq19_rows():
    """Rows of eq. (19) share a 5th-order denominator (G11, G12 share the pole at -0.0118, ...)."""
    H = freqresp(paper.plant(), W200)
    res = sysid.fit_frequency_response(W200, H, orders=5, num_orders=4, common_denominator=True)
    assert res.max_rel_error < 1e-8
    for i in range(2):
        np.testing.assert_allclose(res.model.den[i][0], res.model.den[i][1], rtol=0)
    expected_row0 = np.sort(np.concatenate([np.roots(f) for f in [[1, 0.0118], [1, 0.0025], [1, 4.46e-5],
                                                                    [1, 0.0010, 8.28e-7]]]))
    poles_row0 = np.sort(np.roots(res.model.den[0][0]))
    np.testing.assert_allclose(poles_row0, expected_row0, rtol=1e-6)


def test_unequal_orders_in_a_common_denominator_row_raise():
    H = freqresp(paper.plant(), W200)
    with pytest.raises(ValueError, match="same order"):
        sysid.fit_frequency_response(W200, H, orders=[[3, 4], [3, 3]], common_denominator=True)


def test_stability_is_enforced_or_not():
    w = np.logspace(-2, 2, 60)
    H = 2.0 / (1j * w - 0.5)                                   # unstable first-order element
    res = sysid.fit_frequency_response(w, H, orders=1, stable=True)
    assert np.all(np.real(res.model.poles()) < 0)
    assert res.max_rel_error < 1.0                             # honest: it cannot be exact ...
    assert res.max_rel_error > 1e-3                            # ... and it says so
    free = sysid.fit_frequency_response(w, H, orders=1, stable=False)
    np.testing.assert_allclose(free.model.poles(), [0.5], rtol=1e-8)
    assert free.max_rel_error < 1e-10


def test_order_scan_picks_the_smallest_sufficient_order():
    P = zpk_tf(padded_zpk())
    res = sysid.reduce_model(P, "auto", omega=W200, tol=1e-4, weight="paper")
    assert np.all(res.orders == 3)
    for ij, tried in res.order_scan.items():
        assert [n for n, _ in tried] == [1, 2, 3]
        assert tried[-1][1] <= 1e-4 < tried[-2][1]


def test_per_element_orders_and_numerator_orders():
    H = freqresp(paper.plant(), W200)
    res = sysid.fit_frequency_response(W200, H, orders=[[3, 2], [2, 3]], num_orders=[[2, 1], [1, 0]])
    assert res.orders.tolist() == [[3, 2], [2, 3]]
    assert res.num_orders.tolist() == [[2, 1], [1, 0]]
    assert len(res.model.num[1][1]) == 1 and len(res.model.den[0][1]) == 3
    assert res.rel_error[0, 0] < 1e-10 and res.rel_error[0, 1] > 1e-3


def test_discrete_model_with_negative_real_pole_falls_back_to_the_response():
    Gd = control.ss([[-0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)     # pole at z = -0.5: no ZOH preimage
    res = sysid.reduce_model(Gd, 1, weight=None)
    assert res.d2c == "response"
    with pytest.raises(ValueError, match="negative real axis"):
        sysid.reduce_model(Gd, 1, weight=None, d2c="zoh")


def test_default_grid_covers_the_poles():
    w = default_grid(paper.plant())
    assert w[0] == pytest.approx(4.46e-6) and w[-1] == pytest.approx(0.188) and w.size == 200
    wd = default_grid(control.sample_system(control.ss(control.tf([1.0], [1.0, 0.01])), 60.0))
    assert wd[-1] == pytest.approx(np.pi / 60)


def test_inputs_are_not_modified_and_result_pickles():
    H = freqresp(paper.plant(), W200)
    H0, w0 = H.copy(), W200.copy()
    H.setflags(write=False)
    res = sysid.fit_frequency_response(W200, H, orders=3)
    np.testing.assert_array_equal(H, H0)
    np.testing.assert_array_equal(W200, w0)
    back = pickle.loads(pickle.dumps(res))
    np.testing.assert_allclose(back.fitted, res.fitted)


def test_summary_dataframe_and_plot():
    import matplotlib.pyplot as plt

    res = sysid.reduce_model(paper.plant(), 3, omega=W200)
    text = res.summary()
    assert "x_MeAc <- reflux_ratio" in text and "a continuous model of order 3" in text
    assert "(s - 0.0105)" in text
    df = res.to_dataframe()
    assert list(df["output"]) == ["x_MeAc", "x_MeAc", "x_H2O", "x_H2O"]
    assert {"gain", "zeros", "poles", "den_factors", "rel_error"} <= set(df.columns)
    axes = res.plot()
    assert axes.shape == (4, 2)
    assert len(axes[0, 0].get_lines()) == 2
    fig, ax = plt.subplots(4, 2)
    assert res.plot(ax=ax).shape == (4, 2)
    with pytest.raises(ValueError, match="8 axes"):
        res.plot(ax=ax[:2])
    plt.close("all")


def test_weight_forms_agree():
    H = freqresp(paper.plant(), W200)
    gw = np.abs(freqresp(paper.reduction_weight(), W200)[:, 0, 0])
    a = sysid.fit_frequency_response(W200, H, orders=2, weight="paper")
    b = sysid.fit_frequency_response(W200, H, orders=2, weight=paper.reduction_weight())
    c = sysid.fit_frequency_response(W200, H, orders=2, weight=gw)
    d = sysid.fit_frequency_response(W200, H, orders=2, weight=np.broadcast_to(gw[:, None, None], H.shape))
    for r in (b, c, d):
        np.testing.assert_allclose(r.rel_error, a.rel_error, rtol=1e-8)


def test_over_parametrised_fit_warns():
    w = np.logspace(-2, 2, 50)
    H = 1.0 / (1j * w + 1)
    with pytest.warns(IllConditionedWarning, match="rank-deficient"):
        res = sysid.fit_frequency_response(w, H, orders=3)
    assert res.max_rel_error < 1e-8


# ------------------------------------------------------------------------------------------- bad input

@pytest.fixture
def siso():
    w = np.logspace(-2, 2, 30)
    return w, 1.0 / (1j * w + 1)


def test_non_finite_response_raises(siso):
    w, H = siso
    H = H.copy()
    H[7] = np.nan
    with pytest.raises(ValueError, match=r"response must be finite.*index 7"):
        sysid.fit_frequency_response(w, H, orders=1)


def test_fewer_points_than_parameters_raises():
    w = np.logspace(-1, 1, 5)
    H = 1.0 / (1j * w + 1)
    with pytest.raises(ValueError, match=r"fewer frequency points \(5\) than free parameters \(6\)"):
        sysid.fit_frequency_response(w, H, orders=3)


@pytest.mark.parametrize("omega, match", [
    ([1.0, 0.5, 2.0], "sorted increasing"),
    ([0.5, 1.0, 1.0], "repeat"),
    ([-1.0, 0.5, 2.0], ">= 0"),
    ([0.0], "> 0"),
    ([], "at least one"),
])
def test_bad_frequency_grids_raise(omega, match):
    H = np.ones(len(omega), dtype=complex)
    with pytest.raises(ValueError, match=match):
        sysid.fit_frequency_response(omega, H, orders=0)


def test_orders_that_cannot_be_met_raise(siso):
    w, H = siso
    with pytest.raises(ValueError, match="improper"):
        sysid.fit_frequency_response(w, H, orders=1, num_orders=2)
    with pytest.raises(ValueError, match="fixed zeros"):
        sysid.fit_frequency_response(w, H, orders=1, fixed_zeros=[0.3])
    with pytest.raises(ValueError, match=">= 0"):
        sysid.fit_frequency_response(w, H, orders=-1)
    with pytest.raises(ValueError, match="shape"):
        sysid.fit_frequency_response(w, H, orders=[1, 2])
    with pytest.raises(ValueError, match="exceeds the order 3"):
        sysid.reduce_model(paper.plant(), 4)
    with pytest.raises(ValueError, match="exceeds the order 1"):
        sysid.reduce_model(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), 2)
    with pytest.raises(ValueError, match="'auto'"):
        sysid.fit_frequency_response(w, H, orders="best")


def test_other_bad_arguments_raise(siso):
    w, H = siso
    with pytest.raises(ValueError, match="weight must be 'paper'"):
        sysid.fit_frequency_response(w, H, orders=1, weight="GW")
    with pytest.raises(ValueError, match="weight array must be >= 0"):
        sysid.fit_frequency_response(w, H, orders=1, weight=-np.ones(w.size))
    with pytest.raises(ValueError, match="conjugate pairs"):
        sysid.fit_frequency_response(w, H, orders=2, num_orders=1, fixed_zeros=[1 + 1j])
    with pytest.raises(TypeError):
        sysid.fit_frequency_response(w, H, orders=1, bogus=3)
    with pytest.raises(TypeError, match="python-control"):
        sysid.reduce_model(np.eye(2), 1)
    with pytest.raises(ValueError, match="d2c must be one of"):
        sysid.reduce_model(paper.plant(), 3, d2c="tustin")
    Gd = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)
    with pytest.raises(ValueError, match="Nyquist"):
        sysid.reduce_model(Gd, 1, omega=[0.1, 4.0])
    with pytest.raises(ValueError, match="one row per frequency"):
        sysid.fit_frequency_response(w, H[:-1], orders=1)


def test_reduction_result_with_state_space_original_pickles():
    Gd = control.sample_system(control.ss(control.tf([0.5, 0.3], [1.0, 0.3, 0.02])), 1.0)
    res = sysid.reduce_model(Gd, 2, weight=None)
    back = pickle.loads(pickle.dumps(res))
    assert isinstance(back.original, control.StateSpace) and back.original.dt == 1.0
    np.testing.assert_array_equal(back.original.A, res.original.A)
    assert back.summary() == res.summary()


@settings(max_examples=15, deadline=None)
@given(st.floats(-3, 3).filter(lambda v: abs(v) > 1e-3), st.floats(-3, 3))
def test_fit_is_equivariant_in_response_gain_and_weight_scale(gain, logw):
    """Property: scaling the data by c scales the numerator by c; scaling the weight changes nothing."""
    w = np.logspace(-3, 1, 60)
    H = (1j * w + 0.3) / ((1j * w + 0.05) * (1j * w + 2.0) * (1j * w + 0.01))   # fitted at order 2: not exact
    Wt = 1.0 / np.abs(1j * w + 0.1)
    ref = sysid.fit_frequency_response(w, H, orders=2, weight=Wt)
    res = sysid.fit_frequency_response(w, gain * H, orders=2, weight=Wt * 10 ** logw)
    np.testing.assert_allclose(res.model.den[0][0], ref.model.den[0][0], rtol=1e-6)
    np.testing.assert_allclose(res.model.num[0][0], gain * ref.model.num[0][0], rtol=1e-6)
    np.testing.assert_allclose(res.rel_error, ref.rel_error, rtol=1e-6)


def test_frequency_response_data_are_fitted_on_their_own_frequencies():
    """python-control has no fitfrd (its issue 550): reduce_model takes FrequencyResponseData."""
    G = paper.plant()
    frd = control.frd(G, W200)
    res = sysid.reduce_model(frd, 3, fixed_zeros=[0.0105])
    np.testing.assert_array_equal(res.omega, W200)
    assert rel_coef_error(res.model, eq19_coefficients()) <= 1e-6
    assert "frequency-response data" in res.summary()
    with pytest.raises(ValueError, match="own frequencies"):
        sysid.reduce_model(frd, 3, omega=W200)
    A0 = np.array(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]).A)
    Gss = control.ss(A0, [[1.0]], [[1.0]], [[0.0]])
    sysid.reduce_model(Gss, 1)
    np.testing.assert_array_equal(Gss.A, A0)            # the caller's model is left alone


# ------------------------------------------------------------------------------------------- dead times

def pdt_element(gain, taus, theta, dt):
    """Sampled (ZOH, scipy's matrix exponential) ``gain exp(-theta s) / prod(tau s + 1)`` with the dead time as a
    shift register (theta a whole number of samples)."""
    den = np.real(np.poly([-1.0 / t for t in taus]))
    g = control.ss(control.tf([gain / np.prod(taus)], den))
    gd = control.sample_system(g, dt, method="zoh")
    return sysid.add_io_delay(gd, int(round(theta / dt)))


def block_any(elements, ny, nu, dt, inputs=None, outputs=None):
    """MIMO state space from SISO sampled elements {(i, j): StateSpace} (block diagonal, non-minimal)."""
    import scipy.linalg
    As, Bs, Cs = [], [], []
    D = np.zeros((ny, nu))
    for (i, j), e in elements.items():
        A, B, C = np.asarray(e.A), np.asarray(e.B), np.asarray(e.C)
        Bf = np.zeros((A.shape[0], nu))
        Bf[:, j] = B[:, 0]
        Cf = np.zeros((ny, A.shape[0]))
        Cf[i, :] = C[0, :]
        D[i, j] = float(np.asarray(e.D)[0, 0])
        As.append(A), Bs.append(Bf), Cs.append(Cf)
    kw = {} if inputs is None else dict(inputs=inputs, outputs=outputs)
    return control.ss(scipy.linalg.block_diag(*As), np.vstack(Bs), np.hstack(Cs), D, dt, **kw)


#: a 2x2 plant of first- and second-order elements with dead times that do not split into input and output delays
#: (gain, time constants [s], dead time [s]); sampled at 10 s
PDT = {(0, 0): (2.0, [50.0], 30.0), (0, 1): (-0.8, [120.0, 15.0], 0.0),
       (1, 0): (0.6, [40.0, 25.0], 50.0), (1, 1): (1.5, [80.0], 20.0)}


def test_fopdt_with_shift_register_comes_back_as_first_order_plus_dead_time():
    """2 exp(-30 s) / (50 s + 1) sampled at 10 s, the dead time as 3 shift-register states (4 states in all): the
    reduction keeps the dead time apart and finds the first-order element exactly."""
    Gd = pdt_element(2.0, [50.0], 30.0, 10.0)
    assert Gd.nstates == 4
    res = sysid.reduce_model(Gd, "auto")
    assert res.orders.tolist() == [[1]] and res.order_scan[(0, 0)][0][0] == 1
    assert len(res.order_scan[(0, 0)]) == 1            # the delay-free element is first order: nothing to scan
    np.testing.assert_allclose(res.io_delay, [[30.0]], rtol=0, atol=1e-12)
    assert res.dead_time_samples.tolist() == [[3]] and res.element_orders.tolist() == [[1]]
    assert res.d2c == "zoh"
    np.testing.assert_allclose(res.model.den[0][0], [1.0, 1 / 50.0], rtol=1e-9)
    np.testing.assert_allclose(res.model.num[0][0], [2.0 / 50.0], rtol=1e-9)
    # sampled again with its dead time, the reduced model is the model it came from
    w = np.geomspace(1e-3, 0.3, 40)
    np.testing.assert_allclose(freqresp(res.to_discrete(), w), freqresp(Gd, w), rtol=1e-8)
    assert "dead time 30 s" in res.summary() and "exp(-30 s)" in res.summary()
    assert res.to_dataframe()["dead_time"].tolist() == [30.0]


def test_mimo_fopdt_sopdt_with_non_splitting_dead_times_is_recovered():
    dt = 10.0
    Gd = block_any({ij: pdt_element(*spec, dt) for ij, spec in PDT.items()}, 2, 2, dt,
                   inputs=["u1", "u2"], outputs=["y1", "y2"])
    res = sysid.reduce_model(Gd, "auto")
    assert res.orders.tolist() == [[1, 2], [2, 1]]
    for (i, j), (gain, taus, theta) in PDT.items():
        assert res.io_delay[i, j] == pytest.approx(theta, abs=1e-9)
        poles = np.sort(np.roots(res.model.den[i][j]).real)
        np.testing.assert_allclose(poles, np.sort([-1 / t for t in taus]), rtol=1e-7)
        assert float(control.dcgain(res.model[i, j])) == pytest.approx(gain, rel=1e-8)
    assert list(res.model.input_labels) == ["u1", "u2"]


def test_dead_time_left_to_the_fit_needs_higher_orders():
    """dead_times="fit" gives the old behaviour: the rational fit approximates the dead time (here badly at order
    1), so the order scan climbs."""
    Gd = pdt_element(2.0, [50.0], 30.0, 10.0)
    one = sysid.reduce_model(Gd, 1, dead_times="fit")
    assert np.all(one.io_delay == 0) and one.max_rel_error > 0.05
    auto = sysid.reduce_model(Gd, "auto", dead_times="fit")
    assert auto.orders[0, 0] > 1


def test_explicit_dead_times_are_checked_against_the_impulse_response():
    Gd = pdt_element(2.0, [50.0], 30.0, 10.0)
    res = sysid.reduce_model(Gd, 1, dead_times=[[2]])          # part of the dead time separated, the rest fitted
    assert res.io_delay.tolist() == [[20.0]]
    with pytest.raises(ValueError, match="not a dead time of 5 samples"):
        sysid.reduce_model(Gd, 1, dead_times=[[5]])
    with pytest.raises(ValueError, match="dead_times must be one of|dead_times"):
        sysid.reduce_model(Gd, 1, dead_times="keep")
    with pytest.raises(ValueError, match="need a sampled model"):
        sysid.reduce_model(paper.plant(), 3, dead_times=[[1, 1], [1, 1]])
    with pytest.raises(ValueError, match="exceeds the order 1 of that element of the model without its dead time"):
        sysid.reduce_model(Gd, 2)


def test_dead_times_outside_the_model_are_added():
    res = sysid.reduce_model(pdt_element(2.0, [50.0], 30.0, 10.0), 1, io_delay=60.0)
    assert res.io_delay.tolist() == [[90.0]]
    again = sysid.reduce_model(res, 1, io_delay=5.0)           # a reduced result carries its dead times
    assert again.io_delay.tolist() == [[95.0]] and again.dead_time_samples.tolist() == [[0]]


def _noisy_pdt_data(seed=1, n=1500, dt=10.0):
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([-1.0, 1.0], size=(n // 5, 2)), 5, axis=0)
    G = block_any({ij: pdt_element(*spec, dt) for ij, spec in PDT.items()}, 2, 2, dt)
    y = sysid._lti.simulate(G, u)
    y = y + 0.01 * rng.standard_normal(y.shape)
    return sysid.IOData(y=y, u=u, dt=dt, inputs=["u1", "u2"], outputs=["y1", "y2"], input_units=["V", "V"],
                        output_units=["m", "K"])


def test_every_result_type_and_model_kind_is_accepted():
    data = _noisy_pdt_data()
    delays = np.round(np.array([[PDT[(i, j)][2] for j in range(2)] for i in range(2)]) / 10).astype(int)
    obf = sysid.estimate_obf(data, n_poles=3, delays=delays)
    sub = sysid.estimate_subspace(data, 6, delays=[3, 0])
    arx = sysid.estimate_arx(data, 2, 2, 1)
    for result in (obf, sub, arx):
        red = sysid.reduce_model(result, 2)
        assert red.model.dt == 0 and red.orders.shape == (2, 2)
        assert red.history[:-1] == list(result.history) and red.history[-1]["step"] == "reduce_model"
        assert red.input_units == ["V", "V"] and red.output_units == ["m", "K"]
    # OBF: the estimator's own dead times are used; reduced to the plant's orders, the GOBF model estimated from
    # the noisy record gives the plant's gains and time constants back
    red = sysid.reduce_model(obf, [[1, 2], [2, 1]])
    np.testing.assert_allclose(red.io_delay, [[30.0, 0.0], [50.0, 20.0]])
    assert red.d2c == "zoh" and red.max_rel_error < 0.01
    for (i, j), (gain, taus, _) in PDT.items():
        assert float(control.dcgain(red.model[i, j])) == pytest.approx(gain, rel=0.02)
        np.testing.assert_allclose(np.sort(red.model[i, j].poles().real), np.sort([-1 / t for t in taus]),
                                   rtol=0.05)
    # a reduced result, python-control models (SISO, MIMO, continuous, sampled, tf and ss)
    assert sysid.reduce_model(red, 1).io_delay.tolist() == red.io_delay.tolist()
    for m in (paper.plant(), as_ss(paper.plant()), control.tf([1.0], [10.0, 1.0]),
              control.sample_system(control.tf([1.0], [10.0, 1.0]), 1.0), sub.model):
        assert sysid.reduce_model(m, 1).model.dt == 0
    with pytest.raises(TypeError, match="estimation result with a .model"):
        sysid.reduce_model(object(), 1)


def as_ss(G):
    return sysid._lti.as_statespace(G)


def test_auto_picks_the_smallest_adequate_order_per_element():
    """Elements of orders 2 (poles 80 x apart: order 1 is within 2 %) and 1: the scan stops at the first order within tol, per element,
    and never goes above an element's own order."""
    dt = 10.0
    Gd = block_any({(0, 0): pdt_element(1.0, [200.0, 2.5], 40.0, dt), (0, 1): pdt_element(1.0, [30.0], 0.0, dt)},
                   1, 2, dt)
    for tol in (sysid._freqfit.AUTO_TOL, 1e-6):
        res = sysid.reduce_model(Gd, "auto", tol=tol)
        for idx, tried in res.order_scan.items():
            chosen = int(res.orders[idx])
            errs = dict(tried)
            assert errs[chosen] <= tol
            assert all(errs[n] > tol for n in errs if n < chosen)
            assert max(errs) == chosen                   # the scan stopped there
        assert res.orders[0, 1] == 1
    coarse = sysid.reduce_model(Gd, "auto")
    fine = sysid.reduce_model(Gd, "auto", tol=1e-6)
    assert coarse.orders.tolist() == [[1, 1]] and fine.orders.tolist() == [[2, 1]]
    assert sysid._freqfit.AUTO_TOL == 0.02


def test_default_weight_is_none():
    res = sysid.reduce_model(paper.plant(), 2, omega=W200)
    assert res.weight_kind == "none" and np.all(res.weight == 1.0)
    ref = sysid.fit_frequency_response(W200, freqresp(paper.plant(), W200), orders=2)
    np.testing.assert_allclose(res.rel_error, ref.rel_error, rtol=1e-8)
    gw = sysid.reduce_model(paper.plant(), 2, omega=W200, weight="paper")
    assert gw.weight_kind == "paper" and not np.allclose(gw.rel_error, res.rel_error, rtol=1e-3)


def test_default_grid_comes_from_the_model_not_the_column():
    fast = control.tf([1.0], np.polymul([1.0, 50.0], [1.0, 800.0]))
    w = default_grid(fast)
    assert w[0] == pytest.approx(5.0) and w[-1] == pytest.approx(8000.0)
    fast_d = control.sample_system(fast, 1e-4)
    wd = default_grid(fast_d)
    assert wd[-1] == pytest.approx(np.pi / 1e-4) and wd[0] == pytest.approx(5.0, rel=1e-6)
    res = sysid.reduce_model(fast_d, 2)
    assert res.omega[0] == pytest.approx(5.0, rel=1e-6) and res.max_rel_error < 1e-8


def test_names_with_dots_become_valid_python_control_names():
    res = sysid.fit_frequency_response(W200, freqresp(paper.plant(), W200), orders=3, name="gobf.v2",
                                       inputs=["u.a", "u.b"], outputs=["y1", "y2"])
    assert res.model.name == "gobf_v2" and list(res.model.input_labels) == ["u_a", "u_b"]


def test_reduction_result_with_dead_times_pickles():
    res = sysid.reduce_model(pdt_element(2.0, [50.0], 30.0, 10.0), 1)
    back = pickle.loads(pickle.dumps(res))
    assert back.io_delay.tolist() == [[30.0]] and back.summary() == res.summary()


def test_direct_term_behind_a_dead_time_is_read_and_fitted_biproper():
    """0.5 + 2/(50 s + 1) behind a 30 s dead time, sampled at 10 s: the impulse response starts at sample 3 with the
    direct term, so the dead time is 3 samples (not 2 plus a left-over sample), and the reduced element is
    biproper by default: exact at order 1."""
    g = control.ss(control.tf([0.5, 0.5 / 50.0 + 2.0 / 50.0], [1.0, 1.0 / 50.0]))
    Gd = sysid.add_io_delay(control.sample_system(g, 10.0), 3)
    res = sysid.reduce_model(Gd, "auto")
    assert res.io_delay.tolist() == [[30.0]] and res.orders.tolist() == [[1]] and res.num_orders.tolist() == [[1]]
    np.testing.assert_allclose(res.model.num[0][0], [0.5, 0.05], rtol=1e-8)
    np.testing.assert_allclose(res.model.den[0][0], [1.0, 0.02], rtol=1e-9)
    strict = sysid.reduce_model(Gd, 1, num_orders=0)                 # strictly proper on request
    assert strict.num_orders.tolist() == [[0]] and strict.max_rel_error > 0.1
    w = np.logspace(-2, 1, 30)
    H = 0.5 + 1.0 / (1j * w + 1)
    fit = sysid.fit_frequency_response(w, H, orders=1, biproper=True)
    np.testing.assert_allclose(fit.model.num[0][0], [0.5, 1.5], rtol=1e-9)
    with pytest.raises(ValueError, match="biproper"):
        sysid.fit_frequency_response(w, H, orders=1, biproper=[True, False])
