"""Reading plant logs (CSV and whitespace-separated text) into :class:`~sysid.IOData`, and writing them back.

Plant logs are messy; :func:`read_csv` loads them correctly or says exactly why not (file, row, column, what was
expected).  What it copes with:

* delimiters sniffed among comma, semicolon, tab and runs of whitespace (decimal commas with ``;``), a UTF-8 BOM,
  CRLF line ends, trailing empty columns (a delimiter at the end of every row), header names with stray spaces,
  units in the header as ``name [unit]``, files without a header (columns are then named ``c1, c2, ...``),
  exponents like ``1e+000``;
* a time column in seconds or as timestamps (ISO, day-first ``dd/mm/yyyy``, and the ``DD-HH:MM`` day-hour index
  of some historians, with the month wrap-around unwrapped); ``dt`` is the median step; jitter within
  ``jitter_tol`` (a fraction of ``dt``) is accepted and reported; missing samples and irregular steps are errors
  unless the user asks for ``nan_policy=`` or ``resample=``; time gaps longer than ``max_gap`` split the log into
  segments;
* missing cells (empty, ``NaN``) follow ``nan_policy``: ``"raise"`` (default), ``"interpolate"`` (linear in time,
  inside a segment; rows missing at the ends are trimmed) or ``"split"`` (segments between the incomplete rows).

Everything found and done is recorded in the first ``history`` entry (``step = "read_csv"``).  Input files are only
read, never modified; :func:`write_csv` writes atomically.
"""
from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np
import pandas as pd

from ._data import IOData
from ._errors import DataError
from ._util import atomic_path, check_choice, check_positive

__all__ = ["read_csv", "write_csv", "inspect_csv", "LogInfo"]

_UNIT_RE = re.compile(r"^(.*?)\s*\[([^\[\]]*)\]\s*$")
_DAYHOUR_RE = re.compile(r"^\s*(\d{1,2})-(\d{1,2}):(\d{2})\s*$")
_DMY_RE = re.compile(r"^\s*(\d{1,2})[/.-](\d{1,2})[/.-](\d{2,4})")
_NA_TOKENS = {"", "nan", "NaN", "NAN", "NA", "N/A", "n/a", "null", "NULL", "#N/A", "-"}


# ---------------------------------------------------------------------------------------------- low-level table
def _read_text(path: Path) -> str:
    if not path.exists():
        raise DataError(f"{path}: file not found")
    if path.is_dir():
        raise DataError(f"{path}: is a directory, expected a CSV or text file")
    raw = path.read_bytes()
    if b"\x00" in raw[:4096]:
        raise DataError(f"{path}: looks like a binary file, expected CSV or text")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _sniff(lines: list[str]) -> str:
    """Return the delimiter: ',', ';', '\\t' or 'ws' (runs of whitespace)."""
    sample = lines[:50]
    for cand in (";", ",", "\t"):
        counts = [ln.count(cand) for ln in sample]
        if min(counts) > 0 and len(set(counts)) <= 2:
            if cand == "\t":
                # tab-separated with padding spaces behaves like whitespace-separated
                fields = [f.strip() for f in sample[0].split("\t")]
                if all(" " not in f for f in fields):
                    return "\t"
                return "ws"
            return cand
    return "ws"


def _split(line: str, delim: str) -> list[str]:
    if delim == "ws":
        return line.split()
    return next(csv.reader([line], delimiter=delim))


def _is_number(text: str, decimal: str) -> bool:
    t = text.strip()
    if decimal == ",":
        t = t.replace(",", ".")
    try:
        float(t)
        return True
    except ValueError:
        return False


