"""Monte Carlo studies on the batch engine: :func:`monte_carlo`.

Run ``k`` draws a random record with ``simulate(rng_k)`` and estimates from it with ``estimate(data)``.  The random
generators come from one ``numpy.random.SeedSequence(seed)`` spawned into ``n_runs`` children, so run ``k`` sees the
same random numbers whatever the number of workers, the order in which they finish, or ``client="serial"``.  Both
functions must be picklable (module-level functions, or closures of picklable values) and pure: what they return
depends on their arguments only.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .._util import check_int
from ._engine import open_client
from ._fit import one_line

__all__ = ["monte_carlo", "MonteCarloResult", "mc_task"]


def mc_task(simulate, estimate, entropy, runs) -> list:
    """Runs *runs* of a study: ``[(run, status, value, reason, seconds), ...]``; an error in one run is its row."""
    out = []
    for k in runs:
        t0 = time.perf_counter()
        try:
            rng = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(k,)))
            value = estimate(simulate(rng))
            out.append((k, "ok", value, "", time.perf_counter() - t0))
        except Exception as exc:  # noqa: BLE001 -- a failed run is reported, the study goes on
            out.append((k, "error", None, one_line(exc), time.perf_counter() - t0))
    return out


@dataclass
class MonteCarloResult:
    """Result of :func:`monte_carlo`.

    Attributes
    ----------
    results : list
        ``estimate``'s value per run, in run order (``None`` where the run failed).
    status : list of str
        ``"ok"`` or ``"error"`` per run.
    errors : list of str
        The one-line reason per run (``""`` where it succeeded).
    seconds : ndarray
        Time of each run (simulation and estimation) [s].
    seed : int
        The study's seed: run ``k`` uses ``SeedSequence(seed, spawn_key=(k,))``.
    wall_time : float
        Elapsed time of the whole study [s].
    """

    results: list
    status: list
    errors: list
    seconds: np.ndarray
    seed: int
    wall_time: float
    where: str = "serial"
    notes: list = field(default_factory=list)

    @property
    def n_runs(self) -> int:
        return len(self.results)

    @property
    def n_ok(self) -> int:
        return sum(s == "ok" for s in self.status)

    @property
    def values(self) -> list:
        """The values of the runs that succeeded, in run order."""
        return [r for r, s in zip(self.results, self.status) if s == "ok"]

    def to_dataframe(self) -> pd.DataFrame:
        """One row per run: ``run``, ``status``, ``reason``, ``seconds`` and the value (a dict of scalars gives one
        column per key, anything else a ``value`` column)."""
        base = pd.DataFrame({"run": np.arange(self.n_runs), "status": self.status, "reason": self.errors,
                             "seconds": self.seconds})
        if self.results and all(isinstance(r, dict) for r in self.values) and self.values:
            vals = pd.DataFrame([r if isinstance(r, dict) else {} for r in self.results])
            return pd.concat([base, vals], axis=1)
        return base.assign(value=self.results)

    def summary(self) -> str:
        lines = [f"Monte Carlo study: {self.n_runs} runs ({self.where}), {self.n_ok} ok, "
                 f"{self.n_runs - self.n_ok} failed; {self.wall_time:.2f} s in all, median run "
                 f"{np.median(self.seconds) if self.n_runs else float('nan'):.3g} s; seed {self.seed}"]
        failed = [(k, e) for k, (s, e) in enumerate(zip(self.status, self.errors)) if s != "ok"]
        for k, e in failed[:5]:
            lines.append(f"  run {k}: {e}")
        if len(failed) > 5:
            lines.append(f"  ... and {len(failed) - 5} more failed runs")
        lines += [f"Note: {n}" for n in self.notes]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def plot(self, column: str | None = None, ax=None):
        """Histogram of one numeric column of :meth:`to_dataframe` (default: the first after ``seconds``)."""
        import matplotlib.pyplot as plt

        df = self.to_dataframe()
        df = df[df["status"] == "ok"]
        numeric = [c for c in df.columns if c not in ("run", "status", "reason", "seconds")
                   and pd.api.types.is_numeric_dtype(df[c])]
        if column is None:
            column = numeric[0] if numeric else "seconds"
        if column not in df.columns:
            raise ValueError(f"column must be one of {list(df.columns)}, got {column!r}")
        if ax is None:
            _, ax = plt.subplots(figsize=(5, 3.5))
        ax.hist(df[column].astype(float), bins=min(30, max(5, len(df) // 4)), color="C0", alpha=0.8)
        ax.set_xlabel(column + (" [s]" if column == "seconds" else ""))
        ax.set_ylabel("runs")
        ax.set_title(f"{len(df)} Monte Carlo runs")
        return ax


def _chunks(n_runs: int, chunk: int) -> list[range]:
    return [range(a, min(a + chunk, n_runs)) for a in range(0, n_runs, chunk)]


def monte_carlo(simulate, estimate, n_runs: int, *, client=None, seed: int = 0, workers: int | None = None,
                chunk: int | None = None, host: str = "127.0.0.1", timeout: float = 10.0,
                say=None) -> MonteCarloResult:
    """Repeat ``estimate(simulate(rng))`` over *n_runs* independent random generators, on Dask.

    Parameters
    ----------
    simulate : callable
        ``simulate(rng) -> data`` with ``rng`` a ``numpy.random.Generator``: one random record.
    estimate : callable
        ``estimate(data) -> value``: whatever the study collects (a dict of scalars gives a table column per key).
    n_runs : int
        Number of runs (>= 1).
    client : None, str, distributed.Client or "serial"
        Where the runs go (:mod:`sysid.batch._engine`); default an embedded local cluster.
    seed : int
        Seed of the study: run ``k`` uses ``SeedSequence(seed, spawn_key=(k,))``, the ``k``-th child of
        ``SeedSequence(seed).spawn``.
    workers : int, optional
        Worker processes of the embedded local cluster.
    chunk : int, optional
        Runs per task (default: about four tasks per worker, at most 50 runs each), to keep the scheduler's
        per-task overhead small against short runs.
    host : str
        Interface the embedded local cluster binds to (default the loopback).
    timeout : float
        Seconds a scheduler given by address has to answer.
    say : callable, optional
        Receives one line about the cluster.

    Returns
    -------
    MonteCarloResult
    """
    n_runs = check_int("n_runs", n_runs, minimum=1)
    seed = check_int("seed", seed, minimum=0)
    if not callable(simulate) or not callable(estimate):
        raise TypeError("simulate and estimate must be callables: simulate(rng) -> data, estimate(data) -> value")
    t0 = time.perf_counter()
    with open_client(client, workers=workers, host=host, timeout=timeout, say=say) as c:
        if c is None:
            rows, where = mc_task(simulate, estimate, seed, range(n_runs)), "serial"
        else:
            n_w = max(1, len(c.scheduler_info().get("workers", {})))
            size = check_int("chunk", chunk, minimum=1) if chunk is not None else max(1, min(50, -(-n_runs // (4 * n_w))))
            futures = [c.submit(mc_task, simulate, estimate, seed, r, pure=False) for r in _chunks(n_runs, size)]
            rows = [row for part in c.gather(futures) for row in part]
            where = f"Dask, {n_w} workers, {len(futures)} tasks"
    rows.sort(key=lambda r: r[0])
    return MonteCarloResult(results=[r[2] for r in rows], status=[r[1] for r in rows], errors=[r[3] for r in rows],
                            seconds=np.array([r[4] for r in rows]), seed=seed, wall_time=time.perf_counter() - t0,
                            where=where)
