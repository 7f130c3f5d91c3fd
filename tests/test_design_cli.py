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
    out = capsys.readouterr().out
    assert "PI reduced from K0" in out or "PI tuned in closed loop" in out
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


# ---------------------------------------------------------------------------------------------------------------
# a plant that is not the column: SISO, seconds, defaults derived from the plant

@pytest.fixture()
def heat(tmp_path):
    plant = control.tf([2.0], [5.0, 1.0], inputs=["Q"], outputs=["T"])       # a 5-s heating process
    sysid.save_model(tmp_path / "heat.json", plant)
    return tmp_path, plant


def test_cli_siso_qparam_then_pi_with_the_plants_defaults(heat, capsys):
    # the user's report: 'sysid design pi' crashed on a SISO plant (the column's 2x2 PI reached a 1x1 loop)
    d, plant = heat
    k0, pi = d / "k0.json", d / "pi.json"
    assert main(["design", "qparam", str(d / "heat.json"), "--delay-weight", "1", "-o", str(k0)]) == 0
    out = capsys.readouterr().out
    assert "grids from the plant" in out
    meta = json.loads(k0.read_text())["meta"]["design"]
    assert meta["stable"] and meta["rs_index"] < 1
    grids = meta["grids"]
    assert grids["source"] == "plant" and grids["t_final"] == pytest.approx(50.0)      # 10 time constants
    assert grids["omega"][0] == pytest.approx(0.02) and grids["omega"][1] > 1.0         # around 1/5 rad/s
    assert main(["design", "pi", str(d / "heat.json"), "--k0", str(k0), "--delay-weight", "1", "-o", str(pi),
                 "--plot", str(d / "pi.png")]) == 0
    out = capsys.readouterr().out
    assert ("PI reduced from K0" in out or "PI tuned in closed loop" in out) and "eq22" not in out  # no column ref.
    Kpi = sysid.load_model(pi)
    assert (Kpi.ninputs, Kpi.noutputs) == (1, 1)
    W = sysid.delay_weight(1.0, 3)
    c = design.check(plant, Kpi, W)
    assert c.stable and c.rs_index < 1 and c.u_peak <= 2 * (1 + 1e-4)
    pmeta = json.loads(pi.read_text())["meta"]["design"]
    assert pmeta["grids"]["t_final"] == pytest.approx(50.0) and pmeta["check"]["t_final"] == pytest.approx(50.0)
    assert (d / "pi.png").stat().st_size > 0


def test_cli_pi_reuses_the_grids_of_the_k0_file(heat, capsys):
    d, _ = heat
    k0, pi = d / "k0.json", d / "pi.json"
    assert main(["design", "qparam", str(d / "heat.json"), "--delay-weight", "1", "--n-t", "201", "--nb", "8",
                 "-o", str(k0)]) == 0
    assert main(["design", "pi", str(d / "heat.json"), "--k0", str(k0), "--delay-weight", "1", "-o", str(pi)]) == 0
    capsys.readouterr()
    g_k0 = json.loads(k0.read_text())["meta"]["design"]["grids"]
    g_pi = json.loads(pi.read_text())["meta"]["design"]["grids"]
    assert g_k0["n_t"] == g_pi["n_t"] == 201 and g_pi["t_final"] == pytest.approx(g_k0["t_final"])
    assert g_pi["omega"] == pytest.approx(g_k0["omega"])


def test_cli_dead_time_from_the_model_file(tmp_path, capsys):
    plant = control.tf([2.0], [5.0, 1.0])
    sysid.save_model(tmp_path / "fopdt.json", plant, io_delay=1.0)             # first order plus 1 s dead time
    k0 = tmp_path / "k0.json"
    assert main(["design", "qparam", str(tmp_path / "fopdt.json"), "--delay-weight", "0.5", "--nb", "8",
                 "-o", str(k0)]) == 0
    out = capsys.readouterr().out
    assert "Padé" in out
    meta = json.loads(k0.read_text())["meta"]["design"]
    assert meta["grids"]["t_final"] == pytest.approx(60.0)                       # 10 (5 s + 1 s)
    assert meta["order"] == 7 + 1 + 3                                            # Q, plant and 3rd-order Padé
    # the design model includes the dead time: K0 is robustly stable on the plant with its Padé delay
    Gp = plant * control.tf(*control.pade(1.0, 3))
    c = design.check(Gp, sysid.load_model(k0), sysid.delay_weight(0.5, 3))
    assert c.stable and c.rs_index < 1


def test_cli_wrong_scaling_and_reference_are_errors_that_say_why(heat, capsys):
    d, _ = heat
    rc = main(["design", "qparam", str(d / "heat.json"), "--scaling", "paper", "-o", str(d / "x.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "--scaling paper" in err and "2 outputs and 2 inputs" in err
    assert "1 output and 1 input" in err
    k0 = design.pi_statespace([[1.0]], [[0.1]])
    sysid.save_model(d / "k0.json", k0)
    rc = main(["design", "pi", str(d / "heat.json"), "--k0", str(d / "k0.json"), "--reference", "paper",
               "-o", str(d / "x.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "--reference paper" in err and "2x2" in err
    # a model file whose stored scaling does not match its plant
    doc = json.loads((d / "heat.json").read_text())
    doc["scaling"]["output_scale"] = [[1.0, 0.0], [0.0, 1.0]]
    (d / "bad.json").write_text(json.dumps(doc))
    rc = main(["design", "qparam", str(d / "bad.json"), "-o", str(d / "x.json")])
    err = capsys.readouterr().err
    assert rc != 0 and ("scaling" in err or "output_scale" in err)
    assert not (d / "x.json").exists()


def test_cli_paper_preset_and_help(files, capsys):
    d, _ = files
    k0 = d / "k0.json"
    assert main(["design", "qparam", str(d / "plant.json"), "--preset", "paper", "--t-final", "300", "--n-t", "301",
                 "--nb", "6", "-o", str(k0)]) == 0
    capsys.readouterr()
    g = json.loads(k0.read_text())["meta"]["design"]["grids"]
    # the dense grid used reaches a hundred times below K0's slowest closed-loop pole (1e-6 rad/s)
    assert g["source"] == "paper" and g["omega"] == [1e-4, 0.1, 50] and g["dense"][1] == 10.0
    assert g["dense"][0] <= 1e-8 * (1 + 1e-6) and g["dense"][2] >= 2000
    assert g["t_final"] == 300 and g["n_t"] == 301 and g["basis"]["w_min"] == 1e-6
    with pytest.raises(SystemExit):
        main(["design", "qparam", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--preset" in text and "Table 1" in text and "slowest pole" in text and "pi/dt" in text
