"""combine_uncertainty, fit_weight, save_weight / load_weight, plot_weight (issue 7)."""
import json

import matplotlib

matplotlib.use("Agg")
import numpy as np
import pytest
import scipy.io
import control
from hypothesis import given, settings, strategies as st

import sysid
from sysid._lti import freqresp

W = np.logspace(-6, 0, 300)


def paper_like_bound(rule="sum"):
    """Fig. 5-like: delay bound for 170 s plus an invalidation-like part, large at low frequency."""
    l_m = 0.15 + 0.8 / np.sqrt(1 + (W / 2e-4) ** 2)
    return sysid.combine_uncertainty(l_m, sysid.delay_bound(W, 170), rule=rule)


def test_combine_rules():
    a, b = np.array([0.1, 0.5]), np.array([0.2, 1.0])
    np.testing.assert_allclose(sysid.combine_uncertainty(a, b), [0.3, 1.5])
    np.testing.assert_allclose(sysid.combine_uncertainty(a, b, rule="product"), [0.1 + 0.2 + 0.02, 0.5 + 1 + 0.5])
    # an LTI weight is evaluated on omega
    lw = sysid.combine_uncertainty(a, sysid.delay_weight(170), omega=[1e-3, 1e-2])
    assert lw.shape == (2,)
    with pytest.raises(ValueError, match="rule"):
        sysid.combine_uncertainty(a, b, rule="max")
    with pytest.raises(ValueError, match=">= 0"):
        sysid.combine_uncertainty(a, -b)
    with pytest.raises(ValueError, match="shape"):
        sysid.combine_uncertainty(a, np.ones(3))


@pytest.mark.slow
@pytest.mark.parametrize("rule", ["sum", "product"])
def test_fit_covers_paper_like_bound_within_20_percent(rule):
    lb = paper_like_bound(rule)[::2]
    w = W[::2]
    fit = sysid.fit_weight(w, lb, 3)
    mag = np.abs(freqresp(fit.weight, w)[:, 0, 0])
    assert np.all(mag >= lb * (1 - 1e-12))                  # covers every sample
    assert fit.overbound <= 0.20
    assert fit.overbound == pytest.approx(np.max(mag / lb) - 1, rel=1e-9)
    # stable and minimum-phase
    assert np.all(np.real(control.poles(fit.weight)) < 0)
    assert np.all(np.real(control.zeros(fit.weight)) < 0)


def test_fit_exact_first_order():
    """A first-order shape is recovered (over-bound ~0) at order 1."""
    true = control.tf([1 / 1e-4, 1.0], [1 / 1e-2, 1.0]) * 0.2
    lb = np.abs(freqresp(true, W)[:, 0, 0])
    fit = sysid.fit_weight(W, lb, 1)
    assert fit.overbound < 1e-4
    assert fit.covers


@settings(max_examples=5, deadline=None)
@given(c=st.floats(0.01, 10.0), slope=st.floats(-1.0, 1.0))
def test_property_fit_always_covers(c, slope):
    lb = c * (W / 1e-3) ** (0.3 * slope) + 0.01
    fit = sysid.fit_weight(W[::3], lb[::3], 2)
    mag = np.abs(freqresp(fit.weight, W[::3])[:, 0, 0])
    assert np.all(mag >= lb[::3] * (1 - 1e-12))


def test_fit_bad_input():
    with pytest.raises(ValueError, match="magnitude"):
        sysid.fit_weight(W, -np.ones_like(W), 2)
    with pytest.raises(ValueError, match="omega"):
        sysid.fit_weight(-W, np.ones_like(W), 2)
    with pytest.raises(ValueError, match="equal length"):
        sysid.fit_weight(W, np.ones(3), 2)


def test_save_load_roundtrip(tmp_path):
    w3 = sysid.delay_weight(170)
    p = sysid.save_weight(tmp_path / "w.json", w3, bounds={"l_theta": sysid.delay_bound(np.logspace(-6, 0, 400),
                                                                                        170)})
    doc = json.loads(p.read_text())
    assert doc["format"] == "sysid.weight/1"
    assert {"zpk", "tf", "ss", "magnitude"} <= set(doc)
    back = sysid.load_weight(p)
    om = np.logspace(-5, 0, 50)
    np.testing.assert_allclose(np.abs(freqresp(back, om)), np.abs(freqresp(w3, om)), rtol=1e-10)
    # the stored state space has the same response
    ss = control.ss(*(np.array(doc["ss"][k]) for k in "ABCD"))
    np.testing.assert_allclose(np.abs(freqresp(ss, om)), np.abs(freqresp(w3, om)), rtol=1e-8)
    with pytest.raises(FileExistsError):
        sysid.save_weight(tmp_path / "w.json", w3)
    m = sysid.save_weight(tmp_path / "w.mat", w3)
    mat = scipy.io.loadmat(m)
    assert {"A", "B", "C", "D", "num", "den"} <= set(mat)
    np.testing.assert_allclose(mat["num"][0, 0].ravel(), np.asarray(w3.num[0][0], float), rtol=1e-12)
    c = sysid.save_weight(tmp_path / "w.csv", w3, omega=om)
    assert c.read_text().splitlines()[0] == "omega,|l|"


def test_mimo_export_and_plot(tmp_path):
    w3 = sysid.delay_weight(170)
    Wm = control.tf([[w3.num[0][0], [0.1]], [[0.1], w3.num[0][0]]], [[w3.den[0][0], [1.0, 1.0]],
                                                                      [[1.0, 1.0], w3.den[0][0]]])
    sysid.save_weight(tmp_path / "m.json", Wm)
    assert sysid.load_weight(tmp_path / "m.json").noutputs == 2
    sysid.save_weight(tmp_path / "m.csv", Wm)
    assert "sigma_max" in (tmp_path / "m.csv").read_text().splitlines()[0]
    lines = sysid.plot_weight(Wm, bounds={"l_theta": sysid.delay_bound(np.logspace(-6, 0, 400), 170)})
    assert len(lines) == 6


def test_rhp_zero_weight_rejected(tmp_path):
    bad = control.tf([1.0, -1e-3], [1.0, 1e-2])
    with pytest.raises(ValueError, match="non-minimum-phase"):
        sysid.save_weight(tmp_path / "bad.json", bad)
    assert not (tmp_path / "bad.json").exists()
    with pytest.raises(ValueError, match="unstable"):
        sysid.check_weight(control.tf([1.0], [1.0, -1.0]))
    (tmp_path / "other.json").write_text('{"format": "sysid.model/1"}')
    with pytest.raises(ValueError, match="format"):
        sysid.load_weight(tmp_path / "other.json")