class _Table:
    """The parsed text of a log: column names, units, the string cells and the file line of each row."""

    def __init__(self, path, delimiter=None, header="infer"):
        self.path = Path(path)
        text = _read_text(self.path)
        all_lines = text.splitlines()
        numbered = [(k + 1, ln) for k, ln in enumerate(all_lines) if ln.strip()]
        if not numbered:
            raise DataError(f"{self.path}: the file is empty")
        lines = [ln for _, ln in numbered]
        if delimiter is None:
            delim = _sniff(lines)
        elif delimiter in ("ws", "whitespace", " ", r"\s+"):
            delim = "ws"
        else:
            if not isinstance(delimiter, str) or len(delimiter) != 1:
                raise ValueError(f"delimiter must be a single character or 'whitespace', got {delimiter!r}")
            delim = delimiter
        self.delimiter = {"ws": "whitespace"}.get(delim, delim)
        rows = [_split(ln, delim) for ln in lines]
        # a delimiter at the end of every row makes an empty trailing column: drop columns empty everywhere
        width = max(len(r) for r in rows)
        rows = [r + [""] * (width - len(r)) for r in rows]
        keep = [j for j in range(width) if any(r[j].strip() for r in rows)]
        rows = [[r[j].strip() for j in keep] for r in rows]
        self.decimal = "."
        if delim == ";":
            body = [c for r in rows[1:50] for c in r if c]
            if body and any(re.fullmatch(r"[-+]?\d+,\d*([eE][-+]?\d+)?", c) for c in body) and \
                    not any(re.fullmatch(r"[-+]?\d+\.\d*([eE][-+]?\d+)?", c) for c in body):
                self.decimal = ","
        if header == "infer":
            first = rows[0]
            has_header = not all(_is_number(c, self.decimal) for c in first if c)
        elif header is None or header is False:
            has_header = False
        elif header is True or header == 0:
            has_header = True
        else:
            raise ValueError(f"header must be 'infer', True or None, got {header!r}")
        if has_header:
            names, units = [], []
            for k, c in enumerate(rows[0]):
                m = _UNIT_RE.match(c)
                nm, un = (m.group(1).strip(), m.group(2).strip()) if m else (c.strip(), "")
                names.append(nm or f"c{k + 1}")
                units.append(un)
            body_rows, body_lines = rows[1:], [n for n, _ in numbered[1:]]
        else:
            names = [f"c{k + 1}" for k in range(len(rows[0]))]
            units = [""] * len(names)
            body_rows, body_lines = rows, [n for n, _ in numbered]
        if not body_rows:
            raise DataError(f"{self.path}: the file holds a header but no data rows")
        dup = sorted({n for n in names if names.count(n) > 1})
        self.duplicates = dup
        self.names, self.units = names, units
        self.has_header = has_header
        self.cells = body_rows
        self.lines = np.asarray(body_lines)

    def column(self, name: str) -> list[str]:
        j = self.index(name)
        return [r[j] for r in self.cells]

    def index(self, name) -> int:
        if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
            if not 0 <= int(name) < len(self.names):
                raise DataError(f"{self.path}: column index {name} out of range; the file has {len(self.names)} "
                                f"columns {self.names!r}")
            return int(name)
        key = str(name).strip()
        m = _UNIT_RE.match(key)
        if m and key not in self.names:
            key = m.group(1).strip()
        if key in self.duplicates:
            raise DataError(f"{self.path}: column name {key!r} appears more than once in the header")
        if key not in self.names:
            raise DataError(f"{self.path}: unknown column {name!r}; the file has columns {self.names!r}")
        return self.names.index(key)

    def numeric(self, name) -> np.ndarray:
        """Column as floats; NaN for missing cells; DataError naming row and column for a non-numeric cell."""
        j = self.index(name)
        out = np.empty(len(self.cells))
        for k, r in enumerate(self.cells):
            c = r[j]
            if c in _NA_TOKENS:
                out[k] = np.nan
                continue
            t = c.replace(",", ".") if self.decimal == "," else c
            try:
                out[k] = float(t)
            except ValueError:
                raise DataError(f"{self.path}: line {self.lines[k]}, column {self.names[j]!r}: expected a number, "
                                f"got {c!r}") from None
        if np.isinf(out).any():
            k = int(np.argmax(np.isinf(out)))
            raise DataError(f"{self.path}: line {self.lines[k]}, column {self.names[j]!r}: infinite value "
                            f"{self.cells[k][j]!r}")
        return out


