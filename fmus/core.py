"""The version-neutral core of every FMU interface: declare each variable once; bind, check, document it.

An FMU folder's ``slave.py`` lists its interface as a tuple of :class:`Var` and subclasses
``InterfaceSlave`` (imported from ``auvcosim.fmus.interface``)::

    INTERFACE = (
        Var("T", Causality.parameter, Variability.fixed, VarType.Real, 2.0, unit="s", min=0.1, max=100.0),
        Var("u", Causality.input, Variability.continuous, VarType.Real, 0.0, unit="m"),
        Var("y", Causality.output, Variability.continuous, VarType.Real, 0.0, unit="m", depends_on=()),
    )

    class Lag(InterfaceSlave):
        INTERFACE = INTERFACE
        def step(self, t, h): ...

This module knows no FMI version and imports no pythonfmu. What is specific to one standard lives in
one adapter per standard: ``fmi2.py`` (FMI 2.0, pythonfmu 0.7.0) and ``fmi3.py`` (FMI 3.0, pythonfmu3).
Each adapter defines ``InterfaceSlave`` = :class:`SlaveCore` + that package's slave base class, and
re-exports the names of this module; ``auvcosim.fmus.interface`` is the module slaves import, and the
build stages the adapter of the standard it builds under that name (so no slave is written twice).

From the tuple come the README table (:func:`interface_table`), the ModelStructure dependencies
(:func:`output_dependencies`, used by ``normalize.py``), the checks on every value a host sets
(:func:`check_value`) and, through an adapter, the registration on the pythonfmu slave.

Binding a name to Python state (:func:`binding`):
  * ``"T"``          -> attribute ``T`` of the slave;
  * ``"eta.x"``      -> attribute ``eta_x`` (dots become underscores);
  * ``"x_hat[3]"``   -> element 2 of the 1-D float ndarray attribute ``x_hat``: FMI structured names are
    1-based, the array is 0-based. All elements ``[1]..[n]`` must be declared. This is how a block's flat
    state vector (models/ convention) is exposed element by element so that FMU state save/restore sees it.
    (The FMI 3 adapter may publish such a vector as one FMI 3 array variable ``x_hat``, see fmi3.py.)

Error policy (see fmus/README.md "Errors"): a Python exception escaping a slave method makes the C
wrapper of either package return Fatal *and* release the Python instance while the host still holds it,
so :class:`SlaveCore` never lets one escape. A bad value set by the host is rejected (the old value is
kept), an Error message naming variable, value and range is logged, and the next doStep refuses
(FMI 2: fmi2Discard, the only non-fatal failure 0.7.0 can return; FMI 3: fmi3Error) until a valid
value is set. An exception in :meth:`SlaveCore.step` (the step is not applied) and non-finite Real
outputs after a step (the step was applied) are reported the same way and make every later step refuse.

This module is EMBEDDED into every FMU (under the FMU's private package), so it depends only on the
standard library and numpy.
"""
from __future__ import annotations

import functools
import keyword
import math
import re
import weakref
from abc import abstractmethod
from dataclasses import dataclass, replace
from enum import Enum
from types import MappingProxyType
from typing import Any, Callable, Mapping, Sequence

import numpy as np

__all__ = [
    "Causality", "Variability", "Initial", "VarType", "Var", "InterfaceError",
    "Binding", "binding", "check_interface", "check_value", "default_initial", "has_start",
    "output_dependencies", "start_values", "StartValues", "interface_table", "FmiVariable", "SlaveCore", "array_vars",
    "real_params", "make_accessors", "is_computed", "START_OVERRIDES", "with_starts", "read_start_overrides",
    "InterfacePlan", "make_plan", "interface_plan", "DeferredRegistry", "fast_getter", "LazyArray", "attrsetter",
    "ADAPTER_EXPORTS", "with_typed_callbacks",
]
#: The names of this module that each standard's adapter (fmi2.py, fmi3.py) offers beside its own, so that
#: a slave imports everything from ``interface``.
ADAPTER_EXPORTS = (
    "Causality", "Variability", "Initial", "VarType", "Var", "InterfaceError", "Binding", "binding",
    "check_interface", "check_value", "default_initial", "has_start", "output_dependencies", "interface_table",
    "array_vars", "real_params", "LazyArray", "attrsetter",
)


class Causality(Enum):
    """FMI causality (the members FMI 2.0 and FMI 3.0 share; the adapters map them by name)."""

    parameter = 0
    calculatedParameter = 1
    input = 2
    output = 3
    local = 4


class Variability(Enum):
    """FMI variability (FMI 2.0 and 3.0 alike)."""

    constant = 0
    fixed = 1
    tunable = 2
    discrete = 3
    continuous = 4


class Initial(Enum):
    """FMI ``initial`` attribute (FMI 2.0 and 3.0 alike)."""

    exact = 0
    approx = 1
    calculated = 2


class VarType(Enum):
    """Base type of a variable; the value is the FMI 2.0 XML element name (FMI 3.0: Float64, Int32,
    Boolean, String, see the FMI 3 adapter)."""

    Real = "Real"
    Integer = "Integer"
    Boolean = "Boolean"
    String = "String"

    # members are singletons: hash them by identity, in C (Enum's own __hash__ is a Python function,
    # called on every dict look-up keyed by a VarType -- one per fmi2Get* call)
    __hash__ = object.__hash__


class InterfaceError(ValueError):
    """An interface declaration is inconsistent; ``problems`` lists every problem found."""

    def __init__(self, problems: Sequence[str] | str, owner: str = ""):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        head = f"invalid interface {owner}: " if owner else "invalid interface: "
        if len(self.problems) == 1:
            msg = head + self.problems[0]
        else:
            msg = head + f"{len(self.problems)} problems\n" + "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(msg)


# FMI 2.0 section 2.2.7 (FMI 3.0 table 18 agrees for these causalities): allowed causality/variability.
_ALLOWED_VARIABILITY = {
    Causality.parameter: {Variability.fixed, Variability.tunable},
    Causality.calculatedParameter: {Variability.fixed, Variability.tunable},
    Causality.input: {Variability.discrete, Variability.continuous},
    Causality.output: {Variability.constant, Variability.discrete, Variability.continuous},
    Causality.local: set(Variability),
}
_NAME_RE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*(\[[1-9]\d*\])?$", re.ASCII)   # FMI 2.0 structured names
_INDEX_RE = re.compile(r"^(?P<base>.+)\[(?P<index>[1-9]\d*)\]$")


def default_initial(causality: Causality, variability: Variability) -> Initial | None:
    """The ``initial`` FMI 2.0 assumes when none is given (None: the attribute is not allowed)."""
    if causality == Causality.input:
        return None
    if causality == Causality.parameter or variability == Variability.constant:
        return Initial.exact
    return Initial.calculated


