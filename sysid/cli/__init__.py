"""The ``sysid`` command line.

Each module in this package defines ``register(subparsers)``, which adds one sub-command and sets its handler
through ``parser.set_defaults(func=...)``; the handler takes the parsed arguments and returns an exit code (or None
for 0).  Errors become one line on stderr: exit code 2 for usage errors (bad option values, including those
argparse finds, with a hint to ``--help``), 1 for data errors (unreadable or unusable files, naming the file; solver
failures).  Ctrl-C prints ``sysid: interrupted`` and exits with 130 (SIGTERM: ``sysid: terminated``, 143); no output
of the interrupted run remains (:class:`sysid.cli._common.OutputSet`).  ``--debug`` shows the traceback instead.
Text from files is shown with non-printable characters escaped.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import pkgutil
import signal
import sys
import threading

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse's parser with usage errors in one line, and a hint to ``--help`` instead of the usage text
    (sub-command parsers are of the same class)."""

    def error(self, message):
        from ._common import printable

        self.exit(2, f"{self.prog}: error: {printable(message)} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = _Parser(prog="sysid", description="Identification for control of process plants.")
    parser.add_argument("--version", action="version", version=f"sysid {__version__}",
                        help="print the version and exit")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_")):
        module = importlib.import_module(f"{__name__}.{mod}")
        module.register(sub)
    parser.commands = sorted(sub.choices)
    return parser


class _Terminated(BaseException):
    """Raised by the SIGTERM handler so that partly written outputs are removed before the process ends."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def _install_sigterm():
    if threading.current_thread() is not threading.main_thread():
        return None
    try:
        return signal.signal(signal.SIGTERM, _on_sigterm)
    except (ValueError, OSError):  # pragma: no cover
        return None


def _restore_sigterm(previous) -> None:
    if previous is not None:
        with contextlib.suppress(ValueError, OSError):
            signal.signal(signal.SIGTERM, previous)


def main(argv=None) -> int:
    """Entry point of the ``sysid`` console script; returns the exit code."""
    from .._errors import DataError, SolverError
    from ._common import printable

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        print(f"sysid: error: give a command ({', '.join(parser.commands)}) (see 'sysid --help')", file=sys.stderr)
        return 2
    previous = _install_sigterm()
    try:
        rc = args.func(args)
    except KeyboardInterrupt:  # Ctrl-C: temporaries are removed on the way out; one line, exit 130
        if args.debug:
            raise
        print("sysid: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        if args.debug:
            raise
        print("sysid: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except Exception as exc:  # one line, no traceback, unless --debug
        if args.debug:
            raise
        if isinstance(exc, (DataError, SolverError, OSError, UnicodeDecodeError)):
            code = 1
        elif isinstance(exc, (ValueError, TypeError, KeyError)):
            code = 2
        else:
            code = 1
        if isinstance(exc, MemoryError):
            msg = "out of memory"
        else:
            msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"sysid {args.command}: error: {printable(msg)}", file=sys.stderr)
        return code
    finally:
        _restore_sigterm(previous)
    return 0 if rc is None else int(rc)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
