"""Fast tests of the design package: reference checks, affine maps, FOH ISE, small designs, bad inputs."""
from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import scipy.integrate
import control
from hypothesis import given, settings, strategies as st

import matplotlib

matplotlib.use("Agg")

import sysid  # noqa: E402
import design  # noqa: E402
from conftest import REAL  # noqa: E402
from design import _lti as dl  # noqa: E402
from design._qparam import QBasis, _column_realisations, _k0_statespace, _q_statespace, affine_maps  # noqa: E402
from sysid._errors import SolverError  # noqa: E402
from sysid._lti import freqresp  # noqa: E402

PAPER_NUMBERS = REAL / "paper" / "column_paper_numbers.json"


def _ref():
    return json.loads(PAPER_NUMBERS.read_text())["reference_checks"]["paper_pi_on_eq19"]


# ---------------------------------------------------------------------------------------------------------------
# design.check against the numbers computed outside this project (column_paper_numbers.json)

@pytest.fixture(scope="module")
def paper_check():
    return design.check(sysid.paper.plant(), sysid.paper.pi_controller(), sysid.delay_weight(170, 3),
                        scaling=sysid.paper.scaling(), preset="paper")


def test_check_reproduces_paper_reference_numbers(paper_check):
    ref = _ref()
    r = paper_check
    assert r.stable is ref["stable"]
    assert r.n_unstable_nyquist == 0
    assert r.poles[0].real == pytest.approx(ref["slowest_pole"], rel=2e-3)
    assert r.u_peak == pytest.approx(ref["u_peak_scaled"], abs=5e-4)
    assert r.ise == pytest.approx(ref["ise_weighted"], abs=0.05)
    assert r.rs_index == pytest.approx(ref["rs_index_delay_only_3rd_order_weight"], abs=5e-4)
    # method.md §10 (convention B): delay alone tolerated up to about 269 s
    assert r.delay_tolerated == pytest.approx(269, abs=2)
    # the grid reaches a hundred times below the slowest closed-loop pole (Table 1's 2000 points, plus that)
    assert r.t.size == 30001 and r.omega[-1] == pytest.approx(10.0) and r.omega[0] <= abs(r.poles[0].real) / 100
    assert r.omega.size > 2000 and r.sigma_T_dc == pytest.approx(1.0) and r.sigma_S_dc < 1e-12
    assert r.max_real_pole == r.spectral_abscissa and r.as_dict()["max_real_pole"] == r.spectral_abscissa
    assert "scaled" in r.units and "stable: True" in r.summary()
    df = r.to_dataframe()
    assert df.shape == (30001, 9)


def test_check_convention_A_matches_method_note():
    # method.md §10, convention A (printed G and K read as scaled): peak |u_s| = 1.20, ISE = 1076, rs 0.843
    r = design.check(sysid.paper.plant(), sysid.paper.pi_controller(), sysid.delay_weight(170, 3), preset="paper")
    assert r.u_peak_grid == pytest.approx(1.203, abs=2e-3)
    # over the whole signal (to the horizon of the slowest mode) the input still rises towards its steady state
    # u(inf) = G(0)^-1 (integral action), which is larger than anything on the 30000 s grid
    u_inf = np.abs(np.linalg.inv(control.dcgain(sysid.paper.plant()))).max()
    assert r.u_peak == pytest.approx(u_inf, rel=1e-9) and r.t_u_peak == np.inf
    assert r.ise == pytest.approx(1076, rel=2e-3)
    assert r.rs_index == pytest.approx(0.843, abs=2e-3)
    assert r.units == "as given"


def test_check_detects_mixed_convention_C_unstable():
    # method.md §0: G scaled, K unscaled is unstable with poles at +1.25e-4 +- 0.0101j
    L, R = sysid.paper.scaling()
    K = sysid.paper.pi_controller()
    Ks = dl.scale_controller(dl.to_statespace(K), L, R)          # K unscaled -> Ks = R^-1 K L^-1
    r = design.check(sysid.paper.plant(), Ks, time_grid=np.linspace(0, 3000, 301))
    assert not r.stable
    assert r.spectral_abscissa == pytest.approx(1.25e-4, rel=0.02)
    assert r.n_unstable_nyquist == 2
    assert r.delay_tolerated is None


def test_check_plot_returns_axes(paper_check):
    ax = paper_check.plot()
    assert ax.shape == (4, 2)
    assert len(ax[0, 0].lines) == 1
    import matplotlib.pyplot as plt
    plt.close("all")


# ---------------------------------------------------------------------------------------------------------------
# argument principle against known loops

@pytest.mark.parametrize("k, n_rhp", [(0.5, 0), (-2.0, 1), (-5.0, 1)])
def test_nyquist_count_siso(k, n_rhp):
    # G = 1/(s+1), K = k: closed-loop pole at -(1+k)
    G = control.ss(-1.0, 1.0, 1.0, 0.0)
    K = control.ss([], [], [], [[k]])
    assert design.nyquist_count(G, K) == n_rhp


def test_nyquist_count_mimo_with_integrators():
    # diagonal loop of two integrating PI loops, one stable and one unstable
    G = control.ss(np.diag([-1.0, -2.0]), np.eye(2), np.eye(2), np.zeros((2, 2)))
    K = design.pi_statespace(np.diag([1.0, -3.0]), np.diag([0.5, 0.1]))
    A = dl.closed_loop(G, K)[0]
    n_true = int(np.sum(np.linalg.eigvals(A).real > 0))
    assert n_true == 2          # s^2 - s + 0.1 in the second loop
    assert design.nyquist_count(G, K) == n_true


# ---------------------------------------------------------------------------------------------------------------
# FOH ISE: exact integral of the piecewise-linear interpolant

