"""Pieces of FMU slaves that several blocks share: embedded into each FMU that uses them.

A slave imports this module as ``import auvcosim.fmus.blocks as blocks`` and lists ``"auvcosim.fmus.blocks"`` under
``embed`` in its ``fmu.toml``; the build copies it into the FMU's private package (``P.blocks``), so two FMUs in
one process each run their own copy (no module name is shared, see ``fmus/build.py``).
"""
import numpy as np

from auvcosim.models import observers as ob

__all__ = ["observer_setup"]

_OBSERVER_DIAGONALS = ("K10", "K20", "K00", "Q", "R", "P0")


def observer_setup(slave) -> ob.ObserverSetup:
    """The :class:`~auvcosim.models.observers.ObserverSetup` of an observer FMU's parameters (``method``, ``T``,
    the diagonals ``K10 K20 K00 Q R P0``, the lever arm ``r_a_x/y/z`` and ``g``), shared by the instances of a
    process with the same values (:func:`~auvcosim.models.observers.cached_setup`)."""
    return ob.cached_setup(slave.method, slave.T,
                           *(np.asarray(getattr(slave, n), dtype=float).tobytes() for n in _OBSERVER_DIAGONALS),
                           np.array((slave.r_a_x, slave.r_a_y, slave.r_a_z), dtype=float).tobytes(),
                           np.array(slave.g, dtype=float).tobytes())
