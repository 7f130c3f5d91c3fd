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

The layout (delimiter, decimal mark, header) is found from the first lines; the cells are then parsed by pandas'
C parser in chunks of rows and only for the columns asked for, so time and memory grow linearly with the file and
the memory held is that of the arrays returned plus one chunk.  Quoted fields may hold delimiters and line breaks.
Only regular files are read (a directory, FIFO or device is refused before reading).  A file whose first lines
hold UTF-8 characters must be UTF-8 throughout (a later byte that is not is an error naming line and character);
any other file that is not UTF-8 is read as Latin-1.  At most 100 000 columns.  See docs/method.md §3.1.
"""
from __future__ import annotations

import codecs
import collections
import csv
import io
import os
import re
import stat
import warnings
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
_ISO_RE = re.compile(r"^\d{4}-\d{2}-\d{2}(?:[T ]\d{2}:\d{2}(?::\d{2}(?:\.\d{1,9})?)?)?$")
_NA_TOKENS = {"", "nan", "NaN", "NAN", "NA", "N/A", "n/a", "null", "NULL", "#N/A", "-"}
_FORMULA_STARTS = ("=", "+", "-", "@")  # a header cell a spreadsheet would run as a formula
_HEAD_LINES = 50  # lines used to find the layout
_HEAD_MAX_BYTES = 64 << 20
_CHUNK_ROWS = 1_000_000  # rows parsed at a time (fewer for wide files: about _CHUNK_CELLS fields)
_CHUNK_CELLS = 5_000_000
_MAX_PASSES = 8
_MAX_COLUMNS = 100_000


# ---------------------------------------------------------------------------------------------- opening the file
def _open_regular(path: Path):
    """The log opened for binary reading, after checking that it is a regular file (never blocks on a FIFO)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise DataError(f"{path}: file not found") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read the file ({exc.strerror})") from None
    _check_regular(path, st.st_mode)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise DataError(f"{path}: cannot read the file ({exc.strerror})") from None
    fh = os.fdopen(fd, "rb")
    try:
        _check_regular(path, os.fstat(fd).st_mode)  # the path may have been replaced since the stat above
    except BaseException:
        fh.close()
        raise
    return fh


def _check_regular(path, mode: int) -> None:
    if stat.S_ISREG(mode):
        return
    if stat.S_ISDIR(mode):
        raise DataError(f"{path}: is a directory, expected a CSV or text file")
    kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(mode) else "a device" if stat.S_ISCHR(mode) or
            stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")
    raise DataError(f"{path}: is {kind}, expected a regular CSV or text file; save the log to a file and read that")


def _read_head(fh) -> tuple[bytes, bool]:
    """The first lines of the file (enough for sniffing) and whether they are the whole file."""
    buf = bytearray()
    newlines = 0
    while newlines <= _HEAD_LINES + 1 and len(buf) < _HEAD_MAX_BYTES:
        block = fh.read(1 << 20)
        if not block:
            return bytes(buf), True
        buf += block
        newlines += block.count(b"\n") or block.count(b"\r")
    return bytes(buf), False


def _decode_head(raw: bytes, whole: bool) -> tuple[str, str]:
    """The text of the first lines and the file's encoding: UTF-8 (a BOM dropped) if they are, else Latin-1."""
    if not whole:  # only complete lines: cut after the last line end (unless the first line is longer)
        cut = max(raw.rfind(b"\n"), raw.rfind(b"\r"))
        raw = raw[:cut + 1] if cut > 0 else raw
    try:
        return raw.decode("utf-8-sig"), "utf-8"
    except UnicodeDecodeError as exc:
        if not whole and exc.start >= len(raw) - 3 and exc.reason == "unexpected end of data":
            return raw[:exc.start].decode("utf-8-sig"), "utf-8"  # a character cut by the end of the sample
        return raw.decode("latin-1"), "latin-1"


def _lines_of(text: str) -> list[str]:
    """Physical lines as the parser counts them (``\\n``, ``\\r\\n`` or ``\\r`` ends a line)."""
    return text.replace("\r\n", "\n").replace("\r", "\n").split("\n")


def _records(path, text: str, delim: str) -> list[list[str]]:
    """Non-blank records of *text* split at *delim* (quoted fields, also across lines, handled by the csv module)."""
    if delim == "ws":
        return [ln.split() for ln in _lines_of(text) if ln.strip()]
    if '"' not in text:
        return [ln.split(delim) for ln in _lines_of(text) if ln.strip()]
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=delim)
    try:
        return [row for row in reader if len(row) > 1 or (row and row[0].strip())]
    except csv.Error as exc:
        raise DataError(f"{path}: line {reader.line_num}: {_csv_message(exc)}") from None


def _csv_message(exc) -> str:
    text = str(exc)
    if "field limit" in text:
        return (f"a field is longer than {csv.field_size_limit()} characters (an opening quote '\"' without its "
                f"closing one?)")
    return text


def _sniff(path, text: str) -> str:
    """Return the delimiter: ',', ';', '\\t' or 'ws' (runs of whitespace)."""
    for cand in (";", ",", "\t"):
        sample = _records(path, text, cand)[:_HEAD_LINES]
        counts = [len(r) - 1 for r in sample]
        if counts and min(counts) > 0 and len(set(counts)) <= 2:
            if cand == "\t":
                # tab-separated with padding spaces behaves like whitespace-separated
                if all(" " not in f.strip() for f in sample[0]):
                    return "\t"
                return "ws"
            return cand
    return "ws"


