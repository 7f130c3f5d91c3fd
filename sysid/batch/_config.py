"""The campaign configuration of :func:`sysid.batch.fit_many`: a TOML file or a dict, checked key by key.

Top-level keys mirror the options of ``sysid fit`` (reading the log and the automatic path); two tables hold the
preprocessing and the optional uncertainty step.  A minimal configuration::

    inputs = ["u1", "u2"]
    outputs = ["y1", "y2"]
    time = "time"

Every key, its meaning and its default are in :data:`CONFIG_KEYS`, :data:`PREPROCESSING_KEYS` and
:data:`UNCERTAINTY_KEYS` (and in docs/batch.md).  The checked configuration is a plain dict of plain values, so it
pickles, hashes (:func:`config_digest`) and prints the same everywhere.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from .._errors import DataError
from .._util import parse_order_range

__all__ = ["load_config", "check_config", "config_digest", "CONFIG_KEYS", "PREPROCESSING_KEYS",
           "UNCERTAINTY_KEYS"]

#: top-level keys: name -> (default, meaning)
CONFIG_KEYS = {
    "inputs": (None, "input columns (list of names or 0-based positions; required)"),
    "outputs": (None, "output columns (required)"),
    "time": (None, "time column: seconds or timestamps (give time or dt)"),
    "dt": (None, "sample time [s] when the log has no time column"),
    "delimiter": (None, "column delimiter (default: sniffed)"),
    "header": (True, "the first line is a header (false: columns c1, c2, ...)"),
    "dayfirst": (None, "timestamps are day-first"),
    "nan_policy": ("raise", "missing cells: raise, interpolate or split"),
    "max_gap": (None, "time gaps longer than this [s] split the log"),
    "resample": (None, "resample an irregular log to this sample time [s]"),
    "order": ("auto", "'auto' (chosen by criterion) or a fixed order (int, or one per input)"),
    "orders": ("1-10", "orders the automatic path scans: a range 'A-B' or a list of integers"),
    "criterion": ("holdout", "what chooses the order (as sysid fit --criterion)"),
    "structure": ("auto", "auto, per_input, shared or subspace"),
    "delays": ("auto", "dead times in samples: auto, none, one value, one per input, or a matrix"),
    "feedthrough": ("auto", "auto, true, false or the list of outputs with direct terms"),
    "regularization": ("tc", "GOBF coefficients: tc (regularised) or none"),
    "repeat": (1, "repetitions of the GOBF basis"),
    "preprocessing": ({}, "table: detrend, highpass, decimate"),
    "uncertainty": (None, "table: the uncertainty weight of each model (omit for none)"),
}

#: ``[preprocessing]`` keys
PREPROCESSING_KEYS = {
    "detrend": ("means", "means, linear or none"),
    "highpass": ("none", "none, paper (the paper's drift filter) or a table {zero, pole, order}"),
    "decimate": (None, "keep every k-th sample after anti-aliasing"),
}

#: ``[uncertainty]`` keys (those of :func:`sysid.uncertainty_weight`, plus the report's frequencies)
UNCERTAINTY_KEYS = {
    "delay_max": (None, "largest uncertain delay [s]"),
    "method": ("shaped", "shaped, constant, bands or smith-doyle"),
    "noise_bound": ("estimate", "||d||_2 over the invalidated samples, or 'estimate'"),
    "noise_rel": (None, "the noise bound as a fraction of ||y||_2"),
    "x0": ("auto", "initial state: auto, estimate or zero"),
    "rule": ("product", "product or sum"),
    "order": (3, "order of the rational cover"),
    "max_samples": (2000, "samples of the time-domain invalidation"),
    "tol": (1e-3, "relative tolerance of the invalidation solver"),
    "max_iter": (20000, "iteration limit of the invalidation solver"),
    "informed": (None, "band [lo, hi] rad/s where the record carries information (default: from the record)"),
    "uninformed": ("hold", "the bound outside the informed band: hold or grow"),
    "frequencies": ([], "frequencies [rad/s] at which the summary reports |l_Delta(j omega)|"),
}

_CHOICES = {
    "nan_policy": ("raise", "interpolate", "split"),
    "criterion": ("holdout", "cv", "validation", "foe", "fpe", "aic", "aicc", "bic", "mdl"),
    "structure": ("auto", "per_input", "shared", "subspace"),
    "regularization": ("tc", "none"),
}


class ConfigError(DataError):
    """A campaign configuration that cannot be used; the message names the key (a ``ValueError``)."""


def _where(section: str | None, key: str) -> str:
    return f"{section}.{key}" if section else key


def _unknown(keys, known: dict, section: str | None) -> None:
    bad = [k for k in keys if k not in known]
    if bad:
        where = f"[{section}] " if section else ""
        raise ConfigError(f"config: unknown {where}key {bad[0]!r}; the keys are {', '.join(sorted(known))}")


def _names(key: str, value, required: bool):
    if value is None:
        if required:
            raise ConfigError(f"config key {key!r} is required (a list of column names), e.g. {key} = [\"a\", \"b\"]")
        return None
    if isinstance(value, (str, int)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, (list, tuple)) or not value or not all(
            isinstance(v, str) and v or (isinstance(v, int) and not isinstance(v, bool) and v >= 0) for v in value):
        raise ConfigError(f"config key {key!r} must be a non-empty list of column names or positions, got {value!r}")
    if len(set(value)) != len(value):
        raise ConfigError(f"config key {key!r} names a column twice: {value!r}")
    return list(value)


def _number(key: str, value, *, positive: bool = True, integer: bool = False, minimum=None):
    if value is None:
        return None
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if integer:
        ok = ok and float(value).is_integer()
    if ok and positive and not value > 0:
        ok = False
    if ok and minimum is not None and value < minimum:
        ok = False
    if not ok:
        want = "an integer" if integer else "a finite number"
        want += f" >= {minimum}" if minimum is not None else (" > 0" if positive else "")
        raise ConfigError(f"config key {key!r} must be {want}, got {value!r}")
    return int(value) if integer else float(value)


def _choice(key: str, value, choices) -> str:
    if value not in choices:
        raise ConfigError(f"config key {key!r} must be one of {', '.join(choices)}, got {value!r}")
    return value


def _orders(value) -> list[int]:
    key = "orders"
    if isinstance(value, str):
        try:
            out = parse_order_range(value.strip(), f"config key {key!r}")
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    elif isinstance(value, (list, tuple)) and all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        out = list(value)
    else:
        raise ConfigError(f"config key {key!r} must be 'A-B', 'n1,n2,...' or a list of integers, got {value!r}")
    if not out or any(v < 1 for v in out):
        raise ConfigError(f"config key {key!r} must give orders >= 1, got {value!r}")
    return out


def _order(value):
    if value == "auto":
        return "auto"
    if isinstance(value, int) and not isinstance(value, bool) and value >= 1:
        return int(value)
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1
                                                          for v in value):
        return [int(v) for v in value]
    raise ConfigError(f"config key 'order' must be 'auto', an integer >= 1 or a list of them (one per input), "
                      f"got {value!r}")


def _delays(value):
    if value is None or value in ("none",):
        return None
    if value == "auto":
        return "auto"

    def is_d(v):
        return isinstance(v, int) and not isinstance(v, bool) and v >= 0

    if is_d(value) or (isinstance(value, list) and value and (all(is_d(v) for v in value) or all(
            isinstance(r, list) and r and all(is_d(v) for v in r) and len(r) == len(value[0]) for r in value))):
        return value
    raise ConfigError("config key 'delays' must be 'auto', 'none', an integer >= 0 (samples), one per input, or an "
                      f"outputs x inputs matrix (list of lists), got {value!r}")


def _feedthrough(value):
    if value == "auto" or isinstance(value, bool):
        return value
    if isinstance(value, list) and value and all(isinstance(v, (str, bool)) for v in value):
        return value
    raise ConfigError("config key 'feedthrough' must be 'auto', true, false, or a list of output names (or one "
                      f"bool per output), got {value!r}")


def _preprocessing(table) -> dict:
    if not isinstance(table, dict):
        raise ConfigError(f"config key 'preprocessing' must be a table, got {table!r}")
    _unknown(table, PREPROCESSING_KEYS, "preprocessing")
    out = {k: v[0] for k, v in PREPROCESSING_KEYS.items()}
    out.update(table)
    out["detrend"] = _choice("preprocessing.detrend", out["detrend"], ("means", "linear", "none"))
    hp = out["highpass"]
    if isinstance(hp, dict):
        extra = [k for k in hp if k not in ("zero", "pole", "order")]
        if extra:
            raise ConfigError(f"config: unknown [preprocessing.highpass] key {extra[0]!r}; the keys are order, pole, "
                              "zero")
        if "zero" not in hp or "pole" not in hp:
            raise ConfigError("config key 'preprocessing.highpass' as a table needs 'zero' and 'pole' [rad/s]")
        hp = {"zero": _number("preprocessing.highpass.zero", hp["zero"]),
              "pole": _number("preprocessing.highpass.pole", hp["pole"]),
              "order": _number("preprocessing.highpass.order", hp.get("order", 4), integer=True, minimum=1)}
        if not hp["pole"] > hp["zero"]:
            raise ConfigError(f"config key 'preprocessing.highpass': the pole must be above the zero, got {hp}")
    else:
        hp = _choice("preprocessing.highpass", hp, ("none", "paper"))
    out["highpass"] = hp
    out["decimate"] = _number("preprocessing.decimate", out["decimate"], integer=True, minimum=2)
    return out


def _uncertainty(table) -> dict | None:
    if table is None or table is False:
        return None
    if table is True:
        table = {}
    if not isinstance(table, dict):
        raise ConfigError(f"config key 'uncertainty' must be a table, got {table!r}")
    _unknown(table, UNCERTAINTY_KEYS, "uncertainty")
    out = {k: v[0] for k, v in UNCERTAINTY_KEYS.items()}
    out.update(table)
    w = "uncertainty."
    out["delay_max"] = _number(w + "delay_max", out["delay_max"])
    out["method"] = _choice(w + "method", out["method"], ("shaped", "constant", "bands", "smith-doyle"))
    if out["noise_bound"] != "estimate":
        out["noise_bound"] = _number(w + "noise_bound", out["noise_bound"], positive=False, minimum=0)
    out["noise_rel"] = _number(w + "noise_rel", out["noise_rel"], positive=False, minimum=0)
    if out["noise_rel"] is not None and out["noise_bound"] != "estimate":
        raise ConfigError("config: give uncertainty.noise_bound or uncertainty.noise_rel, not both")
    out["x0"] = _choice(w + "x0", out["x0"], ("auto", "estimate", "zero"))
    out["rule"] = _choice(w + "rule", out["rule"], ("product", "sum"))
    out["order"] = _number(w + "order", out["order"], integer=True, positive=False, minimum=0)
    out["max_samples"] = _number(w + "max_samples", out["max_samples"], integer=True, minimum=50)
    out["tol"] = _number(w + "tol", out["tol"])
    out["max_iter"] = _number(w + "max_iter", out["max_iter"], integer=True, minimum=1)
    out["uninformed"] = _choice(w + "uninformed", out["uninformed"], ("hold", "grow"))
    band = out["informed"]
    if band is not None:
        if not (isinstance(band, (list, tuple)) and len(band) == 2):
            raise ConfigError(f"config key 'uncertainty.informed' must be [lo, hi] in rad/s, got {band!r}")
        band = [_number(w + "informed", b) for b in band]
        if not band[0] < band[1]:
            raise ConfigError(f"config key 'uncertainty.informed' must have lo < hi, got {band!r}")
        out["informed"] = band
    freqs = out["frequencies"]
    if isinstance(freqs, (int, float)) and not isinstance(freqs, bool):
        freqs = [freqs]
    if not isinstance(freqs, (list, tuple)):
        raise ConfigError(f"config key 'uncertainty.frequencies' must be a list of frequencies [rad/s], got {freqs!r}")
    out["frequencies"] = [_number(w + "frequencies", f) for f in freqs]
    return out


def check_config(config) -> dict:
    """The configuration *config* (dict) checked and completed with the defaults; raises :class:`ConfigError`
    (a ``ValueError``) naming the first bad key."""
    if not isinstance(config, dict):
        raise ConfigError(f"config must be a dict or a TOML file, got {type(config).__name__}")
    _unknown(config, CONFIG_KEYS, None)
    c = {k: v[0] for k, v in CONFIG_KEYS.items()}
    c.update(config)
    c["inputs"] = _names("inputs", c["inputs"], True)
    c["outputs"] = _names("outputs", c["outputs"], True)
    if (c["time"] is None) == (c["dt"] is None):
        raise ConfigError("config: give exactly one of 'time' (the time column) and 'dt' (the sample time [s]), got "
                          + ("both" if c["time"] is not None else "neither"))
    if c["time"] is not None and not (isinstance(c["time"], str) and c["time"]
                                      or isinstance(c["time"], int) and not isinstance(c["time"], bool)):
        raise ConfigError(f"config key 'time' must be a column name or position, got {c['time']!r}")
    c["dt"] = _number("dt", c["dt"])
    if c["delimiter"] is not None and c["delimiter"] not in (",", ";", "\t", "whitespace"):
        raise ConfigError(f"config key 'delimiter' must be one of ',', ';', '\\t', 'whitespace', got {c['delimiter']!r}")
    for key in ("header",):
        if not isinstance(c[key], bool):
            raise ConfigError(f"config key {key!r} must be true or false, got {c[key]!r}")
    if c["dayfirst"] is not None and not isinstance(c["dayfirst"], bool):
        raise ConfigError(f"config key 'dayfirst' must be true or false, got {c['dayfirst']!r}")
    for key, choices in _CHOICES.items():
        c[key] = _choice(key, c[key], choices)
    if c["criterion"] == "validation":
        raise ConfigError("config key 'criterion': 'validation' needs a validation log per source, which a batch does "
                          "not have; use holdout, cv or an in-sample criterion")
    c["max_gap"] = _number("max_gap", c["max_gap"])
    c["resample"] = _number("resample", c["resample"])
    c["order"] = _order(c["order"])
    c["orders"] = _orders(c["orders"])
    c["delays"] = _delays(c["delays"])
    c["feedthrough"] = _feedthrough(c["feedthrough"])
    c["repeat"] = _number("repeat", c["repeat"], integer=True, minimum=1)
    c["preprocessing"] = _preprocessing(c["preprocessing"])
    c["uncertainty"] = _uncertainty(c["uncertainty"])
    return c


def load_config(config) -> dict:
    """A configuration from a TOML file (path) or a dict, checked (:func:`check_config`)."""
    if isinstance(config, (str, Path)):
        import tomllib

        path = Path(config)
        try:
            with open(path, "rb") as fh:
                raw = tomllib.load(fh)
        except FileNotFoundError:
            raise FileNotFoundError(f"config file {str(path)!r} does not exist") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config file {str(path)!r} is not valid TOML: {exc}") from None
        except UnicodeDecodeError as exc:
            raise ConfigError(f"config file {str(path)!r} is not UTF-8 text: {exc}") from None
        try:
            return check_config(raw)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    return check_config(dict(config))


def config_digest(config: dict) -> str:
    """SHA-256 of the checked configuration's canonical JSON (key order does not matter)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()
