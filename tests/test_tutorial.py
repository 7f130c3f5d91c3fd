"""docs/tutorial.md runs as written: every ```python block in order, in one namespace.

The figures go into pytest's tmp_path (``SYSID_TUTORIAL_FIGURES``); the test checks that every figure the markdown
shows is written by the code (and the other way round), and that the numbers the text quotes still hold, with
tolerances.  When a change to the toolbox moves one of them, update the tutorial's text and this test together.
"""
from __future__ import annotations

import re
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
TUTORIAL = REPO / "docs" / "tutorial.md"
FIGURE_DIR = "figures/tutorial"      # where the markdown's figures live, relative to docs/


def _blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def _figures(text: str) -> set[str]:
    return set(re.findall(r"!\[[^\]]*\]\(" + re.escape(FIGURE_DIR) + r"/([^)\s]+\.png)\)", text))


@pytest.fixture(scope="module")
def tutorial(tmp_path_factory):
    """Run the tutorial once; returns (namespace, figure folder, run time [s])."""
    tmp = tmp_path_factory.mktemp("tutorial")
    fig = tmp / "figures"
    mp = pytest.MonkeyPatch()
    mp.setenv("SYSID_TUTORIAL_FIGURES", str(fig))
    mp.setenv("MPLBACKEND", "Agg")
    mp.chdir(tmp)
    ns = {"__name__": "__tutorial__"}
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # the OrderWarning the text discusses, solver chatter
            for k, code in enumerate(_blocks(TUTORIAL.read_text(encoding="utf-8")), 1):
                exec(compile(code, f"{TUTORIAL.name}, python block {k}", "exec"), ns)
    finally:
        mp.undo()
        import matplotlib.pyplot as plt

        plt.close("all")
    return ns, fig, time.perf_counter() - t0


def _close(value, target, rel=None, abs_=None, what=""):
    assert value == pytest.approx(target, rel=rel, abs=abs_), (
        f"{what}: {value!r} no longer matches the {target!r} quoted in docs/tutorial.md; update the text")


def test_markdown_has_blocks_and_figures():
    text = TUTORIAL.read_text(encoding="utf-8")
    assert len(_blocks(text)) >= 10
    assert len(_figures(text)) >= 8
    assert ".." + "/shared" not in text            # nothing points outside the repository