@dataclass(frozen=True)
class Var:
    """One FMI variable, declared once.

    name        : FMI name (see module docstring for how it binds to a slave attribute)
    causality   : parameter / calculatedParameter / input / output / local
    variability : constant / fixed / tunable / discrete / continuous (Integer/Boolean/String: not continuous)
    type        : VarType.Real / Integer / Boolean / String
    start       : value of the attribute when the slave is created; written as the XML ``start`` where
                  FMI requires or allows it (inputs, parameters, initial exact/approx)
    unit        : unit of a Real ('' = dimensionless / none); becomes a UnitDefinition
    min, max    : closed range a host-set value must lie in (Real, Integer); None = unbounded
    initial     : Initial.exact / approx / calculated; None = the FMI default
    depends_on  : outputs only -- names of the inputs the output depends on directly (feedthrough) within a
                  step; () = none (the output only depends on state); None = all inputs (conservative)
    """

    name: str
    causality: Causality
    variability: Variability
    type: VarType
    start: Any
    unit: str = ""
    description: str = ""
    min: float | int | None = None
    max: float | int | None = None
    initial: Initial | None = None
    depends_on: tuple[str, ...] | None = None

    def __post_init__(self):
        problems: list[str] = []
        n = self.name
        if not isinstance(n, str) or not _NAME_RE.match(n):
            problems.append(f"name {n!r} is not a structured FMI name like 'a', 'a.b' or 'a[1]'")
        if not isinstance(self.causality, Causality):
            problems.append(f"{n}: causality {self.causality!r} is not a Causality")
        if not isinstance(self.variability, Variability):
            problems.append(f"{n}: variability {self.variability!r} is not a Variability")
        if not isinstance(self.type, VarType):
            problems.append(f"{n}: type {self.type!r} is not a VarType")
        if problems:
            raise InterfaceError(problems, n if isinstance(n, str) else "")
        allowed = _ALLOWED_VARIABILITY[self.causality]
        if self.variability not in allowed:
            problems.append(f"{n}: causality {self.causality.name} does not allow variability "
                            f"{self.variability.name} (allowed: {', '.join(sorted(v.name for v in allowed))})")
        if self.type != VarType.Real and self.variability == Variability.continuous:
            problems.append(f"{n}: a {self.type.value} cannot be continuous (use discrete/fixed/tunable/constant)")
        if self.unit and self.type != VarType.Real:
            problems.append(f"{n}: unit {self.unit!r} given for a {self.type.value} (units are for Real)")
        if (self.min is not None or self.max is not None) and self.type not in (VarType.Real, VarType.Integer):
            problems.append(f"{n}: min/max given for a {self.type.value}")
        for label, bound in (("min", self.min), ("max", self.max)):
            if bound is not None and (isinstance(bound, bool) or not isinstance(bound, (int, float))
                                      or not math.isfinite(bound)):
                problems.append(f"{n}: {label} = {bound!r} is not a finite number")
        if (isinstance(self.min, (int, float)) and isinstance(self.max, (int, float))
                and self.min > self.max):
            problems.append(f"{n}: min = {self.min!r} > max = {self.max!r}")
        if self.initial is not None:
            if self.causality == Causality.input:
                problems.append(f"{n}: initial is not allowed for an input")
            elif not isinstance(self.initial, Initial):
                problems.append(f"{n}: initial {self.initial!r} is not an Initial")
            elif self.causality == Causality.parameter and self.initial != Initial.exact:
                problems.append(f"{n}: a parameter must have initial exact")
            elif self.variability == Variability.constant and self.initial != Initial.exact:
                problems.append(f"{n}: a constant must have initial exact")
        if self.depends_on is not None:
            if self.causality != Causality.output:
                problems.append(f"{n}: depends_on is only meaningful for outputs")
            elif not isinstance(self.depends_on, tuple) or not all(isinstance(d, str) for d in self.depends_on):
                problems.append(f"{n}: depends_on must be a tuple of input names (or None = all inputs)")
        if not problems:
            problem = check_value(self, self.start, what="start")
            if problem:
                problems.append(problem)
        if problems:
            raise InterfaceError(problems, n)


def array_vars(name: str, starts: Sequence[Any], causality: Causality, variability: Variability,
               type: VarType = VarType.Real, *, units: Sequence[str] | str = "",
               labels: Sequence[str] | None = None, description: str = "", **kwargs) -> tuple[Var, ...]:
    """``name[1] .. name[n]`` declarations for a vector with start values ``starts``.

    ``units`` is one unit for all or one per element; ``labels`` (one per element) are appended to the
    description so the README table says what each element is. Other keyword arguments go to :class:`Var`.
    """
    n = len(starts)
    unit_list = [units] * n if isinstance(units, str) else list(units)
    out = []
    for i, start in enumerate(starts):
        desc = description
        if labels is not None:
            desc = f"{description}: {labels[i]}" if description else labels[i]
        out.append(Var(f"{name}[{i + 1}]", causality, variability, type, start,
                       unit=unit_list[i] if type == VarType.Real else "", description=desc, **kwargs))
    return tuple(out)


def real_params(specs: Sequence[tuple], variability: Variability = Variability.fixed) -> tuple[Var, ...]:
    """Real parameters from ``(name, start, unit, description, min, max)`` rows (min/max may be None)."""
    return tuple(Var(name, Causality.parameter, variability, VarType.Real, start, unit=unit,
                     description=desc, min=lo, max=hi) for name, start, unit, desc, lo, hi in specs)


def has_start(var: Var) -> bool:
    """True if FMI 2.0 requires a ``start`` attribute in the XML for ``var``."""
    initial = var.initial or default_initial(var.causality, var.variability)
    return var.causality in (Causality.input, Causality.parameter) or initial in (Initial.exact, Initial.approx)


def _fmt_range(var: Var) -> str:
    lo = "-inf" if var.min is None else repr(var.min)
    hi = "inf" if var.max is None else repr(var.max)
    return f"[{lo}, {hi}]" + (f" {var.unit}" if var.unit else "")