# ---------------------------------------------------------------------------------------------- time handling
def _parse_time(table: _Table, name, dayfirst) -> tuple[np.ndarray, pd.Timestamp | None, str]:
    """Seconds from the first sample, the absolute start (for timestamps) and the format detected."""
    cells = table.column(name)
    j = table.index(name)
    if all(_is_number(c, table.decimal) for c in cells if c):
        t = table.numeric(name)
        if np.isnan(t).any():
            k = int(np.argmax(np.isnan(t)))
            raise DataError(f"{table.path}: line {table.lines[k]}, time column {table.names[j]!r} is empty")
        return t - t[0], None, "seconds"
    for k, c in enumerate(cells):
        if not c:
            raise DataError(f"{table.path}: line {table.lines[k]}, time column {table.names[j]!r} is empty")
    if all(_DAYHOUR_RE.match(c) for c in cells):
        parts = np.array([[int(g) for g in _DAYHOUR_RE.match(c).groups()] for c in cells], dtype=float)
        day = parts[:, 0]
        # day-of-month only: a drop in the day number is a new month; unwrap with the previous day count
        month_len = np.zeros_like(day)
        offset = 0.0
        for k in range(1, len(day)):
            if day[k] < day[k - 1]:
                offset += day[k - 1]
            month_len[k] = offset
        t = (day + month_len) * 86400 + parts[:, 1] * 3600 + parts[:, 2] * 60
        return t - t[0], None, "DD-HH:MM"
    if dayfirst is None:
        firsts, seconds = [], []
        for c in cells[:5000]:
            m = _DMY_RE.match(c)
            if m:
                firsts.append(int(m.group(1)))
                seconds.append(int(m.group(2)))
        if firsts:
            if max(firsts) > 12 and max(seconds) <= 12:
                dayfirst = True
            elif max(seconds) > 12 and max(firsts) <= 12:
                dayfirst = False
            else:
                raise DataError(f"{table.path}: time column {table.names[j]!r}: day/month order of "
                                f"{cells[0]!r} is ambiguous; pass dayfirst=True or dayfirst=False")
        else:
            dayfirst = False
    try:
        ts = pd.to_datetime(pd.Series(cells), dayfirst=bool(dayfirst), format="mixed")
    except (ValueError, TypeError) as exc:
        bad = None
        for k, c in enumerate(cells):
            try:
                pd.to_datetime(c, dayfirst=bool(dayfirst))
            except (ValueError, TypeError):
                bad = k
                break
        where = f"line {table.lines[bad]}: {cells[bad]!r}" if bad is not None else str(exc)
        raise DataError(f"{table.path}: time column {table.names[j]!r}: cannot read timestamp at {where}") from None
    if getattr(ts.dt, "tz", None) is not None:
        ts = ts.dt.tz_convert("UTC").dt.tz_localize(None)
    start = ts.iloc[0]
    t = (ts - start).dt.total_seconds().to_numpy(dtype=float)
    return t, start, "timestamps (day-first)" if dayfirst else "timestamps"


def _grid(t: np.ndarray, dt: float, jitter_tol: float, max_gap: float):
    """Assign each sample to a slot of a regular grid; return per-sample slot index and segment starts.

    Steps within (1 +- jitter_tol) dt advance one slot; steps close to m*dt (m >= 2) leave m-1 missing samples;
    steps longer than max_gap start a new segment; anything else is irregular sampling.  The caller has already
    rejected duplicate and decreasing timestamps.
    """
    steps = np.diff(t)
    slots = np.zeros(len(t), dtype=np.int64)
    seg_starts = [0]
    missing = []
    irregular = []
    for k, s in enumerate(steps):
        if s > max_gap:
            seg_starts.append(k + 1)
            slots[k + 1] = 0
            continue
        m = int(round(s / dt))
        if m >= 1 and abs(s - m * dt) <= jitter_tol * dt:
            slots[k + 1] = slots[k] + m
            if m > 1:
                missing.append((k, m - 1))
        else:
            irregular.append(k)
            slots[k + 1] = slots[k] + max(m, 1)
    return slots, seg_starts, missing, irregular


