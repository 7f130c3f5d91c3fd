"""Batch identification and Monte Carlo studies on Dask (sysid.batch, ``sysid batch fit``).

The cluster tests start a real ``distributed.LocalCluster`` with worker processes (shared by the module).
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import control
import numpy as np
import pandas as pd
import pytest

import sysid
from sysid.batch import ConfigError, SchedulerUnreachable, fit_many, load_config, model_digest, monte_carlo

pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]
CONFIG = {"inputs": ["u1", "u2"], "outputs": ["y1", "y2"], "time": "time", "orders": "1-2"}
# the columns that depend on where and when a log ran, not on what it computed
VOLATILE = ["t_read", "t_fit", "t_uncertainty", "t_total", "worker", "resumed"]


def _log(path, seed, n=800, flat=False):
    Gd = control.sample_system(control.ss(sysid.paper.plant()), 60.0, method="zoh")
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([-1.0, 1.0], size=(-(-n // 5), 2)), 5, axis=0)[:n]
    y = sysid._lti.simulate(Gd, u)
    y = y + rng.standard_normal(y.shape) * 0.1 * y.std(axis=0)
    if flat:
        u[:, 1] = 0.5
    sysid.write_csv(path, sysid.IOData(y=y, u=u, dt=60.0, inputs=["u1", "u2"], outputs=["y1", "y2"]))
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    good = [_log(d / f"plant{k}.csv", k) for k in range(3)]
    corrupt = d / "corrupt.csv"
    corrupt.write_text("time,u1,u2,y1,y2\n0,1,1,0.1,0.2\n60,1,x,0.1\n", encoding="utf-8")
    flat = _log(d / "unexcited.csv", 7, flat=True)
    return {"good": good, "corrupt": corrupt, "flat": flat}


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address="127.0.0.1:0") as cluster, \
            distributed.Client(cluster, set_as_default=False) as c:
        yield c


def _serial_api(path):
    """The same log through the serial API: what every ok row must reproduce bit for bit."""
    data = sysid.remove_means(sysid.read_csv(path, inputs=["u1", "u2"], outputs=["y1", "y2"], time="time"))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sel = sysid.select_order(data, [1, 2])
    return sel


def test_cluster_batch_two_bad_logs_give_two_error_rows(logs, client, tmp_path):
    sources = [logs["good"][0], logs["corrupt"], logs["good"][1], logs["flat"]]
    df = fit_many(sources, CONFIG, client=client, out=tmp_path / "res")
    assert list(df["log"]) == ["plant0", "corrupt", "plant1", "unexcited"]
    assert list(df["status"]) == ["ok", "error", "ok", "error"]
    assert df.loc[1, "reason"].startswith("reading: ") and "corrupt.csv" in df.loc[1, "reason"]
    assert df.loc[3, "reason"].startswith("estimation: ") and "not excited" in df.loc[3, "reason"]
    assert all("\n" not in r for r in df["reason"])
    workers = set(df["worker"])
    assert all(w.split(":")[-1] != str(os.getpid()) for w in workers)      # ran in worker processes
    for k in (0, 2):
        sel = _serial_api(sources[k])
        row = df.loc[k]
        assert row["model_hash"] == model_digest(sel.result.model)         # identical model, bit for bit
        assert row["order"] == sel.best_order and row["structure"] == sel.structure
        np.testing.assert_array_equal([row["fit_y1"], row["fit_y2"]], sel.result.fit_percent)
        m = sysid.load_model(row["model_path"])
        assert m.noutputs == 2 and m.ninputs == 2
    summary = pd.read_csv(tmp_path / "res" / "summary.csv")
    assert list(summary["status"]) == list(df["status"])
    # an error row leaves no model behind
    entry = Path(tmp_path / "res") / f"corrupt-{df.loc[1, 'key'][:12]}"
    assert sorted(p.name for p in entry.iterdir()) == ["result.json"]


def test_serial_client_gives_the_cluster_table(logs, client, tmp_path):
    sources = logs["good"][:2]
    a = fit_many(sources, CONFIG, client=client)
    b = fit_many(sources, CONFIG, client="serial")
    pd.testing.assert_frame_equal(a.drop(columns=VOLATILE), b.drop(columns=VOLATILE))
    assert a["model_path"].isna().all()                                    # no out: nothing written


def test_uncertainty_table_in_rows_and_weight_files(logs, tmp_path):
    cfg = dict(CONFIG, order=2, uncertainty={"delay_max": 120.0, "frequencies": [1e-4, 1e-2], "max_samples": 150})
    df = fit_many([logs["good"][0]], cfg, client="serial", out=tmp_path)
    row = df.iloc[0]
    assert row["status"] == "ok", row["reason"]
    assert 0 < row["gamma_min"] < 1
    w, info = sysid.load_weight(row["weight_path"], info=True)
    assert info["provenance"]["key"] == row["key"]
    mag = np.abs(sysid.weight_response(w, np.array([1e-4, 1e-2]))).ravel()
    np.testing.assert_allclose([row["l_delta@0.0001"], row["l_delta@0.01"]], mag, rtol=1e-12)


def test_resume_skips_finished_logs(logs, tmp_path):
    out = tmp_path / "res"
    first = fit_many(logs["good"][:2], CONFIG, client="serial", out=out)
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("result.json")}
    again = fit_many(logs["good"][:2] + [logs["corrupt"]], CONFIG, client="serial", out=out, resume=True)
    assert list(again["resumed"]) == [True, True, False]
    assert {p: p.stat().st_mtime_ns for p in out.rglob("result.json") if p in stamps} == stamps
    pd.testing.assert_frame_equal(first.drop(columns=VOLATILE), again.iloc[:2].drop(columns=VOLATILE))
    # another configuration is another key: nothing is taken over
    other = fit_many(logs["good"][:1], dict(CONFIG, orders="1-1"), client="serial", out=out, resume=True)
    assert not other["resumed"].any()


def _cli(*args, **kw):
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "sysid.cli", *args], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=300, **kw)


def _toml(path, text):
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.slow
def test_cli_killed_batch_resumes_to_the_same_table(tmp_path):
    d = tmp_path / "logs"
    d.mkdir()
    logs = [str(_log(d / f"p{k}.csv", 20 + k, n=1500)) for k in range(6)]
    cfg = _toml(tmp_path / "c.toml", 'inputs = ["u1", "u2"]\noutputs = ["y1", "y2"]\ntime = "time"\norders = "1-2"\n')
    out = tmp_path / "res"
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "sysid.cli", "batch", "fit", *logs, "--config", str(cfg),
                             "--out", str(out), "--workers", "1", "--no-progress"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and len(list(out.glob("*/result.json"))) < 2 and proc.poll() is None:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    done = {p: p.stat().st_mtime_ns for p in out.glob("*/result.json")}
    assert 2 <= len(done) < 6, "the batch was not stopped half-way"
    assert not (out / "summary.csv").exists()
    r = _cli("batch", "fit", *logs, "--config", str(cfg), "--out", str(out), "--scheduler", "serial", "--resume")
    assert r.returncode == 0, r.stderr
    resumed = pd.read_csv(out / "summary.csv")
    assert resumed["resumed"].sum() == len(done)
    assert {p: p.stat().st_mtime_ns for p in done} == done                 # finished logs were not fitted again
    fresh = fit_many(logs, load_config(cfg), client="serial", out=tmp_path / "fresh")
    cols = ["log", "status", "structure", "order", "n_states", "fit_y1", "fit_y2", "key", "model_hash"]
    pd.testing.assert_frame_equal(resumed[cols], fresh[cols], check_dtype=False)


def test_cli_batch_fit_with_bad_logs_exits_1_with_table(logs, tmp_path):
    cfg = _toml(tmp_path / "c.toml", 'inputs = ["u1", "u2"]\noutputs = ["y1", "y2"]\ntime = "time"\norders = "1-1"\n')
    r = _cli("batch", "fit", str(logs["good"][0]), str(logs["corrupt"]), "--config", str(cfg), "--out",
             str(tmp_path / "res"), "--scheduler", "serial")
    assert r.returncode == 1
    assert "1 of 2 logs fitted, 1 failed" in r.stdout
    assert (tmp_path / "res" / "summary.csv").is_file()
    again = _cli("batch", "fit", str(logs["good"][0]), "--config", str(cfg), "--out", str(tmp_path / "res"),
                 "--scheduler", "serial")
    assert again.returncode == 1 and "--resume" in again.stderr              # results of an earlier run kept


def test_unreachable_scheduler_fails_within_timeout_and_writes_nothing(logs, tmp_path):
    out = tmp_path / "res"
    t0 = time.monotonic()
    with pytest.raises(SchedulerUnreachable, match="did not answer within 1 s"):
        fit_many(logs["good"][:1], CONFIG, client="tcp://127.0.0.1:9", out=out, timeout=1.0)
    assert time.monotonic() - t0 < 30
    assert not out.exists()
    r = _cli("batch", "fit", str(logs["good"][0]), "--config", str(_toml(tmp_path / "c.toml", _MIN)), "--out",
             str(out), "--scheduler", "tcp://127.0.0.1:9", "--timeout", "1")
    assert r.returncode == 1 and "tcp://127.0.0.1:9" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


_MIN = 'inputs = ["u1", "u2"]\noutputs = ["y1", "y2"]\ntime = "time"\n'


def test_unknown_config_key_is_named_with_the_keys_that_exist(tmp_path, logs):
    with pytest.raises(ConfigError, match=r"unknown key 'ordrs'; the keys are .*orders"):
        load_config(dict(CONFIG, ordrs="1-3"))
    with pytest.raises(ConfigError, match=r"unknown \[uncertainty\] key 'delay'; the keys are .*delay_max"):
        load_config(dict(CONFIG, uncertainty={"delay": 3}))
    bad = _toml(tmp_path / "bad.toml", _MIN + 'criterion = "best"\n')
    r = _cli("batch", "fit", str(logs["good"][0]), "--config", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 1 and "criterion" in r.stderr and "holdout" in r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("config, match", [
    ({"outputs": ["y1"], "time": "time"}, "'inputs' is required"),
    ({"inputs": ["u1"], "outputs": ["y1"]}, "exactly one of 'time'"),
    ({"inputs": ["u1"], "outputs": ["y1"], "dt": -1}, "'dt' must be a finite number > 0"),
    (dict(CONFIG, orders="3-x"), "'orders' must be"),
    (dict(CONFIG, order=0), "'order' must be 'auto'"),
    (dict(CONFIG, preprocessing={"highpass": {"zero": 1e-3, "pole": 1e-4}}), "pole must be above the zero"),
    (dict(CONFIG, uncertainty={"method": "magic"}), "uncertainty.method"),
    (dict(CONFIG, criterion="validation"), "validation log"),
])
def test_config_errors_name_the_key(config, match):
    with pytest.raises(ConfigError, match=match):
        load_config(config)


def test_output_folder_that_is_a_file_fails_before_any_work(logs, tmp_path):
    f = tmp_path / "results"
    f.write_text("not a folder")
    with pytest.raises(NotADirectoryError, match="not a folder"):
        fit_many(logs["good"][:1], CONFIG, client="tcp://127.0.0.1:9", out=f)   # before connecting
    r = _cli("batch", "fit", str(logs["good"][0]), "--config", str(_toml(tmp_path / "c.toml", _MIN)), "--out", str(f))
    assert r.returncode == 1 and "not a folder" in r.stderr
    assert f.read_text() == "not a folder"


def test_fit_many_takes_iodata_and_checks_sources(logs):
    data = sysid.read_csv(logs["good"][0], inputs=["u1", "u2"], outputs=["y1", "y2"], time="time")
    df = fit_many([data], dict(CONFIG, orders="1-1"), client="serial")
    assert df.loc[0, "status"] == "ok"
    with pytest.raises(FileNotFoundError, match=r"sources\[1\]"):
        fit_many([logs["good"][0], "/no/such.csv"], CONFIG, client="serial")
    with pytest.raises(ValueError, match="at least one log"):
        fit_many([], CONFIG, client="serial")


# ------------------------------------------------------------------------------------------------ Monte Carlo

def _simulate(rng):
    return rng.standard_normal(64)


def _estimate(x):
    if x[0] > 2.5:
        raise ValueError("an outlier first sample")
    return {"mean": float(x.mean()), "var": float(x.var(ddof=1))}


def test_monte_carlo_same_runs_serial_and_on_the_cluster(client):
    a = monte_carlo(_simulate, _estimate, 40, client="serial", seed=11)
    b = monte_carlo(_simulate, _estimate, 40, client=client, seed=11, chunk=3)
    assert a.status == b.status and a.errors == b.errors
    assert [r for r in a.results] == [r for r in b.results]
    # run k is the k-th child of SeedSequence(seed).spawn: independent of workers and chunks
    child = np.random.SeedSequence(11).spawn(40)[17]
    assert a.results[17]["mean"] == float(np.random.default_rng(child).standard_normal(64).mean()) or \
        a.status[17] == "error"
    df = a.to_dataframe()
    assert list(df.columns[:4]) == ["run", "status", "reason", "seconds"] and "mean" in df
    assert a.n_ok == int((df["status"] == "ok").sum())


def test_monte_carlo_failed_runs_are_rows_not_crashes():
    r = monte_carlo(_simulate, _estimate, 300, client="serial", seed=1)
    bad = [k for k, s in enumerate(r.status) if s == "error"]
    assert bad, "with 300 runs some first samples exceed 2.5 (P = 0.6 %)"
    assert all(r.results[k] is None and "outlier" in r.errors[k] for k in bad)
    assert "failed" in r.summary()
    # the study's statistics are what independent draws give: the variance estimates average to 1
    assert abs(np.mean([v["var"] for v in r.values]) - 1.0) < 0.05


def test_monte_carlo_checks_its_arguments():
    with pytest.raises(ValueError, match="n_runs"):
        monte_carlo(_simulate, _estimate, 0, client="serial")
    with pytest.raises(TypeError, match="callables"):
        monte_carlo(_simulate, 3, 5, client="serial")
    with pytest.raises(ValueError, match="workers"):
        monte_carlo(_simulate, _estimate, 5, client="serial", workers=2)


def test_the_guide_lists_every_configuration_key():
    from sysid.batch import CONFIG_KEYS, PREPROCESSING_KEYS, UNCERTAINTY_KEYS

    text = (ROOT / "docs" / "batch.md").read_text(encoding="utf-8")
    for keys in (CONFIG_KEYS, PREPROCESSING_KEYS, UNCERTAINTY_KEYS):
        for k in keys:
            if k not in ("preprocessing", "uncertainty"):
                assert f"| `{k}` |" in text, k