def _is_number(text: str, decimal: str) -> bool:
    t = text.strip()
    if decimal == ",":
        t = t.replace(",", ".")
    try:
        float(t)
        return True
    except ValueError:
        return False


class _Reparse(Exception):
    """The parse must start again: a wider row, a column thought empty that is not, or not UTF-8 after all."""


# ---------------------------------------------------------------------------------------------- the table
class _Table:
    """A log's layout, found from its first lines: delimiter, decimal mark, header, column names and units.

    The cells are parsed on demand by pandas' C parser, chunk by chunk and only for the columns asked for
    (:meth:`read`, :meth:`_chunks`), so the memory used is that of the arrays returned plus one chunk.  Columns are
    numbered among the columns kept (a column empty in every row, as a delimiter at the end of every row makes, is
    dropped); ``self._keep`` maps them to the file's raw field positions.
    """

    def __init__(self, path, delimiter=None, header="infer"):
        self.path = Path(path)
        with _open_regular(self.path) as fh:
            raw, whole = _read_head(fh)
            size = os.fstat(fh.fileno()).st_size
        # rows expected, generously: a guess only sizes the arrays (pages never written cost no memory)
        self._rows_guess = int(1.25 * size / max(len(raw) / max(raw.count(b"\n"), 1), 1.0)) + 1024
        if b"\x00" in raw[:4096]:
            raise DataError(f"{self.path}: looks like a binary file, expected CSV or text")
        text, self.encoding = _decode_head(raw, whole)
        self._head_utf8 = self.encoding == "utf-8" and not raw.isascii()  # then the rest must be UTF-8 too
        if not text.strip():
            raise DataError(f"{self.path}: the file is empty")
        if delimiter is None:
            delim = _sniff(self.path, text)
        elif delimiter in ("ws", "whitespace", " ", r"\s+"):
            delim = "ws"
        else:
            if not isinstance(delimiter, str) or len(delimiter) != 1:
                raise ValueError(f"delimiter must be a single character or 'whitespace', got {delimiter!r}")
            delim = delimiter
        self._sep = delim
        self.delimiter = {"ws": "whitespace"}.get(delim, delim)
        rows = _records(self.path, text, delim)[:_HEAD_LINES + 1]
        self._width = max(len(r) for r in rows)
        self._header_width = len(rows[0])
        self._all_fields = False  # parse every field (the parser cannot take a subset of this file's columns)
        self._check_width(self._width, next(k for k, r in enumerate(rows) if len(r) == self._width) + 1)
        rows = [[c.strip() for c in r] + [""] * (self._width - len(r)) for r in rows]
        self.decimal = "."
        if delim == ";":
            body = [c for r in rows[1:50] for c in r if c]
            if body and any(re.fullmatch(r"[-+]?\d+,\d*([eE][-+]?\d+)?", c) for c in body) and \
                    not any(re.fullmatch(r"[-+]?\d+\.\d*([eE][-+]?\d+)?", c) for c in body):
                self.decimal = ","
        if header == "infer":
            has_header = not all(_is_number(c, self.decimal) for c in rows[0] if c)
        elif header is None or header is False:
            has_header = False
        elif header is True or header == 0:
            has_header = True
        else:
            raise ValueError(f"header must be 'infer', True or None, got {header!r}")
        self.has_header = has_header
        # the parser skips the blank lines before the header and the header itself (it counts a record spanning
        # lines once); the header's field count then does not limit the rows' width
        lead = 0
        for ln in _lines_of(text):
            if ln.strip():
                break
            lead += 1
        self._skip = lead + 1 if has_header else lead
        if has_header and len(rows) < 2 and whole:
            raise DataError(f"{self.path}: the file holds a header but no data rows")
        self._head_cells = rows[0] if has_header else [""] * self._width
        self._head_body = rows[1:] if has_header else rows
        # columns empty in every line read so far are dropped; beyond the first lines they are only "maybe" empty
        filled = [any(col) for col in zip(*rows)]
        self._maybe = set() if whole else {j for j, f in enumerate(filled) if not f}
        self._set_columns([j for j, f in enumerate(filled) if f])

    def _check_width(self, width: int, where) -> None:
        if width > _MAX_COLUMNS:
            raise DataError(f"{self.path}: line {where}: {width} fields; logs of more than {_MAX_COLUMNS} columns are "
                            f"not supported")

    def _set_columns(self, keep) -> None:
        self._keep = list(keep)
        names, units = [], []
        for k, j in enumerate(self._keep):
            c = self._head_cells[j] if j < len(self._head_cells) else ""
            m = _UNIT_RE.match(c)
            nm, un = (m.group(1).strip(), m.group(2).strip()) if m else (c.strip(), "")
            names.append((nm or f"c{k + 1}") if self.has_header else f"c{k + 1}")
            units.append(un if self.has_header else "")
        self.names, self.units = names, units
        counts = collections.Counter(names)
        self.duplicates = sorted(n for n, c in counts.items() if c > 1)
        self._pos = {}
        for k, n in enumerate(names):
            self._pos.setdefault(n, k)

    def index(self, name) -> int:
        if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
            if not 0 <= int(name) < len(self.names) and self._maybe:
                self._settle()  # columns empty in the first lines may hold data further down
            if not 0 <= int(name) < len(self.names):
                raise DataError(f"{self.path}: column index {name} out of range; the file has {len(self.names)} "
                                f"columns {_short(self.names)}")
            return int(name)
        key = str(name).strip()
        m = _UNIT_RE.match(key)
        if m and key not in self._pos:
            key = m.group(1).strip()
        if key in self.duplicates:
            raise DataError(f"{self.path}: column name {key!r} appears more than once in the header")
        if key not in self._pos:
            raise DataError(f"{self.path}: unknown column {name!r}; the file has columns {_short(self.names)}")
        return self._pos[key]

    # ------------------------------------------------------------------ parsing
    def _iso_column(self, j) -> bool:
        """Whether the first lines of kept column *j* hold ISO 8601 timestamps without zone (then the parser
        converts them itself, without making a string of each cell)."""
        if j is None:
            return False
        cells = [r[self._keep[j]] for r in self._head_body if self._keep[j] < len(r)]
        return bool(cells) and all(_ISO_RE.match(c) for c in cells)

    def _settle(self) -> None:
        """Parse the columns empty in the first lines to the end of the file; keep those that hold data."""
        for _ in range(_MAX_PASSES):
            if not self._maybe:
                return
            try:
                for _ in self._chunks([]):
                    pass
            except _Reparse:
                continue
            self._maybe = set()

    def _chunks(self, cols, *, every=False, dates=()):
        """DataFrames of successive rows, holding the raw fields of the kept columns *cols* (and the maybe-empty
        ones, which are checked here).  With *every*, all fields are parsed, and a row wider than the first lines
        adds columns (with only some columns asked for, the parser ignores fields beyond the known width)."""
        use = None if every or self._all_fields else sorted({self._keep[j] for j in cols} | self._maybe)
        rows = max(1, min(_CHUNK_ROWS, _CHUNK_CELLS // max(self._width, 1)))
        # a header as wide as the widest row is parsed as the header; otherwise it is skipped, so that its width
        # does not limit the rows'
        at_header = self.has_header and self._header_width == self._width
        kw = dict(sep=r"\s+" if self._sep == "ws" else self._sep, header=0 if at_header else None,
                  skiprows=None if at_header else self._skip, names=list(range(self._width)), usecols=use,
                  index_col=False, keep_default_na=False, na_values=sorted(_NA_TOKENS),
                  dtype={j: str for j in self._maybe} or None, decimal=self.decimal, skip_blank_lines=True,
                  encoding=self.encoding, chunksize=rows, engine="c",
                  quoting=csv.QUOTE_NONE if self._sep == "ws" else csv.QUOTE_MINIMAL)  # runs of blanks: no quoting
        if dates:  # a chunk the parser cannot read as ISO 8601 comes as text, read then by _TimeColumn
            kw.update(parse_dates=[self._keep[j] for j in dates], date_format="ISO8601")
        with _open_regular(self.path) as fh:
            try:
                reader = pd.read_csv(fh, **kw)
            except (ValueError, UnicodeDecodeError) as exc:  # ParserError and EmptyDataError are ValueErrors
                self._parse_error(exc)
            with reader:
                row0 = 0
                while True:
                    try:
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore", UserWarning)  # "could not parse dates": done below
                            chunk = next(reader)
                    except StopIteration:
                        break
                    except (ValueError, UnicodeDecodeError) as exc:
                        self._parse_error(exc)
                    if self._maybe:
                        self._check_maybe(chunk)
                    yield row0, chunk
                    row0 += len(chunk)
        if row0 == 0:
            raise DataError(f"{self.path}: the file holds a header but no data rows")

    def _check_maybe(self, chunk) -> None:
        full = [j for j in self._maybe if (chunk[j].notna() & (chunk[j].astype(str).str.strip() != "")).any()]
        if full:
            self._maybe -= set(full)
            self._set_columns(sorted(self._keep + full))
            raise _Reparse()

    def _parse_error(self, exc):
        if isinstance(exc, UnicodeDecodeError):
            if self.encoding == "utf-8" and not self._head_utf8:  # ASCII so far: the file is Latin-1, as a whole
                self.encoding = "latin-1"
                raise _Reparse() from None
            line, col, byte = _first_invalid_utf8(self.path)
            raise DataError(f"{self.path}: line {line}, character {col}: byte 0x{byte:02x} is not UTF-8, while the "
                            f"start of the file is UTF-8; save the whole log in one encoding") from None
        text = str(exc).replace("Error tokenizing data. C error: ", "").strip()
        if "Too many columns specified" in text and not self._all_fields:  # rows narrower than the header
            self._all_fields = True
            raise _Reparse() from None
        m = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", text)
        if m and int(m.group(3)) > self._width:
            new = int(m.group(3))
            self._check_width(new, m.group(2))
            self._maybe |= set(range(self._width, new))
            self._width = new
            raise _Reparse() from None
        m = re.search(r"EOF inside string starting at row (\d+)", text)
        if m:
            raise DataError(f"{self.path}: line {int(m.group(1)) + 1}: a quoted field is never closed (an opening "
                            f"quote '\"' without its closing one)") from None
        if isinstance(exc, pd.errors.EmptyDataError):
            raise DataError(f"{self.path}: the file is empty") from None
        raise DataError(f"{self.path}: cannot parse the file: {text}") from None

    def floats(self, s: pd.Series, j: int, row0: int) -> np.ndarray:
        """The chunk *s* of kept column *j* as floats: NaN for missing cells; DataError naming line and column for
        a non-numeric or infinite cell."""
        if s.dtype.kind in "fiu":
            out = s.to_numpy(dtype=float)
        else:
            out, bad, _ = _to_floats(s, self.decimal)
            if bad is not None:
                raise DataError(f"{self.path}: line {self.line(row0 + bad)}, column {self.names[j]!r}: expected a "
                                f"number, got {str(s.iloc[bad]).strip()!r}")
        inf = np.isinf(out)
        if inf.any():
            k = int(np.argmax(inf))
            raise DataError(f"{self.path}: line {self.line(row0 + k)}, column {self.names[j]!r}: infinite value "
                            f"{str(s.iloc[k]).strip()!r}")
        return out

    def read(self, cols, time=None, dayfirst=None):
        """``(values, time, n_rows)``: the kept columns *cols* as an (n_rows, len(cols)) float array and, with
        *time* (a kept column), ``(t, start, format)`` as :class:`_TimeColumn` gives."""
        cols = list(cols)
        tcol = None if time is None else _TimeColumn(self, time, dayfirst)
        vals = np.empty((self._rows_guess, len(cols)))
        n = 0
        dates = [time] if self._iso_column(time) else []
        for row0, chunk in self._chunks(cols + ([] if time is None else [time]), dates=dates):
            m = len(chunk)
            if n + m > len(vals):  # more rows than guessed: grow (copying what was read)
                grown = np.empty((max(2 * len(vals), n + m), len(cols)))
                grown[:n] = vals[:n]
                vals = grown
            for c, j in enumerate(cols):
                vals[n:n + m, c] = self.floats(chunk[self._keep[j]], j, row0)
            if tcol is not None:
                tcol.add(chunk[self._keep[time]], row0)
            n += m
        return vals[:n], (None if tcol is None else tcol.result()), n

    def line(self, row: int):
        return self.lines(row)[0]

    def lines(self, *rows) -> list:
        """The file line (1-based) on which each data row (0-based, counting the rows parsed) starts; a scan of
        the file, done only to name the place of an error."""
        want = {int(r) for r in rows}
        found = {}
        skip = 1 if self.has_header else 0
        try:
            for n, start in enumerate(self._record_starts()):
                if n - skip in want:
                    found[n - skip] = start
                    if len(found) == len(want):
                        break
        except (csv.Error, UnicodeDecodeError, OSError):
            pass
        return [found.get(int(r), f"? (data row {int(r) + 1})") for r in rows]

    def _record_starts(self):
        """Line number at which each non-blank record starts."""
        done = 0
        with _open_regular(self.path) as fh:
            text = io.TextIOWrapper(fh, encoding=self.encoding, errors="replace", newline="")
            for n, ln in enumerate(text, 1):
                if '"' in ln and self._sep != "ws":
                    break
                if ln.strip():
                    done += 1
                    yield n
            else:
                return
        with _open_regular(self.path) as fh:  # quoted fields may span lines: let the csv module find the records
            text = io.TextIOWrapper(fh, encoding=self.encoding, errors="replace", newline="")
            reader = csv.reader(text, delimiter=self._sep)
            start, k = 1, 0
            for row in reader:
                if len(row) > 1 or (row and row[0].strip()):
                    if k >= done:  # the records before the first quote were counted above
                        yield start
                    k += 1
                start = reader.line_num + 1


def _short(names, n: int = 20) -> str:
    """A list of column names for a message, shortened for wide files."""
    if len(names) <= n:
        return repr(list(names))
    return repr(list(names[:n]))[:-1] + f", ... ({len(names)} columns)]"


def _to_floats(s: pd.Series, decimal: str):
    """Cells the parser left as text, read as Python's ``float`` does: ``(values, index of the first non-numeric
    cell or None, number of missing cells)``; stripped, missing-value tokens are NaN (and counted as missing)."""
    cells = s.to_numpy(dtype=object, na_value=None)
    out = np.empty(len(cells))
    missing = 0
    for k, c in enumerate(cells):
        c = "" if c is None else str(c).strip()
        if c in _NA_TOKENS:
            out[k] = np.nan
            missing += 1
            continue
        try:
            out[k] = float(c.replace(",", ".") if decimal == "," else c)
        except ValueError:
            return out, k, missing
    return out, None, missing


def _first_invalid_utf8(path: Path) -> tuple[int, int, int]:
    """(line, character in the line, value) of the first byte of *path* that is not UTF-8."""
    dec = codecs.getincrementaldecoder("utf-8")()
    line, line_start, pos = 1, 0, 0
    with _open_regular(path) as fh:
        while True:
            block = fh.read(1 << 20)
            pending = len(dec.getstate()[0])
            try:
                dec.decode(block, final=not block)
            except UnicodeDecodeError as exc:
                bad, byte = pos - pending + exc.start, exc.object[exc.start]
                break
            if not block:
                return line, 1, 0
            line += block.count(b"\n")
            if b"\n" in block:
                line_start = pos + block.rfind(b"\n") + 1
            pos += len(block)
        head = block[:max(bad - pos, 0)]
        line += head.count(b"\n")
        if b"\n" in head:
            line_start = pos + head.rfind(b"\n") + 1
        fh.seek(line_start)
        prefix = fh.read(bad - line_start)
    return line, len(prefix.decode("utf-8", errors="replace")) + 1, byte


class _TimeColumn:
    """A time column read chunk by chunk: seconds (numbers), ``DD-HH:MM`` day-hour stamps or timestamps."""

    def __init__(self, table: _Table, j: int, dayfirst):
        self.table, self.j, self.dayfirst = table, j, dayfirst
        self.kind = None
        self.parts = []
        self.start = None
        self.aware = None
        self.numeric_values = []

    @property
    def name(self):
        return self.table.names[self.j]

    def _empty(self, row0, k):
        raise DataError(f"{self.table.path}: line {self.table.line(row0 + k)}, time column {self.name!r} is empty")

    def add(self, s: pd.Series, row0: int) -> None:
        if self.kind is None:
            self.kind = self._kind(s)
        if self.kind == "seconds":
            miss = s.isna().to_numpy()
            if miss.any():
                self._empty(row0, int(np.argmax(miss)))
            v = self.table.floats(s, self.j, row0)
            if np.isnan(v).any():
                self._empty(row0, int(np.argmax(np.isnan(v))))
            self.parts.append(v)
            return
        miss = s.isna().to_numpy()
        if miss.any():
            self._empty(row0, int(np.argmax(miss)))
        if s.dtype.kind in "fiub":  # a chunk of plain numbers in a column of stamps
            raise DataError(f"{self.table.path}: line {self.table.line(row0)}, time column {self.name!r}: expected "
                            f"{self.kind} like the rows before, got {s.iloc[0]!r}")
        if self.kind == "DD-HH:MM":
            g = s.str.extract(_DAYHOUR_RE)
            bad = g[0].isna().to_numpy()
            if bad.any():
                k = int(np.argmax(bad))
                raise DataError(f"{self.table.path}: line {self.table.line(row0 + k)}, time column {self.name!r}: "
                                f"expected DD-HH:MM like the rows before, got {str(s.iloc[k]).strip()!r}")
            self.parts.append(g.to_numpy(dtype=float))
            return
        self.parts.append(self._stamps(s, row0))

    def _kind(self, s: pd.Series) -> str:
        if s.dtype.kind in "fiu":
            return "seconds"
        if s.dtype.kind == "M":  # ISO 8601, read by the parser
            self.dayfirst = False if self.dayfirst is None else self.dayfirst
            return "timestamps"
        first = s.dropna()
        c0 = str(first.iloc[0]).strip() if len(first) else ""
        if c0 and _is_number(c0, self.table.decimal) and _to_floats(s, self.table.decimal)[1] is None:
            return "seconds"
        if c0 and _DAYHOUR_RE.match(c0):
            return "DD-HH:MM"
        if self.dayfirst is None:
            firsts, seconds = [], []
            for c in first.iloc[:5000]:
                m = _DMY_RE.match(str(c))
                if m:
                    firsts.append(int(m.group(1)))
                    seconds.append(int(m.group(2)))
            if firsts:
                if max(firsts) > 12 and max(seconds) <= 12:
                    self.dayfirst = True
                elif max(seconds) > 12 and max(firsts) <= 12:
                    self.dayfirst = False
                else:
                    raise DataError(f"{self.table.path}: time column {self.name!r}: day/month order of {c0!r} is "
                                    f"ambiguous; pass dayfirst=True or dayfirst=False")
            else:
                self.dayfirst = False
        return "timestamps"

    def _stamps(self, s: pd.Series, row0: int) -> np.ndarray:
        """The chunk as float seconds from the first timestamp of the column."""
        ts = None
        if s.dtype.kind == "M":  # read by the parser
            aware = getattr(s.dt, "tz", None) is not None
            ts = (s.dt.tz_convert("UTC").dt.tz_localize(None) if aware else s).to_numpy().astype("datetime64[ns]")
        elif _ISO_RE.match(str(s.iloc[0])):  # ISO 8601 without zone: numpy reads it, much faster than pandas
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                try:
                    ts = s.to_numpy(dtype=object).astype("datetime64[ns]")
                    aware = False
                except (ValueError, TypeError, Warning):
                    ts = None
        if ts is None:
            text = s.astype(str).str.strip()
            try:
                parsed = pd.to_datetime(text, dayfirst=bool(self.dayfirst), format="mixed")
            except (ValueError, TypeError, OverflowError) as exc:
                try:
                    coerced = pd.to_datetime(text, dayfirst=bool(self.dayfirst), format="mixed", errors="coerce")
                    bad = np.flatnonzero(coerced.isna().to_numpy())
                except (ValueError, TypeError, OverflowError):
                    bad = []
                if len(bad):
                    where = f"line {self.table.line(row0 + int(bad[0]))}: {text.iloc[int(bad[0])]!r}"
                else:
                    where = f"lines {self.table.line(row0)}-{self.table.line(row0 + len(s) - 1)}: {exc}"
                raise DataError(f"{self.table.path}: time column {self.name!r}: cannot read timestamp at "
                                f"{where}") from None
            aware = getattr(parsed.dt, "tz", None) is not None
            if aware:
                parsed = parsed.dt.tz_convert("UTC").dt.tz_localize(None)
            ts = parsed.to_numpy().astype("datetime64[ns]")
        if self.aware is not None and aware != self.aware:
            raise DataError(f"{self.table.path}: time column {self.name!r}: timestamps with and without a time "
                            f"zone (from line {self.table.line(row0)} on); give all in one form")
        self.aware = aware
        if self.start is None:
            self.start = ts[0]
        return (ts - self.start).astype("timedelta64[ns]").astype(np.int64) / 1e9

    def result(self) -> tuple[np.ndarray, pd.Timestamp | None, str]:
        """Seconds from the first sample, the absolute start (for timestamps) and the format detected."""
        if self.kind == "seconds":
            t = np.concatenate(self.parts)
            return t - t[0], None, "seconds"
        if self.kind == "DD-HH:MM":
            parts = np.concatenate(self.parts)
            day = parts[:, 0]
            # day-of-month only: a drop in the day number is a new month; unwrap with the previous day count
            drop = np.concatenate([[0.0], np.where(day[1:] < day[:-1], day[:-1], 0.0)])
            t = (day + np.cumsum(drop)) * 86400 + parts[:, 1] * 3600 + parts[:, 2] * 60
            return t - t[0], None, "DD-HH:MM"
        t = np.concatenate(self.parts)
        return t, pd.Timestamp(self.start), "timestamps (day-first)" if self.dayfirst else "timestamps"


# ---------------------------------------------------------------------------------------------- time handling
def _grid(t: np.ndarray, dt: float, jitter_tol: float, max_gap: float):
    """Assign each sample to a slot of a regular grid; return per-sample slot index and segment starts.

    Steps within (1 +- jitter_tol) dt advance one slot; steps close to m*dt (m >= 2) leave m-1 missing samples;
    steps longer than max_gap start a new segment; anything else is irregular sampling.  The caller has already
    rejected duplicate and decreasing timestamps.  Returns ``(slots, seg_starts, missing, irregular)`` with
    *missing* the pairs (step index, samples missing) and *irregular* the indices of irregular steps.
    """
    steps = np.diff(t)
    if np.all(np.abs(steps - dt) <= jitter_tol * dt) and not (steps > max_gap).any():  # the common case
        return np.arange(len(t)), [0], [], []
    new_seg = steps > max_gap
    with np.errstate(over="ignore", invalid="ignore"):
        m = np.where(new_seg, 0, np.rint(steps / dt)).astype(np.int64)
    fits = ~new_seg & (m >= 1) & (np.abs(steps - m * dt) <= jitter_tol * dt)
    irregular = np.flatnonzero(~new_seg & ~fits)
    advance = np.where(new_seg, 0, np.maximum(m, 1))
    pos = np.concatenate([[0], np.cumsum(advance)])
    seg_starts = np.concatenate([[0], np.flatnonzero(new_seg) + 1])
    first = np.zeros(len(t), dtype=np.int64)
    first[seg_starts] = seg_starts
    first = np.maximum.accumulate(first)  # index of the first sample of each sample's segment
    slots = pos - pos[first]
    gaps = np.flatnonzero(fits & (m > 1))
    missing = [(int(k), int(m[k] - 1)) for k in gaps]
    return slots, [int(a) for a in seg_starts], missing, [int(k) for k in irregular]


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


def _passes(path, fn):
    """Run the parse *fn* again while the table finds its layout was not final (see :class:`_Reparse`)."""
    for _ in range(_MAX_PASSES):
        try:
            return fn()
        except _Reparse:
            continue
    raise DataError(f"{path}: the rows keep getting wider than the lines before them; give every row the same "
                    f"number of fields")


def _resolve(table: _Table, inputs, outputs, time):
    in_idx = [table.index(c) for c in inputs]
    out_idx = [table.index(c) for c in outputs]
    both = sorted({table.names[j] for j in set(in_idx) & set(out_idx)})
    if both:
        raise ValueError(f"column(s) {both!r} requested both as input and as output")
    t_idx = table.index(time) if time is not None else None
    if t_idx is not None and t_idx in set(in_idx) | set(out_idx):
        raise ValueError(f"time column {table.names[t_idx]!r} is also requested as a signal")
    return in_idx, out_idx, t_idx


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
        Unreadable or unusable file: not a regular file (a directory, FIFO or device), empty file, header only,
        a non-numeric or infinite cell (naming line and column), a quote never closed, bytes that are not UTF-8
        in a file that starts as UTF-8 (naming line and character), more than 100 000 columns, an unknown
        column, duplicate or decreasing timestamps, irregular sampling or missing values with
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

    def parse():
        in_idx, out_idx, t_idx = _resolve(table, inputs, outputs, time)
        return (in_idx, out_idx, t_idx) + table.read(out_idx + in_idx, t_idx, dayfirst)

    in_idx, out_idx, t_idx, vals, time_read, n_rows = _passes(path, parse)
    sel = out_idx + in_idx
    step: dict = {"step": "read_csv", "path": str(path), "delimiter": table.delimiter, "header": table.has_header,
                  "rows": int(n_rows)}
    if table.decimal == ",":
        step["decimal"] = ","
    start_time = None
    if t_idx is not None:
        t, start_time, tfmt = time_read
        del time_read
        step["time_column"] = table.names[t_idx]
        step["time_format"] = tfmt
        steps = np.diff(t)
        if len(steps) == 0:
            raise DataError(f"{path}: a single data row; cannot infer the sample time")
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            k = int(bad[0])
            what = "duplicate" if steps[k] == 0 else "decreasing"
            a, b = table.lines(k, k + 1)
            raise DataError(f"{path}: lines {a}-{b}: {what} timestamps in column {table.names[t_idx]!r} (step "
                            f"{steps[k]:g} s)")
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
                a, b = table.lines(k, k + 1)
                raise DataError(f"{path}: irregular sampling: {len(irregular)} step(s) are not a whole number of "
                                f"dt = {med:g} s within {jitter_tol:.0%} (first at lines {a}-{b}: {steps[k]:g} s); "
                                f"pass resample=<dt> to resample the log")
            with np.errstate(invalid="ignore"):
                jit = np.abs(steps - med * np.maximum(np.round(steps / med), 1))
            jit = jit[steps <= gap]
            step.update(jitter_max=float(jit.max() / med) if jit.size else 0.0, max_gap=gap)
            del jit
            if missing and nan_policy == "raise":
                k, m = missing[0]
                raise DataError(f"{path}: {sum(m for _, m in missing)} missing sample(s) in {len(missing)} short "
                                f"gap(s) (first after line {table.line(k)}: {steps[k]:g} s = {m + 1} dt); pass "
                                f"nan_policy='interpolate' or 'split', or max_gap to split there")
            seg_bounds = seg_starts + [n_rows]
            segments = [(a, b, float(t[a])) for a, b in zip(seg_bounds[:-1], seg_bounds[1:])]
            if missing:  # lay the samples on the regular grid, NaN where samples are missing
                parts, segments, pos = [], [], 0
                for a, b in zip(seg_bounds[:-1], seg_bounds[1:]):
                    n_slots = int(slots[b - 1]) + 1
                    block = np.full((n_slots, vals.shape[1]), np.nan)
                    block[slots[a:b]] = vals[a:b]
                    parts.append(block)
                    segments.append((pos, pos + n_slots, float(t[a])))
                    pos += n_slots
                vals = np.vstack(parts)
                del parts
                step["missing_samples"] = int(sum(m for _, m in missing))
            del slots
            dt_eff = med
            if len(seg_starts) > 1:
                step["gaps"] = [(float(t[c - 1]), float(t[c])) for c in seg_starts[1:]]
        del t, steps
    else:
        dt_eff = dt
        segments = [(0, n_rows, 0.0)]
    step["dt"] = float(dt_eff)
    vals, segments = _apply_nan_policy(path, table, vals, segments, nan_policy, [table.names[j] for j in sel],
                                       step, dt_eff, regular_rows=(t_idx is None or resample is None) and
                                       vals.shape[0] == n_rows)
    step["segments"] = [[int(a), int(b), float(t0)] for a, b, t0 in segments]
    ny = len(out_idx)
    unit_of = dict(zip(table.names, table.units))
    if units:
        unknown = [k for k in units if k not in unit_of]
        if unknown:
            raise DataError(f"{path}: units given for unknown column(s) {unknown!r}; the file has "
                            f"{_short(table.names)}")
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


def _runs(ok: np.ndarray):
    """(start, stop) of the runs of True in *ok*."""
    d = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    return zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))