@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-5, 5, allow_nan=False), min_size=2, max_size=25), st.floats(0.1, 20.0))
def test_foh_ise_equals_integral_of_interpolant(values, h):
    e = np.array(values)
    t = h * np.arange(e.size)
    exact = sum(scipy.integrate.quad(lambda s: np.interp(s, t, e) ** 2, t[k], t[k + 1], epsabs=1e-13)[0]
                for k in range(e.size - 1))
    assert dl.foh_ise(e, h) == pytest.approx(exact, rel=1e-9, abs=1e-12)


def test_foh_matrix_is_gram_matrix_of_hat_functions():
    dg, od = dl.foh_matrix(5, 2.0)
    assert dg[0] == pytest.approx(2 / 3) and dg[2] == pytest.approx(4 / 3) and od[0] == pytest.approx(1 / 3)


# ---------------------------------------------------------------------------------------------------------------
# affine maps against a direct closed-loop simulation with python-control

@pytest.fixture(scope="module")
def small_maps():
    plant = sysid.paper.plant()
    L, R = sysid.paper.scaling()
    G = dl.check_continuous_model("plant", plant)
    Ge = dl.scale_plant(dl.entrywise_statespace(plant), L, R)
    Gs = dl.scale_plant(G, L, R)
    bas = QBasis(nb=6, w_min=1e-5, w_max=0.05, eps=1e-7)
    t = np.linspace(0, 4000.0, 401)
    omega = np.logspace(-4, -1, 7)
    maps = affine_maps(_column_realisations(plant, Ge, L, R), Gs, bas, t, omega, 10.0)
    return Gs, bas, t, omega, maps


@pytest.mark.parametrize("seed", [7, 11, 23])
def test_affine_maps_match_closed_loop_simulation(small_maps, seed):
    Gs, bas, t, omega, maps = small_maps
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=0.3, size=maps.n_x)
    X = x.reshape(2, 2, bas.nb)
    K = _k0_statespace(_q_statespace(X, bas), Gs)
    # python-control: r -> y is feedback(G K, I), r -> u is feedback(K, G)
    Tyr = control.feedback(control.series(K, Gs), np.eye(2))
    Tur = control.feedback(K, Gs)
    for k in range(2):
        yk = control.forced_response(Tyr, T=t, U=np.vstack([np.full(t.size, float(k == 0)),
                                                           np.full(t.size, float(k == 1))])).outputs
        uk = control.forced_response(Tur, T=t, U=np.vstack([np.full(t.size, float(k == 0)),
                                                           np.full(t.size, float(k == 1))])).outputs
        y_map = maps.y(x)[:, :, k].T
        u_map = maps.u(x)[:, :, k].T
        scale_y = max(1.0, np.max(np.abs(y_map)))
        scale_u = max(1.0, np.max(np.abs(u_map)))
        # u(0): python-control starts from zero state, the feedthrough gives u(0+) in both
        assert np.max(np.abs(yk - y_map)) / scale_y < 1e-8
        assert np.max(np.abs(uk - u_map)) / scale_u < 1e-8
    # frequency map T(j w) = G Q
    Tf = np.einsum("wikx,x->wik", maps.t_rows(), x)
    Tdir = freqresp(Tyr, omega)
    assert np.max(np.abs(Tf - Tdir)) < 1e-8 * max(1.0, np.max(np.abs(Tdir)))


def test_basis_step_and_frequency_responses_are_consistent():
    bas = QBasis(nb=5, w_min=1e-3, w_max=1e-1, eps=1e-6)
    a, b, c, d = bas.realisation()
    t = np.linspace(0, 200, 21)
    for l in range(bas.nb):
        sys_ = control.ss(a, b[:, None], c[[l]], [[d[l]]])
        y = control.step_response(sys_, T=t).outputs.ravel()
        assert np.allclose(y, bas.step(t)[:, l], atol=1e-10)
        w = np.array([1e-3, 1e-2])
        assert np.allclose(freqresp(sys_, w)[:, 0, 0], bas.freq(w)[:, l])


# ---------------------------------------------------------------------------------------------------------------
# small designs (seconds)

def _siso_plant():
    return control.tf([0.5], [200.0, 30.0, 1.0])      # two real poles (-0.1, -0.05), DC gain 0.5


def test_small_qparam_design_meets_specs_and_methods_agree():
    G = _siso_plant()
    kw = dict(weight=sysid.delay_weight(5.0, 3), basis={"nb": 8, "w_min": 1e-3, "w_max": 1.0},
              time_grid=np.linspace(0, 300, 301), freq_grid=np.logspace(-2, 1, 20), u_max=3.0)
    r1 = design.qparam_design(G, method="sdp", **kw)
    r2 = design.qparam_design(G, method="cuts", **kw)
    for r in (r1, r2):
        assert r.stable
        assert r.u_peak_fine <= 3.0 * (1 + 1e-5)
        assert r.rs_index < 1
        assert r.order == 7 + 2
        assert r.x.shape == (1, 1, 8)
    assert r2.n_cuts >= 0
    assert r1.ise == pytest.approx(r2.ise, rel=2e-3)
    # the design-grid step responses of the affine maps agree with the closed-loop check on the fine grid
    assert np.allclose(r1.check.y[::10], r1.y, atol=1e-6)
    assert np.allclose(r1.check.u[::10], r1.u, atol=1e-6)
    # the FOH ISE on the design grid equals the sum of foh_ise of the errors
    assert r1.ise == pytest.approx(dl.foh_ise(r1.e[:, 0, 0], 1.0), rel=1e-10)
    assert "order" in r1.summary()
    assert r1.to_dataframe().shape[0] == 301
    r1.plot()
    import matplotlib.pyplot as plt
    plt.close("all")


