"""The data model of a co-simulation: components, connections, system, experiment, result.

Plain frozen records; nothing here loads an FMU. :class:`CosimResult` is what a run returns, with
its :class:`RunStatus`.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

if TYPE_CHECKING:      # annotations only: the command line reads Algorithm without loading numpy
    import numpy as np

from .errors import ConfigurationError, SimulationError

REAL, INTEGER, BOOLEAN, STRING = "Real", "Integer", "Boolean", "String"


class RunStatus(str, enum.Enum):
    """How a run ended. A ``str`` (``RunStatus.OK == "ok"``), printed and written as its value."""

    OK = "ok"                  # reached the stop time
    DISCARDED = "discarded"    # an FMU returned fmi2Discard: stopped cleanly
    ERROR = "error"            # an FMU call failed (error, fatal, an exception)
    DIVERGED = "diverged"      # a recorded value became non-finite or left its bound
    INTERRUPTED = "interrupted"  # a signal (SIGINT, SIGTERM) asked to stop: stopped at a step boundary
    TIMEOUT = "timeout"        # the watchdog stopped an FMU call that took longer than the step timeout

    __str__ = str.__str__
    __format__ = str.__format__


class InitialInputs(enum.Enum):
    """What the connected inputs hold at initialisation and for the first step.

    PROPAGATED (default): values are propagated in causal order during initialisation, then once more,
    so the first step sees the outputs at t0 -- libcosim and ecos do the same.
    ZERO: nothing is propagated during initialisation (each FMU initialises with its inputs' start
    values) and every connected input is 0 for the first step -- fmpy's ``simulate_ssp``."""

    PROPAGATED = "propagated"
    ZERO = "zero"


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


#: the largest transport delay or jitter of a link [communication steps] (each step of it is a row of
#: the link's ring of samples in flight)
MAX_LINK_STEPS = 10_000


@dataclass(frozen=True)
class LinkEffect:
    """What a network link does to the samples of a connection, in communication steps; seeded, so a
    run is repeatable. A sample is what the link's input holds when its consumer is about to step.

    ``delay_steps``: every sample arrives that many steps late (transport delay). ``jitter_probability``:
    the chance that a sample arrives a further 1..``jitter_max_steps`` steps late (uniform). ``drop_rate``:
    the chance that a sample is lost. The consumer holds the newest sample that has arrived (a sample
    overtaken by a newer one is never used; before the first arrival, the value set at initialisation).
    ``seed``: the link's random stream (equal seeds draw equal schedules). All zero: no effect, the plain
    connection (the master then generates exactly the loop it generates without links). See
    :mod:`.links`."""

    delay_steps: int = 0
    jitter_probability: float = 0.0
    jitter_max_steps: int = 0
    drop_rate: float = 0.0
    seed: int = 0

    def __post_init__(self):
        problems = []
        isint = lambda v: isinstance(v, int) and not isinstance(v, bool)  # noqa: E731
        isnum = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)  # noqa: E731
        for name in ("delay_steps", "jitter_max_steps"):
            v = getattr(self, name)
            if not isint(v) or not 0 <= v <= MAX_LINK_STEPS:
                problems.append(f"{name} = {v!r} must be an integer in [0, {MAX_LINK_STEPS}] (communication steps)")
        if not isnum(self.jitter_probability) or not 0 <= self.jitter_probability <= 1:
            problems.append(f"jitter_probability = {self.jitter_probability!r} must be a number in [0, 1]")
        elif self.jitter_probability > 0 and isint(self.jitter_max_steps) and self.jitter_max_steps < 1:
            problems.append(f"jitter_probability = {self.jitter_probability!r} needs jitter_max_steps >= 1 "
                            "(how many steps late a jittered sample may arrive)")
        if not isnum(self.drop_rate) or not 0 <= self.drop_rate < 1:
            problems.append(f"drop_rate = {self.drop_rate!r} must be a number in [0, 1)")
        if not isint(self.seed) or self.seed < 0:
            problems.append(f"seed = {self.seed!r} must be an integer >= 0")
        if problems:
            raise ConfigurationError(problems, "link")

    @property
    def is_null(self) -> bool:
        """True when the link changes nothing (every effect zero)."""
        return self.delay_steps == 0 and self.drop_rate == 0 and (self.jitter_probability == 0
                                                                 or self.jitter_max_steps == 0)


@dataclass(frozen=True)
class Connection:
    """``start`` output (instance, variable) -> ``end`` input (instance, variable); ``link``: what the
    network between them does to its samples (None: a perfect link)."""

    start: tuple[str, str]
    end: tuple[str, str]
    link: LinkEffect | None = None

    @property
    def has_link_effect(self) -> bool:
        return self.link is not None and not self.link.is_null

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

    def with_link(self, start: tuple, end: tuple, effect: LinkEffect | None) -> "System":
        """The same system with ``effect`` on every connection from ``start`` to ``end``: each an
        ``(instance,)`` (all its outputs / inputs) or an ``(instance, variable)``. No connection between
        them is a ConfigurationError naming both."""
        def matches(pair, pattern):
            return pair[0] == pattern[0] and (len(pattern) < 2 or pattern[1] is None or pair[1] == pattern[1])

        conns, hit = [], 0
        for c in self.connections:
            if matches(c.start, start) and matches(c.end, end):
                c = Connection(c.start, c.end, effect)
                hit += 1
            conns.append(c)
        if not hit:
            raise ConfigurationError(f"no connection from {'.'.join(x for x in start if x)} to "
                                     f"{'.'.join(x for x in end if x)} to put a link effect on", "link")
        return System(self.components, tuple(conns), self.order)

    @property
    def has_link_effects(self) -> bool:
        """True when a connection carries a link effect (an importer that cannot model one must refuse)."""
        return any(c.has_link_effect for c in self.connections)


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
    initial_inputs: InitialInputs = InitialInputs.PROPAGATED   # see InitialInputs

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
    stopped_by: str | None = None  # with status 'interrupted': the signal's name ('SIGINT', 'SIGTERM')
    links: list = field(default_factory=list)  # per link with an effect: what it did (links.LinkChannel.report)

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
