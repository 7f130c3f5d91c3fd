"""Fleets of plant logs on Dask: batch identification and Monte Carlo studies.

* :func:`fit_many` -- every log of a campaign through reading, preprocessing, the automatic order selection and
  optionally the uncertainty weight; one row per log (``status`` ``ok`` / ``error`` with the reason), per-log
  results written whole into an output folder and keyed by content, so a killed batch resumes
  (:mod:`sysid.batch._fit`).
* :func:`monte_carlo` -- ``estimate(simulate(rng))`` over independent random generators
  (:mod:`sysid.batch._montecarlo`).
* The configuration (:func:`load_config`, a TOML file or a dict) and where the tasks run (:func:`open_client`: an
  embedded local cluster, a scheduler address, a client or ``"serial"``).

The guide is docs/batch.md; the ``sysid batch fit`` command offers :func:`fit_many` from the shell.
"""
from __future__ import annotations

from ._config import CONFIG_KEYS, PREPROCESSING_KEYS, UNCERTAINTY_KEYS, ConfigError, check_config, load_config
from ._engine import SchedulerUnreachable, open_client
from ._fit import fit_many, fit_task, model_digest, source_key
from ._montecarlo import MonteCarloResult, monte_carlo

__all__ = ["fit_many", "fit_task", "monte_carlo", "MonteCarloResult", "load_config", "check_config", "ConfigError",
           "CONFIG_KEYS", "PREPROCESSING_KEYS", "UNCERTAINTY_KEYS", "open_client", "SchedulerUnreachable",
           "model_digest", "source_key"]