def check_value(var: Var, value: Any, what: str = "value") -> str | None:
    """Return a message naming variable, value and allowed range if ``value`` is not valid for ``var``.

    Real: a real number, finite, inside [min, max]. Integer: an int (bool excluded) inside [min, max].
    Boolean: a bool or 0/1. String: a str. Returns None when the value is valid.
    """
    u = f" {var.unit}" if var.unit else ""
    if var.type == VarType.Real:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            return f"{var.name}: {what} {value!r} is not a real number"
        v = float(value)
        if not math.isfinite(v):
            return f"{var.name} = {v!r} is not finite (allowed range {_fmt_range(var)})"
    elif var.type == VarType.Integer:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            return f"{var.name}: {what} {value!r} is not an integer"
        v = int(value)
    elif var.type == VarType.Boolean:
        if not isinstance(value, (bool, np.bool_)) and value not in (0, 1):
            return f"{var.name}: {what} {value!r} is not a Boolean"
        return None
    else:
        return None if isinstance(value, str) else f"{var.name}: {what} {value!r} is not a string"
    if (var.min is not None and v < var.min) or (var.max is not None and v > var.max):
        return f"{var.name} = {v!r}{u} is outside the allowed range {_fmt_range(var)}"
    return None


_COERCE = {VarType.Real: float, VarType.Integer: int, VarType.Boolean: bool, VarType.String: str}


def _coerce(var: Var, value: Any) -> Any:
    """The plain Python value stored for ``var`` (float / int / bool / str), JSON-serialisable."""
    return _COERCE[var.type](value)


@dataclass(frozen=True)
class Binding:
    """Where a variable lives on the slave: ``attr`` and, for ``a[i]`` names, the 0-based ``index``."""

    attr: str
    index: int | None = None


@functools.lru_cache(maxsize=4096)
def binding(name: str) -> Binding:
    """Attribute (and array index) a variable name binds to, see module docstring (memoised: pure)."""
    m = _INDEX_RE.match(name)
    if m:
        return Binding(m.group("base").replace(".", "_"), int(m.group("index")) - 1)
    return Binding(name.replace(".", "_"))


def check_interface(variables: Sequence[Var], owner: str = "") -> None:
    """Check a whole declaration: unique names and attributes, complete arrays, valid ``depends_on``.

    Raises :class:`InterfaceError` listing every problem.
    """
    problems: list[str] = []
    if not isinstance(variables, tuple) or not all(isinstance(v, Var) for v in variables):
        raise InterfaceError("the interface must be a tuple of Var", owner)
    names = [v.name for v in variables]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        problems.append(f"duplicate names: {', '.join(dup)}")
    scalars: dict[str, str] = {}
    arrays: dict[str, list[int]] = {}
    for v in variables:
        b = binding(v.name)
        if b.index is None:
            if b.attr in scalars and scalars[b.attr] != v.name:
                problems.append(f"{v.name} and {scalars[b.attr]} bind to the same attribute {b.attr!r}")
            scalars[b.attr] = v.name
        else:
            if v.type != VarType.Real:
                problems.append(f"{v.name}: array elements must be Real (they bind to a float ndarray)")
            arrays.setdefault(b.attr, []).append(b.index)
    for attr, idx in arrays.items():
        if attr in scalars:
            problems.append(f"attribute {attr!r} is used both as a scalar and as an array")
        if sorted(idx) != list(range(len(idx))):
            problems.append(f"array {attr!r} must declare elements [1]..[{len(idx)}] exactly once each")
    inputs = {v.name for v in variables if v.causality == Causality.input}
    for v in variables:
        for d in v.depends_on or ():
            if d not in inputs:
                problems.append(f"{v.name}: depends_on names {d!r}, which is not an input")
    if problems:
        raise InterfaceError(problems, owner)


def output_dependencies(variables: Sequence[Var]) -> dict[str, tuple[str, ...]]:
    """For each output: the inputs it depends on within a step, in declaration order (None -> all inputs)."""
    inputs = tuple(v.name for v in variables if v.causality == Causality.input)
    deps = {}
    for v in variables:
        if v.causality == Causality.output:
            wanted = inputs if v.depends_on is None else set(v.depends_on)
            deps[v.name] = tuple(i for i in inputs if i in wanted)
    return deps




def make_accessors(var: Var) -> tuple[Callable[[Any], Any], Callable[[Any, Any], None]]:
    """``(get, put)`` of ``var``: ``get(slave)`` returns a plain float / int / bool / str; ``put(slave, value)``
    stores (an array element by replacing the array with a modified copy, so arrays handed out stay
    untouched). Functions of the slave, not closures over one: every instance of a class shares them."""
    b = binding(var.name)
    attr, index = b.attr, b.index
    if index is None:
        coerce = _COERCE[var.type]

        def get(slave):
            return coerce(getattr(slave, attr))

        def put(slave, value):
            setattr(slave, attr, coerce(value))
    else:
        def get(slave):
            return float(getattr(slave, attr)[index])

        def put(slave, value):
            arr = np.array(getattr(slave, attr), dtype=float)  # copy: arrays handed out stay untouched
            arr[index] = float(value)
            setattr(slave, attr, arr)
    return get, put


class LazyArray:
    """Descriptor of a declared array attribute (``a[1]`` .. ``a[n]``, see :func:`binding`) that the slave
    holds between two reads in the form its step works with, not as the float ndarray the interface reads.

    The slave keeps its form in ``_<a>_src`` and clears ``_<a>_arr`` (two plain assignments,
    ``self._a_src, self._a_arr = form, None``); the first read of ``a`` after that makes the ndarray with
    ``build(form)`` and keeps it until the next change. Assigning ``a`` (the start values, an FMU state
    restore, an element set through the interface) stores the ndarray itself and sets ``_<a>_src`` to
    None: the slave then derives its form from ``a``. For state that the host reads only to save the FMU
    state, this saves making an array at every step. ``build`` must return a new float ndarray or one
    that nothing else holds, and never raise for a form the slave keeps.
    """

    def __init__(self, build: Callable[[Any], np.ndarray]):
        self.build = build

    def __set_name__(self, owner, name):
        self.name, self.src, self.arr = name, f"_{name}_src", f"_{name}_arr"

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        d = obj.__dict__
        try:
            a = d[self.arr]
        except KeyError:
            raise AttributeError(self.name) from None
        if a is None:
            a = d[self.arr] = self.build(d[self.src])
        return a

    def __set__(self, obj, value):
        d = obj.__dict__
        d[self.arr], d[self.src] = value, None


def is_computed(slave: Any, attr: str) -> bool:
    """True if ``attr`` is a read-only property of the slave's class (a computed output)."""
    prop = getattr(slave if isinstance(slave, type) else type(slave), attr, None)
    return isinstance(prop, property) and prop.fset is None


def _has_data_descriptor(cls: type, attr: str) -> bool:
    """True if setting ``attr`` on an instance of ``cls`` goes through the class (a property, a slot ...)."""
    for klass in cls.__mro__:
        if attr in klass.__dict__:
            return hasattr(type(klass.__dict__[attr]), "__set__")
    return False


