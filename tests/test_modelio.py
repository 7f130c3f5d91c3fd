"""Model files: save_model / load_model round trips, physical units, shift delays, bad files (issue 4)."""
from __future__ import annotations

import json

import control
import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

import sysid
from sysid import paper
from sysid._errors import DataError
from sysid._lti import as_statespace, freqresp, simulate

W_C = np.logspace(-5, -1, 25)  # rad/s, the band of the column plant


def _resp_close(a, b, omega, rtol=1e-9):
    ga, gb = freqresp(a, omega), freqresp(b, omega)
    scale = np.max(np.abs(ga))
    np.testing.assert_allclose(ga, gb, rtol=rtol, atol=rtol * scale)


def _discrete_plant():
    return control.sample_system(as_statespace(paper.plant()), 60.0, method="zoh")


# ---------------------------------------------------------------------------------------------- round trips
def test_roundtrip_continuous_tf_keeps_structure_names_units(tmp_path):
    G = paper.plant()
    path = sysid.save_model(tmp_path / "g.json", G, input_units=["-", "mol/s"], output_units=["mol/mol"] * 2,
                            meta={"source": "eq. 19"})
    doc = json.loads(path.read_text())
    assert doc["format"] == "sysid.model/1" and doc["dt"] == 0 and doc["kind"] == "tf"
    for key in ("A", "B", "C", "D", "inputs", "outputs", "input_units", "output_units", "history"):
        assert key in doc
    G2, info = sysid.load_model(path, info=True)
    assert isinstance(G2, control.TransferFunction)
    assert G2.dt == 0
    assert list(G2.input_labels) == ["reflux_ratio", "acetic_acid_feed"]
    assert list(G2.output_labels) == ["x_MeAc", "x_H2O"]
    assert info["input_units"] == ["-", "mol/s"] and info["meta"] == {"source": "eq. 19"}
    for i in range(2):
        for j in range(2):
            np.testing.assert_allclose(G2.num[i][j], G.num[i][j], rtol=1e-15)
            np.testing.assert_allclose(G2.den[i][j], G.den[i][j], rtol=1e-15)
    # the state-space part of the same file describes the same plant (eq. 19 poles, python-control's own tf)
    Gss = sysid.load_model(path, as_ss=True)
    assert isinstance(Gss, control.StateSpace)
    _resp_close(Gss, G, W_C, rtol=1e-8)


def test_roundtrip_discrete_ss_is_exact(tmp_path):
    Gd = _discrete_plant()
    sysid.save_model(tmp_path / "gd.json", Gd)
    G2 = sysid.load_model(tmp_path / "gd.json")
    assert isinstance(G2, control.StateSpace) and G2.dt == 60.0
    for m in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(G2, m), getattr(Gd, m))
    assert list(G2.input_labels) == list(Gd.input_labels)


def test_static_gain_with_zero_states_round_trips(tmp_path):
    K = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[1.5, -2.0]], 10.0,
                   inputs=["a", "b"], outputs=["c"])
    sysid.save_model(tmp_path / "k.json", K)
    K2 = sysid.load_model(tmp_path / "k.json")
    assert K2.nstates == 0 and K2.ninputs == 2 and K2.dt == 10.0
    np.testing.assert_array_equal(K2.D, [[1.5, -2.0]])


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 4), n_u=st.integers(1, 3), n_y=st.integers(1, 3), seed=st.integers(0, 10_000),
       discrete=st.booleans())
