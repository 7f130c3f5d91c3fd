"""``sysid design qparam`` / ``sysid design pi`` end to end on a small plant (files in tmp_path only)."""
from __future__ import annotations

import json

import numpy as np
import pytest
import control

import matplotlib

matplotlib.use("Agg")

import sysid  # noqa: E402
import design  # noqa: E402
from sysid.cli import main  # noqa: E402


@pytest.fixture()
def files(tmp_path):
    plant = control.tf([0.5], [200.0, 30.0, 1.0], inputs=["u"], outputs=["y"])
    sysid.save_model(tmp_path / "plant.json", plant)
    sysid.save_weight(tmp_path / "w.json", sysid.delay_weight(5.0, 3))
    return tmp_path, plant


def test_cli_qparam_then_pi(files, capsys):
    d, plant = files
    k0 = d / "k0.json"
    rc = main(["design", "qparam", str(d / "plant.json"), "--weight", str(d / "w.json"), "--nb", "6",
               "--w-min", "1e-3", "--w-max", "1", "--t-final", "300", "--n-t", "301", "--u-max", "3",
               "-o", str(k0), "--plot", str(d / "k0.png")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "Q-parametrisation design" in out and "wrote" in out
    doc = json.loads(k0.read_text())
    assert doc["format"] == "sysid.model/1"
    meta = doc["meta"]["design"]
    assert meta["stable"] and meta["rs_index"] < 1 and meta["u_peak_fine"] <= 3 * (1 + 1e-5)
    K0 = sysid.load_model(k0)
    # the controller file reproduces the design's closed loop
    c = design.check(plant, K0, sysid.delay_weight(5.0, 3), time_grid=np.linspace(0, 300, 3001))
    assert c.stable and c.u_peak == pytest.approx(meta["u_peak_fine"], rel=1e-5)
    assert (d / "k0.png").stat().st_size > 0

    pi = d / "pi.json"
    rc = main(["design", "pi", str(d / "plant.json"), "--k0", str(k0), "--weight", str(d / "w.json"),
               "--u-max", "3", "--reference", "none", "--t-final", "300", "--n-t", "301", "-o", str(pi)])
    assert rc == 0
    assert "PI reduction" in capsys.readouterr().out
    Kpi = sysid.load_model(pi)
    assert Kpi.ninputs == 1 and Kpi.noutputs == 1
    c = design.check(plant, Kpi, sysid.delay_weight(5.0, 3), time_grid=np.linspace(0, 300, 3001))
    assert c.stable and c.u_peak <= 3 * (1 + 1e-4) and c.rs_index < 1
    assert json.loads(pi.read_text())["meta"]["design"]["check"]["stable"]
    # an existing output is not overwritten without --force (exit 1), and nothing changes
    before = pi.read_text()
    rc = main(["design", "pi", str(d / "plant.json"), "--k0", str(k0), "-o", str(pi)])
    assert rc == 1 and pi.read_text() == before
    assert "exists" in capsys.readouterr().err


def test_cli_bad_inputs(files, capsys):
    d, _ = files
    rc = main(["design", "qparam", str(d / "plant.json"), "--u-max", "-1", "-o", str(d / "x.json")])
    assert rc == 2 and "u_max" in capsys.readouterr().err
    unstable = control.tf([1.0], [1.0, -0.1])
    sysid.save_model(d / "unstable.json", unstable)
    rc = main(["design", "qparam", str(d / "unstable.json"), "-o", str(d / "x.json")])
    assert rc == 2 and "stable plant" in capsys.readouterr().err
    assert not (d / "x.json").exists()
    rc = main(["design", "qparam", str(d / "missing.json"), "-o", str(d / "x.json")])
    assert rc == 1
