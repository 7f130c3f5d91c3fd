"""combine_uncertainty, fill_uninformed, fit_weight, save_weight / load_weight / load_weight_samples, plot_weight."""
import json
import os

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
    np.testing.assert_allclose(sysid.combine_uncertainty(a, b, rule="sum"), [0.3, 1.5])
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


def _resonant_bound(w, zeta=0.15, w0=3e-3):
    """|W| of a weight with a lightly damped zero pair and pole pair: no real-pole weight follows it closely."""
    true = control.tf([1 / w0 ** 2, 2 * 0.7 / w0, 1.0], [1 / (1.3 * w0) ** 2, 2 * zeta / (1.3 * w0), 1.0]) * 0.2
    return np.abs(freqresp(true, w)[:, 0, 0])


def test_fit_complex_pairs_cover_a_resonant_bound():
    """Real poles only over-bound a resonance by far more than 20 %; complex pairs fit it (order 2)."""
    w = np.logspace(-5, -1, 120)
    lb = _resonant_bound(w)
    real = sysid.fit_weight(w, lb, 2, complex_pairs=False)
    cplx = sysid.fit_weight(w, lb, 2)
    assert real.overbound > 0.5
    assert cplx.overbound < 0.01 and cplx.covers
    mag = np.abs(freqresp(cplx.weight, w)[:, 0, 0])
    assert cplx.overbound == pytest.approx(np.max(mag / lb) - 1, rel=1e-9)
    assert np.all(mag >= lb * (1 - 1e-12))
    p, z = control.poles(cplx.weight), control.zeros(cplx.weight)
    assert np.all(p.real < 0) and np.all(z.real < 0) and np.any(np.abs(p.imag) > 0)
    np.testing.assert_allclose(np.sort_complex(p), np.sort_complex(cplx.poles), rtol=1e-6)
    assert "zeros [rad/s]" in cplx.summary()


def test_fit_diagonal_weight_per_channel():
    w = np.logspace(-5, -1, 80)
    a = 0.1 * np.sqrt(1 + (w / 1e-3) ** 2)
    b = _resonant_bound(w)
    fit = sysid.fit_weight(w, np.column_stack([a, b]), 2)
    assert fit.weight.noutputs == fit.weight.ninputs == 2 and len(fit.channels) == 2
    resp = freqresp(fit.weight, w)
    assert np.all(resp[:, 0, 1] == 0) and np.all(resp[:, 1, 0] == 0)
    for c, bound in enumerate((a, b)):
        assert np.all(np.abs(resp[:, c, c]) >= bound * (1 - 1e-12))
    assert fit.overbound == pytest.approx(max(f.overbound for f in fit.channels))
    assert fit.overbound < 0.05
    df = fit.to_dataframe()
    assert list(df.columns[:4]) == ["omega", "bound_1", "weight_1", "ratio_1"]
    sysid.check_weight(fit.weight)


def test_fill_uninformed_grows_outside_the_informed_band():
    w = np.logspace(-6, -1, 51)
    b = np.full(w.size, 0.2)
    b[w < 1e-5] = np.nan
    held = sysid.fill_uninformed(w, b)
    assert np.allclose(held, 0.2)                    # the old behaviour: held flat
    grown = sysid.fill_uninformed(w, b, informed=(3e-4, 0.1), growth=1.0, ceiling=0.9)
    low = w < 3e-4
    np.testing.assert_allclose(grown[low], np.minimum(0.9, 0.2 * 3e-4 / w[low]))
    np.testing.assert_allclose(grown[~low], 0.2)
    with pytest.raises(ValueError, match="informed"):
        sysid.fill_uninformed(w, b, informed=(1e-2, 1e-3), growth=1.0)


def test_fit_bad_input():
    with pytest.raises(ValueError, match="magnitude"):
        sysid.fit_weight(W, -np.ones_like(W), 2)
    with pytest.raises(ValueError, match="omega"):
        sysid.fit_weight(-W, np.ones_like(W), 2)
    with pytest.raises(ValueError, match="equal length"):
        sysid.fit_weight(W, np.ones(3), 2)
    with pytest.raises(ValueError, match="shape"):
        sysid.fit_weight(W, np.ones((W.size, 2, 2)), 2)
    with pytest.raises(TypeError, match="complex_pairs"):
        sysid.fit_weight(W, np.ones(W.size), 2, complex_pairs="yes")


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
    table = [ln for ln in c.read_text().splitlines() if not ln.startswith("#")]
    assert table[0] == "omega [rad/s],|l_Delta|"