def test_property_scaling_is_undone_and_recoverable(tmp_path_factory, n, n_u, n_y, seed, discrete):
    """A model fitted on scaled data is stored as L^-1 Gs R^-1 and load_model(scaled=True) gives Gs back."""
    rng = np.random.default_rng(seed)
    Gs = control.rss(n, n_y, n_u) if not discrete else control.drss(n, n_y, n_u)
    if discrete:
        Gs = control.ss(Gs.A, Gs.B, Gs.C, Gs.D, 2.0)
    L = np.diag(rng.uniform(0.5, 40, n_y)) + (0.1 * rng.standard_normal((n_y, n_y)) if n_y > 1 else 0)
    R = np.diag(rng.uniform(0.01, 3, n_u))
    y0, u0 = rng.standard_normal(n_y), rng.standard_normal(n_u)
    history = [{"step": "remove_means", "kind": "constant", "y_offset": y0.tolist(), "u_offset": u0.tolist()},
               {"step": "scale", "output_scale": L.tolist(), "input_scale": R.tolist()}]
    path = tmp_path_factory.mktemp("prop") / "m.json"
    sysid.save_model(path, Gs, history=history)
    Gp, info = sysid.load_model(path, info=True)
    omega = np.array([1e-3, 0.05, 0.4]) / (2.0 if discrete else 1.0)
    # independent dense reference: G = L^-1 Gs R^-1 evaluated pointwise
    ref = np.linalg.inv(L)[None] @ freqresp(Gs, omega) @ np.linalg.inv(R)[None]
    np.testing.assert_allclose(freqresp(Gp, omega), ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    _resp_close(sysid.load_model(path, scaled=True), Gs, omega, rtol=1e-9)
    np.testing.assert_allclose(info["y_offset"], y0, rtol=1e-12)
    np.testing.assert_allclose(info["output_scale"], L)


def test_paper_scaling_convention_eq18(tmp_path):
    """Scaled plant Gs = L G R (method.md section 0) saved with its scaling history gives eq. (19) back."""
    G = paper.plant()
    L, R = paper.scaling()
    Gss = as_statespace(G)
    Gs = control.ss(Gss.A, Gss.B @ R, L @ Gss.C, L @ Gss.D @ R, 0, inputs=list(G.input_labels),
                    outputs=list(G.output_labels))
    hist = [{"step": "scale", "output_scale": np.asarray(L).tolist(), "input_scale": np.asarray(R).tolist()}]
    sysid.save_model(tmp_path / "s.json", Gs, history=hist)
    _resp_close(sysid.load_model(tmp_path / "s.json"), G, W_C, rtol=1e-9)


def test_tf_with_diagonal_scaling_keeps_tf_structure(tmp_path):
    G = paper.plant()
    L, R = paper.scaling()
    lr = np.outer(np.diag(L), np.diag(R))
    Gs = control.tf([[np.asarray(G.num[i][j]) * lr[i, j] for j in range(2)] for i in range(2)],
                    [[G.den[i][j] for j in range(2)] for i in range(2)], inputs=list(G.input_labels),
                    outputs=list(G.output_labels))
    hist = [{"step": "scale", "output_scale": np.asarray(L).tolist(), "input_scale": np.asarray(R).tolist()}]
    sysid.save_model(tmp_path / "t.json", Gs, history=hist)
    G2 = sysid.load_model(tmp_path / "t.json")
    assert isinstance(G2, control.TransferFunction)
    np.testing.assert_allclose(G2.num[0][1], G.num[0][1], rtol=1e-12)
    _resp_close(sysid.load_model(tmp_path / "t.json", scaled=True), Gs, W_C, rtol=1e-9)


# ---------------------------------------------------------------------------------------------- estimation results
def test_estimation_result_saved_in_physical_units(tmp_path):
    """Noise-free data of the discretised eq. (19) plant, preprocessed (means, eq. 18 scaling), fitted by GOBF with
    the true poles: the saved model is eq. (19) (ZOH) in physical units; scaled=True is the fitted model."""
    Gd = _discrete_plant()
    rng = np.random.default_rng(3)
    u = np.repeat(np.sign(rng.standard_normal((300, 2))), 5, axis=0) * [0.05, 0.005]
    y = simulate(Gd, u)
    data = sysid.IOData(y + [0.4, 0.2], u + [3.0, 0.04], 60.0, inputs=list(Gd.input_labels),
                        outputs=list(Gd.output_labels), input_units=["-", "mol/s"],
                        output_units=["mol/mol", "mol/mol"])
    # zero-mean steps so that remove_means leaves the plant at rest (exact offsets)
    hist_means = {"step": "remove_means", "kind": "constant", "y_offset": [0.4, 0.2], "u_offset": [3.0, 0.04]}
    dm = data.replace(y=data.y - [0.4, 0.2], u=data.u - [3.0, 0.04], step=hist_means)
    L, R = paper.scaling()
    ds = sysid.scale(dm, output_scale=L, input_scale=R)
    poles = [np.linalg.eigvals(control.ss(Gd[:, j]).A) for j in range(2)]
    res = sysid.estimate_obf(ds, poles=poles)
    path = sysid.save_model(tmp_path / "fit.json", res, meta={"fit_percent": res.fit_percent},
                            input_units=["-", "mol/s"])
    Gp, info = sysid.load_model(path, info=True)
    assert info["input_units"] == ["-", "mol/s"]
    # the units of scaled signals are not physical units: unknown unless the scale step records them
    assert info["output_units"] in (["mol/mol", "mol/mol"], ["", ""])
    assert [h["step"] for h in info["history"]][:3] == ["remove_means", "scale", "estimate_obf"]
    np.testing.assert_allclose(info["y_offset"], [0.4, 0.2])
    w = np.logspace(-4, np.log10(0.05), 30)
    _resp_close(Gp, Gd, w, rtol=1e-6)
    _resp_close(sysid.load_model(path, scaled=True), res.model, w, rtol=1e-9)


def test_result_and_history_keyword_conflict(tmp_path):
    class Result:  # the contract of an estimation result: .model, .history, units
        model = _discrete_plant()
        history = []
        input_units = ["-", "mol/s"]
        output_units = ["mol/mol", "mol/mol"]

    sysid.save_model(tmp_path / "r.json", Result())
    assert sysid.load_model(tmp_path / "r.json", info=True)[1]["input_units"] == ["-", "mol/s"]
    sysid.save_model(tmp_path / "r1.json", Result(), output_units=["%", "%"])
    assert sysid.load_model(tmp_path / "r1.json", info=True)[1]["output_units"] == ["%", "%"]
    with pytest.raises(TypeError, match="history is taken from the estimation result"):
        sysid.save_model(tmp_path / "r2.json", Result(), history=[])
    with pytest.raises(TypeError, match="unexpected keyword"):
        sysid.save_model(tmp_path / "r3.json", Result(), units=["x"])
    with pytest.raises(TypeError, match="StateSpace/TransferFunction"):
        sysid.save_model(tmp_path / "r4.json", np.eye(2))


# ---------------------------------------------------------------------------------------------- delays
def test_shift_delays_are_recorded_and_restored(tmp_path):
    """Delays removed by sysid.shift are stored as io_delay [s]; with_delay=True puts them back exactly."""
    rng = np.random.default_rng(0)
    G = control.ss(control.tf([[[0.5], [0.2, 0.1]]], [[[1, -0.8], [1, -0.5, 0.06]]], 10.0))
    G = control.ss(G.A, G.B, G.C, G.D, 10.0, inputs=["a", "b"], outputs=["y"])
    d_true = np.array([[3, 1]])
    u = rng.standard_normal((400, 2))
    ud = np.column_stack([np.r_[np.zeros(d_true[0, j]), u[:-d_true[0, j], j]] for j in range(2)])
    y = simulate(G, ud)
    data = sysid.IOData(y, u, 10.0, inputs=["a", "b"], outputs=["y"])
    shifted = sysid.shift(data, d_true)
    # the shift removed the delays (after the start-up transient of the trimmed record, poles 0.8 and 0.5)
    np.testing.assert_allclose(simulate(G, shifted.u)[100:], shifted.y[100:], atol=1e-8)
    sysid.save_model(tmp_path / "d.json", G, history=shifted.history)
    doc = json.loads((tmp_path / "d.json").read_text())
    assert doc["io_delay"] == [[30.0, 10.0]] and doc["io_delay_samples"] == [[3, 1]]
    assert sysid.load_model(tmp_path / "d.json").nstates == G.nstates  # delay-free by default
    Gdel = sysid.load_model(tmp_path / "d.json", with_delay=True)
    np.testing.assert_allclose(simulate(Gdel, u), y, atol=1e-12)


@pytest.mark.parametrize("delays", [[[2, 0], [2, 0]], [[0, 1], [3, 2]], [[1, 4], [0, 0]]])
def test_add_io_delay_against_per_channel_shift(delays):
    """Independent reference: superpose each channel's response to its own shifted input (scipy dlsim)."""
    Gd = _discrete_plant()
    rng = np.random.default_rng(1)
    u = rng.standard_normal((120, 2))
    out = simulate(sysid.add_io_delay(Gd, delays), u)
    ref = np.zeros((120, 2))
    d = np.asarray(delays)
    A, B, C, D = (np.asarray(m) for m in (Gd.A, Gd.B, Gd.C, Gd.D))
    for i in range(2):
        for j in range(2):
            uj = np.r_[np.zeros(d[i, j]), u[:120 - d[i, j], j]]
            _, yij, _ = scipy.signal.dlsim((A, B[:, [j]], C[[i]], D[[i]][:, [j]], 60.0), uj)
            ref[:, i] += yij[:, 0]
    np.testing.assert_allclose(out, ref, atol=1e-10 * np.abs(ref).max())


def test_with_delay_on_continuous_model_raises(tmp_path):
    sysid.save_model(tmp_path / "c.json", paper.plant(), io_delay=170.0)
    with pytest.raises(ValueError, match="sampled model"):
        sysid.load_model(tmp_path / "c.json", with_delay=True)
    assert json.loads((tmp_path / "c.json").read_text())["io_delay"] == [[170.0, 170.0], [170.0, 170.0]]
    with pytest.raises(ValueError, match="whole multiples of dt"):
        sysid.save_model(tmp_path / "x.json", _discrete_plant(), io_delay=[[30, 0], [0, 0]])


# ---------------------------------------------------------------------------------------------- bad files
def _good_doc(tmp_path):
    sysid.save_model(tmp_path / "good.json", _discrete_plant())
    return json.loads((tmp_path / "good.json").read_text())


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.update(format="sysid.model/2"), "unsupported model file version"),
    (lambda d: d.update(format="other/1"), "format must be"),
    (lambda d: d.pop("format"), "missing key 'format'"),
    (lambda d: d.pop("C"), r"missing key\(s\) \['C'\]"),
    (lambda d: d.pop("history"), "missing key"),
    (lambda d: d["A"][0].__setitem__(0, float("nan")), "A must be finite"),
    (lambda d: d["D"][1].__setitem__(0, float("inf")), "D must be finite"),
    (lambda d: d["B"].pop(), "B has shape"),
    (lambda d: d.update(inputs=["only_one"], input_units=[""]), "B has shape"),
    (lambda d: d.update(inputs=["only_one"]), "input_units/output_units must have"),
    (lambda d: d.update(output_units=["x"]), "output_units"),
    (lambda d: d.update(dt=-1), "dt must be"),
    (lambda d: d.update(dt="60"), "dt must be"),
    (lambda d: d.update(A="not a matrix"), "A must be a numeric matrix|A has shape"),
    (lambda d: d.update(inputs=[1, 2]), "list of strings"),
])
def test_bad_files_raise_clear_data_errors(tmp_path, mutate, message):
    doc = _good_doc(tmp_path)
    mutate(doc)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(DataError, match=message):
        sysid.load_model(bad)


