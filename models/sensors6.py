"""6-DOF sensor block: every pose and velocity channel, the accelerometer (4)-(6) with lever arm and
gravity, bounded noise on every channel, sample-and-hold, and savable random-number generators.

Truth input (18, :data:`TRUTH6_NAMES`): ``[eta (6), nu (6), nu' (6)]`` at a communication point.
Measurement (15, :data:`MEASUREMENT6_NAMES`): the nine channels of the 3-DOF block, in its order
(:data:`.sensors.MEASUREMENT_NAMES`: x, y, psi, u, v, r, a_x, a_y, a_z), then the six added ones
``z, phi, theta, w, p, q``. The accelerometer is eq. (5) in full,
``a = nu1' + omega x nu1 + omega' x r_a + omega x (omega x r_a) + g1(q)`` (:func:`.sensors.accelerometer`).

Noise. The same bounded, uniform, zero-mean white law as :mod:`.sensors` (eta = b (2U - 1),
|eta| < b). Two streams: the nine 3-DOF channels draw their nine variates per sample from the
generator ``PCG64(seed)`` in exactly the order and manner of :func:`.sensors.sensor_step`; the six
added channels draw from a second generator, ``PCG64(seed)`` jumped once (an independent stream,
:meth:`numpy.random.PCG64.jumped`). Hence adding channels, enabling their noise or changing their
bounds never changes a draw of the 3-DOF channels: with the 3-DOF truth the planar measurement is
the 3-DOF block's, variate for variate (tested).

Bounds of the added channels (the paper bounds only u, v, r, psi, (50)-(53)); chosen, with reasons:

* depth z: +-0.1 m -- a pressure sensor of 0.1 % of a 100 m range;
* roll, pitch phi, theta: +-0.5 deg -- an inclinometer/AHRS levels better than the +-1 deg compass (50);
* heave velocity w: +-0.1 m/s -- the Doppler log that gives u, v (51)-(52);
* roll, pitch rates p, q: +-0.1 deg/s -- the gyro that gives r.

Sampling and timing exactly as :func:`.sensors.sensor_step` (integer sample counter, skipped
instants consume their variates in both streams).

State (36, :data:`STATE6_NAMES`): held measurement (15), next sample index, the ten words of each
generator (:data:`.sensors.RNG_WORD_NAMES`, second set with suffix ``_b``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from . import sensors as sn
from .errors import ParameterError, check_range

TRUTH6_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r",
                "u_dot", "v_dot", "w_dot", "p_dot", "q_dot", "r_dot")
TRUTH6_UNITS = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s",
                "m/s2", "m/s2", "m/s2", "rad/s2", "rad/s2", "rad/s2")
ADDED_NAMES = ("z_m", "phi_m", "theta_m", "w_m", "p_m", "q_m")
#: the noise channels the 6-DOF block adds to the planar ones (its bound_<c> parameters)
ADDED_CHANNELS = tuple(n[:-2] for n in ADDED_NAMES)
ADDED_UNITS = ("m", "rad", "rad", "m/s", "rad/s", "rad/s")
MEASUREMENT6_NAMES = sn.MEASUREMENT_NAMES + ADDED_NAMES
MEASUREMENT6_UNITS = sn.MEASUREMENT_UNITS + ADDED_UNITS
N6 = len(MEASUREMENT6_NAMES)
N_ADDED = len(ADDED_NAMES)
RNG_B_WORD_NAMES = tuple(n + "_b" for n in sn.RNG_WORD_NAMES)
STATE6_NAMES = (tuple("held_" + n for n in MEASUREMENT6_NAMES) + ("next_sample_index",)
                + sn.RNG_WORD_NAMES + RNG_B_WORD_NAMES)
STATE6_SIZE = len(STATE6_NAMES)
_I_HELD = slice(0, N6)
_I_NEXT = N6
_I_WA = slice(N6 + 1, N6 + 1 + sn.N_RNG_WORDS)
_I_WB = slice(N6 + 1 + sn.N_RNG_WORDS, STATE6_SIZE)
#: Truth entries of the 3-DOF channels x, y, psi, u, v, r.
_PLANAR_TRUTH = (0, 1, 5, 6, 7, 11)
#: Truth entries of the added channels z, phi, theta, w, p, q.
_ADDED_TRUTH = (2, 3, 4, 8, 9, 10)

_ADDED_UNITS_MAP = {"bound_z": "m", "bound_phi": "rad", "bound_theta": "rad", "bound_w": "m/s",
                    "bound_p": "rad/s", "bound_q": "rad/s"}


@dataclass(frozen=True)
class Sensor6Config:
    """The 3-DOF channels' configuration (:class:`.sensors.SensorConfig`: their bounds, seed, sample
    period, lever arm r_a, g) and the bounds of the six added channels (module docstring). Noise on an
    added channel is applied iff ``planar.noise_enabled`` and ``enable_added``."""

    planar: sn.SensorConfig = sn.NO_NOISE
    bound_z: float = 0.1                      # |eta_z| [m]
    bound_phi: float = math.radians(0.5)      # |eta_phi| [rad]
    bound_theta: float = math.radians(0.5)    # |eta_theta| [rad]
    bound_w: float = 0.1                      # |eta_w| [m/s]
    bound_p: float = math.radians(0.1)        # |eta_p| [rad/s]
    bound_q: float = math.radians(0.1)        # |eta_q| [rad/s]
    enable_added: bool = True
    added_gain: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        problems: list[str] = []
        if not isinstance(self.planar, sn.SensorConfig):
            problems.append(f"planar = {self.planar!r} is not a SensorConfig")
        for name, unit in _ADDED_UNITS_MAP.items():
            check_range(name, getattr(self, name), problems, lo=0.0, unit=unit)
        if not isinstance(self.enable_added, (bool, np.bool_)):
            problems.append(f"enable_added = {self.enable_added!r} is not a bool")
        if problems:
            raise ParameterError(problems, "Sensor6Config")
        on = bool(self.planar.noise_enabled) and bool(self.enable_added)
        gain = np.array([float(getattr(self, n)) for n in _ADDED_UNITS_MAP]) * on
        gain.setflags(write=False)
        object.__setattr__(self, "added_gain", gain)

    def with_values(self, **changes) -> "Sensor6Config":
        return replace(self, **changes)

    @property
    def seed(self) -> int:
        return self.planar.seed


def second_rng(seed: int) -> np.random.Generator:
    """The added channels' generator: PCG64(seed) jumped once."""
    return np.random.Generator(np.random.PCG64(seed).jumped())