def test_mimo_export_and_plot(tmp_path):
    w3 = sysid.delay_weight(170)
    Wm = control.tf([[w3.num[0][0], [0.1]], [[0.1], w3.num[0][0]]], [[w3.den[0][0], [1.0, 1.0]],
                                                                      [[1.0, 1.0], w3.den[0][0]]])
    sysid.save_weight(tmp_path / "m.json", Wm)
    assert sysid.load_weight(tmp_path / "m.json").noutputs == 2
    sysid.save_weight(tmp_path / "m.csv", Wm)
    table = [ln for ln in (tmp_path / "m.csv").read_text().splitlines() if not ln.startswith("#")]
    assert "sigma_max" in table[0]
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


# ------------------------------------------------------------------------------------------ metadata and formats
from sysid._errors import DataError  # noqa: E402
from sysid._weights import fill_uninformed, load_weight_samples  # noqa: E402

L_SC, R_SC = np.diag([2.0, 0.5]), np.array([[1.0, 0.2], [0.0, 3.0]])
PROV = {"model_file": "model.json", "data_file": "log.csv", "method": "constant", "noise_bound": 0.12,
        "gamma_min": 0.2993, "delay_max": 170.0, "rule": "product", "nested": {"order": 3, "ok": True}}


def _diag2():
    """A diagonal 2-output weight, one element per output."""
    return control.tf([[[10.0, 0.1], [0.0]], [[0.0], [200.0, 0.3]]],
                      [[[20.0, 1.0], [1.0]], [[1.0], [100.0, 1.0]]])


def _disc():
    """A sampled SISO weight, Ts = 4 s (stable, minimum-phase)."""
    return control.tf([1.5, -0.9], [1.0, -0.5], 4.0)


CASES = {
    "scalar": (lambda: sysid.delay_weight(170),
               dict(channels=["y1", "y2"], loop="scaled", output_scale=L_SC, input_scale=R_SC, provenance=PROV),
               dict(Ts=0.0, form="scalar", structure="output-multiplicative", loop="scaled",
                    channels=["y1", "y2"])),
    "diagonal": (_diag2, dict(channels=["T_top", "T_bottom"], loop="physical", provenance={"method": "bands"}),
                 dict(Ts=0.0, form="diagonal", structure="output-multiplicative", loop="physical",
                      channels=["T_top", "T_bottom"])),
    "discrete": (_disc, dict(structure="input-multiplicative", channels=["u1"], provenance=PROV),
                 dict(Ts=4.0, form="scalar", structure="input-multiplicative", loop="unspecified",
                      channels=["u1"])),
}


def _resp(sys, om):
    return freqresp(sys, om)


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("ext", ["json", "mat"])
def test_roundtrip_with_metadata(tmp_path, case, ext):
    make, kw, expect = CASES[case]
    W = make()
    om = np.logspace(-4, np.log10(0.7), 60)
    p = sysid.save_weight(tmp_path / f"w.{ext}", W, omega=om, **kw)
    back, info = sysid.load_weight(p, info=True)
    assert isinstance(back, control.TransferFunction)
    assert (back.noutputs, back.ninputs) == (W.noutputs, W.ninputs)
    assert back.dt == expect["Ts"] and sysid._lti.is_discrete(back) == (expect["Ts"] > 0)
    np.testing.assert_allclose(_resp(back, om), _resp(W, om), rtol=1e-12, atol=1e-14)
    for key, val in expect.items():
        assert info[key] == val, key
    assert info["format"] == "sysid.weight/1" and info["omega_unit"] == "rad/s" and info["time_unit"] == "s"
    assert info["provenance"] == json.loads(json.dumps(kw["provenance"]))
    assert info["created_by"].startswith("sysid ")
    if expect["loop"] == "scaled":
        np.testing.assert_array_equal(info["output_scale"], L_SC)
        np.testing.assert_array_equal(info["input_scale"], R_SC)
    else:
        assert info["output_scale"] is None and info["input_scale"] is None
    np.testing.assert_allclose(info["omega"], om, rtol=0)
    np.testing.assert_allclose(info["magnitude"], np.abs(_resp(W, om)), rtol=1e-12)
    assert "Delta" in info["perturbation"]
    # the sampled magnitude alone, through the format-independent reader
    om2, mag2, info2 = load_weight_samples(p)
    np.testing.assert_allclose(mag2, np.abs(_resp(W, om)), rtol=1e-12)
    assert info2["channels"] == expect["channels"]


