"""Sensor FMU: bounded measurement noise (50)-(54), position noise, accelerometer (5), sample-and-hold.

Wraps ``auvcosim.models.sensors`` (no physics here). A discrete-time block: at every communication
point -- the end of initialisation and the end of each doStep(t, h) -- it samples its inputs (the
true states and nu' at that point) and, when the point reaches the next sample instant k T_s
(integer counter), takes a new measurement with fresh noise; otherwise it holds the last one.
Outputs at t + h therefore depend directly on the inputs set before doStep (direct feedthrough).
Noise: independent uniform draws on [-b, b] per channel (variance b^2/3), always nine draws per
sample in a fixed channel order, so switching a channel off never changes another channel's noise.
The PCG64 generator state is part of the declared state (``state[11..20]``), so FMU state
save/restore continues the noise sequence bit for bit. Between two reads of the state the block keeps
the generator itself and writes its words into ``state`` only when ``state`` is read (a get of
``state[i]``, getFMUstate), not at every sample.
"""
import math
from operator import attrgetter

from auvcosim.fmus.interface import (Causality, InterfaceSlave, Var, Variability, VarType, array_vars,
                                     attrsetter, real_params)
import auvcosim.fmus.blocks as blocks
from auvcosim.models.sensors import (MEASUREMENT_NAMES, MEASUREMENT_UNITS, NOISE_CHANNELS, RNG_WORD_NAMES, STATE_NAMES, STATE_SIZE,
                                     TRUTH_NAMES, TRUTH_UNITS, SensorConfig,
                                     sensor_initial_state, sensor_step_with)

_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous
_CHANNELS = NOISE_CHANNELS
_DEFAULT = SensorConfig()

_GET_TRUTH = attrgetter(*TRUTH_NAMES)
_SET_MEASUREMENTS = attrsetter(*MEASUREMENT_NAMES)
_WORDS = slice(STATE_SIZE - len(RNG_WORD_NAMES), STATE_SIZE)   # the generator words in the state vector

INTERFACE = (
    *real_params([
        ("bound_x", 0.0, "m", "position noise bound |eta_x| (observer study: 1.0)", 0.0, 1e3),
        ("bound_y", 0.0, "m", "position noise bound |eta_y| (observer study: 1.0)", 0.0, 1e3),
        ("bound_psi", _DEFAULT.bound_psi, "rad", "heading noise bound |eta_psi|, (50)/(54): 1 deg", 0.0, math.pi),
        ("bound_u", _DEFAULT.bound_u, "m/s", "surge velocity noise bound |eta_u|, (51)", 0.0, 100.0),
        ("bound_v", _DEFAULT.bound_v, "m/s", "sway velocity noise bound |eta_v|, (52)", 0.0, 100.0),
        ("bound_r", _DEFAULT.bound_r, "rad/s", "yaw rate noise bound |eta_r|, (53): 0.1 deg/s", 0.0, 10.0),
        ("bound_ax", 0.0, "m/s2", "accelerometer noise bound, x", 0.0, 1e3),
        ("bound_ay", 0.0, "m/s2", "accelerometer noise bound, y", 0.0, 1e3),
        ("bound_az", 0.0, "m/s2", "accelerometer noise bound, z", 0.0, 1e3),
    ]),
    *blocks.SENSOR_SWITCHES,
    blocks.SEED,
    *blocks.SAMPLING,
    *(Var(n, _I, _CONT, VarType.Real, 0.0, unit=u, description=f"true {n}")
      for n, u in zip(TRUTH_NAMES, TRUTH_UNITS)),
    *(Var(n, _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=None, description=f"measured {n[:-2]} (held sample)")
      for n, u in zip(MEASUREMENT_NAMES, MEASUREMENT_UNITS)),
    *array_vars("state", [0.0] * STATE_SIZE, Causality.local, _CONT, labels=STATE_NAMES,
                description="sensor state: held measurement, next sample index, PCG64 words"),
)


class AuvSensors(blocks.KeptGenerators, InterfaceSlave):
    """Noise + sample-and-hold sensor block (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvSensors"
    # Between reads the block keeps (state, generator), see blocks.KeptGenerators
    WORDS = (_WORDS,)
    state = blocks.kept_generators_state(*WORDS)
    _get_truth = staticmethod(_GET_TRUTH)
    _set_measurements = staticmethod(_SET_MEASUREMENTS)
    _initial_state = staticmethod(sensor_initial_state)
    _measure = staticmethod(sensor_step_with)

    def _config(self) -> SensorConfig:
        cfg = getattr(self, "_cfg", None)
        if cfg is None:
            kw = {f"bound_{c}": getattr(self, f"bound_{c}") for c in _CHANNELS}
            kw.update({f"enable_{c}": getattr(self, f"enable_{c}") for c in _CHANNELS})
            cfg = SensorConfig(noise_enabled=self.noise_enabled, seed=self.seed, sample_period=self.sample_period,
                               r_a=(self.r_a_x, self.r_a_y, self.r_a_z), g=self.g, **kw)
            self._cfg = cfg
        return cfg
