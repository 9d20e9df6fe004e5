"""6-DOF controller FMU: ASB (28)-(31) and DCAL (32)-(35) through T(eta), adaptive or fixed-parameter, and
the PD baseline tau = g(eta) - T(eta)^T K_D s.

Wraps ``auvcosim.models.control6``. ``position[k]`` selects, per DOF, a position-controlled coordinate
(row k of J(eta)) or a velocity-controlled one (default: u, v velocity; z, phi, theta, psi position).
theta holds the independent entries of M and D of ``parameter_set`` (``models.regressor6``): 31 for
the 6-DOF NPS AUV II, 14 for the embeddings of the 3-DOF sets; the vectors ``Gamma``, ``theta0``,
``theta_bar`` and ``theta_hat`` have MAX_THETA entries of which the first ``n_theta`` (an output) are
used. g(eta) of the set is compensated (known). Timing as the 3-DOF controller FMU: tau at a
communication point uses the inputs sampled there (direct feedthrough) and the current estimate; the
estimate advances by forward Euler over the next step with the inputs stored in ``held`` (declared
state), by the same function call the in-process loop makes.
"""
from operator import attrgetter

import numpy as np

from auvcosim.fmus.interface import Causality, InterfaceSlave, Var, Variability, VarType, array_vars
from auvcosim.fmus.blocks import control
from auvcosim.models import control6 as c6
from auvcosim.models import controllers as ctl
from auvcosim.models.npsauv6 import NPSAUV_6DOF, SIXDOF_PARAMETER_SETS, sixdof_parameter_set
from auvcosim.models.regressor6 import RegressorStructure

_STRUCTURE0 = RegressorStructure.of(NPSAUV_6DOF)
MAX_THETA = _STRUCTURE0.size
_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous
_DOF = c6.DOF_NAMES
MEASURED_NAMES = ("x_m", "y_m", "z_m", "phi_m", "theta_m", "psi_m", "u_m", "v_m", "w_m", "p_m", "q_m", "r_m")
#: The 18 desired inputs (scalars), in the order of ``models.control6.DESIRED6_NAMES``.
DESIRED_INPUTS = c6.DESIRED6_VARIABLES
_WORD = {"pos": "pose", "rate": "rate", "acc": "acceleration"}
_INPUTS = DESIRED_INPUTS + MEASURED_NAMES
_GET_INPUTS = attrgetter(*_INPUTS)
_THETA0 = [float(t) for t in _STRUCTURE0.theta(NPSAUV_6DOF)]
_THETA_LABELS = tuple(f"{n} of the npsauv_6dof set" for n in _STRUCTURE0.names)
_GAIN_UNITS = ("N.s/m", "N.s/m", "N.s/m", "N.m.s", "N.m.s", "N.m.s")

