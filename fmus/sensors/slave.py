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
import functools
from operator import attrgetter

from auvcosim.fmus.interface import (Causality, InterfaceSlave, Var, Variability, VarType, array_vars,
                                     attrsetter)
from auvcosim.fmus.blocks import sensing
from auvcosim.models.sensors import (MEASUREMENT_NAMES, MEASUREMENT_UNITS, RNG_WORD_NAMES, STATE_NAMES, STATE_SIZE,
                                     TRUTH_NAMES, TRUTH_UNITS, SensorConfig,
                                     sensor_initial_state, sensor_step_with)

_P, _I, _O = Causality.parameter, Causality.input, Causality.output
_FIXED, _CONT = Variability.fixed, Variability.continuous

_GET_TRUTH = attrgetter(*TRUTH_NAMES)
_SET_MEASUREMENTS = attrsetter(*MEASUREMENT_NAMES)
_WORDS = slice(STATE_SIZE - len(RNG_WORD_NAMES), STATE_SIZE)   # the generator words in the state vector

INTERFACE = (
    *sensing.PLANAR_NOISE_BOUNDS,
    *sensing.SENSOR_SWITCHES,
    sensing.SEED,
    *sensing.SAMPLING,
    *(Var(n, _I, _CONT, VarType.Real, 0.0, unit=u, description=f"true {n}")
      for n, u in zip(TRUTH_NAMES, TRUTH_UNITS)),
    *(Var(n, _O, _CONT, VarType.Real, 0.0, unit=u, depends_on=None, description=f"measured {n[:-2]} (held sample)")
      for n, u in zip(MEASUREMENT_NAMES, MEASUREMENT_UNITS)),
    *array_vars("state", [0.0] * STATE_SIZE, Causality.local, _CONT, labels=STATE_NAMES,
                description="sensor state: held measurement, next sample index, PCG64 words"),
)


class AuvSensors(sensing.KeptGenerators, InterfaceSlave):
    """Noise + sample-and-hold sensor block (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvSensors"
    # Between reads the block keeps (state, generator), see sensing.KeptGenerators
    WORDS = (_WORDS,)
    state = sensing.kept_generators_state(*WORDS)
    _get_truth = staticmethod(_GET_TRUTH)
    _set_measurements = staticmethod(_SET_MEASUREMENTS)
    _initial_state = staticmethod(sensor_initial_state)
    _measure = staticmethod(sensor_step_with)

    def _config(self) -> SensorConfig:
        cfg = getattr(self, "_cfg", None)
        if cfg is None:
            cfg = self._cfg = sensing.sensor_config(functools.partial(getattr, self))
        return cfg
