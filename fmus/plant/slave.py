"""Plant FMU: the 3-DOF NPS AUV II, eqs. (1)-(2) / App. B, integrated over each communication step.

Wraps ``auvcosim.models.plant`` (no physics here). doStep(t, h) integrates x' = f(x, tau) over
[t, t + h] with the input tau held (ZOH) by ``models.integration.integrate_step`` (RK4 with
internal step <= max_step, or scipy RK45/DOP853 with rtol/atol) and then outputs the state at
t + h and the acceleration nu'(t + h^-) evaluated with the same tau. No output depends on the
input within a step (no direct feedthrough); at initialisation nu' is evaluated with tau = 0.
Any communication step size is accepted.
"""
import numpy as np

from auvcosim.fmus.interface import (Causality, InterfaceSlave, Var, Variability, VarType, array_vars, attrsetter,
                                     real_params)
from auvcosim.models.integration import METHOD_CODES, IntegratorConfig, integrate_step
from auvcosim.models.params import PARAMETER_SET_NAMES, parameter_set
from auvcosim.models.plant import STATE_NAMES, STATE_UNITS, nu_dot, vehicle_rhs

_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_OUTPUTS = ("x", "y", "psi", "u", "v", "r", "u_dot", "v_dot", "r_dot")   # state[0:6], acc[0:3]
_SET_OUTPUTS = attrsetter(*_OUTPUTS)
_FIXED, _CONT = Variability.fixed, Variability.continuous

INTERFACE = (
    Var("parameter_set", _P, _FIXED, VarType.Integer, 0, min=0, max=len(PARAMETER_SET_NAMES) - 1,
        description="vehicle parameters: 0 = paper (App. B as printed), 1 = healey_lienard (Iz, Y_r, Cd of H&L 1993)"),
    *real_params([
        ("x0", 0.0, "m", "initial north position", None, None),
        ("y0", 0.0, "m", "initial east position", None, None),
        ("psi0", 0.0, "rad", "initial heading", None, None),
        ("u0", 0.0, "m/s", "initial surge velocity", -20.0, 20.0),
        ("v0", 0.0, "m/s", "initial sway velocity", -20.0, 20.0),
        ("r0", 0.0, "rad/s", "initial yaw rate", -5.0, 5.0),
    ]),
    Var("integration_method", _P, _FIXED, VarType.Integer, 0, min=0, max=len(METHOD_CODES) - 1,
        description="0 = RK4 fixed step, 1 = scipy RK45 adaptive, 2 = scipy DOP853 adaptive"),
    *real_params([
        ("max_step", 0.05, "s", "RK4 internal step (step split in ceil(h/max_step) equal parts); max step of the adaptive methods", 1e-6, 10.0),
        ("rtol", 1e-9, "", "relative tolerance of the adaptive methods", 1e-14, 1.0),
        ("atol", 1e-12, "", "absolute tolerance of the adaptive methods", 1e-16, 1.0),
    ]),
    Var("tau_X", _I, _CONT, VarType.Real, 0.0, unit="N", description="surge force, held over the step"),
    Var("tau_Y", _I, _CONT, VarType.Real, 0.0, unit="N", description="sway force, held over the step"),
    Var("tau_N", _I, _CONT, VarType.Real, 0.0, unit="N.m", description="yaw moment, held over the step"),
    *(Var(n, _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=(), description=d) for n, u, d in (
        ("x", "m", "north position (earth-fixed)"),
        ("y", "m", "east position (earth-fixed)"),
        ("psi", "rad", "heading (not wrapped)"),
        ("u", "m/s", "surge velocity (body)"),
        ("v", "m/s", "sway velocity (body)"),
        ("r", "rad/s", "yaw rate"),
        ("u_dot", "m/s2", "surge acceleration u' at the end of the step (tau of the step)"),
        ("v_dot", "m/s2", "sway acceleration v' at the end of the step"),
        ("r_dot", "rad/s2", "yaw acceleration r' at the end of the step"),
    )),
    *array_vars("state", [0.0] * 6, Causality.local, _CONT, units=STATE_UNITS, labels=STATE_NAMES,
                description="plant state x = [x, y, psi, u, v, r]"),
    *array_vars("acc", [0.0] * 3, Causality.local, _CONT, units=("m/s2", "m/s2", "rad/s2"),
                labels=("u'", "v'", "r'"), description="acceleration nu'"),
)


class AuvPlant(InterfaceSlave):
    """3-DOF NPS AUV II plant (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvPlant"

    _p = None   # the parameter set and integrator configuration (_setup), None until set up

    def _publish(self, state, acc, values):
        """Store the state and acceleration, and the outputs x .. r_dot as plain floats (``values``:
        the state's then the acceleration's elements), which every fmi2GetReal and the finiteness
        screen read (8 us per step as properties, ~0.2 us so)."""
        self.state, self.acc = state, acc
        _SET_OUTPUTS(self, values)

    def _setup(self):
        self._p = parameter_set(PARAMETER_SET_NAMES[self.parameter_set])
        self._cfg = IntegratorConfig(method=METHOD_CODES[self.integration_method], max_step=self.max_step,
                                     rtol=self.rtol, atol=self.atol)

    def initialize(self):
        self._setup()
        state = np.array([self.x0, self.y0, self.psi0, self.u0, self.v0, self.r0])
        acc = nu_dot(state[3:], np.zeros(3), self._p)
        self._publish(state, acc, state.tolist() + acc.tolist())

    def step(self, current_time, step_size):
        p = self._p
        if p is None:   # restored from an FMU state into a fresh instance
            self._setup()
            p = self._p
        tau = (self.tau_X, self.tau_Y, self.tau_N)   # the models read tau element by element, as floats
        state = integrate_step(vehicle_rhs, current_time, self.state, step_size, tau, p, self._cfg)
        x = state.tolist()
        acc = nu_dot(x[3:], tau, p)
        self._publish(state, acc, x + acc.tolist())
        return True

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        # The parameters come back with the state and may differ from those this instance was initialised
        # with: drop the configuration derived from them, step() rebuilds it.
        vars(self).pop("_p", None)   # (the class's None: step() sets up again)