def _resample_segment(t: np.ndarray, vals: np.ndarray, new_dt: float):
    n = int(np.floor((t[-1] - t[0]) / new_dt + 1e-9)) + 1
    grid = t[0] + new_dt * np.arange(n)
    out = np.empty((n, vals.shape[1]))
    for c in range(vals.shape[1]):
        ok = ~np.isnan(vals[:, c])
        if ok.sum() < 2:
            out[:, c] = np.nan
        else:
            out[:, c] = np.interp(grid, t[ok], vals[ok, c])
    return grid, out


# ---------------------------------------------------------------------------------------------- public API
def read_csv(path, inputs=None, outputs=None, time=None, dt=None, *, delimiter=None, header="infer",
             dayfirst=None, nan_policy="raise", max_gap=None, jitter_tol=0.25, resample=None, units=None,
             name=None) -> IOData:
    """Read a plant log into an :class:`~sysid.IOData`.

    Parameters
    ----------
    path : str or Path
        CSV or whitespace-separated text file; only read, never modified.
    inputs, outputs : sequence of str or int
        Columns of the inputs and outputs: names from the header (``"name [unit]"`` or just ``"name"``) or
        0-based positions; files without a header name their columns ``c1, c2, ...`` (1-based).
    time : str or int, optional
        Time column: seconds (numbers) or timestamps.  Exactly one of ``time`` and ``dt`` must be given.
    dt : float, optional
        Sample time [s] when the file has no time column.
    delimiter : str, optional
        ``","``, ``";"``, ``"\\t"`` or ``"whitespace"``; sniffed when None.
    header : {"infer", True, None}
        Whether the first non-empty line is a header (inferred: it is unless every field is a number).
    dayfirst : bool, optional
        Day-first timestamps (``dd/mm/yyyy``); inferred when the data make it unambiguous, else an error.
    nan_policy : {"raise", "interpolate", "split"}
        Missing cells and missing samples (short time gaps): raise (default), interpolate linearly in time, or
        split the log into segments at them.
    max_gap : float, optional
        Time gaps longer than this [s] always split the log into segments (default ``10 dt``).
    jitter_tol : float
        Accepted timing jitter as a fraction of ``dt`` (default 0.25).
    resample : float, optional
        Resample the log to this sample time [s] by linear interpolation inside each segment (for irregular
        logs); no anti-aliasing filter is applied, so use it at or below the log's own sampling rate and
        :func:`sysid.decimate` to slow down further.
    units : dict, optional
        ``{column: unit}`` overriding units from the header.
    name : str, optional
        Name of the experiment (default: the file stem).

    Returns
    -------
    IOData
        With ``history[0]`` describing what was read and found (delimiter, header, dt, jitter, gaps, segments,
        interpolated cells, resampling).

    Raises
    ------
    DataError
        Unreadable or unusable file: empty file, header only, a non-numeric or infinite cell (naming line and
        column), an unknown column, duplicate or decreasing timestamps, irregular sampling or missing values with
        ``nan_policy="raise"``.
    ValueError
        Inconsistent arguments (same column as input and output, both ``time`` and ``dt``, ...).
    """
    path = Path(path)
    check_choice("nan_policy", nan_policy, {"raise", "interpolate", "split"})
    jitter_tol = float(jitter_tol)
    if not 0 <= jitter_tol < 0.5:
        raise ValueError(f"jitter_tol must lie in [0, 0.5), got {jitter_tol!r}")
    inputs = _as_list("inputs", inputs)
    outputs = _as_list("outputs", outputs)
    if time is not None and dt is not None:
        raise ValueError(f"give either time (a column) or dt (seconds), not both; got time={time!r}, dt={dt!r}")
    if time is None and dt is None:
        raise ValueError("give the time column (time=...) or the sample time (dt=...)")
    if dt is not None:
        dt = check_positive("dt", dt)
        if resample is not None:
            raise ValueError("resample needs a time column (time=...); with dt given the log is already regular")
    table = _Table(path, delimiter=delimiter, header=header)
    in_idx = [table.index(c) for c in inputs]
    out_idx = [table.index(c) for c in outputs]
    both = sorted({table.names[j] for j in set(in_idx) & set(out_idx)})
    if both:
        raise ValueError(f"column(s) {both!r} requested both as input and as output")
    t_idx = table.index(time) if time is not None else None
    if t_idx is not None and t_idx in set(in_idx) | set(out_idx):
        raise ValueError(f"time column {table.names[t_idx]!r} is also requested as a signal")
    sel = out_idx + in_idx
    vals = np.column_stack([table.numeric(j) for j in sel])
    n_rows = vals.shape[0]
    step: dict = {"step": "read_csv", "path": str(path), "delimiter": table.delimiter, "header": table.has_header,
                  "rows": int(n_rows)}
    if table.decimal == ",":
        step["decimal"] = ","
    start_time = None
    if t_idx is not None:
        t, start_time, tfmt = _parse_time(table, t_idx, dayfirst)
        step["time_column"] = table.names[t_idx]
        step["time_format"] = tfmt
        steps = np.diff(t)
        if len(steps) == 0:
            raise DataError(f"{path}: a single data row; cannot infer the sample time")
        for k in np.flatnonzero(steps <= 0):
            what = "duplicate" if steps[k] == 0 else "decreasing"
            raise DataError(f"{path}: lines {table.lines[k]}-{table.lines[k + 1]}: {what} timestamps in column "
                            f"{table.names[t_idx]!r} (step {steps[k]:g} s)")
        med = float(f"{np.median(steps):.12g}")  # drop float noise of printed times (0.1000000000000085)
        gap = float(max_gap) if max_gap is not None else 10.0 * (resample or med)
        if resample is not None:
            new_dt = check_positive("resample", resample)
            cuts = [0] + list(np.flatnonzero(steps > gap) + 1) + [n_rows]
            parts, segs = [], []
            pos = 0
            for a, b in zip(cuts[:-1], cuts[1:]):
                if b - a < 2:
                    continue
                grid, out = _resample_segment(t[a:b], vals[a:b], new_dt)
                parts.append(out)
                segs.append((pos, pos + len(grid), float(grid[0])))
                pos += len(grid)
            if not parts:
                raise DataError(f"{path}: no stretch of at least 2 samples between gaps longer than {gap:g} s")
            vals = np.vstack(parts)
            dt_eff = new_dt
            step.update(resampled_to=new_dt, original_median_step=med, max_gap=gap,
                        gaps=[(float(t[c - 1]), float(t[c])) for c in cuts[1:-1]])
            segments = segs
        else:
            slots, seg_starts, missing, irregular = _grid(t, med, jitter_tol, gap)
            if irregular:
                k = irregular[0]
                raise DataError(f"{path}: irregular sampling: {len(irregular)} step(s) are not a whole number of "
                                f"dt = {med:g} s within {jitter_tol:.0%} (first at lines {table.lines[k]}-"
                                f"{table.lines[k + 1]}: {steps[k]:g} s); pass resample=<dt> to resample the log")
            jit = np.abs(steps - med * np.maximum(np.round(steps / med), 1))
            jit = jit[steps <= gap]
            step.update(jitter_max=float(jit.max() / med) if jit.size else 0.0, max_gap=gap)
            if missing and nan_policy == "raise":
                k, m = missing[0]
                raise DataError(f"{path}: {sum(m for _, m in missing)} missing sample(s) in {len(missing)} short "
                                f"gap(s) (first after line {table.lines[k]}: {steps[k]:g} s = {m + 1} dt); pass "
                                f"nan_policy='interpolate' or 'split', or max_gap to split there")
            # lay the samples on the regular grid, NaN where samples are missing
            seg_bounds = seg_starts + [n_rows]
            parts, segments, pos = [], [], 0
            for a, b in zip(seg_bounds[:-1], seg_bounds[1:]):
                n_slots = int(slots[b - 1]) + 1
                block = np.full((n_slots, vals.shape[1]), np.nan)
                block[slots[a:b]] = vals[a:b]
                parts.append(block)
                segments.append((pos, pos + n_slots, float(t[a])))
                pos += n_slots
            vals = np.vstack(parts)
            dt_eff = med
            if missing:
                step["missing_samples"] = int(sum(m for _, m in missing))
            if len(seg_starts) > 1:
                step["gaps"] = [(float(t[c - 1]), float(t[c])) for c in seg_starts[1:]]
    else:
        dt_eff = dt
        segments = [(0, n_rows, 0.0)]
    step["dt"] = float(dt_eff)
    vals, segments = _apply_nan_policy(path, table, vals, segments, nan_policy, [table.names[j] for j in sel],
                                       step, dt_eff, regular_rows=(t_idx is None or resample is None))
    step["segments"] = [[int(a), int(b), float(t0)] for a, b, t0 in segments]
    ny = len(out_idx)
    unit_of = dict(zip(table.names, table.units))
    if units:
        unknown = [k for k in units if k not in table.names]
        if unknown:
            raise DataError(f"{path}: units given for unknown column(s) {unknown!r}; the file has {table.names!r}")
        unit_of.update({k: str(v) for k, v in units.items()})
    in_names = [table.names[j] for j in in_idx]
    out_names = [table.names[j] for j in out_idx]
    return IOData(vals[:, :ny], vals[:, ny:], dt_eff, t0=segments[0][2], inputs=in_names, outputs=out_names,
                  input_units=[unit_of[n] for n in in_names], output_units=[unit_of[n] for n in out_names],
                  name=path.stem if name is None else name, history=[step], segments=segments,
                  start_time=start_time)