def test_qparam_without_constraints_beats_constrained():
    G = _siso_plant()
    kw = dict(basis={"nb": 8, "w_min": 1e-3, "w_max": 1.0}, time_grid=np.linspace(0, 300, 301))
    free = design.qparam_design(G, u_max=1e3, **kw)
    tight = design.qparam_design(G, u_max=2.5, **kw)
    assert tight.u_peak_fine <= 2.5 * (1 + 1e-5) < free.u_peak_fine
    assert free.ise <= tight.ise


def test_qparam_result_pickles():
    G = _siso_plant()
    r = design.qparam_design(G, basis={"nb": 5, "w_min": 1e-2, "w_max": 1.0}, time_grid=np.linspace(0, 100, 101))
    r2 = pickle.loads(pickle.dumps(r))
    w = np.logspace(-3, 0, 5)
    assert np.allclose(freqresp(r2.controller, w), freqresp(r.controller, w))


def test_reduce_pi_recovers_an_exact_pi():
    # if K0 is itself a PI, the frequency-response fit recovers it exactly and the Enns index is ~0
    G = control.tf([[[0.5], [0.1]], [[-0.2], [0.4]]], [[[100.0, 1.0], [50.0, 1.0]], [[80.0, 1.0], [120.0, 1.0]]])
    kp = np.array([[1.2, -0.3], [0.4, 0.8]])
    ki = np.array([[0.02, -0.001], [0.005, 0.01]])
    K0 = design.pi_statespace(kp, ki)
    r = design.reduce_pi(G, K0, omega=np.logspace(-3, 0, 30), time_grid=np.linspace(0, 600, 601),
                         check_time_grid=np.linspace(0, 600, 601), u_max=5.0)
    assert np.allclose(r.kp, kp, atol=1e-8) and np.allclose(r.ki, ki, atol=1e-9)
    assert r.enns_index < 1e-6 and r.enns_met
    assert r.stage == "enns-constrained fit" and r.method == "reduced" and "PI reduced from K0" in r.summary()
    assert r.stable
    assert isinstance(r.controller, control.TransferFunction)
    assert np.allclose(r.a, ki / kp)
    assert "Enns" in r.summary()
    pickle.loads(pickle.dumps(r))


def test_weight_from_samples_matches_model():
    w = np.logspace(-4, 0, 200)
    wt = sysid.delay_weight(170, 3)
    mag = np.abs(freqresp(wt, w)[:, 0, 0])
    W = dl.Weight((w, mag))
    wq = np.logspace(-3.5, -0.5, 17)
    assert np.allclose(W(wq), dl.Weight(wt)(wq), rtol=1e-3)
    r1 = design.check(sysid.paper.plant(), sysid.paper.pi_controller(), (w, mag), scaling=sysid.paper.scaling(),
                      time_grid=np.linspace(0, 3000, 301), omega=np.logspace(-4, 0, 500))
    r2 = design.check(sysid.paper.plant(), sysid.paper.pi_controller(), wt, scaling=sysid.paper.scaling(),
                      time_grid=np.linspace(0, 3000, 301), omega=np.logspace(-4, 0, 500))
    assert r1.rs_index == pytest.approx(r2.rs_index, rel=1e-3)


# ---------------------------------------------------------------------------------------------------------------
# bad inputs

def test_unstable_plant_is_refused_with_reason():
    G = control.tf([1.0], [1.0, -0.01])
    with pytest.raises(ValueError, match=r"needs a stable plant.*plant has 1 pole\(s\) with Re >= 0: 0\.01 rad/s"):
        design.qparam_design(G)
    with pytest.raises(ValueError, match=r"stable.*: 0 rad/s"):
        design.qparam_design(control.tf([1.0], [1.0, 0.0]))       # integrator: pole on the axis
    two = control.tf([1.0], [1.0, -0.02, 4.0])                     # an unstable complex pair
    with pytest.raises(ValueError, match=r"2 pole\(s\) with Re >= 0: 0\.01\+2j, 0\.01-2j"):
        design.qparam_design(two)


@pytest.mark.parametrize("fn", ["qparam_design", "reduce_pi"])
def test_a_weight_at_least_one_everywhere_is_refused(fn):
    G = _siso_plant()
    W = control.tf([1.5], [1.0])
    with pytest.raises(ValueError, match="no controller can be robustly stable"):
        if fn == "qparam_design":
            design.qparam_design(G, weight=W)
        else:
            design.reduce_pi(G, control.tf([1.0], [1.0, 0.0]), weight=W)
    # a weight below 1 somewhere is accepted (|l| = 1.5 at DC only)
    design.check(G, control.tf([0.2], [1.0, 0.0]), control.tf([1.5], [10.0, 1.0]))


