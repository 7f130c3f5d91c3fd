"""sysid: identification for control of process plants.

The data flow, and where each step lives:

* **data** -- plant log (CSV) -> :func:`read_csv` -> :class:`IOData` (names, units, ``dt``, preprocessing
  history); :func:`inspect_csv` describes a log, :func:`write_csv` writes one back; experiments are lists
  (:func:`as_experiments`); :func:`history_scaling` recovers the eq. (18) scaling from a history.
* **test signals** for the plant test -- :func:`gbn` (Tulleken's generalised binary noise with Zhu's and
  Tulleken's design rules, :func:`gbn_design`, :data:`GBN_RULES`), :func:`gbn_spectrum`, :func:`prbs`,
  :func:`rbs`, :func:`multisine` (:class:`Multisine`).
* **preprocessing**, each step returning a new :class:`IOData` -- :func:`shift`, :func:`estimate_delays`
  (:class:`DelayEstimate`), :func:`remove_means`, :func:`detrend`, :func:`scale`, :func:`highpass`
  (:func:`highpass_filter`), :func:`decimate`, :func:`resample`; :func:`apply_history` repeats a recorded chain
  on other data (a validation run).
* **estimation** (:mod:`sysid.estimation`) -- :func:`select_order` (the automatic path: structure and order on
  held-out data, FOE and the classical criteria beside it; :class:`OrderSelection`, :class:`OrderWarning`);
  :func:`estimate_obf` (GOBF output-error models, regularised, poles per input or a basis shared by all inputs;
  :class:`OBFResult`), :func:`obf_basis`; :func:`estimate_subspace` (N4SID, MOESP, CVA; :class:`SubspaceResult`);
  :func:`estimate_arx` (:class:`ARXResult`); every result is an :class:`EstimationResult`; frequency responses with confidence regions
  (:class:`FrequencyResponse`, also :class:`OBFFrequencyResponse`).
  Models are python-control objects, stored with :func:`save_model` / :func:`load_model` (:func:`add_io_delay`).
* **validation** -- :func:`compare` (:class:`CompareResult`; several models: :class:`CompareSet`), :func:`residual_tests` (:class:`ResidualTestResult`).
* **reduction** -- :func:`fit_frequency_response` (:class:`FrequencyFitResult`), :func:`reduce_model`
  (:class:`ReductionResult`).
* **uncertainty** -- :func:`invalidate` and :func:`invalidation_curve` (Poolla et al. 1994;
  :class:`InvalidationResult`, :class:`InvalidationCurve`, :class:`ConsistencyCertificate` (its central
  extension :class:`CertifiedExtension`),
  :class:`InvalidationWitness`), :func:`frequency_bounds` (:class:`FrequencyBounds`), :func:`delay_bound`,
  :func:`delay_weight`, :func:`delay_cover` (:class:`DelayCover`), :func:`combine_uncertainty`, :func:`fit_weight`
  (:class:`WeightFit`), :func:`weight_response`, :func:`check_weight`, :func:`plot_weight`, :func:`save_weight` /
  :func:`load_weight` (:data:`WEIGHT_FORMAT`).
* **fleets of logs** (:mod:`sysid.batch`) -- :func:`sysid.batch.fit_many` (every log of a campaign on Dask, one
  row per log, resumable) and :func:`sysid.batch.monte_carlo`.
* **the paper's own numbers** -- :mod:`sysid.paper`; errors -- :class:`SysidError`, :class:`DataError`,
  :class:`SolverError`, :class:`IllConditionedWarning`.

The design of robust low-order controllers from model and weight is the separate package :mod:`design`.  The
``sysid`` console script (:mod:`sysid.cli`) offers the same steps from the shell.

Importing :mod:`sysid` registers a pickle reducer for ``control.StateSpace`` (python-control 0.10 models hold a
lambda and do not pickle otherwise), so models and results can be sent to worker processes.
"""
from __future__ import annotations

from ._errors import DataError, IllConditionedWarning, SolverError, SysidError
from ._data import IOData, as_experiments, history_scaling, jsonable
from ._io import LogInfo, inspect_csv, read_csv, write_csv
from ._signals import GBN_RULES, GBNDesign, Multisine, gbn, gbn_design, gbn_spectrum, multisine, prbs, rbs
from ._preprocess import (DelayEstimate, apply_history, decimate, detrend, estimate_delays, highpass,
                          highpass_filter, remove_means, resample, scale, shift)
from .estimation import (ARXResult, EstimationResult, FrequencyResponse, OBFFrequencyResponse, OBFResult, OrderSelection, OrderWarning,
                         OverfitWarning, SubspaceResult, estimate_arx, estimate_obf, estimate_subspace, obf_basis,
                         select_order)
from ._modelio import add_io_delay, load_model, save_model
from ._validation import CompareResult, CompareSet, ResidualTestResult, compare, residual_tests
from ._freqfit import FrequencyFitResult, ReductionResult, fit_frequency_response, reduce_model
from ._delay import DelayCover, delay_bound, delay_cover, delay_weight
from ._invalidation import (CertifiedExtension, ConsistencyCertificate, FrequencyBounds, InvalidationCurve, InvalidationResult,
                            InvalidationWitness, estimate_noise_bound, frequency_bounds, invalidate,
                            invalidation_curve)
from ._weights import (WEIGHT_FORMAT, WeightFit, check_weight, combine_uncertainty, fill_uninformed, fit_weight,
                       load_weight, load_weight_samples, plot_weight, save_weight, weight_response)
from ._uncertainty import UncertaintyWeight, informed_band, uncertainty_weight, weight_grid
from . import paper
from . import datasets
from . import batch

__version__ = "0.1.0"

__all__ = [
    # errors
    "SysidError", "DataError", "SolverError", "IllConditionedWarning",
    # data
    "IOData", "as_experiments", "history_scaling", "jsonable", "read_csv", "write_csv", "inspect_csv", "LogInfo",
    # test signals
    "gbn", "gbn_spectrum", "gbn_design", "GBNDesign", "GBN_RULES", "prbs", "rbs", "multisine", "Multisine",
    # preprocessing
    "shift", "estimate_delays", "DelayEstimate", "remove_means", "detrend", "scale", "highpass", "highpass_filter",
    "decimate", "resample", "apply_history",
    # estimation, order, model files
    "obf_basis", "estimate_obf", "OBFResult", "OBFFrequencyResponse", "FrequencyResponse", "estimate_subspace",
    "SubspaceResult", "estimate_arx", "ARXResult", "EstimationResult", "select_order", "OrderSelection", "OrderWarning",
    "OverfitWarning",
    "save_model", "load_model", "add_io_delay",
    # validation
    "compare", "residual_tests", "CompareResult", "CompareSet", "ResidualTestResult",
    # reduction
    "fit_frequency_response", "reduce_model", "FrequencyFitResult", "ReductionResult",
    # uncertainty
    "invalidate", "invalidation_curve", "frequency_bounds", "estimate_noise_bound", "InvalidationResult",
    "InvalidationCurve",
    "ConsistencyCertificate", "CertifiedExtension", "InvalidationWitness", "FrequencyBounds", "delay_bound", "delay_weight",
    "delay_cover", "DelayCover", "combine_uncertainty", "fit_weight", "WeightFit", "save_weight", "load_weight",
    "load_weight_samples", "fill_uninformed", "uncertainty_weight", "UncertaintyWeight", "weight_grid", "informed_band",
    "weight_response", "plot_weight", "check_weight", "WEIGHT_FORMAT",
    # the paper
    "paper",
    "datasets",
    "batch",
]
