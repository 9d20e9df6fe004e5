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
from auvcosim.models import control6 as c6
from auvcosim.models import guidance as gd
from auvcosim.models import guidance6 as g6

MAX_WAYPOINTS = 32
_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous
_DEFAULT_WP = ((0.0, 0.0, 0.0), (70.0, 0.0, 10.0), (140.0, 50.0, 20.0), (210.0, 0.0, 10.0), (280.0, 0.0, 5.0))
_DOF = c6.DOF_NAMES
#: The 18 desired values, scalar outputs in the order of ``models.control6.DESIRED6_NAMES``.
DESIRED_OUTPUTS = c6.DESIRED6_VARIABLES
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
    *blocks.LOS_SPEEDS,
    *real_params([
        ("rho0", 10.0, "m", "radius of the circle of acceptance (43), horizontal distance", 1e-6, 1e6),
        ("theta_max", math.radians(15.0), "rad", "largest commanded pitch |theta_c| (0: level)", 0.0, math.pi / 3),
    ]),
    *blocks.REFERENCE_FILTERS,
    *real_params([
        ("z0", 0.0, "m", "initial depth of the filters (the vehicle's)", None, None),
        ("theta0", 0.0, "rad", "initial pitch of the filters (the vehicle's)", -1.5, 1.5),
    ]),
    *blocks.LOS_POSITION,
    *(Var(n, _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=(), description=d)
      for n, u, d in zip(DESIRED_OUTPUTS, c6.DESIRED6_UNITS,
                         [f"desired pose, {k} (0, 0, z_d, 0, theta_d, psi_d)" for k in _DOF]
                         + [f"desired rate, {k} (u_d, v_d, z_d', 0, theta_d', psi_d')" for k in _DOF]
                         + [f"derivative of the desired rate, {k}" for k in _DOF])),
    *blocks.LOS_WAYPOINT_OUTPUTS,
    *array_vars("out", [0.0] * 18, Causality.local, _CONT, units=c6.DESIRED6_UNITS,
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
        self._params = g6.Guidance6Parameters(waypoints=blocks.waypoints(self, "xyz"), u_c=self.u_c, v_c=self.v_c, rho0=self.rho0,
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


