"""Small shared helpers: argument checks, atomic file output, array copies.

Used everywhere in the package so that error messages read alike: they name the argument, the expectation and
what came instead.
"""
from __future__ import annotations

import contextlib
import os
import stat
from pathlib import Path
from typing import Iterator

import numpy as np

__all__ = [
    "check_positive", "check_nonnegative", "check_finite_array", "check_int", "check_choice", "check_bool",
    "as_float_matrix", "atomic_write", "atomic_path", "check_output_target", "temp_name", "remove_stale_temporaries",
    "describe", "parse_order_range", "keep_mode",
]


def describe(value) -> str:
    """Short text for *value* in an error message."""
    if isinstance(value, np.ndarray):
        return f"array of shape {value.shape} and dtype {value.dtype}"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def parse_order_range(text: str, what: str) -> list[int]:
    """``"1-10"`` -> ``[1, ..., 10]``, ``"1,2,4"`` -> ``[1, 2, 4]``; the error names *what* (an option or key)."""
    try:
        if "-" in text and "," not in text:
            a, b = (int(v) for v in text.split("-"))
            out = list(range(a, b + 1))
        else:
            out = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{what} must be a range 'A-B' or a list 'n1,n2,...', got {text!r}") from None
    if not out:
        raise ValueError(f"{what} gives an empty order range: {text!r}")
    return out


def check_positive(name: str, value, *, allow_inf: bool = False) -> float:
    """Return *value* as float, raising ``ValueError`` naming *name* unless it is finite and > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a positive number, got {describe(value)}") from None
    if not (v > 0) or (not allow_inf and not np.isfinite(v)):
        raise ValueError(f"{name} must be a finite number > 0, got {describe(value)}")
    return v


def check_nonnegative(name: str, value) -> float:
    """Return *value* as float, raising ``ValueError`` unless it is finite and >= 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a non-negative number, got {describe(value)}") from None
    if not np.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {describe(value)}")
    return v


def check_int(name: str, value, *, minimum: int | None = None) -> int:
    """Return *value* as int, raising ``TypeError``/``ValueError`` naming *name*."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise TypeError(f"{name} must be an integer, got {describe(value)}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value}")
    return value


def check_bool(name: str, value) -> bool:
    """Return *value* as bool, raising ``TypeError`` naming *name* unless it is ``True`` or ``False``."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {describe(value)}")
    return bool(value)


def check_choice(name: str, value, choices) -> str:
    """Raise ``ValueError`` unless *value* is one of *choices* (no silent fall-back to a default)."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {sorted(choices)!r}, got {describe(value)}")
    return value


def check_finite_array(name: str, value, *, ndim: int | None = None, dtype=float) -> np.ndarray:
    """Return a *copy* of *value* as an array of *dtype*, raising unless every entry is finite."""
    try:
        arr = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be numeric, got {describe(value)}") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-dimensional, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} must be finite, got {arr[tuple(bad)]!r} at index {tuple(int(b) for b in bad)}")
    return arr


def as_float_matrix(name: str, value, n_rows: int | None = None) -> np.ndarray:
    """Copy *value* into a float array of shape (n_samples, n_channels); 1-D input is one channel."""
    arr = check_finite_array(name, value)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} must be 1-D or 2-D (n_samples, n_channels), got shape {arr.shape}")
    if n_rows is not None and arr.shape[0] != n_rows:
        raise ValueError(f"{name} must have {n_rows} rows (samples), got {arr.shape[0]}")
    return arr


TEMP_MARKER = ".sysid-tmp-"


def temp_name(path) -> Path:
    """The temporary beside *path* that :func:`atomic_path` writes first: ``.<name>.sysid-tmp-<pid>``."""
    path = Path(path)
    return path.with_name(f".{path.name}{TEMP_MARKER}{os.getpid()}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:          # someone else's live process
        return True
    return True


def remove_stale_temporaries(path) -> list[Path]:
    """Remove the temporaries that processes no longer running left beside *path* (``.<name>.sysid-tmp-<pid>...``,
    e.g. after a killed run); returns the paths removed.  Those of live processes are left alone."""
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    prefix = f".{path.name}{TEMP_MARKER}"
    removed = []
    try:
        entries = list(directory.iterdir())
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        digits = entry.name[len(prefix):].split(".")[0]
        if not digits.isdigit() or int(digits) == os.getpid() or _alive(int(digits)):
            continue
        with contextlib.suppress(OSError):
            if entry.is_file() and not entry.is_symlink():
                entry.unlink()
                removed.append(entry)
    return removed


def check_output_target(path, *, force: bool) -> None:
    """Raise unless *path* can be written: its directory exists, and it is absent or (with *force*) a regular file.

    A FIFO, device or directory at *path* is refused even with *force*: replacing it is never what was meant.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise FileNotFoundError(f"output directory {str(directory)!r} does not exist")
    if os.path.lexists(path):
        if path.exists() and not path.is_file():
            raise FileExistsError(f"output {str(path)!r} exists and is not a regular file; refusing to replace it")
        if not force:
            raise FileExistsError(f"output {str(path)!r} exists; pass force=True (CLI: --force) to overwrite it")


def keep_mode(tmp, path) -> bool:
    """Give *tmp* the mode of the regular file *path* it is about to replace (``--force`` keeps a file's mode);
    returns whether *path* is such a file."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return False
    if not stat.S_ISREG(mode):
        return False
    os.chmod(tmp, stat.S_IMODE(mode))
    return True


@contextlib.contextmanager
def atomic_path(path, *, force: bool = True, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside *path*; on success rename it onto *path*, on error remove it.

    Outputs are written whole or not at all.  With ``force=False`` an existing *path* raises ``FileExistsError``;
    an existing *path* that is not a regular file (FIFO, device, directory) is refused even with ``force=True``.
    The temporary is ``.<name>.sysid-tmp-<pid>`` (plus *suffix*, by default that of *path*) in the output's
    directory; a new file gets the mode the umask gives (as :func:`open` would), an overwritten one keeps its mode.
    """
    path = Path(path)
    check_output_target(path, force=force)
    remove_stale_temporaries(path)
    base = temp_name(path)
    ext = suffix if suffix is not None else path.suffix
    for k in range(1000):
        tmp_path = base.with_name(base.name + (f".{k}" if k else "") + ext)
        try:
            fd = os.open(tmp_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        break
    else:  # pragma: no cover
        raise FileExistsError(f"cannot create a temporary file beside {str(path)!r}")
    os.close(fd)
    try:
        yield tmp_path
        keep_mode(tmp_path, path)
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write(path, text: str | bytes, *, force: bool = True) -> Path:
    """Write *text* to *path* atomically (temporary file + rename)."""
    with atomic_path(path, force=force) as tmp:
        if isinstance(text, bytes):
            tmp.write_bytes(text)
        else:
            tmp.write_text(text, encoding="utf-8")
    return Path(path)