def _apply_nan_policy(path, table, vals, segments, policy, names, step, dt, regular_rows):
    nan = np.isnan(vals)
    bad_rows = nan.any(axis=1)
    if not bad_rows.any():
        return vals, segments
    n_bad = int(nan.sum())
    if policy == "raise":
        r, c = np.argwhere(nan)[0]
        where = f"line {table.line(r)}" if (regular_rows and len(segments) == 1) else f"sample {r}"
        raise DataError(f"{path}: {n_bad} missing value(s) in the requested columns (first at {where}, column "
                        f"{names[c]!r}); pass nan_policy='interpolate' or 'split'")
    del nan
    out_parts, out_segs, pos = [], [], 0
    dropped = 0
    if policy == "interpolate":
        interp = 0
        for a, b, t0 in segments:
            ok_rows = ~bad_rows[a:b]
            if not ok_rows.any():
                dropped += b - a
                continue
            lo, hi = int(np.argmax(ok_rows)), len(ok_rows) - int(np.argmax(ok_rows[::-1]))
            block = vals[a + lo:a + hi].copy()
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
            ok = ~bad_rows[a:b]
            for k, e in _runs(ok):
                if e - k >= 2:
                    out_parts.append(vals[a + k:a + e])
                    out_segs.append((pos, pos + e - k, t0 + k * dt))
                    pos += e - k
                else:
                    dropped += e - k
            dropped += int((~ok).sum())
    if not out_parts:
        raise DataError(f"{path}: no usable samples remain after handling missing values (nan_policy={policy!r})")
    step["dropped_rows"] = int(dropped)
    step["nan_policy"] = policy
    return np.vstack(out_parts), out_segs