@dataclass(frozen=True)
class StartValues:
    """The declared start values of a slave class, ready to bind (:func:`start_values`).

    plain  : {attribute: start} of the scalars stored in the instance's ``__dict__`` directly
    set    : (attribute, start) of the scalars whose class attribute intercepts the assignment (a
             property with a setter, a slot ...), assigned with ``setattr`` in declaration order
    arrays : (attribute, starts) of the ``a[i]`` vectors, each bound to a new float ndarray
    """

    plain: Mapping[str, Any]
    set: tuple[tuple[str, Any], ...]
    arrays: tuple[tuple[str, tuple[float, ...]], ...]

    def bind(self, slave: Any) -> None:
        """Set every bound attribute of ``slave`` to its declared start."""
        slave.__dict__.update(self.plain)
        for attr, value in self.set:
            setattr(slave, attr, value)
        for attr, values in self.arrays:
            setattr(slave, attr, np.array(values, dtype=float))


def start_values(cls: type, variables: tuple[Var, ...]) -> StartValues:
    """Check ``variables`` and gather their start values for instances of ``cls``.

    Scalars become plain attributes; ``a[i]`` elements are gathered into one float ndarray ``a``;
    a read-only property (a computed output) is left alone. Values are immutable (float / int / bool /
    str, tuples for arrays), so one :class:`StartValues` serves every instance of the class.
    """
    check_interface(variables, cls.__name__)
    direct = cls.__setattr__ is object.__setattr__
    plain: dict[str, Any] = {}
    via_setattr: list[tuple[str, Any]] = []
    arrays: dict[str, list[float]] = {}
    for v in variables:
        b = binding(v.name)
        if b.index is None:
            if is_computed(cls, b.attr):
                continue  # a read-only property computes it (e.g. a direct-feedthrough output)
            if direct and not _has_data_descriptor(cls, b.attr):
                plain[b.attr] = _coerce(v, v.start)
            else:
                via_setattr.append((b.attr, _coerce(v, v.start)))
        else:
            arr = arrays.setdefault(b.attr, [])
            arr.extend([0.0] * (b.index + 1 - len(arr)))
            arr[b.index] = float(v.start)
    return StartValues(MappingProxyType(plain), tuple(via_setattr),
                       tuple((attr, tuple(values)) for attr, values in arrays.items()))


#: file in an FMU's resources folder: {parameter name: start value} replacing declared starts
#: (written by the build for a scenario, see fmus/README.md "Scenario-built FMUs")
START_OVERRIDES = "auvcosim_starts.json"


def with_starts(variables: tuple[Var, ...], starts: Mapping[str, Any], owner: str = "") -> tuple[Var, ...]:
    """``variables`` with the start values of the parameters named in ``starts`` replaced.

    Only parameters may be overridden; each value is converted to the variable's type and checked
    against its range like a value set by a host. Raises :class:`InterfaceError` listing every
    unknown name, non-parameter and bad value."""
    by_name = {v.name: v for v in variables}
    problems = []
    for name, value in starts.items():
        v = by_name.get(name)
        if v is None:
            problems.append(f"start override {name!r}: no such variable")
        elif v.causality != Causality.parameter:
            problems.append(f"start override {name!r}: {v.causality.name}, only parameters can be overridden")
        else:
            problem = check_value(v, value, what="start override")
            if problem:
                problems.append(problem)
    if problems:
        raise InterfaceError(problems, owner)
    return tuple(replace(v, start=_coerce(v, starts[v.name])) if v.name in starts else v for v in variables)


def _start_overrides_text(resources: str | None) -> str | None:
    """The text of the start overrides file in the FMU's ``resources`` folder (None when there is none)."""
    import os

    if not resources:
        return None
    path = os.path.join(resources, START_OVERRIDES)
    if not os.path.isfile(path):
        return None
    with open(path, encoding="utf-8") as fh:
        return fh.read()


def read_start_overrides(resources: str | None) -> dict[str, Any]:
    """The start overrides shipped in the FMU's ``resources`` folder ({} when there are none)."""
    import json

    text = _start_overrides_text(resources)
    return {} if text is None else json.loads(text)


def _fmt_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return repr(value)
    return str(value).replace("|", "\\|")


def interface_table(variables: Sequence[Var]) -> str:
    """Markdown table of the interface (for the FMU's README), one row per variable, in vr order."""
    header = ("| vr | name | causality | variability | type | start | unit | range | depends on | description |\n"
              "|---:|---|---|---|---|---|---|---|---|---|\n")
    deps = output_dependencies(variables)
    rows = []
    for vr, v in enumerate(variables):
        rng = "" if v.min is None and v.max is None else \
            f"[{'-inf' if v.min is None else _fmt_cell(v.min)}, {'inf' if v.max is None else _fmt_cell(v.max)}]"
        dep = ", ".join(deps[v.name]) if v.name in deps else ""
        if v.name in deps and not deps[v.name]:
            dep = "(none)"
        start = _fmt_cell(v.start) if has_start(v) else ""
        rows.append(f"| {vr} | `{v.name}` | {v.causality.name} | {v.variability.name} | {v.type.value} | "
                    f"{start} | {_fmt_cell(v.unit)} | {rng} | {dep} | {_fmt_cell(v.description)} |")
    return header + "\n".join(rows) + "\n"


def _exact_float(x) -> bool:
    try:
        return x is None or float(x) == x
    except (OverflowError, TypeError, ValueError):
        return False


def _finite_output(get: Callable[[], Any]) -> bool:
    """True if the output's getter returns a finite real number; anything else (an exception, None,
    a string, an array, an int too large for a float) counts as not finite -- never raises."""
    try:
        return math.isfinite(get())
    except Exception:  # noqa: BLE001 -- reported by the caller as a non-finite output
        return False


_CONVERT = {VarType.Real: "float", VarType.Integer: "int", VarType.Boolean: "bool"}
_MAX_ACCESSORS = 64   # generated accessors kept per instance (a host uses a handful of value-reference lists)


def _float_literal(x: float) -> str:
    """Python source of a float bound: repr is exact; +-inf become +-max float, so inf fails the test."""
    if math.isinf(x):
        return repr(math.copysign(np.finfo(float).max, x))
    return repr(float(x))


_MAX_CHAIN = 200      # a screen of more terms sums a tuple (a long chain of + nests too deep to compile)
_F8 = np.dtype(float)  # the dtype of a float ndarray (a singleton): arrays of another dtype take the checked path