@pytest.mark.parametrize("case", sorted(CASES))
def test_csv_roundtrip_with_metadata(tmp_path, case):
    make, kw, expect = CASES[case]
    W = make()
    om = np.logspace(-4, np.log10(0.7), 40)
    p = sysid.save_weight(tmp_path / "w.csv", W, omega=om, **kw)
    text = p.read_text()
    head = [ln for ln in text.splitlines() if ln.startswith("#")]
    assert head[0] == '# format: "sysid.weight/1"'
    assert f"# Ts: {expect['Ts']}" in head and '# omega_unit: "rad/s"' in head
    om2, mag, info = load_weight_samples(p)
    np.testing.assert_allclose(om2, om, rtol=1e-9)
    np.testing.assert_allclose(mag, np.abs(_resp(W, om)), rtol=1e-9)
    for key, val in expect.items():
        assert info[key] == val, key
    assert info["provenance"] == json.loads(json.dumps(kw["provenance"]))
    # plain pandas reads the table by skipping the '#' header lines
    import pandas as pd

    table = pd.read_csv(p, comment="#")
    assert table.columns[0] == "omega [rad/s]"
    if case == "diagonal":
        assert list(table.columns[1:]) == ["|l_Delta[T_top]|", "|l_Delta[T_bottom]|", "sigma_max"]
    # a CSV holds no rational weight: load_weight says so and where to go instead
    with pytest.raises(ValueError, match="load_weight_samples"):
        sysid.load_weight(p)