def sensor6_initial_state(cfg: Sensor6Config) -> np.ndarray:
    """Held measurement 0, next index 0, the words of both generators."""
    st = np.zeros(STATE6_SIZE)
    st[_I_WA] = sn.rng_state_to_words(sn.seeded_rng(cfg.seed))
    st[_I_WB] = sn.rng_state_to_words(second_rng(cfg.seed))
    return st


def true_output6(truth, cfg: Sensor6Config) -> np.ndarray:
    """Noise-free measurement (15,) for a truth vector (18,)."""
    tr = np.asarray(truth, dtype=float)
    if tr.shape != (len(TRUTH6_NAMES),):
        raise ValueError(f"truth has shape {tr.shape}, expected ({len(TRUTH6_NAMES)},) = {TRUTH6_NAMES}")
    t = tr.tolist()
    a0, a1, a2 = sn.accelerometer(t[6:9], t[9:12], t[12:15], t[15:18], t[3:6], cfg.planar.r_a, cfg.planar.g).tolist()
    return np.array((t[0], t[1], t[5], t[6], t[7], t[11], a0, a1, a2, t[2], t[3], t[4], t[8], t[9], t[10]))


def _due6(state, t: float, cfg: Sensor6Config) -> tuple[np.ndarray, int, int]:
    return sn.due_samples(state, t, STATE6_SIZE, cfg.planar.sample_period, _I_NEXT,
                          "6-DOF sensor state (STATE6_NAMES)", "sensor6_step")


def _add_noise6(meas: np.ndarray, skipped: int, cfg: Sensor6Config, rng_a, rng_b) -> None:
    """Add the noise of a sample, ``skipped`` instants after the last one, to ``meas`` (in place)."""
    sn.skip_variates(rng_a, skipped * sn.N_CHANNELS)
    meas[:sn.N_CHANNELS] += (2.0 * rng_a.random(sn.N_CHANNELS) - 1.0) * cfg.planar.noise_gain
    sn.skip_variates(rng_b, skipped * N_ADDED)
    meas[sn.N_CHANNELS:] += (2.0 * rng_b.random(N_ADDED) - 1.0) * cfg.added_gain


def sensor6_step(state, truth, t: float, cfg: Sensor6Config) -> tuple[np.ndarray, np.ndarray]:
    """One call at communication point t (sample-and-hold as :func:`.sensors.sensor_step`).

    state (36,), truth (18,) -- not mutated; returns (new_state, measurement (15,)).
    """
    st, k_next, k_last = _due6(state, t, cfg)
    if k_last < k_next:
        new_state = st.copy()
        return new_state, new_state[_I_HELD].copy()
    meas = true_output6(truth, cfg)
    rng_a, rng_b = sn.take_generator(st[_I_WA]), sn.take_generator(st[_I_WB])
    _add_noise6(meas, k_last - k_next, cfg, rng_a, rng_b)
    new_state = np.empty(STATE6_SIZE)
    new_state[_I_HELD] = meas
    new_state[_I_NEXT] = float(k_last + 1)
    wa, wb = sn.rng_state_to_words(rng_a), sn.rng_state_to_words(rng_b)
    new_state[_I_WA] = wa
    new_state[_I_WB] = wb
    sn.park_generator(rng_a, wa)
    sn.park_generator(rng_b, wb)
    return new_state, meas.copy()


def sensor6_step_with(state, truth, t: float, cfg: Sensor6Config, rng_a, rng_b) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sensor6_step` for a caller that keeps the two generators itself (as
    :func:`.sensors.sensor_step_with`): the same measurement and state bit for bit, except that the
    words of the new state are those of ``state``; ``rng_a``, ``rng_b`` (in the states the words of an
    up-to-date ``state`` would hold) are advanced in place when a sample is taken."""
    st, k_next, k_last = _due6(state, t, cfg)
    if k_last < k_next:
        new_state = st.copy()
        return new_state, new_state[_I_HELD].copy()
    meas = true_output6(truth, cfg)
    _add_noise6(meas, k_last - k_next, cfg, rng_a, rng_b)
    new_state = st.copy()
    new_state[_I_HELD] = meas
    new_state[_I_NEXT] = float(k_last + 1)
    return new_state, meas.copy()


def truth6_vector(x, nu_dot) -> np.ndarray:
    """Truth (18,) from the 6-DOF state [eta, nu] (12,) and nu' (6,)."""
    return sn.stack_truth(x, nu_dot, 6)


def held_measurement6(state) -> np.ndarray:
    return np.array(np.asarray(state, dtype=float)[_I_HELD])
