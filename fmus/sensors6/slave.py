"""6-DOF sensor FMU: every pose and velocity channel, the accelerometer (5) in full, bounded noise on
every channel, sample-and-hold.

Wraps ``auvcosim.models.sensors6`` (no physics here); the timing is the 3-DOF sensor FMU's: at every
communication point (end of initialisation, end of each doStep(t, h)) the block samples its inputs
(the true eta, nu, nu' at that point) and takes a new measurement when the point reaches the next
sample instant k T_s (integer counter), else holds the last one (direct feedthrough). Noise: the
nine channels of the 3-DOF block draw from PCG64(seed) exactly as that block does; the six added
channels (z, phi, theta, w, p, q) draw from a second, independent stream (PCG64(seed) jumped), so
they never change the planar channels' draws. Both generators' states are declared state
(``state[17..36]``): FMU state save/restore continues the noise bit for bit. Between two reads of the
state the block keeps the generators themselves and writes their words into ``state`` only when it is read.
"""
import functools
import math
from operator import attrgetter

from auvcosim.fmus.interface import (Causality, InterfaceSlave, Var, Variability, VarType, array_vars,
                                     attrsetter, real_params)
from auvcosim.fmus.blocks import sensing
from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6

_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous
_DEFAULT6 = s6.Sensor6Config()
_GET_TRUTH = attrgetter(*s6.TRUTH6_NAMES)
_SET_MEASUREMENTS = attrsetter(*s6.MEASUREMENT6_NAMES)
_N_WORDS = sn.N_RNG_WORDS
_WORDS_A = slice(s6.STATE6_SIZE - 2 * _N_WORDS, s6.STATE6_SIZE - _N_WORDS)   # the generators' words in the state
_WORDS_B = slice(s6.STATE6_SIZE - _N_WORDS, s6.STATE6_SIZE)

INTERFACE = (
    *sensing.PLANAR_NOISE_BOUNDS,
    *real_params([
        ("bound_z", _DEFAULT6.bound_z, "m", "depth noise bound (chosen: 0.1 m)", 0.0, 1e3),
        ("bound_phi", _DEFAULT6.bound_phi, "rad", "roll noise bound (chosen: 0.5 deg)", 0.0, math.pi),
        ("bound_theta", _DEFAULT6.bound_theta, "rad", "pitch noise bound (chosen: 0.5 deg)", 0.0, math.pi),
        ("bound_w", _DEFAULT6.bound_w, "m/s", "heave velocity noise bound (chosen: 0.1 m/s)", 0.0, 100.0),
        ("bound_p", _DEFAULT6.bound_p, "rad/s", "roll rate noise bound (chosen: 0.1 deg/s)", 0.0, 10.0),
        ("bound_q", _DEFAULT6.bound_q, "rad/s", "pitch rate noise bound (chosen: 0.1 deg/s)", 0.0, 10.0),
    ]),
    *sensing.SENSOR_SWITCHES,
    Var("enable_added", _P, _FIXED, VarType.Boolean, True,
        description="noise on the added channels z, phi, theta, w, p, q"),
    sensing.SEED,
    *sensing.SAMPLING,
    *(Var(n, _I, _CONT, VarType.Real, 0.0, unit=u, description=f"true {n}")
      for n, u in zip(s6.TRUTH6_NAMES, s6.TRUTH6_UNITS)),
    *(Var(n, _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=None, description=f"measured {n[:-2]} (held sample)")
      for n, u in zip(s6.MEASUREMENT6_NAMES, s6.MEASUREMENT6_UNITS)),
    *array_vars("state", [0.0] * s6.STATE6_SIZE, Causality.local, _CONT, labels=s6.STATE6_NAMES,
                description="sensor state: held measurement, next sample index, the two generators' words"),
)


class AuvSensors6(sensing.KeptGenerators, InterfaceSlave):
    """6-DOF noise + sample-and-hold sensor block (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvSensors6"
    # Between reads the block keeps (state, generator a, generator b), see sensing.KeptGenerators
    WORDS = (_WORDS_A, _WORDS_B)
    state = sensing.kept_generators_state(*WORDS)
    _get_truth = staticmethod(_GET_TRUTH)
    _set_measurements = staticmethod(_SET_MEASUREMENTS)
    _initial_state = staticmethod(s6.sensor6_initial_state)
    _measure = staticmethod(s6.sensor6_step_with)

    def _config(self) -> s6.Sensor6Config:
        cfg = getattr(self, "_cfg", None)
        if cfg is None:
            cfg = self._cfg = sensing.sensor6_config(functools.partial(getattr, self))
        return cfg
