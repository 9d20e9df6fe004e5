"""fmus/tolerance.py: the rule by which a file committed from another machine is compared."""
import math

import numpy as np

from auvcosim.fmus.tolerance import REFERENCE_RTOL, deviation, printed_within


def test_deviation_is_relative_to_each_columns_scale():
    wanted = np.array([[0.0, 1000.0, 1e-3], [0.5, -2000.0, 0.0]])
    actual = wanted + np.array([[0.0, 2e-11, 0.0], [0.0, 0.0, 1e-16]])
    dev = deviation(actual, wanted)
    assert not dev.bit_identical and (dev.row, dev.column) == (1, 2)      # 1e-16 of 1e-3 beats 2e-11 of 2000
    assert math.isclose(dev.worst, 1e-13, rel_tol=1e-3) and dev.within(REFERENCE_RTOL) and not dev.within(1e-14)
    assert deviation(wanted, wanted.copy()).bit_identical
    assert deviation(wanted[:1], wanted).shape_mismatch and not deviation(wanted[:1], wanted).within(1.0)


def test_deviation_of_non_finite_entries():
    w = np.array([1.0, np.nan, np.inf])
    assert deviation(w.copy(), w).bit_identical
    assert deviation(np.array([1.0, 0.0, np.inf]), w).worst == math.inf
    assert deviation(np.zeros(3), np.array([0.0, -0.0, 0.0])).worst == 0.0     # -0.0 == 0.0, not the same bytes


def test_printed_within_the_sixth_digit_or_the_tolerance():
    assert printed_within(6.194331e-05, "6.19433e-05")
    assert printed_within(6.194335e-05 + 1e-15, "6.19433e-05")             # on the rounding boundary
    assert not printed_within(6.19434e-05, "6.19433e-05")
    assert not printed_within(4.0, "drift") and printed_within(float("nan"), "nan")