@functools.lru_cache(maxsize=1024)
def _generated(name: str, args: str, body: str) -> Callable | None:
    """A function compiled from generated source: attribute names come from validated FMI names
    (:func:`binding`), indices and bounds are numbers, so the source holds nothing else. Kept per
    source text: the function holds no state, instances of the same FMU share it. Its globals are
    ``isfinite`` (math.isfinite) and ``F8`` (the float64 dtype) besides the builtins."""
    namespace: dict = {"isfinite": math.isfinite, "F8": _F8}
    try:
        exec(compile(f"def {name}({args}):\n    {body}\n", f"<InterfaceSlave {name}>", "exec"), namespace)  # noqa: S102
    except (SyntaxError, RecursionError, MemoryError, ValueError):
        return None   # e.g. an attribute named like a keyword ('lambda'): keep the checked path
    return namespace[name]




def attrsetter(*names: str) -> Callable[[Any, Sequence[Any]], None]:
    """``f(obj, values)`` assigning ``values`` to the attributes ``names`` in order (the counterpart of
    ``operator.attrgetter``): one generated unpacking assignment, ~5 times faster than
    ``vars(obj).update(zip(names, values))``. ``names`` must be identifiers (e.g. declared output names)."""
    bad = [n for n in names if not (isinstance(n, str) and n.isidentifier()) or keyword.iskeyword(n)]
    if bad or not names:
        raise ValueError(f"attrsetter: not attribute names: {bad or names!r}")
    f = _generated("put", "s, values", ", ".join(f"s.{n}" for n in names) + ", = values")
    if f is None:
        raise ValueError(f"attrsetter: cannot generate an assignment to {names!r}")
    return f


def fast_getter(kind: VarType, blank: Any) -> Callable:
    """An adapter's get callback of ``kind`` (a host calls it for every ``fmi2GetReal`` ...):
    :meth:`SlaveCore._fast_get` with the look-up of the generated getter inlined, ``blank`` the
    value of a variable the checked path cannot read."""
    def get(self, vrs):
        f = self._getters[kind].get(tuple(vrs))
        if f is not None and not (self._init_mode and self._init_dirty):
            try:
                return f(self)
            except Exception:  # noqa: BLE001 -- the checked path reports it
                return self._get_values(kind, vrs, blank)
        return self._fast_get(kind, vrs, blank)   # first use of this list, or the checked path
    return get


_BLANK = {VarType.Real: math.nan, VarType.Integer: 0, VarType.Boolean: False, VarType.String: ""}


def _checked_setter(kind: VarType) -> Callable:
    def set_values(self, vrs, values):
        self._set_values(kind, vrs, values)
    return set_values


def _checked_getter(kind: VarType) -> Callable:
    def get_values(self, vrs):
        return self._get_values(kind, vrs, _BLANK[kind])
    return get_values


def with_typed_callbacks(cls):
    """Class decorator of a standard's slave class: the set and get callback of each type, named after the
    class's ``TYPE_NAMES`` (``set_real``, ``get_float64`` ...). Real values are set through the compiled
    setters (:meth:`SlaveCore._set_real_values`), the other types through the checked path; every get but
    String's is a :func:`fast_getter`, answering a variable it cannot read with NaN, 0, False."""
    for kind, name in cls.TYPE_NAMES.items():
        n = name.lower()
        setattr(cls, f"set_{n}", SlaveCore._set_real_values if kind is VarType.Real else _checked_setter(kind))
        setattr(cls, f"get_{n}", _checked_getter(kind) if kind is VarType.String else fast_getter(kind, _BLANK[kind]))
    return cls


@dataclass(frozen=True)
class FmiVariable:
    """One variable as a standard publishes it: a declared scalar (``members`` = that one Var), or an
    FMI 3 array variable ``name`` whose elements are the declared ``members`` (``is_array``)."""

    vr: int
    name: str
    type: VarType
    members: tuple[Var, ...]
    is_array: bool = False

    @property
    def size(self) -> int:
        return len(self.members)


@dataclass(frozen=True)
class InterfacePlan:
    """Everything a slave derives from its class and declaration, computed once and shared (read-only) by
    all its instances (:func:`interface_plan`). Per instance remain only the values and what a host does.

    source       : the class's ``INTERFACE`` the plan was made from
    interface    : the declaration in force (``source`` with the FMU's start overrides applied)
    starts       : the start values to bind (:class:`StartValues`)
    accessors    : {name: (get(slave), put(slave, value))} (:func:`make_accessors`)
    state_gets   : (name, get) of every declared variable: the FMU state
    state_puts   : (name, put) of those restored from an FMU state (computed outputs are not)
    layout       : how the standard publishes the declaration (the adapter's ``_fmi_layout``)
    fmi_vars     : {value reference: FmiVariable} of the layout
    real_outputs : (name, get) of every Real output
    screen       : the generated finiteness screen of the Real outputs (see ``_outputs_finite``), or None
    get_expr     : {value reference: (type, expression, array attribute or None)} for the generated getters
    set_target   : {value reference: (attribute, min literal, max literal)} for the generated setters
    """

    source: tuple[Var, ...]
    interface: tuple[Var, ...]
    starts: StartValues
    accessors: Mapping[str, tuple[Callable[[Any], Any], Callable[[Any, Any], None]]]
    state_gets: tuple[tuple[str, Callable[[Any], Any]], ...]
    state_puts: tuple[tuple[str, Callable[[Any, Any], None]], ...]
    layout: tuple[FmiVariable, ...]
    fmi_vars: Mapping[int, FmiVariable]
    real_outputs: tuple[tuple[str, Callable[[Any], Any]], ...]
    screen: Callable | None
    get_expr: Mapping[int, tuple[VarType, str, str | None]]
    set_target: Mapping[int, tuple[str, str, str]]


