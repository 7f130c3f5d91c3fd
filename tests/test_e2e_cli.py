"""The whole chain from the shell on a shipped real record that is not the column, with every default: fit ->
order -> validate -> reduce -> uncertainty -> design qparam -> design pi (the gas furnace, SISO, dt 9 s, 3-sample
dead time); and the same chain on a shipped MIMO record (the evaporator, 3x3, its first 1500 samples; the PI
without its closed-loop refinement)."""
import json

import control
import numpy as np
import pytest

import sysid
from sysid.cli import main


def _csv(tmp_path, name, n=None):
    d = sysid.datasets.load(name)
    if n is not None:
        d = d[:n]
    path = tmp_path / f"{name}.csv"
    d.to_dataframe().to_csv(path)
    return path, d


def _chain(tmp_path, name, n=None, pi_options=()):
    csv, d = _csv(tmp_path, name, n)
    io = ["--time", "time"]
    t = lambda f: str(tmp_path / f)                                        # noqa: E731
    assert main(["fit", str(csv), *io, "--inputs", ",".join(d.inputs), "--outputs", ",".join(d.outputs),
                 "-o", t("model.json")]) == 0
    assert main(["order", str(csv), *io, "--inputs", ",".join(d.inputs), "--outputs", ",".join(d.outputs),
                 "--json", t("order.json")]) == 0
    assert main(["validate", t("model.json"), str(csv), *io, "--json", t("validate.json")]) == 0
    assert main(["reduce", t("model.json"), "--orders", "auto", "-o", t("reduced.json")]) == 0
    assert main(["validate", t("reduced.json"), str(csv), *io, "--detrend", "offsets",
                 "--json", t("validate_reduced.json")]) == 0
    assert main(["uncertainty", t("reduced.json"), str(csv), *io, "-o", t("weight.json"),
                 "--mat", t("weight.mat"), "--csv", t("weight.csv")]) == 0
    assert main(["design", "qparam", t("reduced.json"), "--weight", t("weight.json"), "-o", t("k0.json")]) == 0
    assert main(["design", "pi", t("reduced.json"), "--k0", t("k0.json"), "--weight", t("weight.json"),
                 "-o", t("pi.json"), *pi_options]) == 0
    return {k: json.loads((tmp_path / f"{k}.json").read_text())
            for k in ("validate", "validate_reduced", "weight", "pi")}


@pytest.mark.slow
def test_siso_chain_on_the_gas_furnace_with_defaults(tmp_path):
    out = _chain(tmp_path, "gas-furnace")
    fit, fit_red = out["validate"]["fit_percent"]["co2"], out["validate_reduced"]["fit_percent"]["co2"]
    assert fit > 60 and abs(fit_red - fit) < 3.0                    # the reduction keeps the dead time
    design = out["pi"]["meta"]["design"]
    assert design["check"]["stable"] is True
    assert design["check"]["rs_index"] < 1.0                         # sigma(T)|l| < 1: robustly stable
    # the weight is below 1 at the loop's crossover: the PI uses a band where the model is trusted
    W = sysid.load_weight(tmp_path / "weight.json")
    G, info = sysid.load_model(tmp_path / "reduced.json", info=True)
    K = sysid.load_model(tmp_path / "pi.json")
    theta = float(np.asarray(info["io_delay"]).ravel()[0])
    assert theta == pytest.approx(27.0)                              # 3 samples of 9 s
    w = np.logspace(-4, np.log10(np.pi / 9.0), 2000)
    L = sysid._lti.freqresp(control.series(K, G), w)[:, 0, 0] * np.exp(-1j * w * theta)
    wc = w[np.argmax(np.abs(L) < 1.0)]
    assert abs(sysid._lti.freqresp(W, [wc])[0, 0, 0]) < 1.0
    meta = out["weight"]
    assert meta["Ts"] == 0 and meta["channels"] == ["co2"] and meta["provenance"]["method"] == "shaped"


@pytest.mark.slow
def test_mimo_chain_on_the_evaporator_runs(tmp_path):
    # the PI's closed-loop refinement of a 3x3 loop takes minutes (about 4 on this record); the fitted PI is enough
    # to show the chain runs
    out = _chain(tmp_path, "evaporator", n=1500, pi_options=("--refine", "no"))
    assert len(out["validate"]["fit_percent"]) == 3
    assert out["weight"]["channels"] == ["dry_matter", "outflow", "outflow_temperature"]
    assert "check" in out["pi"]["meta"]["design"]
