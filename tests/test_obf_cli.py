"""CLI of issue 4/5: ``sysid fit`` and ``sysid order`` on a CSV log (tmp_path only)."""
import json

import control
import matplotlib
import numpy as np
import pytest

import sysid
from sysid.cli import main

matplotlib.use("Agg")


@pytest.fixture()
def log(tmp_path):
    rng = np.random.default_rng(1)
    u = sysid.gbn(1500, 2, p_switch=0.3, rng=rng)
    G = control.ss(np.diag([0.9, 0.7]), np.eye(2), np.array([[0.2, 0.1], [-0.1, 0.3]]), 0, 1.0)
    y = sysid._lti.simulate(G, u) + 5.0 + 0.01 * rng.standard_normal((1500, 2))
    d = sysid.IOData(y=y, u=u, dt=1.0, inputs=["F", "Q"], outputs=["T", "L"], input_units=["kg/s", "kW"],
                     output_units=["K", "m"])
    path = tmp_path / "log.csv"
    sysid.write_csv(path, d)
    return path


def test_fit_writes_model_summary_and_plot(log, tmp_path, capsys):
    out = tmp_path / "m.json"
    fig = tmp_path / "fit.png"
    rc = main(["fit", str(log), "--inputs", "F,Q", "--outputs", "T,L", "--dt", "1", "--order", "1",
               "-o", str(out), "--plot", str(fig), "--json", str(tmp_path / "s.json")])
    assert rc == 0
    text = capsys.readouterr().out
    assert "fit T" in text and "poles of F" in text
    m = sysid.load_model(out)
    assert m.input_labels == ["F", "Q"]
    assert np.allclose(np.sort(np.linalg.eigvals(m.A).real), [0.7, 0.9], atol=5e-3)
    assert fig.stat().st_size > 0
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["n_poles"] == [1, 1] and min(s["fit_percent"]) > 95
    # an existing output is not overwritten without --force (exit 1, one line)
    assert main(["fit", str(log), "--inputs", "F,Q", "--outputs", "T,L", "--dt", "1", "-o", str(out)]) == 1
    assert "exists" in capsys.readouterr().err


def test_fit_bad_order_is_usage_error(log, tmp_path, capsys):
    rc = main(["fit", str(log), "--inputs", "F,Q", "--outputs", "T,L", "--dt", "1", "--order", "x",
               "-o", str(tmp_path / "m.json")])
    assert rc == 2
    assert "--order" in capsys.readouterr().err


def test_order_prints_table_and_writes_json(log, tmp_path, capsys):
    rc = main(["order", str(log), "--inputs", "F,Q", "--outputs", "T,L", "--dt", "1", "--orders", "1-3",
               "--plot", str(tmp_path / "o.png"), "--json", str(tmp_path / "o.json"), "-o", str(tmp_path / "b.json")])
    assert rc == 0
    text = capsys.readouterr().out
    assert "best order: 1" in text
    rep = json.loads((tmp_path / "o.json").read_text())
    assert rep["best_order"] == 1 and rep["table"]["order"] == [1, 2, 3]
    assert (tmp_path / "o.png").stat().st_size > 0
    assert sysid.load_model(tmp_path / "b.json").nstates == 2
    assert main(["order", str(log), "--inputs", "F,Q", "--outputs", "T,L", "--dt", "1", "--orders", ""]) == 2
