"""The data model of a co-simulation: components, connections, system, experiment, result.

Plain frozen records; nothing here loads an FMU. :class:`CosimResult` is what a run returns, with
its :class:`RunStatus`.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .errors import ConfigurationError, SimulationError

REAL, INTEGER, BOOLEAN, STRING = "Real", "Integer", "Boolean", "String"


class RunStatus(str, enum.Enum):
    """How a run ended. A ``str`` (``RunStatus.OK == "ok"``), printed and written as its value."""

    OK = "ok"                  # reached the stop time
    DISCARDED = "discarded"    # an FMU returned fmi2Discard: stopped cleanly
    ERROR = "error"            # an FMU call failed (error, fatal, an exception)
    DIVERGED = "diverged"      # a recorded value became non-finite or left its bound

    __str__ = str.__str__
    __format__ = str.__format__


class Algorithm(enum.Enum):
    GAUSS_SEIDEL = "gauss-seidel"
    JACOBI = "jacobi"

    @classmethod
    def parse(cls, value) -> "Algorithm":
        if isinstance(value, cls):
            return value
        try:
            return cls(str(value).lower().replace("_", "-"))
        except ValueError:
            raise ConfigurationError(f"algorithm = {value!r} is not one of {[a.value for a in cls]}") from None


@dataclass(frozen=True)
class Component:
    """One FMU instance: instance ``name``, path of the ``.fmu`` and start/parameter values."""

    name: str
    fmu: str
    parameters: Mapping[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """``start`` output (instance, variable) -> ``end`` input (instance, variable)."""

    start: tuple[str, str]
    end: tuple[str, str]

    def __str__(self) -> str:
        return f"{self.start[0]}.{self.start[1]} -> {self.end[0]}.{self.end[1]}"


@dataclass(frozen=True)
class System:
    """Components, connections and (optionally) the Gauss-Seidel order."""

    components: tuple[Component, ...]
    connections: tuple[Connection, ...] = ()
    order: tuple[str, ...] | None = None

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    def replace_component(self, name: str, fmu: str | None = None, parameters=None) -> "System":
        """The same system with component ``name`` swapped for another FMU (one-line swap)."""
        comps = []
        for c in self.components:
            if c.name == name:
                c = Component(name, fmu or c.fmu, c.parameters if parameters is None else parameters)
            comps.append(c)
        if name not in {c.name for c in comps}:
            raise ConfigurationError(f"no component named {name!r} (have {[c.name for c in comps]})")
        return System(tuple(comps), self.connections, self.order)


@dataclass(frozen=True)
class Experiment:
    """How to run: time span, step, algorithm, what to record, divergence bounds, pacing."""

    stop_time: float
    start_time: float = 0.0
    step_size: float = 0.5
    algorithm: Algorithm = Algorithm.GAUSS_SEIDEL
    record: tuple[tuple[str, str], ...] | None = None  # None: every output of every instance
    bounds: Mapping[tuple[str, str], float] = field(default_factory=dict)  # |value| <= bound
    check_finite: bool = True
    realtime_factor: float | None = None   # simulated s per wall s; None: as fast as possible
    logging_on: bool = True                # instantiate with loggingOn (FMU messages reach the report)
    profile: bool = False                  # time every FMI call of the step loop (CosimResult.step_profile)

    def __post_init__(self):
        object.__setattr__(self, "algorithm", Algorithm.parse(self.algorithm))
        problems = []
        for name in ("stop_time", "start_time", "step_size"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                problems.append(f"{name} = {v!r} is not a finite number")
        if not problems:
            if self.step_size <= 0:
                problems.append(f"step_size = {self.step_size!r} s must be > 0")
            if self.stop_time <= self.start_time:
                problems.append(f"stop_time = {self.stop_time!r} s must exceed start_time = {self.start_time!r} s")
        for key, bound in dict(self.bounds).items():
            if not (isinstance(key, tuple) and len(key) == 2 and all(isinstance(k, str) for k in key)):
                problems.append(f"bounds key {key!r} is not an (instance, variable) pair")
            try:
                ok = not isinstance(bound, bool) and math.isfinite(float(bound)) and float(bound) >= 0
            except (TypeError, ValueError, OverflowError):
                ok = False
            if not ok:
                problems.append(f"bound {bound!r} on {key!r} is not a finite number >= 0")
        if self.realtime_factor is not None and not (self.realtime_factor > 0):
            problems.append(f"realtime_factor = {self.realtime_factor!r} must be > 0")
        if problems:
            raise ConfigurationError(problems, "experiment")

    @property
    def n_steps(self) -> int:
        return int(math.floor((self.stop_time - self.start_time) / self.step_size + 1e-9))


@dataclass
class RealtimeStats:
    factor: float
    deadline_misses: int = 0
    max_lateness: float = 0.0
    step_time_mean: float = 0.0
    step_time_std: float = 0.0
    step_time_max: float = 0.0


@dataclass
class CosimResult:
    """Recorded values at every communication point reached (partial if the run stopped)."""

    names: list[str]            # 'instance.variable', time excluded
    time: np.ndarray            # shape (n,)
    values: np.ndarray          # shape (n, len(names))
    status: RunStatus = RunStatus.OK
    error: SimulationError | None = None
    logs: dict = field(default_factory=dict)   # instance -> list of log lines
    wall_time: float = 0.0
    realtime: RealtimeStats | None = None
    step_profile: dict | None = None
    abandoned: list = field(default_factory=list)  # instances not freed because their FMU returned fatal

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]

    def as_dict(self) -> dict:
        out = {"time": self.time}
        out.update({n: self.values[:, i] for i, n in enumerate(self.names)})
        return out

    def write_csv(self, path) -> Path:
        """FMI cross-check CSV: time first, quoted ``"instance.variable"`` column names, 17 digits."""
        path = Path(path)
        with open(path, "w", newline="") as fh:
            fh.write(",".join(['"time"'] + [f'"{n}"' for n in self.names]) + "\n")
            for t, row in zip(self.time, self.values):
                fh.write(",".join([repr(float(t))] + [repr(float(v)) for v in row]) + "\n")
        return path


def recorded_variables(variables: Mapping[str, Sequence], exp: Experiment) -> list[tuple[str, str]]:
    """The (instance, variable) columns a run records: ``exp.record``, else every output of every
    instance in modelDescription order. ``variables``: instance -> its model variables, in the order of
    the system's components. The one place this list is made (master and watchdog both use it)."""
    if exp.record is not None:
        return list(exp.record)
    return [(name, v.name) for name, mvs in variables.items() for v in mvs if v.causality == "output"]


def coerce_value(value, typ):
    if typ == REAL:
        return float(value)
    if typ == INTEGER:
        if isinstance(value, bool) or int(value) != value:
            raise ConfigurationError(f"value {value!r} is not an integer")
        return int(value)
    if typ == BOOLEAN:
        return bool(value)
    return str(value)
