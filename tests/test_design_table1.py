"""The paper's Table-1 design on eq. (19) with a delay-only weight (theta_max = 170 s), and its PI reduction.

Targets: K0 stabilises the plant, |u| <= 2 re-checked on a 10x finer time grid, rs_index < 1 on 2000
points over [1e-6, 10] rad/s, order 72; the PI stabilises, |u| <= 2, rs_index < 1, ISE within 1.5x of K0's.
The expensive design runs once per module.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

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
    assert k0.check.u_peak <= 2.0 * (1 + 1e-6)
    assert k0.rs_index < 1
    assert k0.check.omega.size == 2000 and k0.check.omega[0] == pytest.approx(1e-6)
    assert k0.check.omega[-1] == pytest.approx(10.0)
    assert k0.check.rs_index == pytest.approx(k0.rs_index, rel=1e-6)
    # method.md §10: the ISE-optimal K0 under |u| <= 2 and RS has J = 670.9 (convention B)
    assert k0.ise == pytest.approx(670.9, rel=0.01)
    assert k0.status.startswith("optimal")


def test_k0_independent_check_of_the_unscaled_controller(k0):
    # the returned (unscaled) K0 evaluated by design.check on the scaled loop gives the same figures
    c = design.check(sysid.paper.plant(), k0.controller, sysid.delay_weight(170, 3), scaling=sysid.paper.scaling(),
                     preset="paper")
    assert c.stable
    assert c.u_peak <= 2.0 * (1 + 1e-6)
    assert c.rs_index < 1
    assert c.ise == pytest.approx(k0.check.ise, rel=1e-4)
    # step responses of the affine maps = closed-loop simulation of the realised K0 at the design samples
    assert np.max(np.abs(c.y[::10] - k0.y)) < 1e-5
    assert np.max(np.abs(c.u[::10] - k0.u)) < 1e-5


def test_pi_meets_the_issue_targets(pi, k0):
    c = pi.check
    assert c.stable and c.n_unstable_nyquist == 0 and c.spectral_abscissa < 0
    assert c.u_peak <= 2.0 * (1 + 1e-6)
    assert c.rs_index < 1
    assert c.ise <= 1.5 * pi.check_K0.ise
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
    assert k0.grids.same_as(design.PAPER_TABLE1) and k0.grids.source == "paper"
    assert k0.t.size == 3001 and k0.t[-1] == 30000.0 and k0.basis == design.QBasis()
    assert k0.freq_grid[0] == pytest.approx(1e-4) and k0.freq_grid.size >= 50
    assert pi.grids.omega == pytest.approx((1e-4, 0.1, 50)) and pi.grids.min_decay == 1e-6
    assert pi.check.t.size == 30001 and pi.check.omega.size == 2000
    assert not k0.check.rs_at_grid_edge and not pi.check.rs_at_grid_edge
    own = design.design_grids(sysid.paper.plant(), sysid.delay_weight(sysid.paper.DELAY_MAX, 3))
    assert not own.same_as(design.PAPER_TABLE1)