def _formula_like(name: str) -> bool:
    return name[:1] in _FORMULA_STARTS


def write_csv(path, data: IOData, *, force: bool = True, float_format: str = "%.10g") -> Path:
    """Write *data* as a CSV that :func:`read_csv` reads back (atomic: written whole or not at all).

    The first column is ``time``: ISO timestamps when the data carry a ``start_time``, else seconds.  Channel
    columns are headed ``name [unit]``, inputs first.  Segment gaps are kept in the time column.

    A channel name beginning with ``=``, ``+``, ``-`` or ``@`` is refused (``ValueError``): spreadsheets read such
    a header cell as a formula, and quoting does not stop them (docs/method.md §3.1).  Rename the channel first,
    e.g. ``data.replace(inputs=[...], outputs=[...])``.
    """
    if not isinstance(data, IOData):
        raise TypeError(f"data must be an IOData, got {type(data).__name__}")
    risky = [n for n in data.inputs + data.outputs if _formula_like(n)]
    if risky:
        raise ValueError(f"channel name(s) {risky!r} begin with one of {' '.join(_FORMULA_STARTS)}, which a "
                         f"spreadsheet opening the CSV would run as a formula; rename the channel(s) before writing, "
                         f"e.g. data.replace(inputs=[...], outputs=[...])")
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


