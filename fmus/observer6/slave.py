"""6-DOF observer FMU: linear-velocity estimation in 3-D from position, attitude, body rates and the
accelerometer -- eqs. (10)-(11) with x in R^3, q = [phi, theta, psi] and omega = [p, q, r] measured.

Wraps ``auvcosim.models.observers`` (its general 3-D path): method 0 -- nonlinear observer (10)-(11)
with gains (20); method 1 -- Kalman-filter observer (12)-(17); method 2 -- nonlinear observer with the
acceleration filter (25). a_c of (9) uses the measured rates, the lever arm r_a and g1(q) (6).
Timing as the 3-DOF observer FMU (a one-sample predictor, no direct feedthrough): the inputs sampled
at a communication point are stored (``y_held``, declared state) and drive the next doStep.
"""
from operator import attrgetter

import numpy as np

from auvcosim.fmus.interface import (Causality, InterfaceSlave, Var, Variability, VarType, array_vars, attrsetter,
                                     real_params)
from auvcosim.fmus.blocks import observing
from auvcosim.models import observers as ob

_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous
INPUT_NAMES = ("x_m", "y_m", "z_m", "phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m", "ax_m", "ay_m", "az_m")
INPUT_UNITS = ("m", "m", "m", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s", "m/s2", "m/s2", "m/s2")
_GET_INPUTS = attrgetter(*INPUT_NAMES)
N_STATE = len(ob.KALMAN_STATE_NAMES)
_XYZ = ("x", "y", "z")

INTERFACE = (
    *observing.OBSERVER_PARAMETERS,
    *real_params([
        ("u_hat0", 0.0, "m/s", "initial surge velocity estimate", -20.0, 20.0),
        ("v_hat0", 0.0, "m/s", "initial sway velocity estimate", -20.0, 20.0),
        ("w_hat0", 0.0, "m/s", "initial heave velocity estimate", -20.0, 20.0),
        ("x_hat0", 0.0, "m", "initial north position estimate", None, None),
        ("y_hat0", 0.0, "m", "initial east position estimate", None, None),
        ("z_hat0", 0.0, "m", "initial depth estimate", None, None),
    ]),
    *(Var(n, _I, _CONT, VarType.Real, 0.0, unit=u, description=f"measured {n[:-2]}")
      for n, u in zip(INPUT_NAMES, INPUT_UNITS)),
    *(Var(n, _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=(), description=f"{n[0]} estimate at t (samples up to t - h)")
      for n, u in zip(ob.OBSERVER_STATE_NAMES, ob.OBSERVER_STATE_UNITS)),
    *array_vars("xi", [0.0] * N_STATE, Causality.local, _CONT, labels=ob.KALMAN_STATE_NAMES,
                description="observer state (first 6, 9 or 27 elements used by method 0, 2, 1)"),
    *array_vars("y_held", [0.0] * len(INPUT_NAMES), Causality.local, _CONT, units=INPUT_UNITS,
                labels=INPUT_NAMES, description="inputs sampled at the last communication point"),
)


_SET_ESTIMATE = attrsetter(*ob.OBSERVER_STATE_NAMES)   # the outputs: xi[0:6] as plain floats


class AuvObserver6(InterfaceSlave):
    """3-D velocity observer (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvObserver6"

    _setup_ = None   # the observer's ob.ObserverSetup (_setup), None until set up

    def _setup(self):
        self._setup_ = observing.observer_setup(self)

    def _sample_inputs(self):
        self.y_held = np.array(_GET_INPUTS(self))

    def _publish(self, st):
        xi = np.zeros(N_STATE)
        xi[:st.size] = st
        self.xi = xi
        _SET_ESTIMATE(self, xi[:6].tolist())

    def initialize(self):
        self._setup()
        v0, x0 = (self.u_hat0, self.v_hat0, self.w_hat0), (self.x_hat0, self.y_hat0, self.z_hat0)
        self._publish(self._setup_.initial_state(v0, x0))
        self._sample_inputs()

    def step(self, current_time, step_size):
        if self._setup_ is None:   # restored from an FMU state into a fresh instance
            self._setup()
        setup = self._setup_
        x, y, z, phi, theta, psi, p, q, r, ax, ay, az = self.y_held.tolist()
        self._publish(setup.step(self.xi[:setup.n_state], (x, y, z), (phi, theta, psi), (p, q, r), (ax, ay, az),
                                 step_size))
        self._sample_inputs()
        return True

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        vars(self).pop("_setup_", None)   # parameters come back with the state: step() rebuilds the configuration


