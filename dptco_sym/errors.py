"""The kinds of failure a user can meet, mapped to exit codes by the CLI.

* :class:`InputError` (and its subclasses :class:`ScenarioError`, :class:`SettingError`,
  :class:`ModelError`): bad input, one line naming the file or flag, the key, what was
  expected and what was given; exit code 2.
* :class:`ComputationError`: a failed computation (integrator, NLP) with a readable reason and
  whatever was computed so far; exit code 1.
* :class:`Interrupted`: SIGINT or SIGTERM; carries the partial result; exit code 128 + signal
  (130 for SIGINT, 143 for SIGTERM).
"""
from __future__ import annotations

import contextlib
import contextvars
import signal
from dataclasses import dataclass


class InputError(ValueError):
    """Bad input of any origin (scenario file, command-line flag, settings); exit code 2."""


class ScenarioError(InputError):
    """Bad input: names the file, the key and what was expected (exit code 2)."""

    def __init__(self, file: str, key: str, expected: str, got: object = None):
        self.file, self.key, self.expected, self.got = file, key, expected, got
        msg = f"{file}: {key}: expected {expected}"
        if got is not None:
            msg += f", got {_short(got)}"
        super().__init__(msg)


class SettingError(ScenarioError):
    """A bad value of a settings field or command-line flag.

    ``key`` names the field and, where one exists, the flag that sets it
    (``"physical_stop (--stop-distance)"``); the "file" part is ``<command line>``.
    """

    def __init__(self, key: str, expected: str, got: object = None, where: str = "<command line>"):
        super().__init__(where, key, expected, got)


class ModelError(InputError):
    """A model that violates the paper's Properties 1-3 (exit code 2 from the CLI)."""


class ComputationError(RuntimeError):
    """A failed computation (integrator, NLP): a readable reason (exit code 1).

    ``partial`` carries whatever was computed before the failure.
    """

    def __init__(self, reason: str, partial: object = None):
        self.reason, self.partial = reason, partial
        super().__init__(reason)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM received; ``partial`` carries what was computed before it.

    A subclass of KeyboardInterrupt, so code that already stops cleanly on Ctrl-C stops
    the same way on SIGTERM. ``exit_code`` is the shell's 128 + signal number.
    """

    def __init__(self, signum: int = signal.SIGINT, partial: object = None):
        self.signum, self.partial = int(signum), partial
        super().__init__(self.signal_name)

    @property
    def signal_name(self) -> str:
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    def with_partial(self, partial: object) -> Interrupted:
        return Interrupted(self.signum, partial)


def interrupt_signal(exc: BaseException) -> int:
    """The signal number behind a KeyboardInterrupt (SIGINT unless it is an :class:`Interrupted`)."""
    return exc.signum if isinstance(exc, Interrupted) else int(signal.SIGINT)


def _short(got: object, limit: int = 200) -> str:
    """repr of a given value, cut to ``limit`` characters (a message stays one readable line)."""
    try:
        text = repr(got)
    except Exception:  # noqa: BLE001 - a value whose repr fails is still reported
        text = f"<{type(got).__name__}>"
    text = text.replace("\n", "\\n")
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass
class SignalLog:
    """The last SIGINT/SIGTERM a handler saw while one command runs. CasADi reports an interrupt
    inside its own calls as a RuntimeError mentioning KeyboardInterrupt, which loses the signal
    number; the CLI's handler records it here. The CLI opens one log per command
    (:func:`signal_log`); outside one, nothing is recorded."""

    signum: int | None = None

    def note(self, signum: int | None) -> None:
        self.signum = None if signum is None else int(signum)


_CURRENT_LOG: contextvars.ContextVar[SignalLog | None] = contextvars.ContextVar("dptco_signal_log", default=None)


@contextlib.contextmanager
def signal_log():
    """A fresh :class:`SignalLog` for the duration of one command (the context the handlers and
    :func:`as_interrupt` read)."""
    log = SignalLog()
    token = _CURRENT_LOG.set(log)
    try:
        yield log
    finally:
        _CURRENT_LOG.reset(token)


def pending_signal() -> int | None:
    """The signal noted since the current command started, if any."""
    log = _CURRENT_LOG.get()
    return None if log is None else log.signum


def as_interrupt(exc: BaseException) -> Interrupted | None:
    """The :class:`Interrupted` behind ``exc``: itself, a plain KeyboardInterrupt, or CasADi's
    RuntimeError for an interrupted call; None for any other exception."""
    if isinstance(exc, Interrupted):
        return exc
    if isinstance(exc, KeyboardInterrupt):
        return Interrupted(pending_signal() or signal.SIGINT)
    if isinstance(exc, RuntimeError) and ("KeyboardInterrupt" in str(exc) or pending_signal() is not None):
        # CasADi turns an interrupt inside its call into a RuntimeError (e.g. CV_RHSFUNC_FAIL)
        return Interrupted(pending_signal() or signal.SIGINT)
    if isinstance(exc, SystemError):   # raised by the handler inside a C extension's callback
        inner = exc.__cause__ or exc.__context__
        if inner is not None and inner is not exc:
            return as_interrupt(inner)
    return None


class BudgetError(InputError):
    """An input whose cost exceeds its budget (time, size): refused with the reason (exit code 2)."""