def make_plan(cls: type, starts: Mapping[str, Any] | None = None) -> InterfacePlan:
    """The :class:`InterfacePlan` of slave class ``cls`` with start overrides ``starts``.

    Raises :class:`InterfaceError` for a bad override or declaration (checked in that order)."""
    source = cls.INTERFACE
    variables = with_starts(source, starts, cls.__name__) if starts else source
    start = start_values(cls, variables)          # checks the declaration
    accessors = {v.name: make_accessors(v) for v in variables}
    layout = cls._fmi_layout(variables)
    real_outputs = tuple((v.name, accessors[v.name][0]) for v in variables
                         if v.type == VarType.Real and v.causality == Causality.output)
    # The same check, cheap: one generated expression adds every Real output (each output array
    # once) and tells whether the sum is finite, see _outputs_finite. On a failure the full
    # per-variable scan names the culprits.
    arrays, terms = set(), ["0.0"]
    for (name, _) in real_outputs:
        b = binding(name)
        if b.index is None:
            terms.append(f"s.{b.attr}")
        elif b.attr not in arrays:
            arrays.add(b.attr)
            terms.append(f"sum(s.{b.attr}.tolist())")
    total = " + ".join(terms) if len(terms) <= _MAX_CHAIN else "sum((" + ", ".join(terms) + "))"
    screen = _generated("screen", "s", f"return isfinite({total})")
    # Fast paths (the hot loop of a co-simulation): a host asks for the same value references at every
    # step, so for each list of value references seen, one accessor is generated (see _compile_getter,
    # _compile_setter) and kept. It does what the checked path does for values that pass its checks
    # (finite, in range, plain float); anything else -- and every call while a problem is pending --
    # goes through the checked path, so messages and statuses are unchanged.
    # get_expr: vr -> (type, expression, array attribute or None); an expression of an array
    # element or array uses the array as a list, "{a}" (read once per call, see _compile_getter).
    get_expr, set_target = dict(cls.EXTRA_GET_EXPR), {}
    for fv in layout:
        if fv.type == VarType.String:
            continue
        b = binding(fv.members[0].name)
        if fv.is_array:       # an FMI 3 array variable: all its elements, in order
            get_expr[fv.vr] = (fv.type, "*{a}", b.attr)
            continue
        v = fv.members[0]
        if b.index is None:
            get_expr[fv.vr] = (v.type, f"{_CONVERT[v.type]}(s.{b.attr})", None)
        else:                 # (array elements are Real: the list of a float ndarray holds floats)
            get_expr[fv.vr] = (v.type, f"{{a}}[{b.index}]", b.attr)
        exact = all(_exact_float(x) for x in (v.min, v.max))   # e.g. int bounds beyond 2**53: checked path
        # (a parameter's checked set is the same as an input's: a float in range is stored, nothing else)
        if (v.type == VarType.Real and v.causality in (Causality.input, Causality.parameter) and b.index is None
                and exact):
            set_target[fv.vr] = (b.attr, _float_literal(-math.inf if v.min is None else float(v.min)),
                                 _float_literal(math.inf if v.max is None else float(v.max)))
    return InterfacePlan(
        source=source, interface=variables, starts=start, accessors=MappingProxyType(accessors),
        state_gets=tuple((v.name, accessors[v.name][0]) for v in variables),
        state_puts=tuple((v.name, accessors[v.name][1]) for v in variables
                         if not is_computed(cls, binding(v.name).attr)),
        layout=layout, fmi_vars=MappingProxyType({fv.vr: fv for fv in layout}), real_outputs=real_outputs,
        screen=screen, get_expr=MappingProxyType(get_expr), set_target=MappingProxyType(set_target))


#: class -> {(id of its INTERFACE, text of the start overrides file): plan}. A cache of read-only plans
#: (a class's instances may come from several FMU files: a default and a scenario build of one source);
#: weak, so a class that is dropped takes its plans with it.
_PLANS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def interface_plan(cls: type, resources: str | None) -> InterfacePlan:
    """The plan of ``cls`` for an FMU whose resources folder is ``resources`` (its start overrides file
    read at every call; the plan made once per class, declaration and overrides)."""
    import json

    text = _start_overrides_text(resources)
    plans = _PLANS.get(cls)
    if plans is None:
        plans = _PLANS[cls] = {}
    key = (id(cls.INTERFACE), text)
    plan = plans.get(key)
    if plan is None or plan.source is not cls.INTERFACE:
        plan = plans[key] = make_plan(cls, None if text is None else json.loads(text))
    return plan


class DeferredRegistry:
    """The attribute of an adapter's slave that holds the pythonfmu package's registry of variables
    (``vars``), registered (:meth:`SlaveCore._register_fmi`) on first use instead of at instantiation.

    At run time the packages read the registry only in the checked getters (a wrong value reference,
    a get in initialisation mode after a set, Strings); their own setters and FMU-state functions are
    replaced by the core's. The build reads it for the model description. So a run that never needs
    it does not build a package variable and two closures per declared variable at every
    instantiation, and the model description is the same (same registration, same order).
    """

    def __set_name__(self, owner, name):
        self.key = f"_registry_{name}"

    def __get__(self, slave, owner=None):
        if slave is None:
            return self
        d = slave.__dict__
        registry = d[self.key]
        if d.pop("_registration_pending", False):   # (before registering: registering reads it too)
            slave._register_fmi(slave._plan.layout)
        return registry

    def __set__(self, slave, registry):
        slave.__dict__[self.key] = registry