class _ColumnStats:
    """Missing cells, kind and numeric range of every kept column, accumulated chunk by chunk."""

    def __init__(self, table: _Table):
        n = len(table.names)
        self.table = table
        self.missing = np.zeros(n, dtype=np.int64)
        self.numeric = np.ones(n, dtype=bool)
        self.lo = np.full(n, np.nan)
        self.hi = np.full(n, np.nan)
        self.total = np.zeros(n)
        self.count = np.zeros(n, dtype=np.int64)

    def add(self, chunk: pd.DataFrame, cols, row0: int) -> None:
        keep = self.table._keep
        where = {c: k for k, c in enumerate(chunk.columns)}
        kinds = [d.kind for d in chunk.dtypes]
        fast = [j for j in cols if kinds[where[keep[j]]] in "fiu"]
        if fast:
            block = chunk.iloc[:, [where[keep[j]] for j in fast]].to_numpy(dtype=float)
            inf = np.isinf(block)
            if inf.any():
                c = int(np.argwhere(inf)[0][1])
                self.table.floats(chunk[keep[fast[c]]], fast[c], row0)  # raises, naming line and column
            self._update(np.asarray(fast), block)
        fast = set(fast)
        for j in (j for j in cols if j not in fast):
            s = chunk[keep[j]]
            if self.numeric[j]:
                first = s.dropna()
                c0 = str(first.iloc[0]).strip() if len(first) else ""
                v, bad, missing = (_to_floats(s, self.table.decimal) if not c0 or c0 in _NA_TOKENS or
                                   _is_number(c0, self.table.decimal) else (None, 0, 0))
                if bad is None:
                    if np.isinf(v).any():
                        self.table.floats(s, j, row0)  # raises, naming line and column
                    self._update(np.asarray([j]), v[:, None], missing=missing)
                    continue
                self.numeric[j] = False
            na = s.isna()
            self.missing[j] += int(na.sum()) + int(s[~na].astype(str).str.strip().isin(_NA_TOKENS).sum())

    def _update(self, idx, block, missing=None) -> None:
        nan = np.isnan(block)
        self.missing[idx] += nan.sum(axis=0) if missing is None else missing
        self.count[idx] += (~nan).sum(axis=0)
        self.lo[idx] = np.fmin(self.lo[idx], np.fmin.reduce(block, axis=0))
        self.hi[idx] = np.fmax(self.hi[idx], np.fmax.reduce(block, axis=0))
        self.total[idx] += np.where(nan, 0.0, block).sum(axis=0)

    def rows(self, n_rows: int, text=()) -> list[dict]:
        out = []
        for j, nm in enumerate(self.table.names):
            numeric = bool(self.numeric[j]) and j not in text
            row = dict(column=nm, unit=self.table.units[j], kind="numeric" if numeric else "text",
                       missing=int(self.missing[j]), min=np.nan, max=np.nan, mean=np.nan)
            if numeric and self.count[j]:
                row.update(min=float(self.lo[j]), max=float(self.hi[j]), mean=float(self.total[j] / self.count[j]))
            out.append(row)
        return out


