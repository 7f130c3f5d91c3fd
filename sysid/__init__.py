"""sysid: identification for control of process plants.

The data flow, and where each step lives:

* plant log (CSV) -> :func:`read_csv` -> :class:`IOData` (names, units, ``dt``, preprocessing history)
* test signals for the plant test: :func:`gbn`, :func:`gbn_spectrum`, :func:`prbs`, :func:`multisine`
* preprocessing, each returning a new :class:`IOData`: :func:`shift`, :func:`estimate_delays`,
  :func:`remove_means`, :func:`detrend`, :func:`scale`, :func:`highpass`, :func:`decimate`, :func:`resample`
* estimation: :func:`obf_basis`, :func:`estimate_obf` (GOBF output-error models), :func:`select_order` (FOE and
  classical criteria); models are python-control objects, saved with :func:`save_model` / :func:`load_model`
* validation: :func:`compare`, :func:`residual_tests`
* reduction: :func:`fit_frequency_response`, :func:`reduce_model`
* uncertainty: :func:`invalidate` (Poolla et al. 1994), :func:`frequency_bounds`, :func:`delay_bound`,
  :func:`delay_weight`, :func:`combine_uncertainty`, :func:`fit_weight`, :func:`save_weight`
* the paper's own numbers: :mod:`sysid.paper`

The design of robust low-order controllers from model and weight is the separate package :mod:`design`.
"""
from __future__ import annotations

import importlib
import importlib.util

__version__ = "0.1.0"

# Modules whose ``__all__`` make up the public API, in data-flow order.
_MODULES = ["_errors", "_data", "_io", "_signals", "_preprocess", "_obf", "_modelio", "_order", "_validation",
            "_freqfit", "_delay", "_invalidation", "_weights"]

__all__: list[str] = ["paper"]
for _m in _MODULES:
    if importlib.util.find_spec(f"{__name__}.{_m}") is None:  # transitional: module not written yet
        continue
    try:  # transitional while modules are being written in parallel; becomes strict imports
        _mod = importlib.import_module(f"{__name__}.{_m}")
        _names = [n for n in _mod.__all__ if hasattr(_mod, n)]
    except Exception as _exc:  # noqa: BLE001
        import warnings
        warnings.warn(f"sysid.{_m} failed to import: {_exc!r}", ImportWarning, stacklevel=1)
        continue
    for _name in _names:
        globals()[_name] = getattr(_mod, _name)
        __all__.append(_name)

from . import paper  # noqa: E402
