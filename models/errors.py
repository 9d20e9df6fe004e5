"""Error hierarchy of the mathematics layer.

Every error raised for bad user input is a :class:`ModelError`; parameter problems are
:class:`ParameterError`, which is also a ``ValueError`` so generic callers can catch it.
Messages always name the field, the offending value and the allowed range.
"""
from __future__ import annotations

import math
from typing import Iterable, Sequence


class ModelError(Exception):
    """Base class of all errors raised by ``auvcosim.models``."""


class ParameterError(ModelError, ValueError):
    """One or more parameters are invalid.

    ``problems`` lists every problem found (one string each), so a user fixes them in one pass.
    """

    def __init__(self, problems: Sequence[str] | str, owner: str = ""):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        self.owner = owner
        head = f"invalid {owner}: " if owner else "invalid parameters: "
        if len(self.problems) == 1:
            msg = head + self.problems[0]
        else:
            msg = head + f"{len(self.problems)} problems\n" + "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(msg)


def check_finite(name: str, value, problems: list[str]) -> bool:
    """Append a problem if ``value`` (scalar or array) is not finite; return True when it is."""
    import numpy as np

    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        problems.append(f"{name} = {value!r} is not finite (allowed: finite real numbers)")
        return False
    return True


def check_range(name: str, value: float, problems: list[str], *, lo: float | None = None,
                hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
                unit: str = "") -> bool:
    """Append a problem if scalar ``value`` is NaN/inf or outside [lo, hi] (or open ends); return True if ok."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        problems.append(f"{name} = {value!r} is not a real number")
        return False
    if not isinstance(value, str):
        value = v  # show plain floats, not numpy reprs
    u = f" {unit}" if unit else ""
    lo_s = "-inf" if lo is None else repr(lo)
    hi_s = "inf" if hi is None else repr(hi)
    rng = f"{'(' if lo_open or lo is None else '['}{lo_s}, {hi_s}{')' if hi_open or hi is None else ']'}"
    if not math.isfinite(v):
        problems.append(f"{name} = {value!r} is not finite (allowed range {rng}{u})")
        return False
    bad = False
    if lo is not None:
        bad = v <= lo if lo_open else v < lo
    if not bad and hi is not None:
        bad = v >= hi if hi_open else v > hi
    if bad:
        problems.append(f"{name} = {value!r}{u} is outside the allowed range {rng}{u}")
        return False
    return True


def parse_enum(cls, value, name: str):
    """The member of the string-valued enum ``cls`` that ``value`` is (a member, or its value in any case);
    :class:`ParameterError` naming ``name``, the value and the allowed values otherwise."""
    if isinstance(value, cls):
        return value
    try:
        return cls(str(value).lower())
    except ValueError:
        raise ParameterError(f"{name} = {value!r} is not one of {[m.value for m in cls]}") from None


def raise_if(problems: Iterable[str], owner: str = "") -> None:
    """Raise :class:`ParameterError` listing all ``problems`` if there are any."""
    problems = list(problems)
    if problems:
        raise ParameterError(problems, owner)