def test_infeasible_specs_name_the_constraint_group_and_status():
    # offset-free tracking makes T(0) = I, while a flat uncertainty bound of 1.5 needs sigma(T) <= 0.98/1.5 at
    # every design frequency, down to 1e-12 rad/s (below the basis' eps, where the integral action shows)
    G = _siso_plant()
    W = control.tf([1.5], [1.0, 1.0])          # 1.5 at DC, below 1 above 1.1 rad/s
    with pytest.raises(SolverError, match=r"infeasible \(solver CLARABEL status 'infeasible.*"
                                          r"integral action.*robust stability"):
        design.qparam_design(G, weight=W, integral_action=True,
                             freq_grid=np.logspace(-12, 0, 25), basis={"nb": 6, "w_min": 1e-2, "w_max": 1.0},
                             time_grid=np.linspace(0, 200, 201))
    # the same specifications without integral action are feasible
    r = design.qparam_design(G, weight=W, freq_grid=np.logspace(-12, 0, 25), integral_action=False,
                             basis={"nb": 6, "w_min": 1e-2, "w_max": 1.0}, time_grid=np.linspace(0, 200, 201))
    assert r.rs_index <= 1.0 and r.status == "optimal"


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(scaling=(np.eye(3), np.eye(2))), ValueError, "scaling L must be 2x2"),
    (dict(scaling=np.eye(2)), (TypeError, ValueError), "scaling"),
    (dict(weight=control.tf([[[1]], [[1]]], [[[1, 1]], [[1, 2]]])), ValueError, "SISO"),
    (dict(weight="big"), TypeError, "weight must be"),
    (dict(method="magic"), ValueError, "method"),
    (dict(u_max=-1), ValueError, "u_max"),
    (dict(time_grid=np.array([1.0, 2.0, 3.0])), ValueError, "start at 0"),
    (dict(freq_grid=np.array([1e-3, 1e-4])), ValueError, "increasing"),
    (dict(basis={"nb": 16, "bad": 1}), TypeError, "unknown keys"),
    (dict(solver="NOPE"), ValueError, "solver"),
])
def test_qparam_bad_arguments(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        design.qparam_design(sysid.paper.plant(), **kwargs)


def test_qparam_unknown_keyword_raises():
    with pytest.raises(TypeError):
        design.qparam_design(sysid.paper.plant(), nonsense=1)


def test_check_and_reduce_pi_dimension_mismatch():
    G = sysid.paper.plant()
    with pytest.raises(ValueError, match="controller must be 2x2"):
        design.check(G, control.tf([1], [1, 1]))
    with pytest.raises(ValueError, match="K0 must be 2x2"):
        design.reduce_pi(G, control.tf([1], [1, 1]))
    with pytest.raises(ValueError, match="continuous-time"):
        design.check(G, control.sample_system(design.pi_statespace(np.eye(2), np.eye(2)), 10.0))
    with pytest.raises(TypeError, match="python-control"):
        design.check(np.eye(2), sysid.paper.pi_controller())
    with pytest.raises(ValueError, match="weights"):
        design.reduce_pi(G, sysid.paper.pi_controller(), weights="magic")


def test_reduce_pi_meets_enns_where_a_pi_can():
    # K0 = a PI followed by a fast lag: a PI approximates it well, Enns' condition is imposed and met
    G = control.tf([[[0.5], [0.1]], [[-0.2], [0.4]]], [[[100.0, 1.0], [50.0, 1.0]], [[80.0, 1.0], [120.0, 1.0]]])
    kp = np.array([[1.2, -0.3], [0.4, 0.8]])
    ki = np.array([[0.02, -0.001], [0.005, 0.01]])
    lag = control.ss(-np.eye(2) / 2.0, np.eye(2) / 2.0, np.eye(2), np.zeros((2, 2)))   # 1/(2s+1) per channel
    K0 = control.series(design.pi_statespace(kp, ki), lag)
    r = design.reduce_pi(G, K0, omega=np.logspace(-3, 0, 30), time_grid=np.linspace(0, 600, 601),
                         check_time_grid=np.linspace(0, 600, 601), u_max=50.0, refine=False)
    assert r.enns_index_min < 1
    assert r.stage == "enns-constrained fit"
    assert r.enns_met and r.enns_index <= 0.98 + 1e-6
    assert r.stable                         # as Enns' lemma guarantees (same integrators in K and K0)
    assert r.refine_info["enns_premise"]["same_count"]


@settings(max_examples=10, deadline=None)
@given(st.floats(0.1, 10.0), st.floats(0.1, 10.0), st.floats(0.01, 1.0), st.floats(0.01, 1.0))
def test_closed_loop_poles_do_not_depend_on_the_scaling(l1, l2, r1, r2):
    # method.md §0: Gs Ks = L (G K) L^-1 is a similarity transform; |u| scales, the poles do not
    G, K = sysid.paper.plant(), sysid.paper.pi_controller()
    t = np.linspace(0, 2000, 201)
    a = design.check(G, K, time_grid=t, omega=np.logspace(-4, -1, 50))
    b = design.check(G, K, scaling=(np.diag([l1, l2]), np.diag([r1, r2])), time_grid=t,
                     omega=np.logspace(-4, -1, 50))
    pa, pb = np.sort_complex(a.poles), np.sort_complex(b.poles)
    assert np.allclose(pa, pb, rtol=1e-6, atol=1e-9)
    assert a.stable == b.stable


# ---------------------------------------------------------------------------------------------------------------
# defaults that follow the plant (not the column's 1e-4..0.1 rad/s and 30000 s), SISO and MIMO, tf and ss

def _heat(tau=5.0):
    return control.tf([2.0], [tau, 1.0])            # a heating process: gain 2, time constant tau


@pytest.mark.parametrize("with_weight", [False, True])
def test_default_grids_scale_with_the_plant(with_weight):
    # a plant 1000 times faster (and a weight 1000 times faster) gets every frequency 1000 times higher and every
    # time 1000 times shorter, on the same number of points
    slow = design.design_grids(_heat(5.0), sysid.delay_weight(1.0, 3) if with_weight else None)
    fast = design.design_grids(_heat(5e-3), sysid.delay_weight(1e-3, 3) if with_weight else None)
    assert fast.n_t == slow.n_t and fast.omega[2] == slow.omega[2] and fast.dense[2] == slow.dense[2]
    assert np.allclose(fast.freq_grid(), 1e3 * slow.freq_grid(), rtol=1e-9)
    assert np.allclose(fast.dense_omega(), 1e3 * slow.dense_omega(), rtol=1e-9)
    assert np.allclose(fast.time_grid(), slow.time_grid() / 1e3, rtol=1e-9)
    for key in ("w_min", "w_max", "eps"):
        assert fast.basis()[key] == pytest.approx(1e3 * slow.basis()[key], rel=1e-9)
    assert fast.min_decay == pytest.approx(1e3 * slow.min_decay, rel=1e-9)


def test_default_grids_follow_the_rule_not_the_column():
    g = design.design_grids(_heat(5.0))
    # one pole at 0.2 rad/s: steps over 10 time constants, basis from the pole to 10x it, frequencies around it
    assert g.t_final == pytest.approx(50.0)
    assert g.omega[:2] == pytest.approx((0.02, 2.0))
    assert g.dense[:2] == pytest.approx((2e-4, 200.0))
    assert (g.w_min, g.w_max) == pytest.approx((0.2, 2.0))
    assert g.t_final / (g.n_t - 1) <= 1.0 + 1e-9               # step at most a fifth of the time constant
    # a dead time lengthens the horizon; the weight's crossover |l| = 1 widens the band
    assert design.design_grids(_heat(5.0), dead_time=2.0).t_final == pytest.approx(70.0)
    gw = design.design_grids(_heat(5.0), sysid.delay_weight(1.0, 3))
    assert 0.5 < gw.time_scales["omega_weight"] < 2.0 and gw.omega[1] > g.omega[1]
    # a sampled plant: every frequency at most pi/dt
    gd = design.design_grids(control.sample_system(_heat(5.0), 0.5), sysid.delay_weight(0.1, 3))
    assert gd.omega_limit == pytest.approx(np.pi / 0.5)
    assert gd.omega[1] <= np.pi / 0.5 + 1e-12 and gd.dense[1] <= np.pi / 0.5 + 1e-12 and gd.w_max <= np.pi / 0.5
    assert gd.time_scales["omega_slow"] == pytest.approx(0.2, rel=1e-9)
    # the paper preset is Table 1
    p = design.PAPER_TABLE1
    assert (p.t_final, p.n_t, p.check_factor) == (30000.0, 3001, 10)
    assert p.omega == (1e-4, 0.1, 50) and p.dense == (1e-6, 10.0, 2000) and p.min_decay == 1e-6
    assert p.basis() == {"nb": 16, "w_min": 1e-6, "w_max": 0.1, "eps": 1e-9}
    assert "Table 1" in p.describe()


def test_default_grids_refuse_a_static_plant_and_bad_presets():
    with pytest.raises(ValueError, match="no time scale can be derived"):
        design.design_grids(control.ss([], [], [], [[2.0]]))
    with pytest.raises(ValueError, match="preset must be"):
        design.qparam_design(_heat(), preset="column")
    with pytest.raises(ValueError, match="upper end must be >= its lower end"):
        design.PAPER_TABLE1.replace(omega=(1.0, 0.1, None))


@pytest.mark.parametrize("representation", ["tf", "ss"])
def test_siso_qparam_then_pi_with_defaults(representation):
    # the user's case: a 5-s heating process, its own defaults, K0 and then the PI (scaling 1x1 from the file)
    G = _heat(5.0)
    G = G if representation == "tf" else control.ss(G)
    W = sysid.delay_weight(1.0, 3)
    k0 = design.qparam_design(G, weight=W, scaling=(np.eye(1), np.eye(1)))
    assert k0.stable and k0.rs_index < 1 and k0.u_peak_fine <= 2 * (1 + 1e-5)
    assert k0.grids.source == "plant" and k0.t[-1] == pytest.approx(50.0)
    # the steps are resolved: not a spike at t = 0 (the rise takes many samples), and settled at the end
    n_rise = int(np.argmax(k0.check.y[:, 0, 0] >= 0.5))
    assert n_rise >= 10
    assert abs(k0.check.y[-1, 0, 0] - 1) < 1e-2
    # the robust-stability peak lies inside the dense grid
    assert 0 < np.argmax(k0.check.sigma_T * k0.check.weight_mag) < k0.check.omega.size - 1
    pi = design.reduce_pi(G, k0, weight=W)
    assert pi.kp.shape == (1, 1) and pi.stable
    assert pi.check.rs_index < 1 and pi.check.u_peak <= 2 * (1 + 1e-4)
    assert pi.check.ise <= 1.5 * pi.check_K0.ise
    assert pi.grids.t_final == pytest.approx(50.0) and pi.check.t.size == 10 * (k0.t.size - 1) + 1
    # an independent check of the returned controller agrees
    c = design.check(G, pi.controller, W)
    assert c.stable and c.rs_index == pytest.approx(pi.check.rs_index, rel=1e-6)
    assert "grids from the plant" in pi.summary() and "grids from the plant" in k0.summary()


def test_mimo_qparam_then_pi_on_a_plant_that_is_not_the_column():
    # a 2x2 plant in state space, seconds not hours; smaller grids than the defaults keep the test fast
    G = control.ss(control.tf([[[1.0], [0.4]], [[-0.3], [0.8]]],
                              [[[10.0, 1.0], [4.0, 1.0]], [[6.0, 1.0], [12.0, 1.0]]]))
    W = sysid.delay_weight(0.5, 3)
    g = design.design_grids(G, W)
    assert g.t_final == pytest.approx(120.0) and g.omega[1] == pytest.approx(10 * g.time_scales["omega_hi"])
    g = g.replace(n_t=241, nb=8)
    k0 = design.qparam_design(G, weight=W, preset=g)
    assert k0.stable and k0.rs_index < 1 and k0.x.shape == (2, 2, 8)
    pi = design.reduce_pi(G, k0, weight=W)
    assert pi.kp.shape == (2, 2) and pi.stable and pi.check.rs_index < 1
    assert pi.check.u_peak <= 2 * (1 + 1e-4) and pi.check.ise <= 1.5 * pi.check_K0.ise


def test_sampled_plant_is_designed_on_its_continuous_equivalent():
    Gd = control.sample_system(_heat(5.0), 0.5)
    W = sysid.delay_weight(1.0, 3)
    k0 = design.qparam_design(Gd, weight=W, basis={"nb": 8})
    assert k0.dt == 0.5 and k0.stable and k0.rs_index < 1
    assert k0.check.omega[-1] <= np.pi / 0.5 * (1 + 1e-12)          # nothing beyond pi/dt
    assert "sampled plant" in k0.summary()
    # the continuous equivalent's ZOH sampling is the plant again
    Gc, dt = dl.check_plant("plant", Gd)
    back = control.sample_system(Gc, dt)
    assert np.allclose(freqresp(back, [0.1, 1.0]), freqresp(Gd, [0.1, 1.0]))
    # dead-time samples (poles at z = 0) have no continuous equivalent: a clear error
    with pytest.raises(ValueError, match="no continuous-time equivalent.*reduce it to a continuous model"):
        design.qparam_design(Gd * control.tf([1.0], [1.0, 0.0], 0.5))


def test_mismatched_scaling_is_an_error_naming_what_was_expected():
    G = _heat(5.0)
    L, R = sysid.paper.scaling()                          # the column's 2x2 scaling on a SISO loop
    msg = r"scaling L must be 1x1 .*plant has 1 output\).*got shape \(2, 2\)"
    with pytest.raises(ValueError, match=msg):
        design.qparam_design(G, scaling=(L, R))
    with pytest.raises(ValueError, match=msg):
        design.reduce_pi(G, design.pi_statespace([[1.0]], [[0.1]]), scaling=(L, R))
    with pytest.raises(ValueError, match=msg):
        design.check(G, design.pi_statespace([[1.0]], [[0.1]]), scaling=(L, R))
    with pytest.raises(ValueError, match=r"scaling R must be 1x1 .*plant has 1 input\)"):
        design.check(G, design.pi_statespace([[1.0]], [[0.1]]), scaling=(np.eye(1), np.eye(2)))
    # scalars and diagonal vectors of the right size are fine
    L1, R1 = dl.check_scaling((2.0, [0.5]), 1, 1)
    assert L1.shape == (1, 1) and R1[0, 0] == 0.5
    # a 2x2 reference controller on a SISO loop (the column's PI) is refused before anything is computed
    with pytest.raises(ValueError, match="reference must be 1x1"):
        design.reduce_pi(G, design.pi_statespace([[1.0]], [[0.1]]), reference=sysid.paper.pi_controller())
    with pytest.raises(ValueError, match="must be 2x1"):
        dl.scale_controller(dl.to_statespace(sysid.paper.pi_controller()), np.eye(1), np.eye(2))


# ---------------------------------------------------------------------------------------------------------------
# the robust-stability peak must not lie at a grid edge silently

def test_check_extends_a_grid_that_ends_before_the_peak():
    G, W = _heat(5.0), sysid.delay_weight(1.0, 3)
    K = design.pi_statespace([[2.0]], [[0.4]])
    wide = design.check(G, K, W, omega=np.logspace(-4, 4, 4001))
    short = design.check(G, K, W, omega=np.logspace(-3, -1, 101))     # ends a decade below the peak
    assert short.omega[-1] > 1.0 and not short.rs_at_grid_edge
    assert short.rs_index == pytest.approx(wide.rs_index, rel=1e-3)
    assert any("extended" in n for n in short.notes) and "note:" in short.summary()


def test_check_says_so_when_the_peak_stays_at_the_end():
    # sampled plant: nothing beyond pi/dt; a weight rising like w^2 puts the peak at the end of the grid
    Gd = control.sample_system(control.tf([1.0], [1.0, 1.0]), 0.1)
    K = design.pi_statespace([[0.5]], [[0.2]])
    W = control.tf([1.0, 2.0, 1.0], [1e-8, 2e-4, 1.0])
    with pytest.warns(RuntimeWarning, match="upper end of the frequency grid.*pi/dt"):
        r = design.check(Gd, K, W)
    assert r.rs_at_grid_edge and r.omega[-1] == pytest.approx(np.pi / 0.1)
    assert r.as_dict()["rs_at_grid_edge"] and "may be larger beyond" in r.summary()


def test_qparam_robust_stability_holds_beyond_a_short_dense_grid():
    # design and dense grids both end below the peak of sigma(T)|l|: the design extends the dense grid
    G, W = _heat(5.0), sysid.delay_weight(1.0, 3)
    k0 = design.qparam_design(G, weight=W, basis={"nb": 8}, freq_grid=np.logspace(-3, -1.5, 10),
                              dense_omega=np.logspace(-3, -1, 100))
    wide = design.check(G, k0.controller, W, omega=np.logspace(-5, 4, 4000), time_grid=k0.t)
    assert wide.rs_index < 1
    assert k0.check.omega[-1] > 1.0


@pytest.mark.parametrize("preset", [None, "paper"])
def test_qparam_robust_stability_holds_down_to_zero_frequency(preset):
    # a weight with |l(0)| = 0.1 > 0: below the near-integrator's pole eps, T(0) = G(0) Q(0) is set by
    # coefficients the ISE barely sees; the dense grid is extended to the low end until sigma(T)|l| peaks inside
    # (without that, Table 1's grids give this K0 sigma(T)|l| ~ 160 at 1e-14 rad/s, far below their 1e-6 rad/s)
    G, W = _heat(5.0), control.tf([1.0, 0.1], [0.5, 1.0])
    k0 = design.qparam_design(G, weight=W, basis={"nb": 8}, preset=preset)
    wide = design.check(G, k0.controller, W, omega=np.logspace(-14, 4, 3000), time_grid=k0.t)
    assert wide.rs_index < 1 and k0.rs_index == pytest.approx(wide.rs_index, rel=1e-3)


def test_violation_peaks_count_a_flat_stretch_once():
    from design._qparam import _violation_peaks
    rng = np.random.default_rng(0)
    # two distinct peaks, then a plateau (sigma(T)|l| of a biproper plant far above its band) with round-off noise
    ratio = np.concatenate([[0.5, 1.2, 0.9, 1.1, 0.8], 3.0 * (1 + 1e-13 * rng.standard_normal(200))])
    bad = np.flatnonzero(ratio > 1 + 1e-3)
    pk = _violation_peaks(ratio, bad)
    assert pk[:2] == [1, 3] and len(pk) == 3 and pk[2] >= 5
    # peaks separated by a real dip are all kept
    assert _violation_peaks(np.array([1.5, 1.4, 1.5, 1.4, 1.5]), np.arange(5)) == [0, 2, 4]


def test_qparam_biproper_mimo_with_a_weight_large_at_high_frequency():
    # D != 0 (a reduced model with feedthrough) and |l| -> 20: sigma(T)|l| -> sigma(D Q(inf))|l(inf)| is flat far
    # above the band; the design once added ~160 copies of that frequency (round-off "local maxima" of a plateau),
    # which made CLARABEL fail with NumericalError (hard failure on a reduced 3x3 evaporator model)
    G = control.ss(control.tf([[[0.1, 1.0], [0.05, 0.4]], [[-0.02, -0.3], [0.2, 0.8]]],
                              [[[10.0, 1.0], [4.0, 1.0]], [[6.0, 1.0], [12.0, 1.0]]]))
    W = control.tf([2.0, 0.1], [0.1, 1.0])
    g = design.design_grids(G, W).replace(n_t=241, nb=8)
    k0 = design.qparam_design(G, weight=W, preset=g)
    assert k0.status == "optimal" and k0.stable and k0.rs_index < 1
    assert k0.freq_grid.size <= g.omega[2] + 10                   # not one constraint per plateau point
    assert not k0.solver_notes and not any("formulation" in h for h in k0.history)
    wide = design.check(G, k0.controller, W, omega=np.logspace(-5, 9, 3000), time_grid=k0.t)
    assert wide.rs_index < 1


def test_qparam_clarabel_failure_rescued_without_chordal_decomposition_and_never_silent(monkeypatch):
    # the reduced 3x3 evaporator model (1500 samples) failed in both objective formulations at CLARABEL's first
    # iteration with the sigma_max cones chordally decomposed; undecomposed they solve.  Emulated here: a solver
    # that fails whenever the decomposition is on.
    import design._qparam as qp
    from sysid._errors import SolverError

    G = control.ss(control.tf([[[0.1, 1.0], [0.05, 0.4]], [[-0.02, -0.3], [0.2, 0.8]]],
                              [[[10.0, 1.0], [4.0, 1.0]], [[6.0, 1.0], [12.0, 1.0]]]))
    W = control.tf([2.0, 0.1], [0.1, 1.0])
    g = design.design_grids(G, W).replace(n_t=241, nb=8)
    real_solve = qp._solve
    calls = []

    def flaky(problem, solver, opts):
        calls.append(dict(opts))
        if opts.get("chordal_decomposition_enable", True):
            return "solver_error: injected NumericalError"
        return real_solve(problem, solver, opts)

    monkeypatch.setattr(qp, "_solve", flaky)
    k0 = design.qparam_design(G, weight=W, preset=g)
    assert k0.status == "optimal" and k0.stable and k0.rs_index < 1
    assert k0.solver_notes and "chordal" in k0.solver_notes[0]          # reported, not silent
    # after the first rescue the undecomposed formulation is tried first
    assert calls[:3] == [{}, {}, {"chordal_decomposition_enable": False}]
    assert all(c == {"chordal_decomposition_enable": False} for c in calls[3:])
    # an option the user set is respected, and a failure of every formulation raises
    with pytest.raises(SolverError, match="solver_error"):
        design.qparam_design(G, weight=W, preset=g, solver_options={"chordal_decomposition_enable": True})


def test_results_are_accepted_as_plants_and_their_dead_times_never_dropped():
    import sysid

    G = control.tf([2.0], [5.0, 1.0]) * control.tf([1.0], [0.1, 1.0])
    W = control.tf([1.0, 0.1], [0.5, 1.0])
    red = sysid.reduce_model(G, 1)
    a = design.qparam_design(red, weight=W)
    b = design.qparam_design(red.model, weight=W)
    assert a.ise == pytest.approx(b.ise, rel=1e-9)
    Gd = control.sample_system(control.ss(G), 0.5)
    delayed = sysid.reduce_model(sysid.add_io_delay(Gd, 4), 2)          # carries a 2 s dead time
    assert np.any(np.asarray(delayed.io_delay) > 0)
    with pytest.raises(ValueError, match="dead times"):
        design.qparam_design(delayed, weight=W)


# ---------------------------------------------------------------------------------------------------------------
# guarantees that hold: the continuous-time peak, the horizon of the slowest mode, DC, solver status, one spec

def test_located_peak_matches_the_closed_form_overshoot():
    # a lightly damped second-order step: peak 1 + exp(-zeta pi / sqrt(1 - zeta^2)) at t = pi / w_d; a grid of
    # 1 s steps misses it, the located maximum does not
    wn, zeta = 1.3, 0.15
    A = np.array([[0.0, 1.0], [-wn ** 2, -2 * zeta * wn]])
    B = np.array([[0.0], [wn ** 2]])
    C = np.array([[1.0, 0.0]])
    D = np.zeros((1, 1))
    t = np.arange(0.0, 60.0, 1.0)
    X = dl.step_states(A, B, t.size, 1.0)
    peak, t_pk, _ = dl.located_peak(A, B, C, D, t, X)
    wd = wn * np.sqrt(1 - zeta ** 2)
    assert peak == pytest.approx(1 + np.exp(-zeta * np.pi / np.sqrt(1 - zeta ** 2)), rel=1e-10)
    assert t_pk == pytest.approx(np.pi / wd, rel=1e-8)
    samples = float(np.max(np.abs(np.einsum("ij,njk->nik", C, X))))
    assert samples < peak - 1e-3                         # the samples alone under-report it
    assert dl.peak_remainder_bound(A, B, C, X, 1.0) + samples >= peak


def test_check_follows_the_slowest_mode_and_evaluates_dc_in_closed_form():
    # G = 1/(10 s + 1) with a P controller k: one closed-loop pole at -(1 + k)/10, T(0) = k/(1 + k), and
    # e(t) = 1/(1 + k) + k/(1 + k) exp(-(1 + k) t / 10) (no integral action: the error settles at 1/(1 + k))
    k = 3.0
    G, K = control.tf([1.0], [10.0, 1.0]), control.tf([k], [1.0])
    W = control.tf([0.5, 0.1], [0.1, 1.0])          # |l(0)| = 0.1
    r = design.check(G, K, W, time_grid=np.linspace(0, 2, 21), omega=np.logspace(-1, 1, 50))
    sigma = (1 + k) / 10
    assert r.max_real_pole == pytest.approx(-sigma, rel=1e-12)
    assert r.t_horizon == pytest.approx(np.log(1e3) / sigma, rel=1e-9)
    assert r.e_horizon == pytest.approx(1 / (1 + k) + k / (1 + k) * 1e-3, rel=1e-6)
    assert r.sigma_T_dc == pytest.approx(k / (1 + k), rel=1e-12)
    assert r.sigma_S_dc == pytest.approx(1 / (1 + k), rel=1e-12)
    assert r.rs_dc == pytest.approx(0.1 * k / (1 + k), rel=1e-9)
    assert r.omega[0] <= sigma / 100                     # grid extended below the slowest pole
    y, u = r.step_at([0.0, 5.0])
    assert y[1, 0, 0] == pytest.approx(k / (1 + k) * (1 - np.exp(-sigma * 5.0)), rel=1e-12)
    assert u[0, 0, 0] == pytest.approx(k) and r.u_peak == pytest.approx(k)     # u(0+) = k is the peak


def test_an_inaccurate_solve_is_retried_and_never_accepted(monkeypatch):
    from design._qparam import _solve

    class Fake:
        def __init__(self, statuses):
            self.statuses, self.calls = list(statuses), []

        def solve(self, solver=None, **opts):
            self.calls.append(opts)
            self.status = self.statuses.pop(0)

    p = Fake(["optimal_inaccurate", "optimal"])
    assert _solve(p, "CLARABEL", {}) == "optimal" and len(p.calls) == 2
    assert p.calls[1]["iterative_refinement_reltol"] == 1e-15
    p = Fake(["optimal_inaccurate"] * 3)
    assert _solve(p, "CLARABEL", {}) == "optimal_inaccurate" and len(p.calls) == 3
    # a design whose every solve ends inaccurate is a failure that names the status
    import design._qparam as dq
    monkeypatch.setattr(dq, "_solve", lambda problem, solver, opts: "optimal_inaccurate")
    with pytest.raises(SolverError, match="optimal_inaccurate"):
        design.qparam_design(_siso_plant(), basis={"nb": 5, "w_min": 1e-2, "w_max": 1.0},
                             time_grid=np.linspace(0, 100, 101))


def test_small_design_has_integral_action_a_decay_rate_and_a_continuous_input_bound():
    G = _siso_plant()
    spec = design.LoopSpec(u_max=2.5, decay_rate=5e-3)
    k0 = design.qparam_design(G, basis={"nb": 6, "w_min": 1e-3, "w_max": 1.0}, time_grid=np.linspace(0, 200, 201),
                              spec=spec)
    assert k0.status == "optimal" and k0.integral_action and k0.decay_rate == 5e-3
    assert np.all(k0.x[..., 0] == 0)                           # 1/(s + eps) is slower than the decay rate
    assert k0.x[..., 2].ravel()[0] == 0                        # so is w_1 = 1e-3 rad/s
    assert k0.Q.nstates == 3                                   # neither state is realised (5 - 2)
    assert k0.max_real_pole <= -5e-3 * (1 - 1e-9) and k0.check.sigma_S_dc < 1e-9
    assert k0.check.e_horizon <= 1e-3 and k0.u_peak_continuous <= 2.5 + 1e-6
    # the input of the realised K0 simulated finely (0.01 s) never exceeds what the design reports
    c = design.check(G, k0.controller, time_grid=np.linspace(0, 200, 20001))
    assert c.u_peak_grid <= k0.u_peak_continuous + 1e-7
    # the spec is stated once: reduce_pi and check take it from the design
    pi = design.reduce_pi(G, k0)
    assert pi.u_max == 2.5 and pi.grids.min_decay == 5e-3
    assert pi.method in ("reduced", "tuned") and pi.as_dict()["method"] == pi.method
    # keyword arguments still override it
    assert design.reduce_pi(G, k0, u_max=3.0).u_max == 3.0


def test_loopspec_validates_and_integral_action_needs_a_gain_of_full_row_rank():
    with pytest.raises(ValueError, match="margin must be < 1"):
        design.LoopSpec(margin=1.0)
    with pytest.raises(ValueError, match="settle_tol must be < 1"):
        design.LoopSpec(settle_tol=2.0)
    with pytest.raises(TypeError, match="spec must be None or a design.LoopSpec"):
        design.check(_siso_plant(), control.tf([1.0], [1.0, 0.0]), spec={"u_max": 2})
    G = control.tf([[[1.0], [1.0]], [[1.0], [1.0]]], [[[10.0, 1.0], [10.0, 1.0]], [[10.0, 1.0], [10.0, 1.0]]])
    with pytest.raises(ValueError, match="integral_action=True needs a plant gain G\\(0\\) of full row rank"):
        design.qparam_design(G, basis={"nb": 4})


def test_nyquist_count_treats_a_numerical_integrator_as_one():
    # K0 of a design with integral action realises its integrators as poles of about +-1e-14
    G = dl.to_statespace(control.tf([1.0], [10.0, 1.0]))
    K = control.ss([[1e-14]], [[1.0]], [[0.05]], [[0.5]])
    assert design.nyquist_count(G, K) == 0
