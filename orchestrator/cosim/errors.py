"""Errors of the co-simulation layer: one base class, structured subclasses.

Messages name the FMU instance, the simulation time, the FMI call and status, or -- for
configuration problems -- list every problem found so a user can fix them in one pass.
"""
from __future__ import annotations

from typing import Sequence

STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")


class CosimError(Exception):
    """Base class of all errors raised by ``auvcosim.orchestrator``."""


class ConfigurationError(CosimError, ValueError):
    """A system description, scenario or interface is invalid; ``problems`` lists every problem."""

    def __init__(self, problems: Sequence[str] | str, what: str = "configuration"):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        self.what = what
        if len(self.problems) == 1:
            msg = f"invalid {what}: {self.problems[0]}"
        else:
            msg = f"invalid {what}: {len(self.problems)} problems\n" + "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(msg)


class ArchiveError(CosimError, ValueError):
    """An FMU or SSP archive is unsafe or malformed (path traversal, links, zip bomb, missing file)."""


class SimulationError(CosimError):
    """A run stopped before its stop time. ``time`` is the simulation time of the failure and
    ``instance`` the FMU instance responsible (None if the master itself failed)."""

    def __init__(self, message: str, *, instance: str | None = None, time: float | None = None,
                 log: Sequence[str] = ()):
        self.instance = instance
        self.time = time
        self.log = list(log)
        text = message
        if self.log:
            text += "\n  FMU log:\n" + "\n".join(f"    {line}" for line in self.log[-20:])
        super().__init__(text)


class FMUCallError(SimulationError):
    """An FMI call returned discard, error or fatal, or raised."""

    def __init__(self, instance: str, function: str, status: int, time: float, log: Sequence[str] = (),
                 detail: str = ""):
        self.function = function
        self.status = status
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
        msg = f"FMU {instance!r}: {function} returned {label} (status {status}) at t = {time:g} s"
        if detail:
            msg += f": {detail}"
        super().__init__(msg, instance=instance, time=time, log=log)


class DivergenceError(SimulationError):
    """A recorded variable became non-finite or left its configured bound."""

    def __init__(self, instance: str, variable: str, value: float, time: float, bound: float | None = None,
                 log: Sequence[str] = ()):
        self.variable = variable
        self.value = value
        self.bound = bound
        why = "is not finite" if bound is None else f"exceeds its bound |{variable}| <= {bound:g}"
        super().__init__(f"divergence: {instance}.{variable} = {value!r} {why} at t = {time:g} s",
                         instance=instance, time=time, log=log)


class StepTimeoutError(SimulationError):
    """An FMU call did not return within the configured step timeout."""
