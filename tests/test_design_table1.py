"""The paper's Table-1 design on eq. (19) with a delay-only weight (theta_max = 170 s), and its PI reduction.

Targets: K0 with integral action stabilises the plant with every closed-loop pole <= -1e-6 rad/s, |e| <= 1e-3 at
1e6 s, the continuous-time |u| <= 2 (+1e-6), rs_index < 1 down to DC, order 72, ISE within 5 % of 671.3; the PI the
same checks and ISE within 1.5x of K0's; the figures are also recomputed with python-control's own interconnection.
The expensive design runs once per module.
"""
from __future__ import annotations

import json

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import sysid
import design
from conftest import REAL

pytestmark = pytest.mark.slow

PAPER_NUMBERS = REAL / "paper" / "column_paper_numbers.json"


@pytest.fixture(scope="module")
def k0():
    return design.qparam_design(sysid.paper.plant(), weight=sysid.delay_weight(sysid.paper.DELAY_MAX, 3),
                                scaling=sysid.paper.scaling(), preset="paper")


@pytest.fixture(scope="module")
def pi(k0):
    return design.reduce_pi(sysid.paper.plant(), k0, weight=sysid.delay_weight(sysid.paper.DELAY_MAX, 3),
                            reference=sysid.paper.pi_controller(), preset="paper")


def test_k0_meets_the_issue_targets(k0):
    table1 = json.loads(PAPER_NUMBERS.read_text())["table1"]
    assert k0.order == table1["K0_order"] == 72
    assert k0.order_minimal <= k0.order
    assert k0.x.shape == (2, 2, 16)
    assert k0.stable and k0.check.n_unstable_nyquist == 0
    # the fine grid is 10x finer than the 3001-point design grid
    assert k0.check.t.size == 30001
    assert k0.u_peak_fine <= 2.0 * (1 + 1e-6)
    # the continuous-time input, between the samples and beyond the grid, to its steady state
    assert k0.u_peak_continuous <= 2.0 + 1e-6 and k0.check.u_peak <= 2.0 + 1e-6
    assert k0.rs_index < 1
    # the check reaches a hundred times below the slowest closed-loop pole, and DC in closed form
    assert k0.check.omega[0] <= 1e-8 * (1 + 1e-6) and k0.check.omega[-1] >= 10.0 * (1 - 1e-9)
    assert k0.check.rs_dc is not None and k0.check.sigma_T_dc == pytest.approx(1.0, abs=1e-6)
    assert k0.check.rs_index == pytest.approx(k0.rs_index, rel=1e-6)
    # integral action and the decay rate: S(0) = 0, every closed-loop pole at or left of -1e-6 rad/s
    assert k0.integral_action and k0.decay_rate == 1e-6
    assert k0.max_real_pole <= -1e-6 * (1 - 1e-9) and k0.check.sigma_S_dc < 1e-6
    assert k0.check.e_horizon <= 1e-3 and k0.check.t_horizon >= 6.9e6
    # method.md §10: the ISE-optimal K0 under |u| <= 2 and RS has J = 670.9 (convention B) without the
    # steady-state requirements; with them the ISE may rise by at most 5 % over the 671.3 measured before
    assert 670.0 <= k0.check.ise <= 1.05 * 671.3
    assert k0.status == "optimal"


def test_k0_independent_check_of_the_unscaled_controller(k0):
    # the returned (unscaled) K0 evaluated by design.check on the scaled loop gives the same figures
    c = design.check(sysid.paper.plant(), k0.controller, sysid.delay_weight(170, 3), scaling=sysid.paper.scaling(),
                     preset="paper")
    assert c.stable
    assert c.u_peak <= 2.0 + 1e-6
    assert c.rs_index < 1
    assert c.ise == pytest.approx(k0.check.ise, rel=1e-4)
    # step responses of the affine maps = closed-loop simulation of the realised K0 at the design samples
    assert np.max(np.abs(c.y[::10] - k0.y)) < 1e-5
    assert np.max(np.abs(c.u[::10] - k0.u)) < 1e-5


