"""The CLI's promises about files: inputs are never outputs, file modes, special files, temporaries, Ctrl-C."""
import hashlib
import os
import signal
import stat

import numpy as np
import pytest

from sysid import _util
from sysid.cli import main


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def log(tmp_path):
    """A small first-order SISO log, u -> y, dt = 1 s."""
    rng = np.random.default_rng(0)
    u = np.repeat(rng.choice([-1.0, 1.0], 40), 5)
    y = np.zeros_like(u)
    for k in range(1, len(u)):
        y[k] = 0.8 * y[k - 1] + 0.2 * u[k - 1]
    path = tmp_path / "s.csv"
    path.write_text("u,y\n" + "".join(f"{a:.6f},{b:.6f}\n" for a, b in zip(u, y)))
    return path


IO = ["--inputs", "u", "--outputs", "y", "--dt", "1"]


def _no_temporaries(directory):
    return not [p.name for p in directory.iterdir() if _util.TEMP_MARKER in p.name]


@pytest.fixture
def model(log, tmp_path):
    path = tmp_path / "m.json"
    assert main(["fit", str(log), *IO, "--order", "1", "--structure", "per_input", "--delays", "none",
                 "--feedthrough", "no", "-o", str(path)]) == 0
    return path


# 1. inputs are never outputs

@pytest.mark.parametrize("force", [[], ["--force"]])
def test_preprocess_refuses_its_input_as_output(log, force, capsys):
    before = _digest(log)
    rc = main(["preprocess", str(log), *IO, "-o", str(log), *force])
    err = capsys.readouterr().err
    assert rc != 0 and "is also an input" in err and str(log) in err and len(err.strip().splitlines()) == 1
    assert _digest(log) == before


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_fit_refuses_its_input_as_output_by_another_spelling(log, force, capsys, monkeypatch):
    monkeypatch.chdir(log.parent)
    before = _digest(log)
    (log.parent / "sub").mkdir()
    rc = main(["fit", "s.csv", *IO, "--order", "1", "-o", "./sub/../s.csv", *force])
    assert rc != 0 and "is also an input" in capsys.readouterr().err
    assert _digest(log) == before
    # the --json report is an output too
    assert main(["fit", "s.csv", *IO, "--order", "1", "-o", "m.json", "--json", str(log), *force]) != 0
    assert _digest(log) == before and not (log.parent / "m.json").exists()


def test_fit_refuses_a_hard_link_to_its_input(log, capsys):
    link = log.parent / "link.csv"
    os.link(log, link)
    before = _digest(log)
    assert main(["fit", str(log), *IO, "--order", "1", "-o", str(link), "--force"]) != 0
    assert "is also an input" in capsys.readouterr().err
    assert _digest(log) == before


@pytest.mark.parametrize("target", ["model", "log"])
def test_validate_refuses_its_inputs_as_output(model, log, target, capsys):
    path = model if target == "model" else log
    before = _digest(path)
    assert main(["validate", str(model), str(log), *IO, "-o", str(path), "--force"]) != 0
    err = capsys.readouterr().err
    assert "is also an input" in err and str(path) in err
    assert _digest(path) == before


def test_reduce_refuses_its_model_as_output(model, capsys):
    before = _digest(model)
    assert main(["reduce", str(model), "--orders", "1", "-o", str(model), "--force"]) != 0
    assert "is also an input" in capsys.readouterr().err
    assert _digest(model) == before


# 2. file modes

def test_new_output_gets_the_umask_mode(log, tmp_path):
    old = os.umask(0o027)
    try:
        out = tmp_path / "clean.csv"
        assert main(["preprocess", str(log), *IO, "-o", str(out)]) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o640
    old = os.umask(0o022)
    try:
        out2 = tmp_path / "clean2.csv"
        assert main(["preprocess", str(log), *IO, "-o", str(out2)]) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out2.stat().st_mode) == 0o644


def test_force_keeps_the_mode_of_the_existing_file(log, tmp_path):
    out = tmp_path / "clean.csv"
    out.write_text("old\n")
    os.chmod(out, 0o644)
    old = os.umask(0o077)
    try:
        assert main(["preprocess", str(log), *IO, "-o", str(out), "--force"]) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o644 and out.read_text() != "old\n"


# 3. special files

@pytest.mark.parametrize("force", [[], ["--force"]])
def test_fifo_output_is_refused(log, tmp_path, force, capsys):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    assert main(["preprocess", str(log), *IO, "-o", str(fifo), *force]) != 0
    err = capsys.readouterr().err
    assert "not a regular file" in err and str(fifo) in err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and _no_temporaries(tmp_path)


def test_directory_output_is_refused_even_with_force(log, tmp_path, capsys):
    d = tmp_path / "out.csv"
    d.mkdir()
    assert main(["preprocess", str(log), *IO, "-o", str(d), "--force"]) != 0
    assert "not a regular file" in capsys.readouterr().err and d.is_dir()