@pytest.mark.parametrize("case", sorted(CASES))
def test_mat_fields_rebuild_the_weight_as_matlab_does(tmp_path, case):
    """``load('w.mat'); W = tf(num, den, Ts)`` and ``ss(A, B, C, D, Ts)`` rebuilt from the raw fields."""
    make, kw, expect = CASES[case]
    W = make()
    p = sysid.save_weight(tmp_path / "w.mat", W, **kw)
    mat = scipy.io.loadmat(p)
    assert mat["num"].dtype == object and mat["num"].shape == (W.noutputs, W.ninputs)   # cell arrays
    assert mat["Ts"].shape == (1, 1)
    num = [[mat["num"][i, j].ravel() for j in range(W.ninputs)] for i in range(W.noutputs)]
    den = [[mat["den"][i, j].ravel() for j in range(W.ninputs)] for i in range(W.noutputs)]
    Ts = float(mat["Ts"][0, 0])
    assert Ts == expect["Ts"]
    W_tf = control.tf(num, den, Ts)
    W_ss = control.ss(mat["A"], mat["B"], mat["C"], mat["D"], Ts)
    om = np.logspace(-4, np.log10(0.7), 30)
    np.testing.assert_allclose(_resp(W_tf, om), _resp(W, om), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(_resp(W_ss, om), _resp(W, om), rtol=1e-9, atol=1e-12)
    # the metadata are plain MATLAB variables (text, cell arrays of text, matrices, JSON text)
    assert str(mat["weight_format"][0]) == "sysid.weight/1" and "format" not in mat
    assert str(mat["omega_unit"][0]) == "rad/s" and str(mat["structure"][0]) == expect["structure"]
    assert str(mat["form"][0]) == expect["form"] and str(mat["loop"][0]) == expect["loop"]
    assert [str(c[0]) for c in mat["channels"].ravel()] == expect["channels"]
    assert json.loads(str(mat["provenance"][0])) == json.loads(json.dumps(kw["provenance"]))
    if expect["loop"] == "scaled":
        np.testing.assert_array_equal(mat["L"], L_SC)
        np.testing.assert_array_equal(mat["R"], R_SC)
    else:
        assert mat["L"].size == 0 and mat["R"].size == 0
    assert mat["mag"].shape[0] == mat["omega"].shape[0]


def test_json_rebuilt_without_sysid(tmp_path):
    """The documented plain-python one-liners (json + control.tf) give the weight."""
    for make, ts in ((lambda: sysid.delay_weight(170), 0.0), (_disc, 4.0)):
        W = make()
        p = sysid.save_weight(tmp_path / "w.json", W, force=True)
        d = json.load(open(p))
        W1 = control.tf(d["tf"][0][0]["num"], d["tf"][0][0]["den"], d["Ts"])
        om = np.logspace(-4, -0.2, 20)
        np.testing.assert_allclose(_resp(W1, om), _resp(W, om), rtol=1e-12)
        assert W1.dt == ts
    Wd = _diag2()
    p = sysid.save_weight(tmp_path / "d.json", Wd)
    d = json.load(open(p))
    Wm = control.tf([[e["num"] for e in r] for r in d["tf"]], [[e["den"] for e in r] for r in d["tf"]], d["Ts"])
    np.testing.assert_allclose(_resp(Wm, om), _resp(Wd, om), rtol=1e-12, atol=1e-15)
    assert d["form"] == "diagonal" and d["Ts"] == 0.0 and d["dt"] == 0.0


def test_defaults_keep_old_calls_working(tmp_path):
    w3 = sysid.delay_weight(170)
    p = sysid.save_weight(tmp_path / "w.json", w3)
    doc = json.loads(p.read_text())
    assert doc["structure"] == "output-multiplicative" and doc["form"] == "scalar"
    assert doc["loop"] == "unspecified" and doc["channels"] is None and doc["provenance"] == {}
    assert doc["output_scale"] is None and doc["Ts"] == 0.0
    # a file written before the metadata existed still reads, with the unknown fields reported as such
    old = {k: doc[k] for k in ("format", "name", "dt", "n_outputs", "n_inputs", "inputs", "outputs", "zpk", "tf",
                               "ss", "magnitude")}
    (tmp_path / "old.json").write_text(json.dumps(old))
    back, info = sysid.load_weight(tmp_path / "old.json", info=True)
    assert info["structure"] is None and info["loop"] == "unspecified" and info["form"] == "scalar"
    assert info["Ts"] == 0.0 and info["channels"] is None
    np.testing.assert_allclose(_resp(back, W[:5]), _resp(w3, W[:5]), rtol=1e-12)


def test_metadata_argument_errors(tmp_path):
    w3 = sysid.delay_weight(170)
    with pytest.raises(ValueError, match="output_scale"):
        sysid.save_weight(tmp_path / "a.json", w3, loop="scaled")
    with pytest.raises(ValueError, match="loop"):
        sysid.save_weight(tmp_path / "a.json", w3, loop="physical", output_scale=np.eye(2), input_scale=np.eye(2))
    with pytest.raises(ValueError, match="structure"):
        sysid.save_weight(tmp_path / "a.json", w3, structure="multiplicative")
    with pytest.raises(ValueError, match="form='diagonal'"):
        sysid.save_weight(tmp_path / "a.json", control.tf([[[1.0], [0.1]], [[0.1], [1.0]]],
                                                          [[[1.0, 1.0]] * 2] * 2), form="diagonal")
    with pytest.raises(ValueError, match="2 channel names"):
        sysid.save_weight(tmp_path / "a.json", _diag2(), channels=["y1"])
    with pytest.raises(ValueError, match="output_scale is 3x3"):
        sysid.save_weight(tmp_path / "a.json", w3, channels=["y1", "y2"], output_scale=np.eye(3),
                          input_scale=np.eye(2))
    with pytest.raises(ValueError, match="provenance"):
        sysid.save_weight(tmp_path / "a.json", w3, provenance={"gamma_min": float("nan")})
    with pytest.raises(TypeError, match="provenance"):
        sysid.save_weight(tmp_path / "a.json", w3, provenance=["model.json"])
    with pytest.raises(ValueError, match="Nyquist"):
        sysid.save_weight(tmp_path / "a.json", _disc(), omega=[1e-3, 1.0])
    with pytest.raises(ValueError, match="dt=True"):
        sysid.save_weight(tmp_path / "a.json", control.tf([1.0, 0.1], [1.0, 0.5], True))
    assert not list(tmp_path.iterdir())                      # nothing written by a refused call


def test_newer_version_and_foreign_files(tmp_path):
    w3 = sysid.delay_weight(170)
    p = sysid.save_weight(tmp_path / "w.json", w3)
    doc = json.loads(p.read_text())
    doc["format"] = "sysid.weight/2"
    (tmp_path / "v2.json").write_text(json.dumps(doc))
    with pytest.raises(DataError) as exc:
        sysid.load_weight(tmp_path / "v2.json")
    msg = str(exc.value)
    assert "v2.json" in msg and "'sysid.weight/2'" in msg and "'sysid.weight/1'" in msg and "newer" in msg
    cases = {"model.json": ('{"format": "sysid.model/1", "A": []}', "sysid.model/1"),
             "foreign.json": ('{"weights": [1, 2, 3]}', "no format"),
             "list.json": ("[1, 2, 3]", "JSON list"),
             "broken.json": ('{"format": "sysid.weight/1", ', "not a JSON weight file"),
             "notf.json": ('{"format": "sysid.weight/1"}', "'tf' section")}
    for fname, (text, needle) in cases.items():
        (tmp_path / fname).write_text(text)
        with pytest.raises(DataError) as exc:
            sysid.load_weight(tmp_path / fname)
        assert fname in str(exc.value) and needle in str(exc.value), str(exc.value)
        assert "sysid.weight/1" in str(exc.value)
    # .mat: a newer version, and a MATLAB file that is not a weight
    m = sysid.save_weight(tmp_path / "w.mat", w3)
    mat = {k: v for k, v in scipy.io.loadmat(m).items() if not k.startswith("__")}
    mat["weight_format"] = "sysid.weight/2"
    scipy.io.savemat(tmp_path / "v2.mat", mat)
    with pytest.raises(DataError, match=r"v2\.mat.*'sysid\.weight/2'.*'sysid\.weight/1'"):
        sysid.load_weight(tmp_path / "v2.mat")
    scipy.io.savemat(tmp_path / "other.mat", {"num": np.array([[1.0]]), "den": np.array([[1.0, 1.0]])})
    with pytest.raises(DataError, match=r"other\.mat.*weight_format"):
        sysid.load_weight(tmp_path / "other.mat")
    (tmp_path / "garbage.mat").write_bytes(b"not a mat file at all")
    with pytest.raises(DataError, match=r"garbage\.mat"):
        sysid.load_weight(tmp_path / "garbage.mat")
    # .csv: a newer version, and a plain table
    c = sysid.save_weight(tmp_path / "w.csv", w3)
    (tmp_path / "v2.csv").write_text(c.read_text().replace("sysid.weight/1", "sysid.weight/2", 1))
    with pytest.raises(DataError, match=r"v2\.csv.*'sysid\.weight/2'"):
        load_weight_samples(tmp_path / "v2.csv")
    (tmp_path / "plain.csv").write_text("omega,|l|\n0.1,0.2\n")
    with pytest.raises(DataError, match=r"plain\.csv.*format"):
        load_weight_samples(tmp_path / "plain.csv")
    # a hand-edited file whose state space no longer matches its transfer function
    doc = json.loads(p.read_text())
    doc["ss"]["D"] = [[5.0]]
    (tmp_path / "edited.json").write_text(json.dumps(doc))
    with pytest.raises(DataError, match="different systems"):
        sysid.load_weight(tmp_path / "edited.json")
    # an omega unit the reader does not know is refused, not reinterpreted
    doc = json.loads(p.read_text())
    doc["omega_unit"] = "Hz"
    (tmp_path / "hz.json").write_text(json.dumps(doc))
    with pytest.raises(DataError, match="omega_unit"):
        sysid.load_weight(tmp_path / "hz.json")


@pytest.mark.parametrize("ext", ["json", "mat", "csv"])
def test_no_partial_file_and_no_silent_overwrite(tmp_path, monkeypatch, ext):
    w3 = sysid.delay_weight(170)
    target = tmp_path / f"w.{ext}"
    # a failure while the file is being written leaves neither the target nor a temporary file behind
    if ext == "mat":
        def broken_savemat(file_name, *args, **kwargs):
            with open(file_name, "wb") as fh:
                fh.write(b"MATLAB 5.0 MAT-file, half")
            raise OSError("disk full")
        monkeypatch.setattr(scipy.io, "savemat", broken_savemat)
    else:
        def broken_replace(src, dst):
            raise OSError("disk full")
        monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        sysid.save_weight(target, w3)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    # an existing file is refused without force, kept on a failed overwrite, replaced with force=True
    sysid.save_weight(target, w3)
    before = target.read_bytes()
    with pytest.raises(FileExistsError, match="force"):
        sysid.save_weight(target, w3 * 2)
    assert target.read_bytes() == before
    monkeypatch.setattr(os, "replace", lambda src, dst: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError):
        sysid.save_weight(target, w3 * 2, force=True)
    monkeypatch.undo()
    assert target.read_bytes() == before and sorted(tmp_path.iterdir()) == [target]
    sysid.save_weight(target, w3 * 2, force=True)
    assert target.read_bytes() != before


# ------------------------------------------------------------------------------------------ combination and filling
def test_combine_default_is_the_product_rule():
    l_m = np.array([0.0, 0.1, 0.3, 0.5, 1.2])
    l_th = np.array([0.05, 0.2, 1.0, 2.0, 2.0])
    hand = np.array([(1 + m) * (1 + t) - 1 for m, t in zip(l_m, l_th)])      # exact worst case
    np.testing.assert_allclose(sysid.combine_uncertainty(l_m, l_th), hand, rtol=1e-15)
    np.testing.assert_allclose(hand, l_m + l_th + l_m * l_th, rtol=1e-15)
    # the sum drops the cross term l_m l_theta, so it under-bounds where both parts are large
    assert np.all(sysid.combine_uncertainty(l_m, l_th, rule="sum") <= hand)
    three = sysid.combine_uncertainty(l_m, l_th, l_m)
    np.testing.assert_allclose(three, (1 + l_m) ** 2 * (1 + l_th) - 1, rtol=1e-14)


def test_fill_uninformed_matches_log_interpolation():
    om = np.logspace(-5, 0, 41)
    b = 0.2 + 0.5 / (1 + om / 1e-3)
    b[:6] = np.nan          # below the record's band
    b[17:21] = np.nan       # a gap inside
    b[-3:] = np.nan         # above
    ok = ~np.isnan(b)
    expected = np.interp(np.log(om), np.log(om[ok]), b[ok])
    filled = fill_uninformed(om, b)
    np.testing.assert_allclose(filled, expected, rtol=1e-14)
    np.testing.assert_array_equal(filled[ok], b[ok])               # informed samples untouched
    assert np.all(filled[:6] == b[6]) and np.all(filled[-3:] == b[-4])   # held beyond the informed band
    assert np.isnan(b[0])                                           # the caller's array is not modified
    # the same filling inside combine_uncertainty, only when asked for
    l_th = sysid.delay_bound(om, 170)
    np.testing.assert_allclose(sysid.combine_uncertainty(b, l_th, omega=om, fill="nearest"),
                               (1 + expected) * (1 + l_th) - 1, rtol=1e-14)
    with pytest.raises(ValueError, match="fill='nearest'"):
        sysid.combine_uncertainty(b, l_th)
    with pytest.raises(ValueError, match="needs omega"):
        sysid.combine_uncertainty(b, l_th, fill="nearest")
    with pytest.raises(ValueError, match="fill"):
        sysid.combine_uncertainty(b, l_th, omega=om, fill="zero")
    # an unsorted grid is filled by frequency, not by position
    perm = np.random.default_rng(0).permutation(om.size)
    np.testing.assert_allclose(fill_uninformed(om[perm], b[perm]), expected[perm], rtol=1e-14)
    # element by element for a matrix bound
    mb = np.stack([b, 2 * b], axis=1)
    np.testing.assert_allclose(fill_uninformed(om, mb), np.stack([expected, 2 * expected], axis=1), rtol=1e-14)


def test_fill_uninformed_all_nan_raises():
    om = np.logspace(-3, 0, 5)
    with pytest.raises(ValueError, match="NaN at every frequency"):
        fill_uninformed(om, np.full(5, np.nan))
    with pytest.raises(ValueError, match="NaN at every frequency"):
        sysid.combine_uncertainty(np.full(5, np.nan), np.ones(5), omega=om, fill="nearest")
    with pytest.raises(ValueError, match="one sample per frequency"):
        fill_uninformed(om, np.ones(4))


def test_provenance_paths_and_form_checked_on_read(tmp_path):
    from pathlib import Path

    p = sysid.save_weight(tmp_path / "w.json", sysid.delay_weight(170),
                          provenance={"model_file": Path("runs") / "model.json", "files": (Path("a.csv"),)})
    doc = json.loads(p.read_text())
    assert doc["provenance"] == {"model_file": str(Path("runs") / "model.json"), "files": ["a.csv"]}
    q = sysid.save_weight(tmp_path / "d.json", _diag2())
    doc = json.loads(q.read_text())
    doc["form"] = "scalar"
    (tmp_path / "bad_form.json").write_text(json.dumps(doc))
    with pytest.raises(DataError, match="form is 'scalar'"):
        sysid.load_weight(tmp_path / "bad_form.json")
