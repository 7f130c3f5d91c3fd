"""Reading logs on a real parser: quoted fields across lines, wide and long files, files that are not logs.

Each test reproduces a defect of the line-by-line reader: quoted fields split at their line breaks, a duplicate
check quadratic in the number of columns, FIFOs and devices read (or waited on) forever, decode errors without a
place, complex arrays silently made real, and header cells a spreadsheet runs as formulas.
"""
import os
import threading
import time

import numpy as np
import pandas as pd
import pytest

import sysid
import sysid._io as sio
from sysid import DataError


def write(tmp_path, text, name="log.csv"):
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    return p


# ------------------------------------------------------------------------------------------ quoted fields
def test_quoted_fields_with_line_breaks_and_delimiters(tmp_path):
    p = write(tmp_path, 't,u,y,note\n0,1,2,"valve stuck\nreset by operator"\n1,1.5,3,ok\n2,2,4,"a, b"\n'
                        '3,2.5,"5",""\n')
    d = sysid.read_csv(p, inputs="u", outputs="y", time="t")
    assert d.u[:, 0].tolist() == [1.0, 1.5, 2.0, 2.5] and d.y[:, 0].tolist() == [2.0, 3.0, 4.0, 5.0]
    info = sysid.inspect_csv(p)
    assert info.n_rows == 4 and [c["column"] for c in info.columns] == ["t", "u", "y", "note"]
    assert info.delimiter == ","


def test_error_after_multiline_fields_names_the_physical_line(tmp_path):
    # each record spans two lines; the bad cell is on line 2 + 2 * 60 = 122
    rows = "".join(f'{k},1,{k},"first\nsecond"\n' for k in range(60))
    p = write(tmp_path, "t,u,y,note\n" + rows + "60,1,zz,ok\n")
    with pytest.raises(DataError, match=r"line 122, column 'y': expected a number, got 'zz'"):
        sysid.read_csv(p, inputs="u", outputs="y", time="t")


def test_unclosed_quote_names_its_line(tmp_path):
    p = write(tmp_path, 't,u,y\n0,1,2\n1,"1,3\n2,1,4\n')
    with pytest.raises(DataError, match=r"log\.csv: line 3: a quoted field is never closed"):
        sysid.read_csv(p, inputs="u", outputs="y", time="t")


# ------------------------------------------------------------------------------------------ wide and long files
def test_forty_thousand_columns_read_quickly(tmp_path):
    n = 40_000
    header = ",".join(["time"] + [f"s{k}" for k in range(1, n)])
    rows = "\n".join(",".join([str(r)] + [f"{(r + k) % 7}" for k in range(1, n)]) for r in range(3))
    p = write(tmp_path, header + "\n" + rows + "\n")
    t = time.perf_counter()
    d = sysid.read_csv(p, inputs=["s1"], outputs=["s39999"], time="time")
    elapsed = time.perf_counter() - t
    assert d.u[:, 0].tolist() == [1.0, 2.0, 3.0] and d.y[:, 0].tolist() == [(r + 39999) % 7 for r in range(3)]
    assert elapsed < 5.0  # the quadratic duplicate check took 14 s here; the reader takes well under 1 s


def raised_within(seconds, fn):
    """The exception *fn* raises, run in a thread given *seconds* (a reader that hangs fails the test, not the run)."""
    result = {}

    def run():
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - the test inspects what came
            result["error"] = exc

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(seconds)
    assert not worker.is_alive(), f"still reading after {seconds} s"
    return result.get("error")


def test_ten_mebibyte_single_line_answers_at_once(tmp_path):
    numbers = write(tmp_path, b"1," * (5 << 20), "numbers.csv")
    err = raised_within(30, lambda: sysid.inspect_csv(numbers))
    assert isinstance(err, DataError) and "numbers.csv: line 1: 5242881 fields; logs of more than" in str(err)
    text = write(tmp_path, b"a" * (10 << 20), "text.csv")
    err = raised_within(30, lambda: sysid.read_csv(text, inputs="u", outputs="y", dt=1))
    assert isinstance(err, DataError) and "header but no data rows" in str(err)


def test_chunked_parse_gives_the_same_data(tmp_path, monkeypatch):
    """Chunk boundaries (forced every 7 rows) change nothing: gaps, missing samples, decimal commas, a column
    empty in the first lines that holds data further down, a row wider than the first lines."""
    rng = np.random.default_rng(3)
    t = np.concatenate([np.arange(40) * 10.0, 400 + np.arange(30) * 10.0 + 10, 2000 + np.arange(40) * 10.0])
    lines = ["time [s];;flow [m3/h];temp [degC]"]
    for k, tk in enumerate(t):
        u, y = rng.standard_normal(2)
        extra = "7" if k == 80 else ""
        lines.append(f"{tk:g};{extra};{u:.5f};{'' if k in (5, 61) else f'{y:.5f}'}".replace(".", ","))
    p = write(tmp_path, "\r\n".join(lines) + "\r\n")
    kw = dict(inputs=["flow"], outputs=["temp"], time="time", nan_policy="interpolate", max_gap=100)
    whole = sysid.read_csv(p, **kw)
    info = sysid.inspect_csv(p)
    monkeypatch.setattr(sio, "_CHUNK_ROWS", 7)
    chunked = sysid.read_csv(p, **kw)
    assert chunked == whole
    assert len(whole.segments) == 2 and whole.history[0]["missing_samples"] == 1
    assert whole.history[0]["interpolated_values"] == 4  # the missing sample (both channels) and two cells
    np.testing.assert_array_equal(whole.u[:3, 0], [float(s.split(";")[2].replace(",", ".")) for s in lines[1:4]])
    assert [c["column"] for c in info.columns] == ["time", "c2", "flow", "temp"]
    again = sysid.inspect_csv(p).columns  # the same, but for the rounding of sums taken chunk by chunk
    assert [{**c, "mean": 0} for c in again] == [{**c, "mean": 0} for c in info.columns]
    assert [c["mean"] for c in again] == pytest.approx([c["mean"] for c in info.columns], rel=1e-12, nan_ok=True)


