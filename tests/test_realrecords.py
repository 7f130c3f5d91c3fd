"""The automatic path on the shipped real records, with the protocol of the peer benchmark: the first 60 % of a
record estimates, the last 40 % validates (the cascaded tanks: their own two records), each part with its own mean
removed, the model simulated free-run from a zero state on the validation inputs; fit % per output, mean over
outputs.  ``scripts/bench/realdata.py`` runs the same protocol with every estimator side by side.

Reference figures on the same protocol (peer benchmark): the best SIPPY subspace model with its order chosen on
the validation part, and a numpy MIMO ARX model (na = nb = 1..6) chosen on the validation part."""
import warnings

import numpy as np
import pytest

import sysid
from sysid.estimation._ssfilter import ss_simulate

# record: (best SIPPY subspace, validation-chosen ARX, this toolbox's default path as measured, tolerance)
FIGURES = {
    "evaporator": (62.6, 42.7, 63.8),
    "glass-furnace": (36.1, 29.5, 45.6),
    "exchanger": (44.6, 23.6, 64.8),
    "cstr": (87.5, 87.3, 87.1),
    "dryer": (74.5, 74.5, 74.3),
    "gas-furnace": (46.8, 46.5, 49.6),
    "cascaded-tanks": (68.8, 68.3, 67.1),
}


def _parts(name):
    if name == "cascaded-tanks":
        est, val = sysid.datasets.load(name), sysid.datasets.load("cascaded-tanks-validation")
    else:
        d = sysid.datasets.load(name)
        n = int(0.6 * d.n_samples)
        est, val = d[:n], d[n:]
    return sysid.remove_means(est), sysid.remove_means(val)


def _validation_fit(model, val):
    A, B, C, D = (np.asarray(m, float) for m in (model.A, model.B, model.C, model.D))
    y = np.asarray(val.y)
    yh = ss_simulate(A, B, C, D, np.asarray(val.u))
    return float(np.mean(100 * (1 - np.linalg.norm(y - yh, axis=0) / np.linalg.norm(y - y.mean(axis=0), axis=0))))


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(FIGURES))
def test_default_path_on_real_records(name):
    sippy_best, arx, measured = FIGURES[name]
    est, val = _parts(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sel = sysid.select_order(est)
    fit = _validation_fit(sel.model, val)
    assert fit == pytest.approx(measured, abs=0.3)
    assert fit >= arx - 2.0                              # never far below the plain ARX baseline
    if name in ("evaporator", "glass-furnace", "exchanger", "gas-furnace"):
        assert fit >= sippy_best                         # the MIMO records and two SISO ones beat the best peer


@pytest.mark.slow
def test_in_sample_criteria_that_over_fit_say_so():
    """On the evaporator the in-sample criteria pick the top of the scan: FOE's choice is flagged (largest order
    scanned, negative fit on the last third of the record), and estimate_obf's automatic order warns that the
    simplest model of its search does better on held-out data."""
    est, _ = _parts("evaporator")
    with pytest.warns(sysid.OrderWarning) as rec:
        sel = sysid.select_order(est, orders=range(1, 9), criterion="foe")
    text = " ".join(str(w.message) for w in rec)
    assert sel.best_order == 8 and "largest scanned" in text and "negative fit" in text
    assert sel.notes and "largest scanned" in sel.summary()
    with pytest.warns(sysid.OverfitWarning, match="simplest model"):
        res = sysid.estimate_obf(est)
    assert res.notes and "over-fits" in res.summary()


def test_subspace_pole_starts_lower_the_per_input_cost_on_the_evaporator():
    """``pole_init="subspace"`` refines the per-input poles also from a CVA model's per-input balanced truncations
    and keeps the lower cost: on the evaporator's estimation part the order-2 model's loss falls from 0.92 (grid
    start, a local minimum) to 0.74."""
    est, _ = _parts("evaporator")
    loss = {}
    for init in ("grid", "subspace"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sel = sysid.select_order(est, orders=[1, 2], structure="per_input", pole_init=init, delays=None,
                                     feedthrough=False)
        loss[init] = sel.table.set_index("order")["loss"]
    assert loss["subspace"][2] < 0.85 * loss["grid"][2]
    assert loss["subspace"][1] <= loss["grid"][1] * 1.001
    with pytest.raises(ValueError, match="pole_init"):
        sysid.select_order(est, pole_init="random")