INTERFACE = (
    Var("law", _P, _FIXED, VarType.Integer, 0, min=0, max=len(ctl.LAW_CODES) - 1,
        description="0 = ASB (30)-(31), 1 = DCAL (32)-(35), 2 = PD baseline tau = g(eta) - T^T K_D s (theta^ unused)"),
    Var("adaptive", _P, _FIXED, VarType.Boolean, True,
        description="true: update theta^ by (31)/(35); false: fixed theta^ = theta0"),
    Var("parameter_set", _P, _FIXED, VarType.Integer, 0, min=0, max=len(SIXDOF_PARAMETER_SETS) - 1,
        description="model of the regressor and g(eta): 0 = npsauv_6dof, 1 = paper, 2 = healey_lienard (6-DOF embeddings)"),
    *(Var(f"position_{d}", _P, _FIXED, VarType.Boolean, bool(b),
          description=f"{d}: true -> position controlled (row of J(eta)), false -> velocity controlled")
      for d, b in zip(_DOF, c6.MISSION_COORDINATES)),
    *array_vars("Lambda", [0.1] * 6, _P, _FIXED, units="1/s", labels=_DOF, min=1e-9, max=1e6,
                description="diagonal of Lambda (acts on position-controlled rows), paper 0.1 I"),
    *array_vars("K_D", [5000.0] * 6, _P, _FIXED, units=_GAIN_UNITS, labels=_DOF, min=1e-9, max=1e12,
                description="diagonal of K_D, paper 5000 I"),
    *control.dcal_gain_vars(6, _DOF),
    *array_vars("Gamma", [100.0] * MAX_THETA, _P, _FIXED, labels=_THETA_LABELS, min=0.0, max=1e15,
                description="diagonal of Gamma (SI units of theta), paper 100 I; first n_theta used"),
    *array_vars("theta0", _THETA0, _P, _FIXED, labels=_THETA_LABELS,
                description="initial estimate theta^(0), first n_theta used (default: the npsauv_6dof theta)"),
    *control.modification_vars("robust modification: 0 none, 1 sigma, 2 e1 (Narendra & Annaswamy 1987)", _THETA0,
                              labels=_THETA_LABELS),
    *(Var(n, _I, _CONT, VarType.Real, 0.0, unit=u,
          description=f"desired {_WORD[n.split('_')[0]]} of the {n.split('_')[-1]} coordinate (guidance)")
      for n, u in zip(DESIRED_INPUTS, c6.DESIRED6_UNITS)),
    *(Var(n, _I, _CONT, VarType.Real, 0.0, unit=u, description=f"measured or estimated {n[:-2]}")
      for n, u in zip(MEASURED_NAMES, c6.DESIRED6_UNITS[:12])),
    *(Var(f"tau_{n}", _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=_INPUTS, description=f"generalised force {n}")
      for n, u in zip("XYZKMN", ("N", "N", "N", "N.m", "N.m", "N.m"))),
    Var("n_theta", _O, Variability.discrete, VarType.Integer, MAX_THETA, depends_on=(),
        description="number of parameters of the set (entries of theta_hat in use)"),
    *array_vars("theta_hat", [0.0] * MAX_THETA, _O, _CONT, labels=_THETA_LABELS, depends_on=(),
                description="estimate used for the current tau (first n_theta)"),
    *array_vars("s", [0.0] * 6, _O, _CONT, labels=_DOF, depends_on=_INPUTS, description="measure of tracking s, (28)"),
    *array_vars("held", [0.0] * len(_INPUTS), Causality.local, _CONT, labels=_INPUTS,
                description="inputs sampled at the last communication point"),
)


class AuvController6(control.HeldInputsController, InterfaceSlave):
    """6-DOF ASB / DCAL controller (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvController6"

    def _setup(self):
        self._p = sixdof_parameter_set(SIXDOF_PARAMETER_SETS[self.parameter_set])
        self._S = RegressorStructure.of(self._p)
        n = self._S.size
        self.n_theta = n
        self._cfg = c6.Controller6Config(position=tuple(bool(getattr(self, f"position_{d}")) for d in _DOF),
                                         Gamma=np.array(self.Gamma[:n]), **control.law_options(self, n))

    def _call(self, theta, held, h):
        return c6.controller6_step(theta, held[:18], held[18:24], held[24:30], h, self._cfg, self._p, self._S)

    def _sample(self, theta):
        """Sample the inputs, output tau and s computed with the estimate ``theta`` and keep the estimate
        for the next point (a cache valid while ``theta_hat`` -- read-only -- and ``held`` are the very
        objects it was computed from, :class:`~auvcosim.fmus.control.HeldInputsController`)."""
        inputs = _GET_INPUTS(self)    # plain floats: the checks of the set path made them so
        h = self._h_last
        theta_next, tau, s = self._call(theta, inputs, h)
        self.tau_X, self.tau_Y, self.tau_Z, self.tau_K, self.tau_M, self.tau_N = tau.tolist()
        self.s = s
        out = np.zeros(MAX_THETA)
        out[:theta.size] = theta
        out.setflags(write=False)
        self.theta_hat = out
        self._keep(inputs, out, h, theta_next)

    def _theta_in(self):
        return np.array(self.theta_hat[:self._S.size])

    def initialize(self):
        self._setup()
        self._sample(np.array(self.theta0[:self._S.size], dtype=float))