def _as_list(arg, cols):
    if cols is None:
        raise ValueError(f"{arg} must name at least one column, got None")
    if isinstance(cols, (str, int, np.integer)):
        cols = [cols]
    cols = list(cols)
    if not cols:
        raise ValueError(f"{arg} must name at least one column, got []")
    return cols


def _apply_nan_policy(path, table, vals, segments, policy, names, step, dt, regular_rows):
    bad_rows = np.isnan(vals).any(axis=1)
    if not bad_rows.any():
        return vals, segments
    n_bad = int(np.isnan(vals).sum())
    if policy == "raise":
        r, c = np.argwhere(np.isnan(vals))[0]
        where = f"line {table.lines[r]}" if (regular_rows and len(segments) == 1 and
                                             vals.shape[0] == len(table.lines)) else f"sample {r}"
        raise DataError(f"{path}: {n_bad} missing value(s) in the requested columns (first at {where}, column "
                        f"{names[c]!r}); pass nan_policy='interpolate' or 'split'")
    out_parts, out_segs, pos = [], [], 0
    dropped = 0
    if policy == "interpolate":
        interp = 0
        for a, b, t0 in segments:
            block = vals[a:b].copy()
            ok_rows = ~np.isnan(block).any(axis=1)
            if not ok_rows.any():
                dropped += b - a
                continue
            lo, hi = int(np.argmax(ok_rows)), len(ok_rows) - int(np.argmax(ok_rows[::-1]))
            block = block[lo:hi]
            dropped += (b - a) - (hi - lo)
            x = np.arange(len(block))
            for c in range(block.shape[1]):
                miss = np.isnan(block[:, c])
                if miss.any():
                    interp += int(miss.sum())
                    block[miss, c] = np.interp(x[miss], x[~miss], block[~miss, c])
            out_parts.append(block)
            out_segs.append((pos, pos + len(block), t0 + lo * dt))
            pos += len(block)
        step["interpolated_values"] = interp
    else:  # split
        for a, b, t0 in segments:
            block = vals[a:b]
            ok = ~np.isnan(block).any(axis=1)
            k = 0
            while k < len(ok):
                if not ok[k]:
                    k += 1
                    continue
                e = k
                while e < len(ok) and ok[e]:
                    e += 1
                if e - k >= 2:
                    out_parts.append(block[k:e])
                    out_segs.append((pos, pos + e - k, t0 + k * dt))
                    pos += e - k
                else:
                    dropped += e - k
                k = e
            dropped += int((~ok).sum())
    if not out_parts:
        raise DataError(f"{path}: no usable samples remain after handling missing values (nan_policy={policy!r})")
    step["dropped_rows"] = int(dropped)
    step["nan_policy"] = policy
    return np.vstack(out_parts), out_segs


