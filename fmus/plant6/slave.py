"""6-DOF plant FMU: the NPS AUV II in the Appendix-A form, or the full Healey & Lienard equations.

Wraps ``auvcosim.models.npsauv6`` / ``models.sixdof`` (no physics here). ``plant`` selects the model
integrated: 0 = the Appendix-A model M nu' + C(nu) nu + D(nu) nu + g(eta) = tau of ``parameter_set``
(0 = the 6-DOF NPS AUV II after Healey & Lienard 1993, 1 / 2 = the 6-DOF embeddings of the 3-DOF
``paper`` / ``healey_lienard`` sets), 1 = the full Healey & Lienard equations driven by tau (the
"true vehicle"; NPS AUV II set only). doStep(t, h) integrates [eta, nu] over [t, t + h] with tau
held (ZOH) by ``models.integration.integrate_step`` and outputs the state at t + h and nu'(t + h^-)
evaluated with the same tau. No direct feedthrough; at initialisation nu' is evaluated with tau = 0.
"""
import numpy as np

from auvcosim.fmus.interface import (Causality, InterfaceSlave, Var, Variability, VarType, array_vars, attrsetter,
                                     real_params)
from auvcosim.models.integration import METHOD_CODES, IntegratorConfig, integrate_step
from auvcosim.models.npsauv6 import SIXDOF_PARAMETER_SETS, Plant6, plant6_functions
from auvcosim.models.sensors6 import TRUTH6_NAMES, TRUTH6_UNITS
from auvcosim.models.sixdof import INPUT_NAMES, STATE_NAMES, STATE_UNITS

METHODS = METHOD_CODES
PLANTS = tuple(Plant6)
_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous
_TAU_UNITS = ("N", "N", "N", "N.m", "N.m", "N.m")
_INITIAL = [(f"{n}0", 0.0, u, f"initial {n}", lo, hi) for n, u, lo, hi in zip(
    STATE_NAMES, STATE_UNITS, (None,) * 3 + (-3.2, -1.55, None) + (-20.0,) * 3 + (-5.0,) * 3,
    (None,) * 3 + (3.2, 1.55, None) + (20.0,) * 3 + (5.0,) * 3)]

INTERFACE = (
    Var("parameter_set", _P, _FIXED, VarType.Integer, 0, min=0, max=len(SIXDOF_PARAMETER_SETS) - 1,
        description="0 = npsauv_6dof (Healey & Lienard 1993, Appendix-A form), 1 = paper, 2 = healey_lienard "
                    "(6-DOF embeddings of the 3-DOF sets)"),
    Var("plant", _P, _FIXED, VarType.Integer, 0, min=0, max=len(PLANTS) - 1,
        description="0 = Appendix-A model of the set, 1 = full Healey & Lienard equations (set 0 only)"),
    *real_params(_INITIAL),
    Var("integration_method", _P, _FIXED, VarType.Integer, 0, min=0, max=len(METHODS) - 1,
        description="0 = RK4 fixed step, 1 = scipy RK45 adaptive, 2 = scipy DOP853 adaptive"),
    *real_params([
        ("max_step", 0.1, "s", "RK4 internal step (step split in ceil(h/max_step) equal parts); max step of the adaptive methods", 1e-6, 10.0),
        ("rtol", 1e-9, "", "relative tolerance of the adaptive methods", 1e-14, 1.0),
        ("atol", 1e-12, "", "absolute tolerance of the adaptive methods", 1e-16, 1.0),
    ]),
    *(Var(f"tau_{n}", _I, _CONT, VarType.Real, 0.0, unit=u, description=f"generalised force {n}, held over the step")
      for n, u in zip(INPUT_NAMES, _TAU_UNITS)),
    *(Var(n, _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=(),
          description=f"{n} at the end of the step" + (" (tau of the step)" if n.endswith("_dot") else ""))
      for n, u in zip(TRUTH6_NAMES, TRUTH6_UNITS)),
    *array_vars("state", [0.0] * 12, Causality.local, _CONT, units=STATE_UNITS, labels=STATE_NAMES,
                description="plant state [eta, nu]"),
    *array_vars("acc", [0.0] * 6, Causality.local, _CONT, units=TRUTH6_UNITS[12:], labels=TRUTH6_NAMES[12:],
                description="acceleration nu'"),
)


_SET_OUTPUTS = attrsetter(*TRUTH6_NAMES)   # the outputs: the state's then nu''s elements, plain floats


class AuvPlant6(InterfaceSlave):
    """6-DOF NPS AUV II plant (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvPlant6"

    def _setup(self):
        self._rhs, self._nu_dot, self._p = plant6_functions(PLANTS[self.plant], SIXDOF_PARAMETER_SETS[self.parameter_set])
        self._cfg = IntegratorConfig(method=METHODS[self.integration_method], max_step=self.max_step,
                                     rtol=self.rtol, atol=self.atol)

    def initialize(self):
        self._setup()
        state = np.array([getattr(self, f"{n}0") for n in STATE_NAMES])
        self._publish(state, self._nu_dot(state[:6], state[6:], np.zeros(6), self._p))

    def _publish(self, state, acc):
        """Store the state and nu', and the outputs (plain floats copied from them: every get and the
        finiteness screen read them, as properties they cost ~0.2 us each)."""
        self.state, self.acc = state, acc
        _SET_OUTPUTS(self, state.tolist() + acc.tolist())

    _p = None   # the plant functions and parameters (_setup), None until set up

    def step(self, current_time, step_size):
        if self._p is None:   # restored from an FMU state into a fresh instance
            self._setup()
        tau = np.array([self.tau_X, self.tau_Y, self.tau_Z, self.tau_K, self.tau_M, self.tau_N])
        state = integrate_step(self._rhs, current_time, self.state, step_size, tau, self._p, self._cfg)
        self._publish(state, self._nu_dot(state[:6], state[6:], tau, self._p))
        return True

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        vars(self).pop("_p", None)   # parameters come back with the state: step() rebuilds the configuration


