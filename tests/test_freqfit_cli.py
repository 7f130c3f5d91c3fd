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
