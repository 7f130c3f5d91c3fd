"""IOData: validation at birth, immutability, no aliasing of caller arrays, history, slicing and splitting."""
import pickle

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

import sysid
from sysid import IOData, DataError


def make(n=50, ny=2, nu=2, dt=2.0, **kw):
    rng = np.random.default_rng(0)
    return IOData(rng.standard_normal((n, ny)), rng.standard_normal((n, nu)), dt, **kw)


def test_construction_defaults_and_repr():
    d = make(inputs=["a", "b"], outputs=["p", "q"], input_units=["-", "mol/s"], output_units="mol/mol", name="t")
    assert d.n_samples == 50 and d.n_inputs == 2 and d.n_outputs == 2 and d.dt == 2.0
    assert d.input_units == ["-", "mol/s"] and d.output_units == ["mol/mol", "mol/mol"]
    assert np.allclose(d.time, 2.0 * np.arange(50))
    text = d.summary()
    assert "50 samples" in text and "dt = 2 s" in text and "mol/s" in text and "p" in text
    assert "IOData" in repr(d)
    assert make(ny=1, nu=1).outputs == ["y1"]


@pytest.mark.parametrize("kwargs, exc, words", [
    (dict(y=np.ones((5, 1)), u=np.ones((4, 1)), dt=1.0), ValueError, "same number of samples"),
    (dict(y=np.ones((5, 1)), u=np.ones((5, 1)), dt=0.0), ValueError, "dt"),
    (dict(y=np.ones((5, 1)), u=np.ones((5, 1)), dt=-1.0), ValueError, "dt"),
    (dict(y=np.ones((5, 1)), u=np.ones((5, 0)), dt=1.0), ValueError, "at least one channel"),
    (dict(y=np.ones((5, 0)), u=np.ones((5, 1)), dt=1.0), ValueError, "at least one channel"),
    (dict(y=[1.0, np.nan, 2.0], u=[1.0, 2.0, 3.0], dt=1.0), DataError, "finite"),
    (dict(y=[1.0, np.inf, 2.0], u=[1.0, 2.0, 3.0], dt=1.0), DataError, "finite"),
    (dict(y=np.ones(3), u=np.ones(3), dt=1.0, inputs=["x"], outputs=["x"]), ValueError, "unique"),
    (dict(y=np.ones(3), u=np.ones(3), dt=1.0, inputs=["a", "b"]), ValueError, "inputs"),
    (dict(y=np.ones((0, 1)), u=np.ones((0, 1)), dt=1.0), DataError, "at least one sample"),
    (dict(y=np.ones((2, 2, 2)), u=np.ones(2), dt=1.0), ValueError, "shape"),
])
def test_validation_at_birth(kwargs, exc, words):
    with pytest.raises(exc, match=words):
        IOData(**kwargs)


def test_immutable_and_no_aliasing():
    y = np.arange(10.0)
    u = np.arange(10.0) ** 2
    d = IOData(y, u, 1.0)
    y[0] = 99.0
    u[:] = 0
    assert d.y[0, 0] == 0.0 and d.u[3, 0] == 9.0
    with pytest.raises(ValueError):
        d.y[0, 0] = 5.0
    v = d.u
    with pytest.raises(ValueError):
        v.flags.writeable = True
    with pytest.raises(AttributeError):
        d.dt = 3.0
    h = d.history
    h.append({"step": "x"})
    assert d.history == []


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(4, 30), st.integers(1, 3)), elements=st.floats(-1e6, 1e6)),
       st.integers(1, 3), st.floats(1e-3, 1e3))
def test_operations_never_alias_caller_arrays(y, nu, dt):
    u = np.linspace(-1.0, 1.0, y.shape[0] * nu).reshape(y.shape[0], nu)
    y0, u0 = y.copy(), u.copy()
    d = IOData(y, u, dt)
    outs = [d[1:], d.select(outputs=[0]), d.split(0.5)[0], sysid.remove_means(d), sysid.scale(d, 2.0, 0.5),
            sysid.detrend(d, "linear"), d.replace(name="x")]
    for o in outs:
        assert not np.shares_memory(o.y, y) and not np.shares_memory(o.u, u)
    np.testing.assert_array_equal(y, y0)
    np.testing.assert_array_equal(u, u0)
    # history records every step, in order
    chain = sysid.scale(sysid.detrend(sysid.remove_means(d), "linear"), 2.0, 0.5)
    assert [h["step"] for h in chain.history] == ["remove_means", "detrend", "scale"]
    assert d.history == []


