"""Tests of GOBF order selection (issue 5, select_order part)."""
import control
import matplotlib
import numpy as np
import pytest

import sysid

matplotlib.use("Agg")


def _case(kind, seed, n=3000, noise=0.05):
    """Simulated plant of known order (GOBF order = poles per input), GBN input, 5 % white output noise."""
    if kind == "siso1":
        G, order = control.ss(control.tf([0.3], [1, -0.85], 1.0)), 1
    elif kind == "siso2":
        G, order = control.ss(control.tf([0.1, 0.05], [1, -1.5, 0.7], 1.0)), 2
    elif kind == "siso3":
        G, order = control.ss(control.tf([0.2], [1, -0.8], 1.0) * control.tf([0.3, 0.1], [1, -1.2, 0.5], 1.0)), 3
    elif kind == "mimo2":
        A = np.diag([0.9, 0.6, 0.8, 0.5])
        B = np.array([[1, 0], [1, 0], [0, 1], [0, 1.0]])
        C = np.array([[0.1, 0.3, 0.2, -0.4], [-0.2, 0.5, 0.1, 0.3]])
        G, order = control.ss(A, B, C, 0, 1.0), 2
    rng = np.random.default_rng(100 + seed)
    u = sysid.gbn(n, G.ninputs, p_switch=0.2, rng=rng)
    y0 = sysid._lti.simulate(G, u)
    y = y0 + noise * y0.std(axis=0) * rng.standard_normal(y0.shape)
    return sysid.IOData(y=y, u=u, dt=1.0), order


CASES = [("siso1", 1), ("siso2", 1), ("siso3", 1), ("mimo2", 1), ("siso3", 2)]


@pytest.mark.slow
def test_criteria_pick_true_order_on_known_plants():
    """Several plants and seeds (fixed in advance, not tuned).  Measured on these five: FOE 4/5 (it over-fits
    siso3 seed 1 with order 5), BIC 5/5, MDL 5/5.  On a wider run (4 plants x 5 seeds, orders 1-6) FOE (and AIC)
    picked the true order in 13/20 cases and BIC/MDL in 20/20, never under-fitting: with the poles refined at
    every order an extra pole fits noise better than its one-parameter FPE penalty assumes."""
    hits = {"foe": 0, "bic": 0, "mdl": 0}
    for kind, seed in CASES:
        data, order = _case(kind, seed)
        sel = sysid.select_order(data, orders=range(1, 6))
        t = sel.table
        picks = {"foe": sel.best_order, "bic": int(t["order"][t["bic"].argmin()]),
                 "mdl": int(t["order"][t["mdl"].argmin()])}
        for k, v in picks.items():
            hits[k] += int(v == order)
        # never under-fits: the loss drops to the noise floor at the true order
        assert sel.best_order >= order
    assert hits["bic"] >= 4 and hits["mdl"] >= 4, hits
    assert hits["foe"] >= 4, hits


def test_table_columns_and_parameter_count():
    data, order = _case("mimo2", 3, n=1200)
    sel = sysid.select_order(data, orders=[1, 2, 3])
    t = sel.table
    for col in ("order", "n_params", "loss", "foe", "fpe", "aic", "aicc", "bic", "mdl", "foe[y1]", "loss[y2]"):
        assert col in t.columns
    # d per output = n_u * n (coefficients) + n_u * n / n_y (share of the poles); n_params = n_y * d
    assert list(t["n_params"]) == [2 * (2 * n + 2 * n / 2) for n in (1, 2, 3)]
    # FOE by hand from the residuals of the order-2 result
    res = sel.results[2]
    N = data.n_samples
    V = np.mean(res.residuals ** 2, axis=0)
    d = 2 * 2 + 2 * 2 / 2
    foe = np.sum((1 + d / N) / (1 - d / N) * V / data.y.var(axis=0))
    assert np.isclose(t["foe"][1], foe, rtol=1e-10)
    assert np.isclose(t["fpe"][1], foe, rtol=1e-10)          # output-error model: FPE = FOE
    # nested scan: the loss does not increase with the order
    assert np.all(np.diff(t["loss"]) <= 1e-9)
    assert sel.best_order == order and sel.model is res.model
    assert set(sel.best_order_per_output) == {"y1", "y2"}
    assert "best order" in sel.summary()
    ax = sel.plot()
    assert len(ax.lines) >= 3
    import matplotlib.pyplot as plt

    plt.close("all")


def test_validation_loss_and_criterion():
    data, order = _case("siso2", 4, n=2000)
    est, val = data.split(0.6)
    sel = sysid.select_order(est, orders=[1, 2, 3], validation=val, criterion="validation")
    assert "validation_loss" in sel.table.columns
    assert sel.best_order == 2
    # validation loss is the normalised simulation error: about the noise-to-signal power (5 % -> 0.0025)
    assert 0.001 < sel.table["validation_loss"][1] < 0.01


def test_bad_inputs():
    data, _ = _case("siso1", 1, n=200)
    with pytest.raises(ValueError, match="empty"):
        sysid.select_order(data, orders=[])
    with pytest.raises(ValueError, match="samples"):
        sysid.select_order(data[:20], orders=range(1, 30))
    other = sysid.IOData(y=data.y, u=data.u, dt=2.0)
    with pytest.raises(ValueError, match="dt"):
        sysid.select_order(data, orders=[1], validation=other)
    renamed = data.replace(outputs=["z"])
    with pytest.raises(ValueError, match="channels"):
        sysid.select_order(data, orders=[1], validation=renamed)
    with pytest.raises(ValueError, match="validation"):
        sysid.select_order(data, orders=[1], criterion="validation")
    with pytest.raises(ValueError, match="criterion"):
        sysid.select_order(data, orders=[1], criterion="cv")
    with pytest.raises(ValueError):
        sysid.select_order(data, orders=[0, 1])
    with pytest.raises(TypeError):
        sysid.select_order(data, orders=[1], bogus=True)