def write_csv(path, data: IOData, *, force: bool = True, float_format: str = "%.10g") -> Path:
    """Write *data* as a CSV that :func:`read_csv` reads back (atomic: written whole or not at all).

    The first column is ``time``: ISO timestamps when the data carry a ``start_time``, else seconds.  Channel
    columns are headed ``name [unit]``, inputs first.  Segment gaps are kept in the time column.
    """
    if not isinstance(data, IOData):
        raise TypeError(f"data must be an IOData, got {type(data).__name__}")
    df = data.to_dataframe(units_in_names=True)
    t = data.time
    if data.start_time is not None:
        stamps = data.start_time + pd.to_timedelta(t, unit="s")
        df.index = pd.Index(stamps.strftime("%Y-%m-%dT%H:%M:%S.%f").str.rstrip("0").str.rstrip("."), name="time")
    else:
        df.index = pd.Index(t, name="time")
    buf = io.StringIO()
    df.to_csv(buf, float_format=float_format, lineterminator="\n")
    with atomic_path(path, force=force) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")
    return Path(path)


class LogInfo:
    """What a log holds, as found by :func:`inspect_csv`: columns, units, numeric ranges, missing cells, time."""

    def __init__(self, path, table: _Table, time_info: dict | None):
        self.path = str(path)
        self.delimiter = table.delimiter
        self.has_header = table.has_header
        self.n_rows = len(table.cells)
        self.time = time_info
        rows = []
        for j, nm in enumerate(table.names):
            cells = [r[j] for r in table.cells]
            n_missing = sum(c in _NA_TOKENS for c in cells)
            numeric = all(c in _NA_TOKENS or _is_number(c, table.decimal) for c in cells)
            if numeric and n_missing < len(cells):
                v = table.numeric(j)
                rows.append(dict(column=nm, unit=table.units[j], kind="numeric", missing=n_missing,
                                 min=float(np.nanmin(v)), max=float(np.nanmax(v)), mean=float(np.nanmean(v))))
            else:
                rows.append(dict(column=nm, unit=table.units[j], kind="numeric" if numeric else "text",
                                 missing=n_missing, min=np.nan, max=np.nan, mean=np.nan))
        self.columns = rows

    def to_dataframe(self) -> pd.DataFrame:
        return pd.DataFrame(self.columns).set_index("column")

    def summary(self) -> str:
        lines = [f"{self.path}: {self.n_rows} rows, {len(self.columns)} columns, delimiter "
                 f"{self.delimiter!r}, {'header' if self.has_header else 'no header'}"]
        if self.time:
            lines.append("time: " + ", ".join(f"{k} {v}" for k, v in self.time.items()))
        with pd.option_context("display.width", 120, "display.max_columns", 10):
            lines.append(self.to_dataframe().to_string(float_format=lambda x: f"{x:.6g}"))
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"<LogInfo {self.path!r}: {self.n_rows} rows, {len(self.columns)} columns>"