def test_slicing_select_split_segments():
    d = make(n=100, t0=10.0, inputs=["a", "b"], outputs=["p", "q"])
    s = d[10:20]
    assert s.n_samples == 10 and s.t0 == 10.0 + 10 * 2.0
    np.testing.assert_array_equal(s.y, d.y[10:20])
    ts = d.time_slice(30.0, 50.0)
    assert ts.time[0] == 30.0 and ts.time[-1] == 48.0
    sel = d.select(inputs=["b"], outputs=["q", "p"])
    assert sel.inputs == ["b"] and sel.outputs == ["q", "p"]
    np.testing.assert_array_equal(sel.y[:, 0], d.y[:, 1])
    est, val = d.split(0.7)
    assert est.n_samples == 70 and val.n_samples == 30 and val.t0 == 10.0 + 140.0
    with pytest.raises(ValueError, match="fraction"):
        d.split(1.0)
    with pytest.raises(ValueError, match="unknown channel"):
        d.select(inputs=["zz"])
    with pytest.raises(TypeError):
        d[3]
    g = IOData(np.ones((10, 1)), np.arange(10.0), 1.0, segments=[(0, 4, 0.0), (4, 10, 100.0)])
    parts = g.split_segments()
    assert [p.n_samples for p in parts] == [4, 6] and parts[1].t0 == 100.0
    assert g.time[4] == 100.0
    assert len(sysid.as_experiments(g)) == 2
    with pytest.raises(ValueError, match="segments"):
        IOData(np.ones(10), np.ones(10), 1.0, segments=[(0, 4, 0.0), (5, 10, 9.0)])


def test_dataframe_round_trip_and_pickle():
    d = make(inputs=["a", "b"], outputs=["p", "q"], input_units=["m", "s"], output_units=["K", "Pa"])
    df = d.to_dataframe()
    back = IOData.from_dataframe(df.reset_index(), inputs=["a", "b"], outputs=["p", "q"], time="time",
                                 units=df.attrs["units"])
    np.testing.assert_allclose(back.y, d.y)
    assert back.dt == d.dt and back.input_units == ["m", "s"]
    df2 = pd.DataFrame({"t": pd.date_range("2004-09-09 08:00", periods=5, freq="60s"), "u": np.arange(5.0),
                        "y": np.ones(5)})
    d2 = IOData.from_dataframe(df2, inputs="u", outputs="y", time="t")
    assert d2.dt == 60.0 and str(d2.start_time) == "2004-09-09 08:00:00"
    with pytest.raises(ValueError, match="both input and output"):
        IOData.from_dataframe(df2, inputs=["u"], outputs=["u"], dt=1.0)
    with pytest.raises(DataError, match="unknown column"):
        IOData.from_dataframe(df2, inputs=["nope"], outputs=["y"], dt=1.0)
    assert pickle.loads(pickle.dumps(d)) == d


def test_as_experiments_checks_channels_and_dt():
    a, b = make(), make(dt=3.0)
    with pytest.raises(ValueError, match="dt"):
        sysid.as_experiments([a, b])
    c = make(inputs=["x", "z"])
    with pytest.raises(ValueError, match="channels"):
        sysid.as_experiments([a, c])
    with pytest.raises(ValueError, match="at least one"):
        sysid.as_experiments([])
    assert len(sysid.as_experiments([a, make()])) == 2


def test_history_scaling_undoes_eq18():
    L, R = sysid.paper.scaling()
    d = make()
    s = sysid.scale(sysid.remove_means(d), output_scale=L, input_scale=R)
    L2, R2, yoff, uoff = sysid.history_scaling(s.history, 2, 2)
    np.testing.assert_allclose(L2, L)
    np.testing.assert_allclose(R2, R)
    np.testing.assert_allclose(s.y, (d.y - yoff) @ L2.T, atol=1e-12)
    np.testing.assert_allclose(s.u, np.linalg.solve(R2, (d.u - uoff).T).T, atol=1e-12)


def test_dataframe_round_trip_keeps_units_dt_and_time():
    d = sysid.datasets.load("gas-furnace")[10:60]
    e = sysid.IOData.from_dataframe(d.to_dataframe(), d.inputs, d.outputs)
    assert e.output_units == d.output_units and e.input_units == d.input_units
    assert e.dt == d.dt and np.allclose(e.time, d.time)
    np.testing.assert_array_equal(e.y, d.y)
    # an explicit unit overrides the stored one
    f = sysid.IOData.from_dataframe(d.to_dataframe(), d.inputs, d.outputs, units={"co2": "percent"})
    assert f.output_units == ["percent"]
