"""Stopping a run on SIGINT / SIGTERM at the next communication-step boundary.

A signal handler that raises (Python's default ``KeyboardInterrupt``) can fire anywhere: inside an
FMU's own Python code (pythonfmu runs it in the host's interpreter), where it becomes an
``fmi2DoStep`` failure, or between the master's calls, where it skips the clean-up and loses the
results -- and once in a while it left an instance half-freed (a heap corruption). Here the handler
only records which signal arrived; the step loop reads that record before every step and stops
cleanly: every instance is terminated and freed, the rows recorded so far are returned with status
``'interrupted'`` and an :class:`~.errors.Interrupted` error naming the signal and the time.

``with stop_on_signals(): ...`` installs the handlers (main thread only; a signal that was ignored
when the scope was entered, as for a background job, stays ignored) and restores the previous ones
on exit. Scopes nest: only the outermost one installs and resets. :func:`stop_requested` is what the
step loop reads (the signal's name, or None); :func:`request_stop` sets it without a signal.
"""
from __future__ import annotations

import contextlib
import signal
import threading

#: the signals a run stops on, and the exit status a command line gives for each (128 + number)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

class StopFlag:
    """``signal``: the name of the signal that asked the run to stop ('SIGINT', 'SIGTERM'), or None.
    The step loop reads this attribute once per step (tens of nanoseconds)."""

    __slots__ = ("signal", "depth", "last")

    def __init__(self):
        self.signal: str | None = None
        self.depth = 0
        self.last: str | None = None    # the signal that stopped the last outermost scope (None: none)


#: the process's one stop flag
STOP = StopFlag()


def stop_requested() -> str | None:
    """The name of the signal that asked the current run to stop, or None."""
    return STOP.signal


def request_stop(name: str = "SIGINT") -> None:
    """Ask the run in progress to stop at its next step boundary (what the signal handler does)."""
    STOP.signal = name


def _handler(signum, frame) -> None:
    STOP.signal = signal.Signals(signum).name


def install_stop_handlers(force: bool = False) -> None:
    """Install the flag-setting handlers for good (a process that exists for one run: the watchdog's
    child). ``force``: also for signals that are ignored now."""
    for sig in STOP_SIGNALS:
        if force or signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, _handler)


@contextlib.contextmanager
def stop_on_signals():
    """Within the block, SIGINT and SIGTERM ask the run to stop (see the module docstring)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    outer = STOP.depth == 0
    previous = {}
    if outer:
        STOP.signal = STOP.last = None
        for sig in STOP_SIGNALS:
            old = signal.getsignal(sig)
            if old is signal.SIG_IGN or old is None:
                continue
            previous[sig] = old
            signal.signal(sig, _handler)
    STOP.depth += 1
    try:
        yield
    finally:
        STOP.depth -= 1
        for sig, old in previous.items():
            signal.signal(sig, old)
        if outer:
            STOP.last = STOP.signal
            STOP.signal = None   # the interrupted run has reported it; later runs start afresh


def exit_status(signal_name: str | None) -> int:
    """The exit status of a command stopped by ``signal_name``: 128 + its number (130 SIGINT, 143 SIGTERM)."""
    try:
        return 128 + int(signal.Signals[signal_name]) if signal_name else 128 + int(signal.SIGINT)
    except KeyError:
        return 128 + int(signal.SIGINT)
