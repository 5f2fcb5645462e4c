"""User errors of the ``copskin`` command, and the argument checks that raise them.

A :class:`UsageError` is a mistake of the person at the keyboard — a bad value, a missing
file, the wrong kind of directory, an unknown name — as opposed to a bug. Verbs raise it
before they start work; :func:`copskin.cli.main` catches it (and only it) and prints one line,
``copskin VERB: error: <message>``, to stderr with exit code 2 (``--debug``: the traceback).
The message names the argument as the user typed it and says what was expected.

:class:`Parser` gives argparse's own errors (a malformed command line) the same one-line form
and exit code. The checks here (argparse ``type=`` functions and path checks) only look: they
create, open for writing or delete nothing, so a verb that fails them has written nothing.
Standard library only, so any layer may import it.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from pathlib import Path

__all__ = ["UsageError", "Parser", "user_input", "positive_int", "nonnegative_int", "positive_float",
           "nonnegative_float", "port", "input_file", "run_dir", "output_file", "output_dir"]


class UsageError(Exception):
    """A user error: the message names the argument and what was expected (one line)."""

    def __str__(self) -> str:
        # one line whatever the wrapped message held
        return " ".join(super().__str__().split())


class Parser(argparse.ArgumentParser):
    """``argparse`` with the project's error style: a malformed command line prints one line,
    ``<prog>: error: <message>`` (no usage block; ``--help`` has it), and exits 2. Every parser
    records its ``prog`` (``copskin calibrate fit``) so that :func:`copskin.cli.main` can name the verb of a
    :class:`~copskin.errors.UsageError`, and takes ``--debug``. Sub-parsers (``add_subparsers``)
    are of this class too."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.set_defaults(_prog=self.prog)
        # SUPPRESS: a sub-parser that did not see --debug does not reset the one before the verb
        self.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                          help="on an error, show the Python traceback")

    def error(self, message: str, prog: str | None = None):
        prog = prog or self.prog
        self.exit(2, f"{prog}: error: {' '.join(message.split())} (see {prog} --help)\n")

    def parse_args(self, args=None, namespace=None):
        # as argparse's, but an unknown argument is reported by the verb that did not know it
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}", prog=getattr(ns, "_prog", None))
        return ns


@contextlib.contextmanager
def user_input(what: str, errors: tuple[type[BaseException], ...] = (ValueError,), fields: dict | None = None):
    """Turn ``errors`` raised inside the block into a :class:`UsageError` prefixed by ``what``
    (the argument, e.g. ``"--set"`` or ``"DATA c.h5"``). ``fields`` maps the field names that
    lower layers start their messages with (``"rate: expected ..."``) to the flags the user
    typed (``"--rate"``): such a message is reported under its flag instead. Wrap only the
    reading or checking of what the user gave (loading their file, building a config from their
    values), never the work itself: there, the same exception is a bug and keeps its traceback."""
    try:
        yield
    except errors as exc:
        msg = str(exc)
        head, sep, rest = msg.partition(":")
        if fields and sep and head.strip() in fields:
            raise UsageError(f"{fields[head.strip()]}:{rest}") from exc
        raise UsageError(f"{what}: {msg}") from exc


# --- argparse types: argparse reports "argument --flag: <message>" and exits 2 -------------------
def _number(text: str, kind, what: str):
    try:
        v = kind(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if kind is float and v != v:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return v


def positive_int(text: str) -> int:
    v = _number(text, int, "an integer >= 1")
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return v


def nonnegative_int(text: str) -> int:
    v = _number(text, int, "an integer >= 0")
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return v


def positive_float(text: str) -> float:
    v = _number(text, float, "a finite number > 0")
    if not 0 < v < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def nonnegative_float(text: str) -> float:
    v = _number(text, float, "a finite number >= 0")
    if not 0 <= v < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


def port(text: str) -> int:
    """A TCP port, 0 (any free port) to 65535."""
    v = _number(text, int, "a TCP port 0..65535")
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"expected a TCP port 0..65535, got {text!r}")
    return v


# --- paths: named as the user typed them ------------------------------------------------------
def input_file(path, flag: str) -> Path:
    """``path`` must be an existing regular file."""
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{flag} {path}: no such file")
    if p.is_dir():
        raise UsageError(f"{flag} {path}: is a directory, expected a file")
    return p


def run_dir(path, flag: str = "RUN", need: tuple[str, ...] = ("run.yaml",)) -> Path:
    """``path`` must be a training run directory: it exists and holds every file of ``need``
    (``"model_*.pt"``: at least one checkpoint)."""
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{flag} {path}: no such directory; expected a run directory (from copskin train)")
    if not p.is_dir():
        raise UsageError(f"{flag} {path}: not a directory; expected a run directory (from copskin train)")
    for name in need:
        if not (any(p.glob(name)) if "*" in name else (p / name).is_file()):
            raise UsageError(f"{flag} {path}: not a run directory (no {name}); expected a directory made by "
                             f"copskin train")
    return p


def _writable_ancestor(p: Path, flag: str, path) -> None:
    """The nearest existing ancestor of ``p`` must be a directory we may write into (the rest
    of the way can be created)."""
    a = p.parent
    while not a.exists() and a != a.parent:
        a = a.parent
    if not a.is_dir():
        raise UsageError(f"{flag} {path}: cannot be created, {a} is not a directory")
    if not os.access(a, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {path}: cannot be created, {a} is not writable")


def output_file(path, flag: str) -> Path:
    """``path`` can be written as a file: not a directory, inside a writable directory (or one
    that can be made)."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{flag} {path}: is a directory, expected a file path")
    if p.exists():
        if not os.access(p, os.W_OK):
            raise UsageError(f"{flag} {path}: exists and is not writable")
        return p
    _writable_ancestor(p, flag, path)
    return p


def output_dir(path, flag: str) -> Path:
    """``path`` is a directory we can write into, or one that can be made."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise UsageError(f"{flag} {path}: not a directory")
        if not os.access(p, os.W_OK | os.X_OK):
            raise UsageError(f"{flag} {path}: directory not writable")
        return p
    _writable_ancestor(p, flag, path)
    return p