def test_row_wider_than_the_first_lines_adds_a_column(tmp_path):
    rows = "".join(f"{k},{k % 3},{2 * k}\n" for k in range(100))
    p = write(tmp_path, "t,u,y\n" + rows + "100,1,2,7\n101,1,2\n")
    info = sysid.inspect_csv(p)
    assert [c["column"] for c in info.columns] == ["t", "u", "y", "c4"] and info.columns[3]["missing"] == 101


# ------------------------------------------------------------------------------------------ what is not a log
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    err = raised_within(10, lambda: sysid.read_csv(fifo, inputs="u", outputs="y", dt=1))
    assert isinstance(err, DataError) and "pipe.csv: is a FIFO (named pipe)" in str(err)
    err = raised_within(10, lambda: sysid.inspect_csv(fifo))
    assert isinstance(err, DataError) and "is a FIFO" in str(err)


@pytest.mark.parametrize("which", ["directory", "device"])
def test_directories_and_devices_are_refused_before_reading(tmp_path, which):
    path = tmp_path if which == "directory" else "/dev/zero"
    if which == "device" and not os.path.exists(path):
        pytest.skip("no /dev/zero")
    words = "is a directory" if which == "directory" else "is a device"
    with pytest.raises(DataError, match=words):
        sysid.read_csv(path, inputs="u", outputs="y", dt=1)
    with pytest.raises(DataError, match=words):
        sysid.inspect_csv(path)


def test_decode_error_names_file_line_and_character(tmp_path):
    # UTF-8 from the start ("°C"), then a Latin-1 byte past the first MiB
    rows = "".join(f"{k},1,2\n" for k in range(200_000))
    p = write(tmp_path, ("t,u [°C],y\n" + rows).encode() + b"200000,1\xb0,2\n200001,1,2\n")
    with pytest.raises(DataError, match=r"log\.csv: line 200002, character 9: byte 0xb0 is not UTF-8"):
        sysid.read_csv(p, inputs="u", outputs="y", time="t")


def test_latin1_logs_still_read(tmp_path):
    """A log in Latin-1 throughout, or ASCII with a Latin-1 byte far down, is read as Latin-1 (as before)."""
    rows = "".join(f"{k},1,2,a\n" for k in range(200_000))
    p = write(tmp_path, ("t,u,y,note\n" + rows + "200000,1,2,°\n").encode("latin-1"))
    q = write(tmp_path, ("t,u [°C],y,note\n" + rows).encode("latin-1"), "latin.csv")
    assert sysid.read_csv(p, inputs="u", outputs="y", time="t").n_samples == 200_001
    assert sysid.read_csv(q, inputs="u", outputs="y", time="t").input_units == ["°C"]


# ------------------------------------------------------------------------------------------ containers and output
@pytest.mark.parametrize("arg", ["y", "u"])
def test_iodata_refuses_complex_arrays(arg):
    real = np.ones((5, 1))
    cplx = real * (1 + 0.5j)
    kw = {"y": cplx, "u": real} if arg == "y" else {"y": real, "u": cplx}
    with pytest.raises(TypeError, match=rf"^{arg} must be real, got complex values"):
        sysid.IOData(kw["y"], kw["u"], 1.0)
    with pytest.raises(TypeError, match=r"^y must be real"):
        sysid.IOData(real, real, 1.0).replace(y=cplx)


def test_from_dataframe_refuses_complex_columns():
    df = pd.DataFrame({"u": np.ones(4), "y": np.ones(4) * (1 + 2j)})
    with pytest.raises(TypeError, match=r"columns \['y'\] must be real"):
        sysid.IOData.from_dataframe(df, "u", "y", dt=1.0)


@pytest.mark.parametrize("name", ["=HYPERLINK(\"http://x\",\"y\")", "+1", "-flow", "@SUM(A1)"])
def test_write_csv_refuses_names_a_spreadsheet_runs(tmp_path, name):
    d = sysid.IOData(np.ones((3, 1)), np.zeros((3, 1)), 1.0, inputs=[name], outputs=["y"])
    out = tmp_path / "out.csv"
    with pytest.raises(ValueError, match=r"begin with one of = \+ - @.*formula"):
        sysid.write_csv(out, d)
    assert not out.exists()
    ok = d.replace(inputs=["u"])
    assert sysid.read_csv(sysid.write_csv(out, ok), inputs="u", outputs="y", time="time").inputs == ["u"]
