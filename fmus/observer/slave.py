"""Observer FMU: linear-velocity estimation from positions, heading, yaw rate and accelerations.

Wraps ``auvcosim.models.observers`` in the horizontal plane (w = z = phi = theta = p = q = 0):
method 0 -- nonlinear observer (10)-(11) with gains (20); method 1 -- Kalman-filter observer
(12)-(17); method 2 -- nonlinear observer with the acceleration-estimating filter (25) instead
of the accelerometer. a_c of (9) uses the measured yaw rate, the lever arm r_a and g1(q) (6).

Timing (a one-sample predictor, no direct feedthrough): at every communication point (end of
initialisation, end of each doStep) the block samples its inputs and stores them; doStep(t, h)
first advances the estimate over [t, t + h] with the samples stored at t held (exact ZOH
solution, see ``models.observers``), so the output at t_k uses the samples up to t_{k-1}.
The stored samples are declared state (``y_held[1..7]``) and survive FMU state save/restore.
"""
from operator import attrgetter

import numpy as np

from auvcosim.fmus.interface import (Causality, InterfaceSlave, LazyArray, Var, Variability, VarType, array_vars,
                                     real_params)
from auvcosim.fmus.blocks import observing
from auvcosim.models import observers as ob

_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous
INPUT_NAMES = ("x_m", "y_m", "psi_m", "r_m", "ax_m", "ay_m", "az_m")
_GET_INPUTS = attrgetter(*INPUT_NAMES)
INPUT_UNITS = ("m", "m", "rad", "rad/s", "m/s2", "m/s2", "m/s2")
N_STATE = len(ob.KALMAN_STATE_NAMES)   # the largest of the three layouts

INTERFACE = (
    *observing.OBSERVER_PARAMETERS,
    *real_params([
        ("u_hat0", 0.0, "m/s", "initial surge velocity estimate", -20.0, 20.0),
        ("v_hat0", 0.0, "m/s", "initial sway velocity estimate", -20.0, 20.0),
        ("x_hat0", 0.0, "m", "initial north position estimate", None, None),
        ("y_hat0", 0.0, "m", "initial east position estimate", None, None),
    ]),
    *(Var(n, _I, _CONT, VarType.Real, 0.0, unit=u, description=f"measured {n[:-2]}")
      for n, u in zip(INPUT_NAMES, INPUT_UNITS)),
    *(Var(n, _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=(), description=d) for n, u, d in (
        ("u_hat", "m/s", "surge velocity estimate at t (from samples up to t - h)"),
        ("v_hat", "m/s", "sway velocity estimate at t"),
        ("x_hat", "m", "north position estimate at t"),
        ("y_hat", "m", "east position estimate at t"),
    )),
    *array_vars("xi", [0.0] * N_STATE, Causality.local, _CONT, labels=ob.KALMAN_STATE_NAMES,
                description="observer state (first 6, 9 or 27 elements used by method 0, 2, 1)"),
    *array_vars("y_held", [0.0] * len(INPUT_NAMES), Causality.local, _CONT, units=INPUT_UNITS,
                labels=INPUT_NAMES, description="inputs sampled at the last communication point"),
)


def _padded(used) -> np.ndarray:
    """The state vector ``xi`` from the elements the method uses (the rest are zero)."""
    xi = np.zeros(N_STATE)
    xi[:len(used)] = used
    return xi


class AuvObserver(InterfaceSlave):
    """Velocity observer (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvObserver"
    # Between reads the block keeps the state as the elements its method uses and the sampled inputs as
    # the tuple read; the declared arrays are made from them when read (the FMU state, a get of xi[i])
    xi = LazyArray(_padded)
    y_held = LazyArray(lambda inputs: np.array(inputs, dtype=float))
    _setup_ = None   # the observer's ob.ObserverSetup (_setup), None until set up

    def _publish(self, used):
        """Keep the state (its first ``len(used)`` elements) and set the outputs u_hat, v_hat, x_hat, y_hat
        (xi[0, 1, 3, 4]) as plain floats."""
        self._xi_src, self._xi_arr = used, None
        self.u_hat, self.v_hat, _, self.x_hat, self.y_hat = used.tolist()[:5]

    def _setup(self):
        self._setup_ = observing.observer_setup(self)

    def _sample_inputs(self):
        self._y_held_src, self._y_held_arr = _GET_INPUTS(self), None

    def initialize(self):
        self._setup()
        self._publish(self._setup_.initial_state((self.u_hat0, self.v_hat0, 0.0), (self.x_hat0, self.y_hat0, 0.0)))
        self._sample_inputs()

    def step(self, current_time, step_size):
        setup = self._setup_
        if setup is None:         # restored from an FMU state into a fresh instance
            self._setup()
            setup = self._setup_
        held = self._y_held_src
        if held is None:          # (restored: from the declared array)
            held = self.y_held.tolist()
        x_m, y_m, psi, r, ax, ay, az = held
        n = setup.n_state
        st = self._xi_src
        if st is None or len(st) != n:
            st = self.xi[:n]
        new = setup.step(st, (x_m, y_m, 0.0), (0.0, 0.0, psi), (0.0, 0.0, r), (ax, ay, az), step_size)
        self._xi_src, self._xi_arr = new, None                    # (_publish, _sample_inputs inlined)
        self.u_hat, self.v_hat, _, self.x_hat, self.y_hat = new.tolist()[:5]
        self._y_held_src, self._y_held_arr = _GET_INPUTS(self), None
        return True

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        # The parameters come back with the state and may differ from those this instance was initialised
        # with: drop the configuration derived from them, step() rebuilds it.
        vars(self).pop("_setup_", None)

