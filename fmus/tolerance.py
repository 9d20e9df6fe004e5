"""Equality of numbers written on another machine: within a tolerance of each column's scale.

Two kinds of equality hold in this project (docs/paper-notes.md, "Bit for bit and within a tolerance"):

* *same machine, same process setup*: bit for bit, where the design promises it (Gauss-Seidel = the
  in-process loop, FMI 3 = FMI 2, an FMU = its emulator, a rebuild byte-identical, ...). Those tests
  compare bytes and do not use this module.
* *a file committed from another machine* (the FMU cross-check references, the reproduction's
  ``results.json`` and tables): the CPU's BLAS kernel and SIMD loops may round a last bit
  differently, and the difference then grows along a run. Such a file is compared with a fresh result
  by :func:`deviation`: ``|fresh - committed| / scale`` per column, where ``scale`` is the column's
  largest magnitude in the committed file (1 for an all-zero column), so a near-zero entry is judged
  against its column, not against itself.

:data:`REFERENCE_RTOL` is the bound for the FMU cross-check references. Measured (tests/fmus/
test_cross_kernel.py, OpenBLAS kernels Haswell, Sandybridge, Nehalem, numpy with and without its
X86_V3 loops, and the files committed from another CPU): the worst deviation of any column of any
reference file was 8.1e-15 of its column's scale (``AuvController_ref.csv``, ``s[3]``, after 70 s of
adaptation); 1e-12 leaves a factor ~120 for other CPUs and libraries. Anything beyond it is a change of
the models, not of the rounding.

:data:`RESULTS_RTOL` is the bound for the reproduction's indices (``docs/reproduction*/results.json`` and
the tables, printed with six significant digits): a printed cell must be what the fresh value prints
as, or differ from it by at most ``RESULTS_RTOL`` relative (a value that sits on a rounding boundary of
the sixth digit). Measured: an initial surge or sway speed moved by one ulp changes the J indices of
every 400 s mission of Tables 1 and 2 (both parameter sets, Gamma in rad and degree units, with and
without noise, adaptive and perfect-model) by at most 1.7e-13 relative (the perfect-model cases, whose
J_r and J_psi are tiny), the adaptive and noisy ones by at most 7e-15, the 2000 s drift and
modification runs' J and final theta^ by at most 3.2e-15, the 6-DOF Table 1/2 missions (one ulp of u_c)
by at most 8e-15; the drift stop falls on the same step. A
last-bit difference does not grow: 1e-9 leaves a factor of several thousand.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["REFERENCE_RTOL", "RESULTS_RTOL", "Deviation", "deviation", "printed_within"]

#: Bound of |fresh - committed| / (column scale) for the FMU cross-check references (see above).
REFERENCE_RTOL = 1e-12
#: Bound of the relative difference of a reproduction index from its committed printed value (see above).
RESULTS_RTOL = 1e-9


@dataclass(frozen=True)
class Deviation:
    """How far ``actual`` is from ``wanted``: ``worst`` = max |actual - wanted| / scale over all entries,
    at ``row``, ``column``; ``bit_identical`` when every entry has the same bytes (NaN at the same places
    included); ``shape_mismatch`` when the arrays cannot be compared at all (then ``worst`` is inf)."""

    worst: float
    row: int = 0
    column: int = 0
    bit_identical: bool = False
    shape_mismatch: bool = False

    def within(self, rtol: float) -> bool:
        return not self.shape_mismatch and self.worst <= rtol

    def describe(self, names=None, times=None) -> str:
        """'bit-identical', or the worst deviation and where (``names``: the column names, ``times``:
        the rows' times)."""
        if self.shape_mismatch:
            return "shapes differ"
        if self.bit_identical:
            return "bit-identical"
        col = names[self.column] if names is not None else f"column {self.column}"
        row = f"t = {float(times[self.row])!r}" if times is not None else f"row {self.row}"
        return f"{self.worst:.3g} of the column scale at {col}, {row}"


def deviation(actual, wanted) -> Deviation:
    """Compare two tables (shape (rows,) or (rows, cols)) column by column against ``wanted``'s scale.

    A NaN or inf must sit at the same place with the same value in both; anywhere else it counts as an
    infinite deviation."""
    a, w = np.asarray(actual, dtype=float), np.asarray(wanted, dtype=float)
    if a.shape != w.shape:
        return Deviation(float("inf"), shape_mismatch=True)
    if a.ndim == 1:
        a, w = a[:, None], w[:, None]
    if a.size == 0:
        return Deviation(0.0, bit_identical=True)
    if a.tobytes() == w.tobytes():
        return Deviation(0.0, bit_identical=True)
    finite_w = np.where(np.isfinite(w), np.abs(w), 0.0)
    scale = finite_w.max(axis=0)
    scale[scale == 0.0] = 1.0
    same = (a == w) | (np.isnan(a) & np.isnan(w))
    with np.errstate(invalid="ignore", over="ignore"):
        rel = np.where(same, 0.0, np.abs(a - w) / scale)
    rel[np.isnan(rel)] = np.inf
    i, j = np.unravel_index(int(np.argmax(rel)), rel.shape)
    return Deviation(float(rel[i, j]), int(i), int(j))


def printed_within(fresh: float, cell: str, rtol: float = RESULTS_RTOL, digits: int = 6) -> bool:
    """Whether a committed table cell (``f"{value:.{digits}g}"``) holds ``fresh``: it prints the same, or
    ``fresh`` is within ``rtol`` (relative) of a value that does (the cell sits on a rounding boundary)."""
    if f"{fresh:.{digits}g}" == cell:
        return True
    try:
        printed = float(cell)
    except ValueError:
        return False            # a status ("drift", "diverged") where a number was computed
    if printed == 0.0 or not (math.isfinite(printed) and math.isfinite(fresh)):
        return False
    half_unit = 0.5 * 10.0 ** (math.floor(math.log10(abs(printed))) - digits + 1)
    return abs(fresh - printed) <= half_unit + rtol * abs(fresh)