def test_figures_written_and_shown(tutorial):
    _, fig, _ = tutorial
    shown = _figures(TUTORIAL.read_text(encoding="utf-8"))
    written = {p.name for p in fig.glob("*.png")}
    assert shown <= written, f"figures shown but not made by the code: {sorted(shown - written)}"
    assert written <= shown, f"figures made but not shown in the text: {sorted(written - shown)}"
    for name in shown:
        data = (fig / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name
    assert (fig / "l_delta.json").is_file() and (fig / "l_delta.mat").is_file()


def test_committed_figures_exist():
    """The figures the markdown shows are in the repository (made with SYSID_TUTORIAL_FIGURES=docs/figures/tutorial)."""
    for name in _figures(TUTORIAL.read_text(encoding="utf-8")):
        assert (REPO / "docs" / FIGURE_DIR / name).is_file(), name


def test_runtime(tutorial):
    assert tutorial[2] < 60.0


def test_data_and_preprocessing(tutorial):
    ns = tutorial[0]
    raw, est, val = ns["raw"], ns["est"], ns["val"]
    assert (raw.n_samples, ns["raw_val"].n_samples, raw.dt) == (1024, 1024, 4.0)
    assert raw.inputs == ["pump_voltage"] and raw.outputs == ["lower_tank_level"]
    step = val.history[-1]
    assert step["step"] == "remove_means" and step["replayed"]
    _close(step["y_offset"][0], 5.58, abs_=0.005, what="level offset")
    _close(step["u_offset"][0], 2.80, abs_=0.005, what="pump offset")
    for d in (raw, ns["raw_val"]):                       # two overflow stretches per record, clipped at 10
        m = d.y[:, 0] >= 9.99
        assert int(np.sum(np.diff(m.astype(int)) == 1)) == 2
    import sysid

    assert int(np.asarray(sysid.estimate_delays(est).delays).ravel()[0]) == 19


def test_identification(tutorial):
    ns = tutorial[0]
    sel = ns["sel"]
    chosen = sel.table[sel.table["chosen"]].iloc[0]
    assert (sel.structure, sel.best_order, bool(chosen["feedthrough"]), chosen["delays"]) == \
        ("shared", 7, True, "estimated"), "the automatic choice changed: update step 3 of docs/tutorial.md"
    _close(float(chosen["fit"]), 76.0, abs_=1.0, what="held-out fit of the chosen model")
    assert sel.model.nstates == 25
    assert any("refit" in n for n in sel.notes)
    best = sel.table.sort_values("fit", ascending=False).iloc[0]
    assert (best["structure"], int(best["order"])) == ("subspace", 8)
    fits = ns["fits"]
    for name, target in (("select_order", 71.1), ("estimate_subspace", 71.8), ("estimate_obf", 71.0),
                         ("estimate_arx", 69.5)):
        _close(fits[name], target, abs_=1.0, what=f"validation fit of {name}")
    assert all(69.0 <= f <= 72.5 for f in fits.values())


def test_validation(tutorial):
    ns = tutorial[0]
    _close(float(ns["cmp"].fit_percent[0]), 71.1, abs_=1.0, what="validation fit (x0 estimated)")
    _close(float(ns["cmp_rest"].fit_percent[0]), 68.1, abs_=1.0, what="validation fit from rest")
    rms = float(ns["cmp_rest"].rmse[0])
    _close(rms, 0.67, abs_=0.02, what="RMS error from rest")
    assert 0.4498 < rms < 0.7574                  # between the published nonlinear and linear results
    res = ns["res"]
    assert not res.passed
    assert not bool(np.all(res.whiteness_passed))
    assert not bool(np.all(res.independence_passed))
    assert float(np.asarray(res.independence_pvalue).ravel()[0]) < 1e-4


def test_reduction(tutorial):
    import control

    ns = tutorial[0]
    Gc = ns["Gc"]
    poles = np.sort(control.poles(Gc).real)
    assert np.all(np.abs(control.poles(Gc).imag) < 1e-12)
    _close(poles[0], -0.0354, rel=0.05, what="fast pole")
    _close(poles[1], -0.00564, rel=0.05, what="slow pole")
    z = control.zeros(Gc)
    assert z.size == 1
    _close(float(z[0].real), 0.0422, rel=0.05, what="right-half-plane zero")
    _close(float(control.dcgain(Gc)), 4.41, rel=0.03, what="static gain")
    import sysid

    _close(float(sysid.compare(Gc, ns["val"], x0="estimate").fit_percent[0]), 70.6, abs_=1.0,
           what="validation fit of the order-2 model")
    paper = sysid.reduce_model(ns["G"], 2, weight="paper", omega=ns["w_fit"],
                               dead_times="fit").model      # the column's weight
    _close(float(sysid.compare(paper, ns["val"], x0="estimate").fit_percent[0]), 71.2, abs_=1.0,
           what="validation fit of the order-2 model with the column's reduction weight")


def test_uncertainty(tutorial):
    ns = tutorial[0]
    c_shape, c_const = ns["curves"]["shape W_m"], ns["curves"]["constant shape"]
    _close(float(c_shape.gamma_min[0]), 0.67, abs_=0.05, what="gamma_min with W_m at 1.2 alpha")
    assert np.all(np.asarray(c_shape.gamma_min) < 1.0)
    g = np.asarray(c_const.gamma_min)
    _close(float(g[0]), 6.9, rel=0.1, what="gamma_min with a constant shape at 1.2 alpha")
    assert np.all(g[:3] > 1.0) and g[3] < 1.0                    # below 1 only at 3 alpha
    assert np.all(np.asarray(c_shape.gamma_lower) < np.asarray(c_shape.gamma_min))
    mag, W = ns["mag"], ns["W"]
    for w, target in ((1e-4, 0.235), (1e-3, 0.219), (1e-2, 1.2)):
        _close(float(mag(W, [w])[0]), target, rel=0.1, what=f"|W| at {w:g} rad/s")
    grid = np.logspace(-4, -1, 3000)
    cross = grid[np.argmax(mag(W, grid) > 1.0)]
    _close(float(cross), 5.5e-3, rel=0.15, what="frequency where |W| = 1")
    low = ns["l_m"][ns["w"] < 1.5e-3]
    assert np.all(low >= 0.14)
    import sysid

    sysid.check_weight(W)
    W_file = sysid.load_weight(Path(ns["FIG"]) / "l_delta.json")
    assert np.allclose(mag(W_file, grid), mag(W, grid), rtol=1e-8)


def test_design(tutorial):
    ns = tutorial[0]
    k0, pi, chk = ns["k0"], ns["pi"], ns["chk"]
    assert k0.stable
    _close(k0.ise, 140.4, rel=0.03, what="ISE of K0")
    _close(k0.u_peak, 1.0, abs_=1e-6, what="peak input of K0")       # the actuator bound is active
    _close(k0.rs_index, 0.98, abs_=0.005, what="robust-stability index of K0")
    assert k0.integral_action
    assert pi.stage == "refined" and pi.method == "tuned" and pi.enns_met
    _close(float(pi.enns_index_min), 0.151, abs_=0.02, what="smallest Enns index of a PI")
    _close(float(pi.kp[0, 0]), 0.093, rel=0.05, what="kp")
    _close(float(pi.a[0, 0]), 0.0135, rel=0.05, what="a = ki / kp")
    assert chk.stable and chk.n_unstable_nyquist == 0
    _close(chk.rs_index, 0.98, abs_=0.005, what="robust-stability index of the PI")
    assert chk.rs_index < 1.0
    _close(chk.u_peak, 0.28, abs_=0.02, what="peak input of the PI")
    _close(chk.ise, 165.9, rel=0.03, what="ISE of the PI")
    _close(chk.ise / k0.check.ise, 1.18, abs_=0.03, what="ISE ratio PI / K0")
    _close(chk.delay_tolerated, 192.0, rel=0.06, what="delay tolerated")
    slow = np.max(chk.poles.real)
    _close(float(slow), -0.00343, rel=0.1, what="slowest closed-loop pole")
    _close(ns["rs_by_hand"], chk.rs_index, abs_=2e-3, what="robust-stability index from the JSON file")


def test_pi_on_identified_model(tutorial):
    ns = tutorial[0]
    assert ns["pole_max_G"] < 1.0
    _close(ns["pole_max_G"], 0.994, abs_=0.002, what="largest closed-loop pole modulus with G")
    _close(ns["u_peak_G"], 0.29, abs_=0.02, what="peak input with G")
