"""Controller FMU: the ASB (46)/(48) and DCAL (47)/(49) adaptive laws, adaptive or fixed-parameter, and the
PD baseline tau = -K_D s (no model feedforward, no estimate).

Wraps ``auvcosim.models.controllers`` (J(eta) = I, surge/sway velocity control, heading control).
Timing: at every communication point (end of initialisation, end of each doStep) the block
samples the desired and measured states, outputs tau computed with the current estimate theta^
(direct feedthrough). The estimate advances by forward Euler over the coming step,
theta^ <- theta^ + h theta^'(inputs at this point); since h is the size of the *next* doStep,
the sampled inputs are stored (``held[1..11]``, declared state) and the update is made at the
start of the next doStep with the same function call the in-process loop makes, so both are
bit-identical. theta_hat[i] outputs the estimate used for the current tau.
"""
from operator import attrgetter

from auvcosim.fmus.interface import Causality, InterfaceSlave, Var, Variability, VarType, array_vars
from auvcosim.fmus.blocks import control
from auvcosim.models import controllers as ctl
from auvcosim.models.params import PAPER, THETA_NAMES, THETA_UNITS

_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous
_DES_UNITS = ("rad", "rad/s", "rad/s2", "m/s", "m/s2", "m/s", "m/s2")
_MEAS = ("psi_m", "u_m", "v_m", "r_m")
_MEAS_UNITS = ("rad", "m/s", "m/s", "rad/s")
_DOF = ("surge", "sway", "yaw")
_INPUTS = ctl.DESIRED_NAMES + _MEAS
_GET_INPUTS = attrgetter(*_INPUTS)

INTERFACE = (
    Var("law", _P, _FIXED, VarType.Integer, 0, min=0, max=len(ctl.LAW_CODES) - 1,
        description="0 = ASB (46), 1 = DCAL (47), 2 = PD baseline tau = -K_D s (theta^ unused, not adapted)"),
    Var("adaptive", _P, _FIXED, VarType.Boolean, True,
        description="true: update theta^ by (48)/(49); false: fixed theta^ = theta0 ('perfect model' when theta0 = theta)"),
    *array_vars("Lambda", [0.1] * 3, _P, _FIXED, units="1/s", labels=_DOF, min=1e-9, max=1e6,
                description="diagonal of Lambda (only yaw acts), paper 0.1 I"),
    *array_vars("K_D", [5000.0] * 3, _P, _FIXED, units=("N.s/m", "N.s/m", "N.m.s"), labels=_DOF, min=1e-9, max=1e12,
                description="diagonal of K_D, (32)/(34), paper 5000 I"),
    *control.dcal_gain_vars(3, _DOF),
    *array_vars("Gamma", [100.0] * 8, _P, _FIXED, labels=THETA_NAMES, min=0.0, max=1e15,
                description="diagonal of the adaptation gain Gamma (SI units of theta), paper 100 I"),
    *array_vars("theta0", [float(t) for t in PAPER.theta], _P, _FIXED, units=THETA_UNITS, labels=THETA_NAMES,
                description="initial estimate theta^(0) (default: the paper's true theta)"),
    *control.modification_vars("robust modification of the update law: 0 none, 1 sigma, 2 e1 (Narendra & Annaswamy 1987)",
                              [float(t) for t in PAPER.theta], units=THETA_UNITS, labels=THETA_NAMES),
    *(Var(n, _I, _CONT, VarType.Real, 0.0, unit=u, description=f"desired {n[:-2]} from guidance")
      for n, u in zip(ctl.DESIRED_NAMES, _DES_UNITS)),
    *(Var(n, _I, _CONT, VarType.Real, 0.0, unit=u, description=f"measured or estimated {n[:-2]}")
      for n, u in zip(_MEAS, _MEAS_UNITS)),
    Var("tau_X", _O, _CONT, VarType.Real, 0.0, unit="N", depends_on=_INPUTS, description="surge force"),
    Var("tau_Y", _O, _CONT, VarType.Real, 0.0, unit="N", depends_on=_INPUTS, description="sway force"),
    Var("tau_N", _O, _CONT, VarType.Real, 0.0, unit="N.m", depends_on=_INPUTS, description="yaw moment"),
    *array_vars("theta_hat", [0.0] * 8, _O, _CONT, units=THETA_UNITS, labels=THETA_NAMES, depends_on=(),
                description="estimate used for the current tau"),
    *array_vars("s", [0.0] * 3, _O, _CONT, units=("m/s", "m/s", "rad/s"), labels=_DOF, depends_on=_INPUTS,
                description="measure of tracking s, (44)"),
    *array_vars("held", [0.0] * len(_INPUTS), Causality.local, _CONT, units=_DES_UNITS + _MEAS_UNITS,
                labels=_INPUTS, description="inputs sampled at the last communication point"),
)


class AuvController(control.HeldInputsController, InterfaceSlave):
    """ASB / DCAL / PD controller (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvController"

    def _setup(self):
        self._cfg = ctl.ControllerConfig(Gamma=tuple(self.Gamma), **control.law_options(self))

    def _call(self, theta, inputs, h):
        return ctl.controller_step(theta, inputs[:7], inputs[7:], h, self._cfg)

    def _theta_in(self):
        return self.theta_hat

    def _sample(self, theta):
        """Sample the inputs and output tau and s computed with the estimate ``theta`` (an array of
        this block's own: it becomes ``theta_hat``); keep the estimate for the next point
        (:class:`~auvcosim.fmus.control.HeldInputsController`)."""
        inputs = _GET_INPUTS(self)    # plain floats: the checks of the set path made them so
        h = self._h_last
        theta_next, tau, s = ctl.controller_step(theta, inputs[:7], inputs[7:], h, self._cfg)
        self.tau_X, self.tau_Y, self.tau_N = tau.tolist()
        theta.setflags(write=False)
        self.s, self.theta_hat = s, theta
        self._keep(inputs, theta, h, theta_next)

    def initialize(self):
        self._setup()
        self._sample(ctl.initial_state(tuple(self.theta0)))