class SlaveCore:
    """What every project FMU does whatever its standard: registration data, value checks, error policy,
    fast accessors and FMU state, from ``INTERFACE``.

    Not used directly: an adapter (fmi2.py, fmi3.py) defines ``InterfaceSlave(SlaveCore, <pythonfmu base>)``
    and supplies the hooks below (``FMI``, ``TYPE_NAMES``, :meth:`_fmi_layout`, :meth:`_register_fmi`,
    :meth:`_base_get`, :meth:`_refused`, :meth:`report_error`) plus the FMI callbacks of its package,
    which call :meth:`_fast_get`, :meth:`_set_real_values`, :meth:`_set_values` and :meth:`_do_step`.

    Subclasses set ``INTERFACE`` (a tuple of :class:`Var`) and implement :meth:`step`; they may override
    :meth:`initialize` (called in exit_initialization_mode, after the host set start values).
    ALL state that must survive Get/SetFMUState has to be a declared variable (typically ``local``
    ``a[i]`` elements of the block's flat state vector): the FMU state is every declared variable.
    :meth:`step` should compute first and assign at the end, so a failing step leaves the previous values
    in place. No mutable module- or class-level state: all instances of an FMU in a process share one module.
    """

    INTERFACE: tuple[Var, ...] = ()
    FMI = ""                                   # "fmi2" / "fmi3": prefix of the function names in messages
    TYPE_NAMES: Mapping[VarType, str] = {}     # the standard's name of each VarType (Real / Float64 ...)

    def _init_interface(self) -> None:
        """Called by the adapter's ``__init__`` after the pythonfmu base class is initialised."""
        # pythonfmu(3) inserts the resources folder into sys.path at every instantiation: drop the
        # repeats (first occurrence kept, order unchanged) so a long-lived host's sys.path stays bounded
        import sys

        seen: set = set()
        sys.path[:] = [p for p in sys.path if not (p in seen or seen.add(p))]
        cls = type(self)
        self.modelName = getattr(cls, "MODEL_NAME", cls.__name__)
        plan = interface_plan(cls, self.resources)   # a scenario build: its start values are the defaults
        if plan.interface is not cls.INTERFACE:
            self.INTERFACE = plan.interface
        plan.starts.bind(self)
        self._plan = plan
        self._problems: dict[str, str] = {}  # variable name -> message, while a rejected value is pending
        self._init_mode = False
        self._init_dirty = False
        self._accessors = plan.accessors
        self._fmi_vars = plan.fmi_vars
        self._screen = plan.screen
        self._get_expr, self._set_target = plan.get_expr, plan.set_target
        self._getters: dict[VarType, dict[tuple, Callable | None]] = {k: {} for k in VarType}
        self._setters: dict[tuple, Callable | None] = {}
        self._registration_pending = True    # see DeferredRegistry

    @property
    def _real_outputs(self) -> list[tuple[str, Callable[[], Any]]]:
        """``(name, get)`` of every Real output (for the exact finiteness scan; made when it is needed)."""
        return [(name, functools.partial(get, self)) for name, get in self._plan.real_outputs]

    # -- adapter hooks ----------------------------------------------------------------------------------
    #: value reference -> (type, Python expression of ``s``) of the values the standard adds to the
    #: declared ones (FMI 3: ``time``), for the generated getters
    EXTRA_GET_EXPR: Mapping[int, tuple[VarType, str, str | None]] = MappingProxyType({})

    @classmethod
    def _fmi_layout(cls, variables: tuple[Var, ...]) -> tuple[FmiVariable, ...]:
        """How the standard publishes ``variables``: value references, names, arrays (a pure function of
        the declaration: computed once per class and declaration, see :func:`interface_plan`)."""
        raise NotImplementedError

    def _register_fmi(self, layout: tuple[FmiVariable, ...]) -> None:
        """Register ``layout`` on the pythonfmu slave; every host-set element must go through :meth:`_on_set`.
        Called on the first use of the package's registry (:class:`DeferredRegistry`), not at instantiation."""
        raise NotImplementedError

    def _base_get(self, kind: VarType, vrs) -> list:
        """The package's own (checked, slow) getter of type ``kind``; may raise for a bad reference."""
        raise NotImplementedError

    def _refused(self) -> Any:
        """What do_step returns when it refuses or fails (a pending problem, an exception, a divergence)."""
        raise NotImplementedError

    def report_error(self, msg: str) -> None:
        """Log ``msg`` with the standard's Error status."""
        raise NotImplementedError

    # -- fast accessors ---------------------------------------------------------------------------------
    def _compile_getter(self, kind: VarType, vrs: tuple) -> Callable | None:
        """``f(slave) -> [value, ...]`` (plain float / int / bool) for these value references of type
        ``kind``, or None (a reference that is not a variable of that type). Each array it reads is
        read once, as a list, if it is a float ndarray (else f raises and the caller takes the checked
        path)."""
        cache = self._getters[kind]
        if len(cache) >= _MAX_ACCESSORS:
            return None
        found = [self._get_expr.get(vr) for vr in vrs]
        f = None
        if found and all(x is not None and x[0] == kind for x in found):
            arrays: dict[str, str] = {}
            for _, _, attr in found:
                if attr is not None and attr not in arrays:
                    arrays[attr] = f"a{len(arrays)}"
            reads = "".join(f"{a} = s.{attr}\n    if {a}.dtype is not F8:\n        raise TypeError\n    "
                            f"{a} = {a}.tolist()\n    " for attr, a in arrays.items())
            items = [e if attr is None else e.format(a=arrays[attr]) for _, e, attr in found]
            f = _generated("g", "s", reads + "return [" + ", ".join(items) + "]")
        cache[vrs] = f
        return f

    def _fast_get(self, kind: VarType, vrs, blank):
        """Values of ``vrs`` by the generated getter of that list (made at its first use), else (a
        rejected value re-initialising, a getter that raises or cannot be made) the checked path.
        The adapters' get callbacks (:func:`fast_getter`) do the same with the look-up inlined."""
        key = tuple(vrs)
        f = self._getters[kind].get(key, False)
        if f is False:
            f = self._compile_getter(kind, key)
        if f is not None and not (self._init_mode and self._init_dirty):
            try:
                return f(self)
            except Exception:  # noqa: BLE001 -- the checked path below reports it
                pass
        return self._get_values(kind, vrs, blank)

    def _compile_setter(self, vrs: tuple) -> Callable | None:
        """``f(slave, values) -> bool`` storing the values if every one is a float in its range (NaN and
        +-inf never are), else False without storing anything; None if not all are scalar Real inputs or parameters."""
        if len(self._setters) >= _MAX_ACCESSORS:
            return None
        targets = [self._set_target.get(vr) for vr in vrs]
        f = None
        if targets and None not in targets:
            names = [f"v{i}" for i in range(len(targets))]
            test = " and ".join(f"type({n}) is float and {lo} <= {n} <= {hi}"
                                for n, (_, lo, hi) in zip(names, targets))
            body = (f"{', '.join(names)}, = values\n    if not ({test}):\n        return False\n    "
                    + "\n    ".join(f"s.{attr} = {n}" for n, (attr, _, _) in zip(names, targets))
                    + "\n    s._init_dirty = True\n    return True")
            f = _generated("p", "s, values", body)
        self._setters[vrs] = f
        return f

    # -- hooks for subclasses -------------------------------------------------------------------------
    def initialize(self) -> None:
        """Compute initial outputs/state from parameters and inputs (exit_initialization_mode)."""

    @abstractmethod
    def step(self, current_time: float, step_size: float) -> bool | None:
        """Advance from ``current_time`` by ``step_size``; return False to reject the step (Discard)."""
        raise NotImplementedError

    # -- error reporting --------------------------------------------------------------------------------
    def _on_set(self, var: Var, value: Any, put: Callable[[Any, Any], None]) -> None:
        """Store ``value`` for ``var`` with ``put(slave, value)`` if :meth:`_accept` accepts it."""
        if self._accept(var, value):
            put(self, value)
            self._init_dirty = True

    def _accept(self, var: Var, value: Any) -> bool:
        """True if the host may set ``var`` to ``value`` (its pending problem is cleared); else the problem
        is reported and kept pending (the next doStep refuses) and the caller keeps the old value."""
        settable = var.causality in (Causality.input, Causality.parameter) or (
            var.causality != Causality.calculatedParameter and var.variability != Variability.constant
            and (var.initial or default_initial(var.causality, var.variability)) in (Initial.exact, Initial.approx))
        problem = None if settable else f"{var.name} ({var.causality.name}) cannot be set by the host"
        problem = problem or check_value(var, value)
        if problem:
            old = getattr(self, binding(var.name).attr, None)
            kept = f"; value rejected, keeping {old!r}" if binding(var.name).index is None else "; value rejected"
            self._problems[var.name] = problem
            self.report_error(f"{self.FMI}Set{self.TYPE_NAMES[var.type]}: {problem}{kept}")
            return False
        self._problems.pop(var.name, None)
        return True

    def _guarded(self, what: str, f: Callable[[], Any]) -> bool:
        try:
            f()
            return True
        except Exception as exc:  # noqa: BLE001 -- converted into an FMI error report, by design
            self._failed(what, exc)
            return False

    def _failed(self, what: str, exc: Exception) -> None:
        """Record ``what`` as a pending problem (the next doStep refuses) and log it as Error."""
        self._problems[f"<{what}>"] = f"{what} failed: {type(exc).__name__}: {exc}"
        self.report_error(self._problems[f"<{what}>"])

    def _set_values(self, kind: VarType, vrs, values) -> None:
        """The checked setter: every element through :meth:`_accept`; a wrong reference is reported.

        Array elements are stored as their accessors store them (a modified copy of the array replaces
        it, see :func:`make_accessors`), with one copy per array and call: the elements a call sets go
        into the same copy, assigned once at the end -- the result of storing them one by one, without
        a copy of the array per element (a host sets a block's vector parameters in one call)."""
        call = f"{self.FMI}Set{self.TYPE_NAMES[kind]}"
        values = list(values)
        offset = 0
        staged: dict[str, np.ndarray] = {}   # array attribute -> its copy with this call's elements
        for vr in vrs:
            fv = self._fmi_vars.get(vr)
            if fv is None or fv.type != kind:
                self.report_error(f"{call}: valueReference {vr} is not a {self.TYPE_NAMES[kind]} variable")
                self._problems[f"<vr {vr}>"] = f"{call} on valueReference {vr}, not a {self.TYPE_NAMES[kind]} variable"
                offset += 1
                continue
            for v, value in zip(fv.members, values[offset:offset + fv.size]):
                try:
                    if not self._accept(v, value):
                        continue
                    b = binding(v.name)
                    if b.index is None:
                        self._accessors[v.name][1](self, value)
                    else:
                        arr = staged.get(b.attr)
                        if arr is None:
                            arr = staged[b.attr] = np.array(getattr(self, b.attr), dtype=float)
                        arr[b.index] = float(value)
                    self._init_dirty = True
                except Exception as exc:  # noqa: BLE001 -- converted into an FMI error report, by design
                    self._failed(f"{call}({v.name})", exc)
            offset += fv.size
        for attr, arr in staged.items():
            try:
                setattr(self, attr, arr)
            except Exception as exc:  # noqa: BLE001 -- converted into an FMI error report, by design
                self._failed(f"{call}({attr})", exc)

    def _set_real_values(self, vrs, values) -> None:
        if not self._problems:
            key = tuple(vrs)
            f = self._setters.get(key, False)
            if f is False:
                f = self._compile_setter(key)
            if f is not None:
                try:
                    if f(self, values):   # stored (and _init_dirty set)
                        return
                except Exception:  # noqa: BLE001 -- e.g. fewer values than references: the checked path
                    pass              # stores the valid pairs and reports the bad ones
        self._set_values(VarType.Real, vrs, values)

    # -- initialisation mode: outputs follow inputs on demand ------------------------------------------
    # Hosts that propagate values while every FMU is still in initialisation mode (libcosim, OMSimulator,
    # ecos) read outputs before ExitInitializationMode. So in initialisation mode every get first re-runs
    # initialize() if a value was set since the last run; initialize() must therefore be idempotent
    # (compute from parameters and inputs only). exit_initialization_mode runs it a final time.
    def enter_initialization_mode(self):
        self._init_mode = True
        self._init_dirty = True

    def _initialize_now(self):
        self._init_dirty = False
        self._problems.pop("<initialize>", None)
        self._guarded("initialize", self.initialize)

    def _refresh_if_initializing(self):
        if self._init_dirty and getattr(self, "_init_mode", False):
            self._initialize_now()

    def exit_initialization_mode(self):
        self._init_mode = False
        self._initialize_now()

    def _get_values(self, kind: VarType, vrs, blank):
        """A getter that never raises: a wrong or unknown value reference is reported (Error in the log,
        the next doStep refuses) and answered with ``blank`` values instead of killing the host."""
        self._refresh_if_initializing()
        try:
            return self._base_get(kind, vrs)
        except Exception as exc:  # noqa: BLE001 -- see the error policy in the module docstring
            msg = f"{self.FMI}Get{self.TYPE_NAMES[kind]}({list(vrs)}) failed: {type(exc).__name__}: {exc}"
            self._problems[f"<get {kind.value}>"] = msg
            self.report_error(msg)
            sizes = [self._fmi_vars[vr].size if vr in self._fmi_vars else 1 for vr in vrs]
            return [blank] * sum(sizes)

    def _do_step(self, current_time: float, step_size: float) -> Any:
        """True (step done), False (the slave rejected it: Discard) or :meth:`_refused`."""
        if self._problems:
            for msg in self._problems.values():
                self.report_error(f"{self.FMI}DoStep(t={current_time!r}) refused: {msg}")
            return self._refused()
        try:   # (not _guarded: no closure per step)
            ok = self.step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 -- converted into an FMI error report, by design
            self._failed(f"{self.FMI}DoStep(t={current_time!r}, h={step_size!r})", exc)
            return self._refused()
        if ok is False:
            return False
        screen = self._screen   # (_outputs_finite inlined: one call less per step)
        if screen is not None:
            try:
                if screen(self):
                    return True
            except Exception:  # noqa: BLE001 -- e.g. a missing attribute: the exact scan reports it
                pass
        bad = [name for name, get in self._real_outputs if not _finite_output(get)]
        if not bad:
            return True
        msg = (f"{self.FMI}DoStep(t={current_time!r}, h={step_size!r}) produced non-finite "
               f"{', '.join(bad)}")
        self._problems["<diverged>"] = msg
        self.report_error(msg)
        return self._refused()

    def _outputs_finite(self) -> bool:
        """Cheap screen: True if every Real output is certainly finite. The sum of all values is NaN or
        infinite if one of them is; a finite overflow of the sum (values near 1e308) only sends the
        caller to the exact per-variable scan."""
        screen = self._screen
        if screen is None:   # not generated
            return all(_finite_output(get) for _, get in self._real_outputs)
        try:
            return screen(self)
        except Exception:  # noqa: BLE001 -- e.g. a missing attribute: the exact scan reports it
            return False

    # -- FMU state: every declared variable, plus the pending problems --------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        state = {name: get(self) for name, get in self._plan.state_gets}
        state["<problems>"] = dict(self._problems)
        return state

    def _set_fmu_state(self, state: Mapping[str, Any]) -> None:
        for name, put in self._plan.state_puts:   # (computed outputs follow from the others)
            put(self, state[name])
        self._problems = dict(state.get("<problems>", {}))