def _scaled_loop_matrices(K):
    """Closed loop r -> (y, u) of the scaled loop built with python-control's own interconnection."""
    L, R = sysid.paper.scaling()
    G = control.ss(sysid.paper.plant())
    Gs = control.ss(G.A, G.B @ R, L @ G.C, L @ G.D @ R)
    K = control.ss(K)
    Ks = control.ss(K.A, K.B @ np.linalg.inv(L), np.linalg.inv(R) @ K.C, np.linalg.inv(R) @ K.D @ np.linalg.inv(L))
    T = control.feedback(Gs * Ks, np.eye(2))          # r -> y
    KS = control.feedback(Ks, Gs)                      # r -> u
    return T, KS


def _step_at(sys, t):
    """Exact unit-step response of a stable state-space model at time t (Van Loan block exponential)."""
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * t, B * t
    return C @ scipy.linalg.expm(M)[:n, n:] + D


def _independent_figures(K):
    T, KS = _scaled_loop_matrices(K)
    poles = np.linalg.eigvals(np.asarray(T.A, float))
    e_1e6 = np.abs(np.eye(2) - _step_at(T, 1e6)).max()
    # input on 0..2000 s at 0.01 s (its peak lies there), exactly at the samples by ZOH
    dt = 0.01
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((np.asarray(KS.A, float), np.asarray(KS.B, float),
                                                    np.asarray(KS.C, float), np.asarray(KS.D, float)), dt)
    x = np.zeros((Ad.shape[0], 2))
    u_max = np.abs(Dd).max()
    for _ in range(200000):
        x = Ad @ x + Bd
        u_max = max(u_max, float(np.abs(Cd @ x + Dd).max()))
    w = np.logspace(-9, 2, 20000)
    Tf = np.moveaxis(T(1j * w), 2, 0)
    sT = np.linalg.svd(Tf, compute_uv=False)[:, 0]
    T0 = np.asarray(T.D) - np.asarray(T.C) @ np.linalg.solve(np.asarray(T.A), np.asarray(T.B))   # T(0)
    return poles, e_1e6, u_max, sT, w, T0


def test_k0_and_pi_figures_recomputed_independently(k0, pi):
    # own interconnection (python-control feedback), own time stepping and frequency grid: every closed-loop
    # pole <= -1e-6 rad/s, |e| <= 1e-3 at 1e6 s, peak |u| <= 2 between samples, sigma(T)|l| < 1 down to DC
    W = sysid.delay_weight(sysid.paper.DELAY_MAX, 3)
    for K, ref in ((k0.controller, k0.check), (pi.controller, pi.check)):
        poles, e_1e6, u_max, sT, w, T0 = _independent_figures(K)
        assert poles.real.max() <= -1e-6 * (1 - 1e-6)
        assert e_1e6 <= 1e-3
        assert u_max <= 2.0 + 1e-6 and u_max <= ref.u_peak + 1e-6
        lw = np.abs(sysid._lti.freqresp(W, w)[:, 0, 0])
        assert np.max(sT * lw) < 1 and np.max(sT * lw) <= ref.rs_index * (1 + 1e-3)
        assert np.linalg.svd(T0, compute_uv=False)[0] == pytest.approx(1.0, abs=1e-6)