def inspect_csv(path, *, time=None, delimiter=None, header="infer", dayfirst=None) -> LogInfo:
    """Describe a log without choosing inputs and outputs (what ``sysid info`` prints).

    With ``time`` (a column), the sampling is analysed too: median step, jitter, gaps and whether the steps are
    regular; a column named like ``time``/``date`` is used automatically when ``time`` is None.
    """
    table = _Table(path, delimiter=delimiter, header=header)
    tcol = time
    if tcol is None:
        for nm in table.names:
            if re.search(r"time|date|stamp", nm, re.IGNORECASE):
                tcol = nm
                break
    info = None
    if tcol is not None:
        t, start, fmt = _parse_time(table, tcol, dayfirst)
        steps = np.diff(t)
        med = float(np.median(steps)) if len(steps) else float("nan")
        info = {"column": repr(table.names[table.index(tcol)]), "format": fmt,
                "start": str(start) if start is not None else f"{t[0]:g} s",
                "median step [s]": f"{med:g}"}
        if len(steps):
            info["step range [s]"] = f"{steps.min():g}..{steps.max():g}"
            big = steps > 10 * med
            if big.any():
                info["gaps > 10 dt"] = ", ".join(f"{s:g} s" for s in steps[big])
            if (steps <= 0).any():
                info["non-increasing steps"] = int((steps <= 0).sum())
    return LogInfo(path, table, info)