class LogInfo:
    """What a log holds, as found by :func:`inspect_csv`: columns, units, numeric ranges, missing cells, time."""

    def __init__(self, path, table: _Table, time_info: dict | None, columns: list[dict], n_rows: int):
        self.path = str(path)
        self.delimiter = table.delimiter
        self.has_header = table.has_header
        self.n_rows = int(n_rows)
        self.time = time_info
        self.columns = columns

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
    regular; a column named like ``time``/``date`` is used automatically when ``time`` is None.  The file is read
    once, chunk by chunk: the memory needed is that of the time column, whatever the number of rows.
    """
    table = _Table(path, delimiter=delimiter, header=header)

    def scan():
        tcol = time
        if tcol is None:
            tcol = next((nm for nm in table.names if re.search(r"time|date|stamp", nm, re.IGNORECASE)), None)
        t_idx = table.index(tcol) if tcol is not None else None
        stats = _ColumnStats(table)
        clock = None if t_idx is None else _TimeColumn(table, t_idx, dayfirst)
        others = [j for j in range(len(table.names)) if j != t_idx]
        n_rows = 0
        dates = [t_idx] if table._iso_column(t_idx) else []
        for row0, chunk in table._chunks(range(len(table.names)), every=True, dates=dates):
            stats.add(chunk, others, row0)
            if clock is not None:
                clock.add(chunk[table._keep[t_idx]], row0)
                if clock.kind == "seconds":
                    stats.add(chunk, [t_idx], row0)
            n_rows = row0 + len(chunk)
        text = () if clock is None or clock.kind == "seconds" else (t_idx,)
        return stats.rows(n_rows, text), n_rows, t_idx, (None if clock is None else clock.result())

    columns, n_rows, t_idx, clock = _passes(table.path, scan)
    info = None
    if clock is not None:
        t, start, fmt = clock
        steps = np.diff(t)
        med = float(np.median(steps)) if len(steps) else float("nan")
        info = {"column": repr(table.names[t_idx]), "format": fmt,
                "start": str(start) if start is not None else f"{t[0]:g} s",
                "median step [s]": f"{med:g}"}
        if len(steps):
            info["step range [s]"] = f"{steps.min():g}..{steps.max():g}"
            big = steps > 10 * med
            if big.any():
                shown = ", ".join(f"{s:g} s" for s in steps[big][:10])
                info["gaps > 10 dt"] = shown + (f", ... ({int(big.sum())} in all)" if big.sum() > 10 else "")
            if (steps <= 0).any():
                info["non-increasing steps"] = int((steps <= 0).sum())
    return LogInfo(path, table, info, columns, n_rows)
