"""Estimation: from a preprocessed :class:`sysid.IOData` to a python-control model and its uncertainty.

Every estimator returns a subclass of :class:`EstimationResult` (``model``, ``fit_percent``, ``residuals``,
``frequency_response``, ``to_continuous``, ``summary``, ``to_dataframe``, ``plot``, ``notes``; :mod:`._result`).  Where each piece lives:

* ``_basis`` -- orthonormal basis functions of a pole set (:func:`obf_basis`), their regressors;
* ``_structure`` -- the GOBF model structures: poles per input, or one basis shared by all inputs;
* ``_lsq`` -- the least-squares problem (experiments, delays, feedthrough, nuisance columns) and its solution;
* ``_regularise`` -- the empirical-Bayes (TC-kernel) prior on the coefficients and its marginal likelihood;
* ``_poles`` -- the coordinates of the automatic pole search (every value a stable pole set);
* ``_varpro`` -- variable projection and the Levenberg-Marquardt refinement of the poles;
* ``_polecov`` -- the covariance of searched poles and its share of the confidence regions;
* ``_search`` -- the stage-wise pole search and its criteria;
* ``_obf`` -- :func:`estimate_obf` and :class:`OBFResult`;
* ``_subspace`` -- :func:`estimate_subspace` (N4SID, MOESP, CVA) and :class:`SubspaceResult`;
* ``_arx`` -- :func:`estimate_arx` and :class:`ARXResult`, the baseline;
* ``_ssfilter`` -- state sequences of state-space models without a loop over samples;
* ``_holdout`` -- held-out parts of a record and simulation fits on them;
* ``_auto`` -- the candidates of the automatic path (structures, feedthrough, dead times) and their refit;
* ``_order`` -- :func:`select_order` and :class:`OrderSelection`;
* ``_result`` -- what every estimator returns (:class:`FrequencyResponse`).
"""
from ._basis import obf_basis
from ._result import EstimationResult, FrequencyResponse, OBFFrequencyResponse
from ._obf import OBFResult, OverfitWarning, estimate_obf
from ._subspace import SubspaceResult, estimate_subspace
from ._arx import ARXResult, estimate_arx
from ._order import OrderSelection, OrderWarning, select_order

__all__ = ["obf_basis", "estimate_obf", "OBFResult", "estimate_subspace", "SubspaceResult", "estimate_arx",
           "ARXResult", "EstimationResult", "FrequencyResponse", "OBFFrequencyResponse", "select_order", "OrderSelection",
           "OrderWarning", "OverfitWarning"]