def test_pi_meets_the_issue_targets(pi, k0):
    c = pi.check
    assert c.stable and c.n_unstable_nyquist == 0 and c.spectral_abscissa < 0
    assert c.u_peak <= 2.0 + 1e-6
    assert c.rs_index < 1
    assert c.ise <= 1.5 * pi.check_K0.ise
    # the same steady-state checks as K0: decay rate, settled error at the horizon
    assert c.max_real_pole <= -1e-6 and c.e_horizon <= 1e-3
    # a closed-loop tuning, and named so
    assert pi.method == ("tuned" if pi.stage == "refined" else "reduced")
    assert pi.as_dict()["method"] == pi.method
    assert ("tuned in closed loop" in pi.summary()) == (pi.method == "tuned")
    assert pi.check_K0.ise == pytest.approx(k0.check.ise, rel=1e-6)
    # the paper's printed PI evaluated the same way reproduces the reference numbers
    ref = json.loads(PAPER_NUMBERS.read_text())["reference_checks"]["paper_pi_on_eq19"]
    assert pi.reference_check.ise == pytest.approx(ref["ise_weighted"], abs=0.05)
    assert pi.reference_check.rs_index == pytest.approx(ref["rs_index_delay_only_3rd_order_weight"], abs=5e-4)
    # controller form of eq. (22): K_ij = (kp_ij s + ki_ij)/s in physical units
    K = pi.controller
    for i in range(2):
        for j in range(2):
            assert np.allclose(K.den[i][j], [1.0, 0.0])
            assert np.allclose(K.num[i][j], [pi.kp[i, j], pi.ki[i, j]])
    L, R = sysid.paper.scaling()
    assert np.allclose(pi.kp, R @ pi.kp_scaled @ L)


def test_pi_enns_condition_is_reported_honestly(pi):
    # the issue measured: the unconstrained fit to the delay-only K0 violates Enns' condition and is unstable
    assert pi.enns_index_min is not None
    if pi.enns_index_min >= 1:
        assert not pi.enns_met and pi.stage == "refined"
        assert pi.refine_info["fit_unconstrained_enns_index"] > 1
    assert not pi.check_fit.stable or pi.enns_index_fit < 1
    text = pi.summary()
    assert "Enns" in text and "eq22" in text
    df = pi.to_dataframe()
    assert set(df["controller"]) >= {"K0", "eq22"}


def test_the_paper_preset_is_what_reproduces_table1(k0, pi):
    # the Table-1 figures above come from the explicit preset; the package's own defaults follow the plant
    # (the dense grid used reaches below the slowest closed-loop pole, 1e-8 rad/s, beyond Table 1's 1e-6)
    assert k0.grids.replace(dense=design.PAPER_TABLE1.dense).same_as(design.PAPER_TABLE1)
    assert k0.grids.source == "paper" and k0.grids.dense[0] <= 1e-8 * (1 + 1e-6)
    assert k0.t.size == 3001 and k0.t[-1] == 30000.0 and k0.basis == design.QBasis()
    assert k0.freq_grid[0] == pytest.approx(1e-4) and k0.freq_grid.size >= 50
    assert pi.grids.omega == pytest.approx((1e-4, 0.1, 50)) and pi.grids.min_decay == 1e-6
    assert pi.check.t.size == 30001 and pi.check.omega[-1] >= 10.0 * (1 - 1e-9)
    assert not k0.check.rs_at_grid_edge and not pi.check.rs_at_grid_edge
    own = design.design_grids(sysid.paper.plant(), sysid.delay_weight(sysid.paper.DELAY_MAX, 3))
    assert not own.same_as(design.PAPER_TABLE1)


def test_k0_designed_for_the_delay_weight_plus_a_constant_holds_for_both():
    # the figure "sigma(T)|l| < 1 on [0, inf) for the delay weight and for the weight plus 0.175" with an ISE at most
    # 5 % above 671.3: met by designing for the larger of the two weights (the delay-only K0 is at 0.98 of its own
    # weight and cannot also hold the added 0.175 near 0.01 rad/s)
    W = sysid.delay_weight(sysid.paper.DELAY_MAX, 3)
    w = np.logspace(-12, 4, 4000)
    W_plus = (w, np.abs(sysid._lti.freqresp(W, w)[:, 0, 0]) + 0.175)
    k0 = design.qparam_design(sysid.paper.plant(), weight=W_plus, scaling=sysid.paper.scaling(), preset="paper")
    assert k0.status == "optimal" and k0.rs_index < 1 and k0.check.rs_dc == pytest.approx(0.175, rel=1e-6)
    assert k0.check.ise <= 1.05 * 671.3 and k0.u_peak_continuous <= 2.0 + 1e-6
    alone = design.check(sysid.paper.plant(), k0.controller, W, scaling=sysid.paper.scaling(), preset="paper")
    assert alone.rs_index < 1