def test_not_json_and_tf_disagreeing_with_ss(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("A,B\n1,2\n")
    with pytest.raises(DataError, match="not a JSON model file"):
        sysid.load_model(p)
    p.write_text("[1, 2]")
    with pytest.raises(DataError, match="JSON object"):
        sysid.load_model(p)
    sysid.save_model(tmp_path / "tf.json", paper.plant())
    doc = json.loads((tmp_path / "tf.json").read_text())
    doc["num"][0][0] = [2 * c for c in doc["num"][0][0]]
    p.write_text(json.dumps(doc))
    with pytest.raises(DataError, match="describe different systems"):
        sysid.load_model(p)
    with pytest.raises(FileNotFoundError):
        sysid.load_model(tmp_path / "missing.json")


def test_atomic_and_no_overwrite(tmp_path):
    p = tmp_path / "m.json"
    sysid.save_model(p, _discrete_plant())
    before = p.read_bytes()
    with pytest.raises(FileExistsError):
        sysid.save_model(p, paper.plant(), force=False)
    bad = control.ss([[np.nan]], [[1.0]], [[1.0]], [[0.0]], 1.0)
    with pytest.raises(ValueError, match="finite"):
        sysid.save_model(p, bad)
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["m.json"]  # no temporary files left behind
    with pytest.raises(TypeError, match="scaled must be True or False"):
        sysid.load_model(p, scaled="yes")


def test_physical_model_keeps_history_and_scaled_view(tmp_path):
    """A model already in physical units (e.g. reduced from a loaded file) is stored as is, with the history's
    scaling, so that load_model(scaled=True) still gives L G R."""
    G = paper.plant()
    L, R = paper.scaling()
    hist = [{"step": "scale", "output_scale": np.asarray(L).tolist(), "input_scale": np.asarray(R).tolist()}]
    sysid.save_model(tmp_path / "p.json", G, history=hist, physical=True)
    _resp_close(sysid.load_model(tmp_path / "p.json"), G, W_C, rtol=1e-12)
    Gs = sysid.load_model(tmp_path / "p.json", scaled=True)
    ref = np.asarray(L)[None] @ freqresp(G, W_C) @ np.asarray(R)[None]
    np.testing.assert_allclose(freqresp(Gs, W_C), ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    # save -> load -> save physical round trip keeps everything
    m, info = sysid.load_model(tmp_path / "p.json", info=True)
    sysid.save_model(tmp_path / "q.json", m, history=info["history"], physical=True)
    a = json.loads((tmp_path / "p.json").read_text())
    b = json.loads((tmp_path / "q.json").read_text())
    for key in ("A", "B", "C", "D", "num", "den", "scaling", "history", "io_delay"):
        assert a[key] == b[key]


# ---------------------------------------------------------------------------------------------- names, meta
def test_any_stored_name_loads(tmp_path):
    """python-control refuses '.' in system and signal names; a model file may hold any text there (free-text
    names, names taken from file names)."""
    p = sysid.save_model(tmp_path / "r.json", paper.plant(), name="reduced (eq. 19 form), physical units")
    assert json.loads(p.read_text())["name"] == "reduced (eq. 19 form), physical units"   # stored as given
    G, info = sysid.load_model(p, info=True)
    assert G.name == "reduced (eq_ 19 form), physical units"
    assert info["name"] == "reduced (eq. 19 form), physical units"
    doc = json.loads(p.read_text())
    doc.update(name="gas.json", inputs=["rate.in", "feed"], outputs=["co2.ppm", "x"])
    (tmp_path / "odd.json").write_text(json.dumps(doc))
    G2 = sysid.load_model(tmp_path / "odd.json", as_ss=True, with_delay=False)
    assert G2.name == "gas_json" and list(G2.output_labels) == ["co2_ppm", "x"]
    sysid.load_model(tmp_path / "odd.json")                              # the tf form too


def test_generic_python_control_names_are_not_stored(tmp_path):
    p = sysid.save_model(tmp_path / "g.json", control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))
    assert json.loads(p.read_text())["name"] == ""


def test_meta_is_a_json_object(tmp_path):
    meta = {"fit": np.array([81.5, np.nan]), "poles": np.array([0.9 + 0.1j]), "n": np.int64(3),
            "nested": {"ok": np.bool_(True), "inf": float("inf")}}
    p = sysid.save_model(tmp_path / "m.json", _discrete_plant(), meta=meta)
    doc = json.loads(p.read_text())
    assert doc["meta"] == {"fit": [81.5, None], "poles": {"real": [0.9], "imag": [0.1]}, "n": 3,
                           "nested": {"ok": True, "inf": None}}
    with pytest.raises(TypeError, match=r"meta\['bad'\] must be JSON data"):
        sysid.save_model(tmp_path / "x.json", _discrete_plant(), meta={"bad": object()})
    with pytest.raises(TypeError, match="meta must be a dict"):
        sysid.save_model(tmp_path / "x.json", _discrete_plant(), meta="text")
    # files written by other tools: a meta string is read back as a dict
    for stored, expected in (('{"a": 1}', {"a": 1}), ("{'a': 1}", {"text": "{'a': 1}"}), (None, {})):
        doc["meta"] = stored
        (tmp_path / "s.json").write_text(json.dumps(doc))
        assert sysid.load_model(tmp_path / "s.json", info=True)[1]["meta"] == expected


def test_scaling_given_explicitly_replaces_the_history(tmp_path):
    G = paper.plant()
    L, R = paper.scaling()
    sc = {"output_scale": np.asarray(L), "input_scale": np.asarray(R), "y_offset": [0.4, 0.2], "u_offset": [3, 0.04]}
    p = sysid.save_model(tmp_path / "s.json", G, physical=True, scaling=sc)
    _, info = sysid.load_model(p, info=True)
    np.testing.assert_allclose(info["y_offset"], [0.4, 0.2])
    np.testing.assert_allclose(info["input_scale"], R)
    with pytest.raises(ValueError, match="shape"):
        sysid.save_model(tmp_path / "x.json", G, scaling={"y_offset": [1.0]})
    with pytest.raises(ValueError, match="unknown keys"):
        sysid.save_model(tmp_path / "x.json", G, scaling={"offset": [1.0]})


# ---------------------------------------------------------------------------------------------- reduced models
def test_reduced_estimation_result_keeps_operating_point_history_and_dead_times(tmp_path):
    """An OBF model fitted on scaled deviations, with dead times built in, reduced and saved: the file maps physical
    units, keeps the offsets, the scaling and the history (with the reduction), and stores the dead times as
    io_delay; it round-trips."""
    dt = 10.0
    G = control.ss(control.tf([0.04], [1.0, 0.02]))
    Gd = sysid.add_io_delay(control.sample_system(G, dt), 3)          # 2 exp(-30 s) / (50 s + 1)
    rng = np.random.default_rng(4)
    u = np.repeat(rng.choice([-1.0, 1.0], size=(120, 1)), 5, axis=0) * 0.5
    y = simulate(Gd, u)
    data = sysid.IOData(y + 7.0, u + 2.0, dt, inputs=["q"], outputs=["T"], input_units=["l/s"], output_units=["K"])
    pre = sysid.scale(sysid.remove_means(data), output_scale=4.0, input_scale=0.5)
    res = sysid.estimate_obf(pre, poles=[[np.exp(-0.02 * dt)]], delays=[[3]])
    red = sysid.reduce_model(res, 1)
    assert red.io_delay.tolist() == [[30.0]]
    path = sysid.save_model(tmp_path / "red.json", red)
    doc = json.loads(path.read_text())
    assert isinstance(doc["meta"], dict) and doc["meta"]["reduction"]["io_delay"] == [[30.0]]
    assert doc["io_delay"] == [[30.0]] and doc["dt"] == 0 and doc["kind"] == "tf"
    assert [h["step"] for h in doc["history"]][-2:] == ["estimate_obf", "reduce_model"]
    model, info = sysid.load_model(path, info=True)
    np.testing.assert_allclose(info["y_offset"], [np.mean(y + 7.0)], rtol=1e-12)   # what remove_means took off
    np.testing.assert_allclose(info["u_offset"], [np.mean(u + 2.0)], rtol=1e-12)
    assert info["input_units"] == ["l/s"] and info["output_units"] == ["K"]
    # physical units: the plant, 2 / (50 s + 1) (the pole was given; the gain is estimated from a record that does
    # not start at rest after mean removal); scaled: the model that was reduced
    np.testing.assert_allclose(model.den[0][0], [1.0, 0.02], rtol=1e-6)
    np.testing.assert_allclose(model.num[0][0], [0.04], rtol=3e-3)
    _resp_close(sysid.load_model(path, scaled=True), red.model, np.logspace(-3, -0.5, 20), rtol=1e-9)
    # save -> load -> save keeps everything
    sysid.save_model(tmp_path / "again.json", model, history=info["history"], io_delay=info["io_delay"],
                     physical=True, meta=info["meta"], input_units=info["input_units"],
                     output_units=info["output_units"])
    again = json.loads((tmp_path / "again.json").read_text())
    for key in ("num", "den", "scaling", "history", "io_delay", "meta", "input_units"):
        assert again[key] == doc[key], key
