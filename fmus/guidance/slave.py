"""Guidance FMU: LOS way-point guidance (42)-(43), pre-filters (39)-(41), reference models (36)-(38).

Wraps ``auvcosim.models.guidance``. Way-points are ordinary Real parameters ``wp_x[i]``,
``wp_y[i]`` (i = 1 .. MAX_WAYPOINTS) of which the first ``n_waypoints`` are used, so any FMI host
can set them.

Timing: at every communication point (end of initialisation, end of each doStep) the block
samples the measured position, switches way-points (43), computes psi_c (42) and outputs the
reference states held in its filter state; it then propagates the filter to the next point
exactly (ZOH) at the next doStep, once the step size is known (``guidance_sample`` /
``guidance_propagate``, together bit-identical to ``guidance_step``). psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d have no direct feedthrough;
wp_index, finished and psi_c depend on the position sampled at that point. psi_d is a continuous
(unwrapped) angle: form the heading error as wrap(psi - psi_d).
"""
import numpy as np

from auvcosim.fmus.interface import (Causality, InterfaceSlave, LazyArray, Var, Variability, VarType, array_vars,
                                     attrsetter, real_params)
import auvcosim.fmus.blocks as blocks
from auvcosim.models import guidance as gd

MAX_WAYPOINTS = 32
_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous
_REFERENCE = ("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d")
_REF_UNITS = ("rad", "rad/s", "rad/s2", "m/s", "m/s2", "m/s", "m/s2")
_SET_REFERENCE = attrsetter(*_REFERENCE)
_DEFAULT_WP = ((0.0, 0.0), (100.0, 0.0), (150.0, 100.0), (50.0, 150.0), (-50.0, 50.0), (0.0, 0.0))

INTERFACE = (
    Var("n_waypoints", _P, _FIXED, VarType.Integer, len(_DEFAULT_WP), min=2, max=MAX_WAYPOINTS,
        description="number of way-points used (the first n of wp_x, wp_y)"),
    *array_vars("wp_x", [p[0] for p in _DEFAULT_WP] + [0.0] * (MAX_WAYPOINTS - len(_DEFAULT_WP)), _P, _FIXED,
                units="m", description="way-point north coordinate x_k"),
    *array_vars("wp_y", [p[1] for p in _DEFAULT_WP] + [0.0] * (MAX_WAYPOINTS - len(_DEFAULT_WP)), _P, _FIXED,
                units="m", description="way-point east coordinate y_k"),
    *blocks.LOS_SPEEDS,
    *real_params([("rho0", 10.0, "m", "radius of the circle of acceptance (43)", 1e-6, 1e6)]),
    *blocks.REFERENCE_FILTERS,
    *blocks.LOS_POSITION,
    *(Var(n, _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=(), description=f"desired {n[:-2]} (36)-(38)")
      for n, u in zip(_REFERENCE, _REF_UNITS)),
    *blocks.LOS_WAYPOINT_OUTPUTS,
    *array_vars("z", [0.0] * gd.N_GUIDANCE_STATES, Causality.local, _CONT, units=gd.GUIDANCE_STATE_UNITS,
                labels=gd.GUIDANCE_STATE_NAMES, description="guidance state, propagated to the next point"),
    *array_vars("out", [0.0] * len(_REFERENCE), Causality.local, _CONT, units=_REF_UNITS, labels=_REFERENCE,
                description="reference outputs at the last communication point"),
)


class AuvGuidance(blocks.SetUpFromParameters, InterfaceSlave):
    """LOS guidance and reference models (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvGuidance"

    def _setup(self):
        self._params = gd.GuidanceParameters(waypoints=blocks.waypoints(self, "xy"), u_c=self.u_c, v_c=self.v_c,
                                             rho0=self.rho0, zeta=self.zeta, w_n=self.w_n, T=self.T, T_f=self.T_f)

    out = LazyArray(lambda ref: np.array(ref, dtype=float))   # kept as the tuple of outputs, between reads
    _params = None   # the way-points and filter constants (_setup), None until set up

    def _sample(self, z):
        """Sample the measured position with the filter state ``z`` (at this point) and output."""
        z, out = gd.guidance_sample(z, self.x_m, self.y_m, self._params)
        ref = out[:7]   # psi_d .. vdot_d, Python floats
        self._out_src, self._out_arr = ref, None
        _SET_REFERENCE(self, ref)   # the outputs psi_d .. vdot_d, plain floats
        self.wp_index, self.finished, self.psi_c = int(out.wp_index), bool(out.finished), float(out.psi_c)
        self.z = z

    def initialize(self):
        self._setup()
        self._sample(gd.initial_guidance_state(self._params, self.psi0, self.u0, self.v0, self.x_m, self.y_m))

    def step(self, current_time, step_size):
        self._set_up()
        self._sample(gd.guidance_propagate(self.z, step_size, self._params))
        return True
