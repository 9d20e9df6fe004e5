"""3-D guidance FMU: LOS heading (42)-(43) with its pre-filters and reference models, a depth reference
from way-points with depth, a pitch reference, phi_d = 0.

Wraps ``auvcosim.models.guidance6`` (its horizontal part is ``models.guidance``, bit for bit). Way-points
are Real parameters ``wp_x[i]``, ``wp_y[i]``, ``wp_z[i]`` (i = 1 .. MAX_WAYPOINTS), the first
``n_waypoints`` used. Outputs, for the 6-DOF controller's coordinates (u, v velocity; z, phi, theta, psi
position): ``pos_d_<dof>`` = [0, 0, z_d, 0, theta_d, psi_d], ``rate_d_<dof>`` = [u_d, v_d, z_d', 0,
theta_d', psi_d'], ``acc_d_<dof>`` their derivatives, dof = surge, sway, heave, roll, pitch, yaw. Timing as the 3-DOF guidance FMU: at every
communication point the block samples x_m, y_m, switches way-points and outputs the references held
in its filter state (no direct feedthrough); the filters are propagated exactly (ZOH) at the next
doStep, when the step size is known.
"""
import math

import numpy as np

from auvcosim.fmus.interface import (Causality, InterfaceSlave, Var, Variability, VarType, array_vars, attrsetter,
                                     real_params)
import auvcosim.fmus.blocks as blocks
from auvcosim.models import guidance as gd
from auvcosim.models import guidance6 as g6

MAX_WAYPOINTS = 32
_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous
_DEFAULT_WP = ((0.0, 0.0, 0.0), (70.0, 0.0, 10.0), (140.0, 50.0, 20.0), (210.0, 0.0, 10.0), (280.0, 0.0, 5.0))
_DOF = ("surge", "sway", "heave", "roll", "pitch", "yaw")
_POS_UNITS = ("m", "m", "m", "rad", "rad", "rad")
_RATE_UNITS = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
_ACC_UNITS = ("m/s2", "m/s2", "m/s2", "rad/s2", "rad/s2", "rad/s2")
#: The 18 desired values, scalar outputs in the order of ``models.control6.DESIRED6_NAMES``.
DESIRED_OUTPUTS = tuple(f"{v}_{k}" for v in ("pos_d", "rate_d", "acc_d") for k in _DOF)
_SET_DESIRED = attrsetter(*DESIRED_OUTPUTS)


def _pad(values):
    values = list(values)
    return values + [0.0] * (MAX_WAYPOINTS - len(values))