def test_input_that_is_not_a_regular_file_is_refused(tmp_path, capsys):
    fifo = tmp_path / "in.csv"
    os.mkfifo(fifo)  # reading it would block: refused before it is opened
    assert main(["preprocess", str(fifo), *IO, "-o", str(tmp_path / "o.csv")]) == 1
    assert "is not a regular file" in capsys.readouterr().err
    assert main(["info", str(tmp_path)]) == 1
    assert "is a directory" in capsys.readouterr().err
    assert not (tmp_path / "o.csv").exists()


def test_atomic_path_refuses_a_fifo_even_with_force(tmp_path):
    fifo = tmp_path / "p"
    os.mkfifo(fifo)
    with pytest.raises(FileExistsError, match="not a regular file"):
        _util.atomic_write(fifo, "x", force=True)


# 4. temporaries

def test_missing_output_directory_is_refused_before_the_work(log, tmp_path, capsys, monkeypatch):
    import sysid._io

    def boom(*a, **k):  # the log must not even be read
        raise AssertionError("read before the output check")

    monkeypatch.setattr(sysid._io, "read_csv", boom)
    out = tmp_path / "missing" / "clean.csv"
    assert main(["preprocess", str(log), *IO, "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "output directory" in err and "does not exist" in err and "read before" not in err


def test_temporary_name_and_removal_on_error(tmp_path):
    target = tmp_path / "out.txt"
    seen = []
    with pytest.raises(RuntimeError):
        with _util.atomic_path(target) as tmp:
            seen.append(tmp.name)
            tmp.write_text("partial")
            raise RuntimeError("writer failed")
    assert seen[0].startswith(f".out.txt.sysid-tmp-{os.getpid()}")
    assert not target.exists() and _no_temporaries(tmp_path)


def test_no_temporary_left_after_a_failing_cli_write(log, tmp_path, monkeypatch, capsys):
    import pandas as pd

    def broken(self, *a, **k):
        raise OSError("disk full")

    out = tmp_path / "u.csv"
    monkeypatch.setattr(pd.DataFrame, "to_csv", broken)
    assert main(["gbn", "--inputs", "1", "--samples", "50", "--dt", "1", "--p-switch", "0.3", "-o", str(out)]) == 1
    assert "disk full" in capsys.readouterr().err
    assert not out.exists() and _no_temporaries(tmp_path)


def test_temporary_removed_on_sigterm(tmp_path, monkeypatch, capsys):
    target = tmp_path / "out.txt"

    def run(args):
        with _util.atomic_path(target) as tmp:
            tmp.write_text("partial")
            os.kill(os.getpid(), signal.SIGTERM)
        return 0

    import argparse

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args",
                        lambda self, argv=None: argparse.Namespace(func=run, debug=False, command="info"))
    before = signal.getsignal(signal.SIGTERM)
    assert main([]) == 143
    assert capsys.readouterr().err.strip() == "sysid: terminated"
    assert not target.exists() and _no_temporaries(tmp_path)
    assert signal.getsignal(signal.SIGTERM) is before


# 5. Ctrl-C

def test_ctrl_c_prints_one_line_and_exits_130(log, tmp_path, monkeypatch, capsys):
    import sysid._io

    real = sysid._io.write_csv
    out = tmp_path / "clean.csv"

    def interrupted(path, *a, **k):
        with _util.atomic_path(path, force=True) as tmp:
            tmp.write_text("partial")
            raise KeyboardInterrupt
        return real(path, *a, **k)

    monkeypatch.setattr(sysid._io, "write_csv", interrupted)
    assert main(["preprocess", str(log), *IO, "-o", str(out)]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "sysid: interrupted"
    assert not out.exists() and _no_temporaries(tmp_path)


def test_two_outputs_naming_the_same_file_are_refused(tmp_path, capsys):
    import sysid

    d = sysid.IOData(y=np.zeros((50, 1)), u=np.ones((50, 1)), dt=1.0)
    src = tmp_path / "s.csv"
    sysid.write_csv(src, d)
    out = tmp_path / "x.csv"
    rc = main(["preprocess", str(src), "--time", "time", "--inputs", "u1", "--outputs", "y1", "-o", str(out),
               "--history", str(tmp_path / "." / "x.csv")])
    assert rc != 0 and not out.exists()
    assert "two outputs of this command name the same file" in capsys.readouterr().err


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path):
    from sysid._util import TEMP_MARKER, atomic_write

    dead = _dead_pid()
    target = tmp_path / "w.json"
    stale = tmp_path / f".w.json{TEMP_MARKER}{dead}.json"
    live = tmp_path / f".w.json{TEMP_MARKER}{os.getppid()}.json"           # a live process: left alone
    stale.write_text("partial")
    live.write_text("in progress")
    atomic_write(target, "{}\n", force=False)
    assert target.read_text() == "{}\n"
    assert not stale.exists() and live.exists()


def _dead_pid() -> int:
    import subprocess

    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid
