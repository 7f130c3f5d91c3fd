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
    for k, (umask, mode) in enumerate(((0o027, 0o640), (0o022, 0o644))):
        old = os.umask(umask)
        try:
            out = tmp_path / f"clean{k}.csv"
            assert main(["preprocess", str(log), *IO, "-o", str(out)]) == 0
        finally:
            os.umask(old)
        assert stat.S_IMODE(out.stat().st_mode) == mode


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


# 6. outputs as a transaction: every output checked before the work, all written or none

def _work_must_not_start(monkeypatch):
    """Make reading the log fail loudly: an output check that comes after the work shows up as this error."""
    import sysid._io

    def boom(*a, **k):
        raise AssertionError("the log was read before the outputs were checked")

    monkeypatch.setattr(sysid._io, "read_csv", boom)


@pytest.mark.parametrize("extra, option", [
    (["--plot", "{t}/fig.xyz"], "--plot"),
    (["--json", "{t}/nodir/fit.json"], "output directory"),
    (["--plot", "{t}/nodir/fig.png"], "output directory"),
])
def test_fit_checks_every_output_before_the_work(log, tmp_path, monkeypatch, capsys, extra, option):
    _work_must_not_start(monkeypatch)
    extra = [a.format(t=tmp_path) for a in extra]
    rc = main(["fit", str(log), *IO, "--order", "1", "-o", str(tmp_path / "m.json"), *extra])
    err = capsys.readouterr().err
    assert rc in (1, 2) and option in err and "read before" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.json").exists() and _no_temporaries(tmp_path)


def test_unsupported_figure_format_is_a_usage_error_naming_the_formats(log, tmp_path, capsys):
    rc = main(["fit", str(log), *IO, "--order", "1", "-o", str(tmp_path / "m.json"), "--plot",
               str(tmp_path / "fig.xyz")])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot write .xyz" in err and ".png" in err and ".pdf" in err
    assert not (tmp_path / "m.json").exists()


def test_preprocess_missing_history_directory_leaves_no_csv(log, tmp_path, monkeypatch, capsys):
    _work_must_not_start(monkeypatch)
    out = tmp_path / "clean.csv"
    rc = main(["preprocess", str(log), *IO, "-o", str(out), "--history", str(tmp_path / "nodir" / "h.json")])
    assert rc == 1 and "output directory" in capsys.readouterr().err
    assert not out.exists() and _no_temporaries(tmp_path)


def test_uncertainty_missing_mat_directory_leaves_no_weight(model, log, tmp_path, capsys):
    import sysid._modelio

    w = tmp_path / "w.json"
    rc = main(["uncertainty", str(model), str(log), "--dt", "1", "-o", str(w), "--mat",
               str(tmp_path / "nodir" / "w.mat")])
    assert rc == 1 and "output directory" in capsys.readouterr().err
    assert not w.exists() and _no_temporaries(tmp_path)
    # a --mat file that is not .mat is refused before the work too
    rc = main(["uncertainty", str(model), str(log), "--dt", "1", "-o", str(w), "--mat", str(tmp_path / "w.txt")])
    assert rc == 2 and "--mat" in capsys.readouterr().err and not w.exists()
    assert sysid._modelio is not None


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_failure_writing_the_second_of_three_outputs_leaves_none(log, tmp_path, monkeypatch, capsys, force):
    import matplotlib.figure

    m, js, fig = tmp_path / "m.json", tmp_path / "fit.json", tmp_path / "fig.png"
    if force:
        for p in (m, js, fig):
            p.write_text("old\n")

    def disk_full(self, *a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", disk_full)
    rc = main(["fit", str(log), *IO, "--order", "1", "--structure", "per_input", "--delays", "none",
               "--feedthrough", "no", "-o", str(m), "--json", str(js), "--plot", str(fig), *force])
    assert rc == 1 and "disk full" in capsys.readouterr().err
    if force:
        assert all(p.read_text() == "old\n" for p in (m, js, fig))
    else:
        assert not m.exists() and not js.exists() and not fig.exists()
    assert _no_temporaries(tmp_path)


def test_ctrl_c_during_the_work_leaves_no_output(log, tmp_path, monkeypatch, capsys):
    import sysid._io

    m, js = tmp_path / "m.json", tmp_path / "fit.json"
    real = sysid._io.read_csv

    def read_then_interrupt(*a, **k):
        assert any(p.name.startswith(".m.json" + _util.TEMP_MARKER) for p in tmp_path.iterdir())
        real(*a, **k)
        raise KeyboardInterrupt

    monkeypatch.setattr(sysid._io, "read_csv", read_then_interrupt)
    assert main(["fit", str(log), *IO, "--order", "1", "-o", str(m), "--json", str(js)]) == 130
    assert capsys.readouterr().err.strip() == "sysid: interrupted"
    assert not m.exists() and not js.exists() and _no_temporaries(tmp_path)


@pytest.mark.parametrize("hard_links", [True, False])
def test_output_set_undoes_the_renames_made_when_a_later_one_fails(tmp_path, monkeypatch, hard_links):
    from sysid.cli import _common

    if not hard_links:  # a file system without them: the old file is kept by a copy
        def no_link(*a, **k):
            raise OSError("hard links not supported")

        monkeypatch.setattr(_common.os, "link", no_link)

    a, b, c = tmp_path / "a.txt", tmp_path / "b.txt", tmp_path / "c.txt"
    a.write_text("old a\n")
    os.chmod(a, 0o640)
    real = os.replace
    calls = []

    def replace(src, dst):
        calls.append(dst)
        if str(dst) == str(c):
            raise OSError("rename failed")
        return real(src, dst)

    monkeypatch.setattr(_common.os, "replace", replace)
    with pytest.raises(OSError, match="rename failed"):
        with _common.OutputSet(force=True) as out:
            for p in (a, b, c):
                out.add(p, "-o")
                out.write_text(p, f"new {p.name}\n")
    assert a.read_text() == "old a\n" and stat.S_IMODE(a.stat().st_mode) == 0o640
    assert not b.exists() and not c.exists() and _no_temporaries(tmp_path)
    monkeypatch.setattr(_common.os, "replace", real)
    with _common.OutputSet(force=True) as out:
        for p in (a, b, c):
            out.add(p, "-o")
            out.write_text(p, f"new {p.name}\n")
    assert [p.read_text() for p in (a, b, c)] == ["new a.txt\n", "new b.txt\n", "new c.txt\n"]
    assert stat.S_IMODE(a.stat().st_mode) == 0o640 and _no_temporaries(tmp_path)


def test_output_set_refuses_an_existing_output_without_force_before_writing(tmp_path):
    from sysid.cli._common import OutputSet

    old = tmp_path / "b.json"
    old.write_text("keep")
    with pytest.raises(FileExistsError, match="pass --force"):
        with OutputSet(force=False) as out:
            out.add(tmp_path / "a.json", "-o")
            out.add(old, "--json")
    assert old.read_text() == "keep" and not (tmp_path / "a.json").exists() and _no_temporaries(tmp_path)


# 7. exit codes by class, every data error naming its file

def test_argparse_errors_are_one_line_with_a_help_hint(log, capsys):
    for argv, prog in ((["fit", str(log), "--inputs", "u", "--dt", "1", "-o", "m.json"], "sysid fit"),
                       (["--bogus"], "sysid"),
                       (["design", "qparam", "m.json", "--u-max", "x", "-o", "k.json"], "sysid design qparam")):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        err = capsys.readouterr().err
        assert exc.value.code == 2 and len(err.strip().splitlines()) == 1, err
        assert err.startswith(f"{prog}: error: ") and f"(see '{prog} --help')" in err and "usage:" not in err


def test_overflowing_log_cell_is_a_data_error_naming_the_log(log, tmp_path, capsys):
    rows = log.read_text().splitlines()
    rows[50] = "1,1e308"
    big = tmp_path / "big.csv"
    big.write_text("\n".join(rows) + "\n")
    out = tmp_path / "m.json"
    for extra in (["--order", "1"], ["--orders", "1-2"]):
        rc = main(["fit", str(big), *IO, *extra, "-o", str(out)])
        err = capsys.readouterr().err
        assert rc == 1 and str(big) in err and "'y'" in err and "sample 50" in err, err
        assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_delay_longer_than_the_record_is_a_usage_error(log, tmp_path, capsys):
    out = tmp_path / "m.json"
    for cmd in (["fit", str(log), *IO, "--order", "1", "--delays", "100000", "-o", str(out)],
                ["order", str(log), *IO, "--orders", "1-2", "--delays", "100000"],
                ["preprocess", str(log), *IO, "--shift", "100000", "-o", str(out)]):
        rc = main(cmd)
        err = capsys.readouterr().err
        assert rc == 2 and "longer than the record" in err and str(log) in err and "200 samples" in err, err
    assert not out.exists()


def test_singular_estimation_is_a_data_error_naming_the_log(log, tmp_path, monkeypatch, capsys):
    import numpy.linalg

    import sysid.estimation

    def singular(*a, **k):
        raise numpy.linalg.LinAlgError("singular matrix")

    monkeypatch.setattr(sysid.estimation, "estimate_obf", singular)
    rc = main(["fit", str(log), *IO, "--order", "1", "--delays", "150", "-o", str(tmp_path / "m.json")])
    err = capsys.readouterr().err
    assert rc == 1 and str(log) in err and "singular matrix" in err and "--delays 150" in err
    assert not (tmp_path / "m.json").exists()


def _nested_json(depth=100000):
    return "[" * depth + "]" * depth


@pytest.mark.parametrize("content", [_nested_json(), b"\xff\xfe{\"format\": 1}"])
def test_unreadable_model_and_weight_files_are_data_errors_naming_them(model, log, tmp_path, capsys, content):
    bad_model, bad_weight = tmp_path / "bad.json", tmp_path / "w.json"
    for p in (bad_model, bad_weight):
        p.write_bytes(content.encode() if isinstance(content, str) else content)
    cases = [(["validate", str(bad_model), str(log), *IO], bad_model),
             (["reduce", str(bad_model), "--orders", "1", "-o", str(tmp_path / "r.json")], bad_model),
             (["design", "qparam", str(model), "--weight", str(bad_weight), "-o", str(tmp_path / "k.json")],
              bad_weight)]
    for argv, named in cases:
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 1 and str(named) in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "k.json").exists()


def test_malformed_weight_entries_are_data_errors(model, tmp_path, capsys):
    import json

    import control

    import sysid

    w = tmp_path / "w.json"
    sysid.save_weight(w, control.tf([0.1, 0.01], [1.0, 1.0]))
    doc = json.loads(w.read_text())
    doc["zpk"] = [[{"zeros": ["a"], "poles": [], "gain": 1}]]
    doc["tf"] = [[{"num": [1, [2]], "den": [1, 1]}]]
    w.write_text(json.dumps(doc))
    rc = main(["design", "qparam", str(model), "--weight", str(w), "-o", str(tmp_path / "k.json")])
    err = capsys.readouterr().err
    assert rc == 1 and str(w) in err and not (tmp_path / "k.json").exists()
    # a weight file name that is not .json or .mat is a usage error, found before any work
    rc = main(["design", "qparam", str(model), "--weight", str(tmp_path / "w.txt"), "-o", str(tmp_path / "k.json")])
    assert rc == 2 and "--weight" in capsys.readouterr().err


# 8. text from files reaches the terminal escaped

def test_escape_sequences_in_names_are_shown_escaped(log, tmp_path, capsys):
    esc = tmp_path / "esc.csv"
    name = "u\x1b[31mred\x07"
    esc.write_text(log.read_text().replace("u,y", f"{name},y", 1))
    assert main(["info", str(esc)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out and "\\x1b[31m" in out
    rc = main(["fit", str(esc), "--inputs", "u", "--outputs", "y", "--dt", "1", "-o", str(tmp_path / "m.json")])
    err = capsys.readouterr().err
    assert rc != 0 and "\x1b" not in err and "\\x1b" in err
    assert main(["fit", str(esc), "--inputs", name, "--outputs", "y", "--dt", "1", "--order", "1",
                 "--structure", "per_input", "--delays", "none", "--feedthrough", "no",
                 "-o", str(tmp_path / "m.json")]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\\x1b[31m" in out


def test_printable_escapes_controls_and_keeps_text():
    from sysid.cli._common import printable

    assert printable("T [°C] µ") == "T [°C] µ"
    assert printable("a\x1b[2Jb\r\u202e") == "a\\x1b[2Jb\\r\\u202e"
    assert printable("line 1\nline 2\tx", multiline=True) == "line 1\nline 2\tx"
    assert printable("line 1\nline 2") == "line 1\\nline 2"


# 9. validate checks model files as load_model does

def test_validate_refuses_a_model_file_whose_forms_disagree(log, tmp_path, capsys):
    import json

    import control

    import sysid

    m = tmp_path / "tf.json"
    sysid.save_model(m, control.tf([0.2], [1.0, -0.8], 1.0, inputs=["u"], outputs=["y"]))
    doc = json.loads(m.read_text())
    assert doc["kind"] == "tf"
    doc["num"] = [[[0.5]]]          # num/den no longer the system of A, B, C, D
    m.write_text(json.dumps(doc))
    with pytest.raises(sysid.DataError, match="describe different systems"):
        sysid.load_model(m, as_ss=True)
    out = tmp_path / "rep.json"
    rc = main(["validate", str(m), str(log), *IO, "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and str(m) in err and "describe different systems" in err and not out.exists()


def test_gbn_refuses_names_a_spreadsheet_would_run_as_formulas(tmp_path, capsys):
    out = tmp_path / "g.csv"
    for names in ("=HYPERLINK(\"http://x\"),u2", "u1,@SUM(A1)", "u1,+1", "u\x1b[31m,u2"):
        rc = main(["gbn", "--inputs", "2", "--samples", "20", "--p-switch", "0.3", f"--names={names}", "-o", str(out)])
        err = capsys.readouterr().err
        assert rc == 2 and "--names" in err and "\x1b" not in err, err
    assert not out.exists()


def test_sigterm_inside_an_output_set_leaves_no_output(tmp_path, monkeypatch, capsys):
    import argparse

    from sysid.cli._common import OutputSet

    a, b = tmp_path / "a.json", tmp_path / "b.png"

    def run(args):
        with OutputSet(force=False) as out:
            out.add(a, "-o")
            out.add(b, "--plot", figure=True)
            out.write_text(a, "{}\n")
            os.kill(os.getpid(), signal.SIGTERM)
        return 0

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args",
                        lambda self, argv=None: argparse.Namespace(func=run, debug=False, command="fit"))
    assert main([]) == 143
    assert capsys.readouterr().err.strip() == "sysid: terminated"
    assert not a.exists() and not b.exists() and _no_temporaries(tmp_path)


def test_sigterm_to_a_running_command_leaves_no_output(tmp_path):
    import subprocess
    import sys
    import time

    out = tmp_path / "g.csv"
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.Popen([sys.executable, "-m", "sysid.cli", "gbn", "--samples", "3000000", "--p-switch", "0.3",
                             "--no-check", "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    try:
        deadline = time.monotonic() + 60
        while _no_temporaries(tmp_path) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)     # the output's temporary exists once the outputs are checked
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143 and err.strip() == "sysid: terminated"
    assert not out.exists() and _no_temporaries(tmp_path)