INTERFACE = (
    Var("n_waypoints", _P, _FIXED, VarType.Integer, len(_DEFAULT_WP), min=2, max=MAX_WAYPOINTS,
        description="number of way-points used (the first n of wp_x, wp_y, wp_z)"),
    *array_vars("wp_x", _pad(p[0] for p in _DEFAULT_WP), _P, _FIXED, units="m", description="way-point north x_k"),
    *array_vars("wp_y", _pad(p[1] for p in _DEFAULT_WP), _P, _FIXED, units="m", description="way-point east y_k"),
    *array_vars("wp_z", _pad(p[2] for p in _DEFAULT_WP), _P, _FIXED, units="m", description="way-point depth z_k"),
    *real_params([
        ("u_c", 1.0, "m/s", "commanded surge speed", -20.0, 20.0),
        ("v_c", 0.0, "m/s", "commanded sway speed", -20.0, 20.0),
        ("rho0", 10.0, "m", "radius of the circle of acceptance (43), horizontal distance", 1e-6, 1e6),
        ("theta_max", math.radians(15.0), "rad", "largest commanded pitch |theta_c| (0: level)", 0.0, math.pi / 3),
        ("zeta", 1.0, "", "reference-model relative damping (36)", 1e-6, 100.0),
        ("w_n", 0.1, "rad/s", "reference-model natural frequency (36)", 1e-6, 100.0),
        ("T", 10.0, "s", "reference-model time constant (37)-(38)", 1e-6, 1e6),
        ("T_f", 10.0, "s", "pre-filter time constant (39)-(41)", 1e-6, 1e6),
        ("psi0", 0.0, "rad", "initial heading of the filters (the vehicle's)", None, None),
        ("u0", 0.0, "m/s", "initial surge speed of the filters (the vehicle's)", -20.0, 20.0),
        ("v0", 0.0, "m/s", "initial sway speed of the filters (the vehicle's)", -20.0, 20.0),
        ("z0", 0.0, "m", "initial depth of the filters (the vehicle's)", None, None),
        ("theta0", 0.0, "rad", "initial pitch of the filters (the vehicle's)", -1.5, 1.5),
    ]),
    Var("x_m", _I, _CONT, VarType.Real, 0.0, unit="m", description="measured north position"),
    Var("y_m", _I, _CONT, VarType.Real, 0.0, unit="m", description="measured east position"),
    *(Var(n, _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=(), description=d)
      for n, u, d in zip(DESIRED_OUTPUTS, _POS_UNITS + _RATE_UNITS + _ACC_UNITS,
                         [f"desired pose, {k} (0, 0, z_d, 0, theta_d, psi_d)" for k in _DOF]
                         + [f"desired rate, {k} (u_d, v_d, z_d', 0, theta_d', psi_d')" for k in _DOF]
                         + [f"derivative of the desired rate, {k}" for k in _DOF])),
    Var("wp_index", _O, Variability.discrete, VarType.Integer, 0, depends_on=("x_m", "y_m"),
        description="active way-point (0-based); n_waypoints once the last one is accepted"),
    Var("finished", _O, Variability.discrete, VarType.Boolean, False, depends_on=("x_m", "y_m"),
        description="true once the last way-point is accepted"),
    Var("psi_c", _O, _CONT, VarType.Real, 0.0, unit="rad", depends_on=("x_m", "y_m"),
        description="LOS commanded heading (42), wrapped to [-pi, pi]"),
    *array_vars("out", [0.0] * 18, Causality.local, _CONT, units=_POS_UNITS + _RATE_UNITS + _ACC_UNITS,
                labels=DESIRED_OUTPUTS, description="desired values at the last communication point"),
    *array_vars("z", [0.0] * g6.N_GUIDANCE6_STATES, Causality.local, _CONT,
                units=gd.GUIDANCE_STATE_UNITS + g6.VERTICAL_STATE_UNITS, labels=g6.GUIDANCE6_STATE_NAMES,
                description="guidance state (sampled at the last point, propagated at the next doStep)"),
)


class AuvGuidance6(blocks.SetUpFromParameters, InterfaceSlave):
    """3-D LOS guidance and reference models (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvGuidance6"

    def _setup(self):
        n = self.n_waypoints
        wps = tuple((float(x), float(y), float(z)) for x, y, z in zip(self.wp_x[:n], self.wp_y[:n], self.wp_z[:n]))
        self._params = g6.Guidance6Parameters(waypoints=wps, u_c=self.u_c, v_c=self.v_c, rho0=self.rho0,
                                              theta_max=self.theta_max, zeta=self.zeta, w_n=self.w_n, T=self.T,
                                              T_f=self.T_f)

    def _sample(self):
        z, hout, des = g6.guidance6_sample(self.z, self.x_m, self.y_m, self._params)
        self.out = out = np.array(des, dtype=float)
        _SET_DESIRED(self, out.tolist())   # the outputs, plain floats
        self.wp_index, self.finished, self.psi_c = int(hout.wp_index), bool(hout.finished), float(hout.psi_c)
        self.z = z

    def initialize(self):
        self._setup()
        self.z = g6.initial_guidance6_state(self._params, self.psi0, self.u0, self.v0, self.x_m, self.y_m,
                                            self.z0, self.theta0)
        self._sample()

    def step(self, current_time, step_size):
        self._set_up()
        self.z = g6.guidance6_propagate(self.z, step_size, self._params)
        self._sample()
        return True


