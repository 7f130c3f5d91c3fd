"""The shipped column data set (issue 9): exactly what its generator makes, with the documented properties."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import control
import numpy as np
import pytest

import sysid
from sysid._lti import simulate

ROOT = Path(__file__).resolve().parents[1]
DATASETS = ROOT / "datasets"
INPUTS = ["reflux_ratio", "acetic_acid_feed"]
OUTPUTS = ["x_MeAc", "x_H2O"]


def _load_generator():
    name = "make_column_dataset"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / "make_column_dataset.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


gen = _load_generator()


def _read(kind):
    return sysid.read_csv(DATASETS / gen.FILES[kind], inputs=INPUTS, outputs=OUTPUTS, time="time")


def test_shipped_csvs_are_what_the_generator_makes(tmp_path):
    paths = gen.write_datasets(tmp_path)
    assert len(paths) == 2
    for path in paths:
        shipped = DATASETS / path.name
        assert shipped.read_bytes() == path.read_bytes(), f"{shipped} differs from a fresh run of the generator"


def test_files_are_small_and_headers_carry_units():
    for fname in gen.FILES.values():
        path = DATASETS / fname
        assert path.stat().st_size < 200_000
        header = path.read_text(encoding="utf-8").splitlines()[0]
        assert header == ("time,reflux_ratio [-],acetic_acid_feed [mol/s],x_MeAc [mol/mol],x_H2O [mol/mol],"
                          "heat_flow [kW]")


@pytest.mark.parametrize("kind, n", [("identification", 1200), ("validation", 720)])
def test_documented_properties(kind, n):
    data = _read(kind)
    assert data.n_samples == n and data.dt == 30.0
    assert data.input_units == ["-", "mol/s"] and data.output_units == ["mol/mol", "mol/mol"]
    assert len(data.segments) == 1
    assert str(data.start_time) == gen.START[kind].replace("T", " ")
    u = data.u
    # binary levels exactly at the operating point +- the eq. (18) amplitudes
    np.testing.assert_allclose(np.unique(u[:, 0]), [0.53, 0.63], atol=1e-12)
    np.testing.assert_allclose(np.unique(u[:, 1]), [0.032, 0.042], atol=1e-12)
    # Fig. 4 ranges
    y = data.y
    assert 0.5 < y[:, 0].min() and y[:, 0].max() < 0.8
    assert 0.0 < y[:, 1].min() and y[:, 1].max() < 0.15
    assert abs(np.mean(y[:, 0]) - 0.65) < 0.05 and abs(np.mean(y[:, 1]) - 0.05) < 0.03
    # GBN: mean run length near T98/3 (few switches on 6-10 h: loose bound), both inputs switch
    for j in range(2):
        n_sw = np.count_nonzero(np.diff(u[:, j]))
        expected = n * 30.0 / gen.MEAN_SWITCH_TIME
        assert 0.8 * expected - 1 <= n_sw <= 1.2 * expected + 1


def test_delay_varies_with_heat_flow_up_to_170s():
    _, hidden = gen.make_run("identification")
    theta = hidden["theta"]
    assert theta.max() == pytest.approx(170.0) and theta.min() >= 50.0
    assert np.std(theta) > 10.0
    q = np.array([3.0, gen.Q_NOM, 4.8])
    np.testing.assert_allclose(gen.delay_of_heat_flow(q), [170.0, 110.0, 50.0])


def test_wiener_gain_is_mild():
    s = gen.OUTPUT_SCALE
    eps = 1e-7
    for sign in (-1.0, 1.0):
        y = sign * s
        local = (gen.wiener(y + eps) - gen.wiener(y - eps)) / (2 * eps)
        np.testing.assert_allclose(local, 1 + sign * 2 * gen.WIENER_BETA, rtol=1e-6)


def _linear_only(monkeypatch, theta):
    monkeypatch.setattr(gen, "THETA_NOM", theta)
    monkeypatch.setattr(gen, "THETA_SLOPE", 0.0)
    monkeypatch.setattr(gen, "THETA_MIN", 0.0)
    monkeypatch.setattr(gen, "THETA_MAX", 1e3)
    monkeypatch.setattr(gen, "WIENER_BETA", np.zeros(2))
    monkeypatch.setattr(gen, "DRIFT_END", np.zeros(2))
    monkeypatch.setattr(gen, "HEAT_GAIN", np.zeros(2))


def _run_open_loop(u):
    plant = gen.Surrogate()
    q = np.full(plant.n_sub, gen.Q_NOM)
    y = np.empty_like(u)
    for k in range(u.shape[0]):
        y[k] = plant.output()
        plant.step(u[k], q)
    return y - gen.Y0


@pytest.mark.parametrize("theta", [0.0, 90.0, 45.0])
def test_simulator_matches_zoh_of_eq19(monkeypatch, theta):
    """Switched to its linear core, the stepper equals python-control's ZOH model of eq. (19), delayed by theta.

    theta = 45 s is 1.5 samples: compared against the ZOH model at 15 s with the input upsampled and shifted."""
    _linear_only(monkeypatch, theta)
    rng = np.random.default_rng(3)
    n = 300
    du = np.repeat(rng.choice([-1.0, 1.0], size=(n // 10, 2)), 10, axis=0) * gen.AMPLITUDE
    y = _run_open_loop(gen.U0 + du)
    h = 15.0
    up = int(gen.DT / h)
    ud = np.repeat(du, up, axis=0)
    shift = int(round(theta / h))
    ud = np.vstack([np.zeros((shift, 2)), ud])[: n * up]
    ref = simulate(control.sample_system(control.ss(sysid.paper.plant()), h, method="zoh"), ud)[::up]
    scale = np.abs(ref).max(axis=0)
    np.testing.assert_allclose(y / scale, ref / scale, atol=1e-8)


def test_closed_loop_paper_pi_is_stable_on_surrogate():
    res = gen.simulate_closed_loop(sysid.paper.pi_controller())
    assert res.stable
    assert res.u_s_peak_setpoint < 2.0
    assert np.all(np.isfinite(res.y))


def test_closed_loop_rejects_non_pi_controller():
    K = control.tf([[[1.0], [1.0]], [[1.0], [1.0]]], [[[1.0, 1.0], [1.0, 1.0]], [[1.0, 1.0], [1.0, 1.0]]])
    with pytest.raises(ValueError, match="PI form"):
        gen.simulate_closed_loop(K)
