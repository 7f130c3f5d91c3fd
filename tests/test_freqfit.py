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
    res = sysid.reduce_model(P, 3, omega=W200)            # weight defaults to the paper's GW
    assert res.original_order == 7
    assert res.max_rel_error <= 1e-4
    # the reduced elements are eq. (19) again, up to the O(delta) perturbation of the padding
    for (i, j), (num, den) in eq19_coefficients().items():
        np.testing.assert_allclose(res.model.den[i][j], den, rtol=1e-3)


def test_padded_state_space_model_reduces_back_to_third_order():
    """The same padded plant as a 28-state block state space (cascade realisation of each element)."""
    P = block_ss({ij: cascade(*zpk) for ij, zpk in padded_zpk().items()}, 2, 2)
    assert P.nstates == 28
    res = sysid.reduce_model(P, 3, omega=W200)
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
    res = sysid.reduce_model(Gd, 3)
    assert res.d2c == "zoh"
    assert res.omega[-1] == pytest.approx(np.pi / 60)
    assert rel_coef_error(res.model, eq19_coefficients()) <= 1e-6
    # the direct fit of the response at exp(j w dt) is offered too; it cannot represent the ZOH's half-sample
    # lag with 3rd-order rational elements, so it is worse (measured: max weighted relative error 0.026)
    direct = sysid.reduce_model(Gd, 3, d2c="response")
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
    res = sysid.reduce_model(P, "auto", omega=W200, tol=1e-4)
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
