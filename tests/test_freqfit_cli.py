"""``sysid reduce``: model file in, reduced model file (and Bode plot) out; one-line errors, exit codes."""
from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")

import control
import numpy as np
import pytest

import sysid
from sysid import paper
from sysid.cli import main


@pytest.fixture
def padded_file(tmp_path):
    """Eq. (19) with one nearly cancelling pole-zero pair per element (4th-order elements), in a model file."""
    nums, dens = [[None, None], [None, None]], [[None, None], [None, None]]
    for (i, j), spec in paper.EQ19.items():
        num, den = paper._element(*spec)
        nums[i][j] = np.polymul(num, [1.0, 0.02 * (1 + 1e-6)])
        dens[i][j] = np.polymul(den, [1.0, 0.02])
    model = control.tf(nums, dens, inputs=paper.INPUTS, outputs=paper.OUTPUTS, name="padded")
    path = tmp_path / "model.json"
    sysid.save_model(path, model, input_units=paper.INPUT_UNITS, output_units=paper.OUTPUT_UNITS,
                     io_delay=[[60.0, 0.0], [0.0, 120.0]])
    return path


def test_reduce_writes_model_meta_and_plot(padded_file, tmp_path, capsys):
    out, png = tmp_path / "reduced.json", tmp_path / "bode.png"
    before = padded_file.read_bytes()
    rc = main(["reduce", str(padded_file), "--orders", "3", "--weight", "paper", "-o", str(out),
               "--plot", str(png), "--fixed-zeros", "0.0105"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "x_MeAc <- reflux_ratio" in text and "(s - 0.0105)" in text
    assert padded_file.read_bytes() == before
    assert png.stat().st_size > 10_000
    model, info = sysid.load_model(out, info=True)
    assert model.dt == 0 and list(model.input_labels) == paper.INPUTS
    assert info["input_units"] == paper.INPUT_UNITS
    np.testing.assert_allclose(info["io_delay"], [[60.0, 0.0], [0.0, 120.0]])
    red = info["meta"]["reduction"]
    assert red["orders"] == [[3, 3], [3, 3]] and max(max(r) for r in red["rel_error"]) < 1e-4
    f00 = red["factors"][0]
    assert f00["gain"] == pytest.approx(-0.0026, rel=1e-4)
    for (i, j), (num, den) in {ij: paper._element(*s) for ij, s in paper.EQ19.items()}.items():
        np.testing.assert_allclose(model.den[i][j], den, rtol=1e-3)


def test_reduce_refuses_to_overwrite_and_reports_one_line(padded_file, tmp_path, capsys):
    out = tmp_path / "reduced.json"
    out.write_text("keep")
    assert main(["reduce", str(padded_file), "--orders", "3", "-o", str(out)]) == 1
    assert out.read_text() == "keep"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists" in err[0]
    assert main(["reduce", str(padded_file), "--orders", "3", "-o", str(out), "--force"]) == 0


@pytest.mark.parametrize("extra, code, words", [
    (["--orders", "3,3"], 2, "1 or 4 integers"),
    (["--orders", "x"], 2, "--orders must be an integer"),
    (["--orders", "9"], 2, "exceeds the order 4"),
    (["--orders", "3", "--omega-min", "1e-4"], 2, "both --omega-min and --omega-max"),
    (["--orders", "3", "--omega-min", "1e-2", "--omega-max", "1e-4"], 2, "need 0 < --omega-min"),
    (["--orders", "3", "--fixed-zeros", "a"], 2, "comma-separated numbers"),
    (["--orders", "3", "--fixed-zeros", "1,2,3"], 2, "fixed zeros"),
])
def test_reduce_usage_errors(padded_file, tmp_path, capsys, extra, code, words):
    rc = main(["reduce", str(padded_file), *extra, "-o", str(tmp_path / "r.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == code and len(err) == 1 and words in err[0], err
    assert not (tmp_path / "r.json").exists()


def test_reduce_missing_or_bad_model_file(tmp_path, capsys):
    assert main(["reduce", str(tmp_path / "nope.json"), "--orders", "3", "-o", str(tmp_path / "r.json")]) == 1
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "something else"}))
    assert main(["reduce", str(bad), "--orders", "3", "-o", str(tmp_path / "r.json")]) == 1
    assert len(capsys.readouterr().err.strip().splitlines()) == 2


def test_reduce_auto_orders_on_a_sampled_model(tmp_path, capsys):
    G = control.ss(control.tf([0.5, 0.3], [1.0, 0.3, 0.02]))
    Gd = control.sample_system(G, 1.0, method="zoh")
    src = tmp_path / "d.json"
    sysid.save_model(src, Gd)
    out = tmp_path / "r.json"
    assert main(["reduce", str(src), "--orders", "auto", "--tol", "1e-6", "--weight", "none", "-o", str(out)]) == 0
    model, info = sysid.load_model(out, info=True)
    assert info["meta"]["reduction"]["d2c"] == "zoh" and info["meta"]["reduction"]["orders"] == [[2]]
    np.testing.assert_allclose(model.den[0][0], [1.0, 0.3, 0.02], rtol=1e-6)


# ---------------------------------------------------------------------------------------------- dead times, offsets
@pytest.fixture(scope="module")
def gas_files(tmp_path_factory):
    """The gas-furnace record (Box & Jenkins; a 3-sample dead time) as a CSV log and a subspace model with that
    dead time built in (shift-register states), fitted on the record's deviations from its mean."""
    tmp = tmp_path_factory.mktemp("gas")
    raw = sysid.datasets.load("gas-furnace")
    csv = tmp / "gas.csv"
    raw.to_dataframe().to_csv(csv)
    res = sysid.estimate_subspace(sysid.remove_means(raw), 3, delays=[3])
    src = tmp / "gas.json"
    sysid.save_model(src, res)
    return tmp, csv, src, raw


def _validate_fit(model_file, csv, tmp, tag):
    report = tmp / f"val_{tag}.json"
    assert main(["validate", str(model_file), str(csv), "--time", "time", "--detrend", "offsets", "--json",
                 str(report), "--force"]) == 0
    return json.loads(report.read_text())["fit_percent"]["co2"]


def test_reduce_keeps_dead_time_operating_point_and_history(gas_files, capsys):
    tmp, csv, src, raw = gas_files
    out = tmp / "gas_red.json"
    assert main(["reduce", str(src), "--orders", "auto", "-o", str(out), "--force"]) == 0
    text = capsys.readouterr().out
    assert "dead time 27 s" in text and "order 8" not in text
    doc = json.loads(out.read_text())
    assert doc["io_delay"] == [[27.0]] and doc["dt"] == 0
    assert isinstance(doc["meta"], dict) and isinstance(doc["meta"]["reduction"], dict)
    red = doc["meta"]["reduction"]
    assert red["weight"] == "none" and red["dead_time_samples"] == [[3]] and red["element_orders"] == [[3]]
    # the smallest order within the default tolerance, never above the element's own (delay-free) order 3
    assert red["orders"][0][0] <= 3 and red["rel_error"][0][0] <= red["tol"]
    src_doc = json.loads(src.read_text())
    assert doc["scaling"]["y_offset"] == src_doc["scaling"]["y_offset"]
    assert doc["scaling"]["u_offset"] == src_doc["scaling"]["u_offset"]
    assert doc["history"][:-1] == src_doc["history"] and doc["history"][-1]["step"] == "reduce_model"
    model, info = sysid.load_model(out, info=True)
    np.testing.assert_allclose(info["y_offset"], [raw.y.mean()], rtol=1e-12)
    # the reduced file acts on the same signals as the model it came from: validated with the stored operating
    # point, it fits the record as well as the model it came from (a sign or offset error would show here)
    fit_src = _validate_fit(src, csv, tmp, "src")
    fit_red = _validate_fit(out, csv, tmp, "red")
    assert fit_src > 70 and abs(fit_red - fit_src) < 1.0
    # a first order plus dead time (FOPDT) is reachable, and the full delay-free order reproduces the model
    fopdt = tmp / "gas_fopdt.json"
    assert main(["reduce", str(src), "--orders", "1", "-o", str(fopdt), "--force"]) == 0
    m1, i1 = sysid.load_model(fopdt, info=True)
    assert len(m1.den[0][0]) == 2 and i1["io_delay"].tolist() == [[27.0]]
    assert _validate_fit(fopdt, csv, tmp, "fopdt") > fit_src - 1.0
    full = tmp / "gas_full.json"
    assert main(["reduce", str(src), "--orders", "3", "-o", str(full), "--force"]) == 0
    assert _validate_fit(full, csv, tmp, "full") == pytest.approx(fit_src, abs=0.01)


def test_reduce_fit_mode_leaves_the_dead_time_to_the_rational_fit(gas_files, capsys):
    tmp, _, src, _ = gas_files
    out = tmp / "gas_fit.json"
    assert main(["reduce", str(src), "--orders", "3", "--dead-times", "fit", "-o", str(out), "--force"]) == 0
    _, info = sysid.load_model(out, info=True)
    assert info["io_delay"].tolist() == [[0.0]] and info["meta"]["reduction"]["rel_error"][0][0] > 0.01


def test_reduce_mimo_sampled_model_with_scaling_and_dead_times(tmp_path, capsys):
    """A 2x2 sampled model in scaled units (offsets, eq. (18)-style scaling) with dead times both inside (shift
    registers) and outside (io_delay) the model: the reduced file keeps all of it, and its scaled view is the
    scaled reduced model."""
    dt = 10.0
    els = {}
    spec = {(0, 0): ([2.0], [1.0, 0.02], 3), (0, 1): ([0.5], [1.0, 0.05], 0),
            (1, 0): ([0.3], [1.0, 0.03], 5), (1, 1): ([1.0], [1.0, 0.01], 2)}
    import scipy.linalg
    As, Bs, Cs = [], [], []
    for (i, j), (num, den, d) in spec.items():
        e = sysid.add_io_delay(control.sample_system(control.ss(control.tf(num, den)), dt), d)
        A, B, C = np.asarray(e.A), np.asarray(e.B), np.asarray(e.C)
        Bf, Cf = np.zeros((A.shape[0], 2)), np.zeros((2, A.shape[0]))
        Bf[:, j], Cf[i] = B[:, 0], C[0]
        As.append(A), Bs.append(Bf), Cs.append(Cf)
    Gs = control.ss(scipy.linalg.block_diag(*As), np.vstack(Bs), np.hstack(Cs), np.zeros((2, 2)), dt,
                    inputs=["u1", "u2"], outputs=["y1", "y2"])
    L, R = np.diag([10.0, 2.0]), np.diag([0.5, 4.0])
    history = [{"step": "remove_means", "kind": "constant", "y_offset": [1.0, -2.0], "u_offset": [0.3, 5.0]},
               {"step": "scale", "output_scale": L.tolist(), "input_scale": R.tolist()}]
    src = tmp_path / "mimo.json"
    sysid.save_model(src, Gs, history=history, io_delay=[[20.0, 0.0], [0.0, 10.0]])
    out = tmp_path / "mimo_red.json"
    assert main(["reduce", str(src), "--orders", "auto", "-o", str(out)]) == 0
    model, info = sysid.load_model(out, info=True)
    np.testing.assert_allclose(info["io_delay"], [[50.0, 0.0], [50.0, 30.0]])
    np.testing.assert_allclose(info["y_offset"], [1.0, -2.0])
    np.testing.assert_allclose(info["u_offset"], [0.3, 5.0])
    np.testing.assert_allclose(info["output_scale"], L)
    assert info["meta"]["reduction"]["orders"] == [[1, 1], [1, 1]]
    for (i, j), (num, den, _) in spec.items():
        np.testing.assert_allclose(model.den[i][j], den, rtol=1e-8)
    # the scaled view is the continuous model that was sampled: the elements of spec, exactly
    scaled = sysid.load_model(out, scaled=True)
    for (i, j), (num, den, _) in spec.items():
        np.testing.assert_allclose(np.trim_zeros(scaled.num[i][j], "f"), num, rtol=1e-8)
        np.testing.assert_allclose(model.num[i][j][-1], num[0] / (L[i, i] * R[j, j]), rtol=1e-8)


def test_reduce_default_weight_is_none_and_names_with_dots_load(tmp_path, capsys):
    src = tmp_path / "plant.v1.json"
    sysid.save_model(src, paper.plant(), name="reduced (eq. 19 form), physical units")
    out = tmp_path / "plant.v1.reduced.json"
    assert main(["reduce", str(src), "--orders", "3", "-o", str(out)]) == 0
    model, info = sysid.load_model(out, info=True)
    assert info["meta"]["reduction"]["weight"] == "none"
    assert info["name"] == "reduced (eq. 19 form), physical units (reduced)"
    assert "." not in model.name
