"""The observer FMUs' shared pieces (:mod:`auvcosim.fmus.blocks`): their parameters before the initial
estimates, and the observer set-up made from them."""
import numpy as np

from auvcosim.fmus.blocks.sensing import LEVER_ARM_AND_GRAVITY
from auvcosim.fmus.interface import Causality, Var, Variability, VarType, array_vars, real_params
from auvcosim.models import observers as ob

__all__ = ["OBSERVER_PARAMETERS", "observer_setup"]

_P, _FIXED = Causality.parameter, Variability.fixed
_XYZ = ("x", "y", "z")

_K = ob.KalmanConfig()
#: the observer FMUs' parameters before their initial estimates: the method, the gains (20)/(25), the Kalman
#: noise model, r_a and g
OBSERVER_PARAMETERS = (
    Var("method", _P, _FIXED, VarType.Integer, 0, min=0, max=len(ob.ObserverMethod) - 1,
        description="0 = nonlinear observer (10)-(11), 1 = Kalman filter (12)-(17), 2 = nonlinear with filter (25)"),
    *array_vars("K10", [0.001] * 3, _P, _FIXED, units="1/s2", labels=_XYZ, min=1e-12, max=1e6,
                description="diagonal of K10, eq. (20) (paper: 0.001 I)"),
    *array_vars("K20", [1.0] * 3, _P, _FIXED, units="1/s", labels=_XYZ, min=1e-12, max=1e6,
                description="diagonal of K20, eq. (20) (paper: 1.0 I)"),
    *real_params([("T", 10.0, "s", "low-pass time constant of filter (25)", 1e-6, 1e6)]),
    *array_vars("K00", [0.1] * 3, _P, _FIXED, units="1/s2", labels=_XYZ, min=1e-12, max=1e6,
                description="diagonal of K00 of filter (25), K0 = K00 / T"),
    *array_vars("Q", [float(q) for q in np.diag(_K.Q_m)], _P, _FIXED, labels=ob.OBSERVER_STATE_NAMES,
                min=0.0, max=1e6, description="diagonal of the Kalman process-noise density Q"),
    *array_vars("R", [float(r) for r in np.diag(_K.R_m)], _P, _FIXED, units="m2", labels=_XYZ,
                min=1e-12, max=1e6, description="diagonal of the Kalman position-noise covariance R"),
    *array_vars("P0", [float(p) for p in np.diag(_K.P0_m)], _P, _FIXED, labels=ob.OBSERVER_STATE_NAMES,
                min=0.0, max=1e9, description="diagonal of the initial Kalman covariance P(0)"),
    *LEVER_ARM_AND_GRAVITY,
)

_OBSERVER_DIAGONALS = ("K10", "K20", "K00", "Q", "R", "P0")


def observer_setup(slave) -> ob.ObserverSetup:
    """The :class:`~auvcosim.models.observers.ObserverSetup` of an observer FMU's parameters (``method``, ``T``,
    the diagonals ``K10 K20 K00 Q R P0``, the lever arm ``r_a_x/y/z`` and ``g``), shared by the instances of a
    process with the same values (:func:`~auvcosim.models.observers.cached_setup`)."""
    return ob.cached_setup(slave.method, slave.T,
                           *(np.asarray(getattr(slave, n), dtype=float).tobytes() for n in _OBSERVER_DIAGONALS),
                           np.array((slave.r_a_x, slave.r_a_y, slave.r_a_z), dtype=float).tobytes(),
                           np.array(slave.g, dtype=float).tobytes())
