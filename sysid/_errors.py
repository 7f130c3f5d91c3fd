"""Exceptions of the toolbox.

Every error names the argument (or file, row and column), what was expected and what came.  They subclass the
built-in exception a caller would catch anyway, so ``except ValueError`` keeps working.
"""

__all__ = ["SysidError", "DataError", "SolverError", "IllConditionedWarning"]


class SysidError(Exception):
    """Base class of the toolbox's own exceptions."""


class DataError(SysidError, ValueError):
    """Data that cannot be used as asked: unreadable file, bad cell, wrong sampling, unexcited input, ...

    The CLI maps it to exit code 1 (usage errors exit with 2).
    """


class SolverError(SysidError, RuntimeError):
    """A numerical solver (cvxpy, least squares, ...) did not return a usable solution; the message carries its status."""


class IllConditionedWarning(UserWarning):
    """A computation was carried out but its result is numerically fragile (say why in the message)."""
