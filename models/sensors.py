"""Sensor block: bounded measurement noise (50)-(53), position noise, accelerometer (5)-(6),
sample-and-hold at the sample period, and a seeded, savable random-number generator.

Signals
-------
Truth input ``truth`` (shape (9,), layout :data:`TRUTH_NAMES`), taken at a communication point t::

    [x, y, psi, u, v, r, u_dot, v_dot, r_dot]   (m, m, rad, m/s, m/s, rad/s, m/s^2, m/s^2, rad/s^2)

i.e. the plant state ``[x, y, psi, u, v, r]`` followed by the plant's ``nu_dot = [u', v', r']``
(:func:`truth_vector` assembles it). Measurement output (shape (9,), layout :data:`MEASUREMENT_NAMES`)::

    [x_m, y_m, psi_m, u_m, v_m, r_m, ax_m, ay_m, az_m]

Each entry is ``truth_channel + eta_channel``: positions (observer study, "+-1.0 m"), yaw (50),
surge/sway velocity (51)-(52), yaw rate (the r bound 0.1 deg/s is stated in the text; the scan
does not show its equation, see docs/paper-notes.md "Tuning stated in the paper"), and the three
body-fixed accelerometer outputs of eq. (5). ``psi_m = psi + eta_psi`` is *not* wrapped: the
plant's psi is continuous and (50) adds noise to it as it is; wrap downstream if needed.

Noise law
---------
eta is bounded, zero-mean and white: at every sample k each channel gets an independent draw
``eta = b * (2 U - 1)`` with U ~ Uniform[0, 1) (numpy ``Generator.random``), so eta lies in
[-b, b) and never exceeds its bound b (``2U - 1`` is exact in binary floating point, and the
product with b rounds monotonically). Why uniform: among all laws supported on [-b, b] the
uniform one has maximum entropy, so it is the least-informative choice when the paper gives only a
bound and "zero-mean white noise". Its moments, used by the drift analysis of (50):
``E[eta] = 0``, ``E[eta^2] = b^2 / 3``, ``E[eta^4] = b^4 / 5``.

Reproducibility: every sample draws exactly :data:`N_CHANNELS` = 9 variates in the fixed channel
order of :class:`Channel`, whether or not a channel (or all noise) is enabled; a disabled channel's
variate is multiplied by zero. Hence enabling or disabling one channel, or changing its bound,
never changes another channel's noise sequence, and ``eta_k`` always belongs to sample index k.

Sample-and-hold (the discretisation)
-------------------------------------
Sample instants are ``t_k = k * T_s`` with an integer counter k (no accumulated floating time).
:func:`sensor_step` is called at every communication point t (which may be more frequent than T_s,
e.g. 0.1 s steps with T_s = 0.5 s) with the truth *at t*. If ``t >= t_k - tol`` for the next
index k (``tol = SAMPLE_TIME_TOL * T_s``, which absorbs rounding in a master's time grid), a new
sample is taken from the truth at t with the noise of the *latest* instant passed,
``k_last = floor((t + tol) / T_s)``, and the next index becomes ``k_last + 1``; otherwise the last
measurement is held unchanged. The returned measurement holds from t until the next call that
samples. Consequences:

* communication step a divisor of T_s (0.1 s, 0.25 s, 0.5 s): samples are renewed exactly at
  the communication points t = k T_s;
* a non-divisor (e.g. 0.3 s with T_s = 0.5 s): the sample for instant k is taken at the first
  communication point at or after k T_s (t = 0.6 for k = 1, 1.2 for k = 2, 1.5 for k = 3, ...), with
  the truth of that point (no interpolation) -- a sampling latency of up to one communication step;
* a step longer than T_s (e.g. 1.0 s): instants that fall strictly between two communication
  points are skipped; their noise variates are consumed (the generator is advanced) so that the
  noise of instant k is the same whatever the communication grid.

State
-----
A flat float ndarray, layout :data:`STATE_NAMES` (length :data:`STATE_SIZE` = 20)::

    [held measurement (9, as MEASUREMENT_NAMES), next_sample_index k, PCG64 words (10, as RNG_WORD_NAMES)]

All entries are exactly representable integers where they are integers (k < 2**53, 32-bit words).
The generator's full state lives in the state vector, so :func:`sensor_step` is a pure function
of ``(state, truth, t, cfg)``: when a sample is due it takes a ``numpy.random.Generator`` in the
state of the words (a private memo keeps the generator of the previous sample parked under its new
words, so it is rebuilt only after a restore), draws, and writes the advanced words into the new
state. Saving the state vector (e.g. as FMI variables, the words as 32-bit Integer variables) at any
step and restoring it later -- in another process -- continues with bit-identical output.
Before the first sample the held measurement is zero; with the default k = 0 the first call at
t >= 0 samples.
"""
from __future__ import annotations

import enum
import math
import numbers
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import ParameterError, check_finite, check_range

# --------------------------------------------------------------------------------------------
# Layouts
# --------------------------------------------------------------------------------------------


class Channel(enum.IntEnum):
    """Measurement / noise channels, in the fixed order in which noise variates are drawn."""

    X = 0    # north position [m]
    Y = 1    # east position [m]
    PSI = 2  # yaw angle [rad], eq. (50)
    U = 3    # surge velocity [m/s], eq. (51)
    V = 4    # sway velocity [m/s], eq. (52)
    R = 5    # yaw rate [rad/s], bound stated in sec. 4.3.2
    AX = 6   # accelerometer, body x [m/s^2], eq. (5)
    AY = 7   # accelerometer, body y [m/s^2], eq. (5)
    AZ = 8   # accelerometer, body z [m/s^2], eq. (5)


N_CHANNELS = len(Channel)
#: acceleration of gravity [m/s^2] of g1(q), eq. (6): the sensors' and the observers' default
G_DEFAULT = 9.81
#: The channels' names, in :class:`Channel` order: the sensor FMUs' ``bound_<c>``, ``enable_<c>`` parameters.
NOISE_CHANNELS = tuple(c.name.lower() for c in Channel)

#: Truth input layout of :func:`sensor_step` (plant state followed by nu_dot).
TRUTH_NAMES = ("x", "y", "psi", "u", "v", "r", "u_dot", "v_dot", "r_dot")
TRUTH_UNITS = ("m", "m", "rad", "m/s", "m/s", "rad/s", "m/s2", "m/s2", "rad/s2")

#: Measurement output layout (one entry per :class:`Channel`).
MEASUREMENT_NAMES = ("x_m", "y_m", "psi_m", "u_m", "v_m", "r_m", "ax_m", "ay_m", "az_m")
MEASUREMENT_UNITS = ("m", "m", "rad", "m/s", "m/s", "rad/s", "m/s2", "m/s2", "m/s2")

#: PCG64 state as ten signed 32-bit words, least-significant word first within each 128-bit number.
RNG_WORD_NAMES = (
    "rng_state_w0", "rng_state_w1", "rng_state_w2", "rng_state_w3",  # 128-bit LCG state
    "rng_inc_w0", "rng_inc_w1", "rng_inc_w2", "rng_inc_w3",          # 128-bit increment (odd)
    "rng_has_uint32",                                                # 0/1: a buffered 32-bit half
    "rng_uinteger",                                                  # the buffered 32-bit half
)
N_RNG_WORDS = len(RNG_WORD_NAMES)

#: Sensor state layout: held measurement, next sample index, generator words.
STATE_NAMES = tuple("held_" + n for n in MEASUREMENT_NAMES) + ("next_sample_index",) + RNG_WORD_NAMES
STATE_SIZE = len(STATE_NAMES)
_I_HELD = slice(0, N_CHANNELS)
_I_NEXT = N_CHANNELS
_I_WORDS = slice(N_CHANNELS + 1, N_CHANNELS + 1 + N_RNG_WORDS)

#: A communication point within SAMPLE_TIME_TOL * T_s before a sample instant counts as at it.
SAMPLE_TIME_TOL = 1e-6

_INT32_MIN, _INT32_MAX = -(2 ** 31), 2 ** 31 - 1
_MASK32 = 0xFFFFFFFF
_MAX_INDEX = 2 ** 53  # sample indices stay exactly representable as floats below this

# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------

_BOUND_UNITS = {  # field name -> unit; order == Channel order
    "bound_x": "m", "bound_y": "m", "bound_psi": "rad", "bound_u": "m/s", "bound_v": "m/s",
    "bound_r": "rad/s", "bound_ax": "m/s^2", "bound_ay": "m/s^2", "bound_az": "m/s^2",
}
_ENABLE_FIELDS = ("enable_x", "enable_y", "enable_psi", "enable_u", "enable_v", "enable_r",
                  "enable_ax", "enable_ay", "enable_az")


@dataclass(frozen=True)
class SensorConfig:
    """Frozen, validated configuration of the sensor block.

    Noise bounds b (|eta| <= b, all finite and >= 0) are stored in SI units; angles in rad.
    The defaults are the paper's noisy case, sec. 4.3.2 (Table 2): |eta_psi| <= 1.0 deg (50),
    |eta_u|, |eta_v| <= 0.1 m/s (51)-(52), |eta_r| <= 0.1 deg/s, no position or accelerometer
    noise. Use :meth:`from_degrees` to give the angular bounds in degrees, :data:`NO_NOISE` for
    Table 1 and :meth:`observer_study` for the position noise of Fig. 2.

    A channel's noise is applied iff ``noise_enabled`` and its ``enable_<channel>`` switch are both
    True; switching noise off never changes which random variates are drawn (module docstring).
    """

    bound_x: float = 0.0                     # |eta_x| [m]; observer study +-1.0 m (sec. 4.1, Fig. 2)
    bound_y: float = 0.0                     # |eta_y| [m]; observer study +-1.0 m
    bound_psi: float = math.radians(1.0)     # |eta_psi| [rad] = 1.0 deg, eq. (50)
    bound_u: float = 0.1                     # |eta_u| [m/s], eq. (51)
    bound_v: float = 0.1                     # |eta_v| [m/s], eq. (52)
    bound_r: float = math.radians(0.1)       # |eta_r| [rad/s] = 0.1 deg/s, sec. 4.3.2
    bound_ax: float = 0.0                    # |eta_ax| [m/s^2] (not in the paper)
    bound_ay: float = 0.0                    # |eta_ay| [m/s^2] (not in the paper)
    bound_az: float = 0.0                    # |eta_az| [m/s^2] (not in the paper)
    noise_enabled: bool = True               # master switch for all channels
    enable_x: bool = True                    # per-channel switches (same order as Channel)
    enable_y: bool = True
    enable_psi: bool = True
    enable_u: bool = True
    enable_v: bool = True
    enable_r: bool = True
    enable_ax: bool = True
    enable_ay: bool = True
    enable_az: bool = True
    seed: int = 0                            # PCG64 seed, 0 <= seed <= 2**31 - 1 (an FMI Integer)
    sample_period: float = 0.5               # T_s [s]; the paper samples all sensors at 2 Hz
    r_a: tuple = (0.0, 0.0, 0.0)             # accelerometer lever arm [x_a, y_a, z_a] [m], eq. (4)
    g: float = G_DEFAULT                     # acceleration of gravity [m/s^2], eq. (6)
    bounds: np.ndarray = field(init=False, repr=False, compare=False)
    noise_gain: np.ndarray = field(init=False, repr=False, compare=False)
    _gains: tuple = field(init=False, repr=False, compare=False)   # noise_gain as Python floats

    def __post_init__(self):
        problems: list[str] = []
        for name, unit in _BOUND_UNITS.items():
            check_range(name, getattr(self, name), problems, lo=0.0, unit=unit)
        for name in ("noise_enabled",) + _ENABLE_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, (bool, np.bool_)):
                problems.append(f"{name} = {value!r} is not a bool (allowed: True or False)")
        seed = self.seed
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral):
            problems.append(f"seed = {seed!r} is not an integer (allowed: integers in [0, {_INT32_MAX}])")
        elif not 0 <= int(seed) <= _INT32_MAX:
            problems.append(f"seed = {seed!r} is outside the allowed range [0, {_INT32_MAX}]")
        check_range("sample_period", self.sample_period, problems, lo=0.0, lo_open=True, unit="s")
        check_range("g", self.g, problems, lo=0.0, unit="m/s^2")
        try:
            r_a = tuple(float(c) for c in np.asarray(self.r_a, dtype=float).reshape(-1))
        except (TypeError, ValueError):
            r_a = None
        if r_a is None or len(r_a) != 3:
            problems.append(f"r_a = {self.r_a!r} is not a 3-vector [x_a, y_a, z_a] in m")
        elif check_finite("r_a", r_a, problems):
            object.__setattr__(self, "r_a", r_a)
        if problems:
            raise ParameterError(problems, "SensorConfig")
        object.__setattr__(self, "seed", int(seed))
        bounds = np.array([float(getattr(self, n)) for n in _BOUND_UNITS])
        bounds.setflags(write=False)
        enabled = np.array([bool(self.noise_enabled) and bool(getattr(self, n)) for n in _ENABLE_FIELDS])
        gain = bounds * enabled  # disabled channels: variate * 0
        gain.setflags(write=False)
        object.__setattr__(self, "bounds", bounds)
        object.__setattr__(self, "noise_gain", gain)
        object.__setattr__(self, "_gains", tuple(gain.tolist()))

    @classmethod
    def from_degrees(cls, bound_psi_deg: float = 1.0, bound_r_deg_s: float = 0.1, **others) -> "SensorConfig":
        """Config with the yaw bound in deg and the yaw-rate bound in deg/s (converted to rad, rad/s).

        ``others`` are any other fields, in SI units. ``from_degrees()`` equals ``SensorConfig()``.
        """
        for key in ("bound_psi", "bound_r"):
            if key in others:
                raise ParameterError(f"{key} given together with its degree form to from_degrees",
                                     "SensorConfig")
        return cls(bound_psi=math.radians(bound_psi_deg), bound_r=math.radians(bound_r_deg_s), **others)

    @classmethod
    def observer_study(cls, **others) -> "SensorConfig":
        """Sec. 4.1 / Fig. 2: position noise of about +-1.0 m, nothing else stated (so other bounds 0)."""
        values = dict(bound_x=1.0, bound_y=1.0, bound_psi=0.0, bound_u=0.0, bound_v=0.0, bound_r=0.0)
        values.update(others)
        return cls(**values)

    def with_values(self, **changes) -> "SensorConfig":
        """A validated copy with some fields changed."""
        return replace(self, **changes)


PAPER_NOISE = SensorConfig()                     # Table 2: noise (50)-(53)
NO_NOISE = SensorConfig(noise_enabled=False)     # Table 1: noise-free measurements

# --------------------------------------------------------------------------------------------
# Generator state <-> 32-bit words
# --------------------------------------------------------------------------------------------


def _to_signed32(w: int) -> int:
    return w - (1 << 32) if w >= (1 << 31) else w


def _split128(value: int) -> list[int]:
    words = [value & _MASK32, (value >> 32) & _MASK32, (value >> 64) & _MASK32, (value >> 96) & _MASK32]
    return [w - (1 << 32) if w >= (1 << 31) else w for w in words]


def _join128(words) -> int:
    return sum((int(w) & _MASK32) << (32 * i) for i, w in enumerate(words))


def rng_state_to_words(gen: np.random.Generator) -> tuple[int, ...]:
    """Full PCG64 state of ``gen`` as ten signed 32-bit ints (layout :data:`RNG_WORD_NAMES`).

    128-bit state (4 words), 128-bit increment (4 words), has_uint32 (0/1), uinteger (the buffered
    32-bit half-output). Each word is in [-2**31, 2**31 - 1], so it fits an FMI 2.0 Integer.
    """
    bg = gen.bit_generator if isinstance(gen, np.random.Generator) else gen
    st = bg.state
    if st.get("bit_generator") != "PCG64":
        raise ParameterError(f"bit generator = {st.get('bit_generator')!r} is not 'PCG64'", "RNG state")
    words = _split128(int(st["state"]["state"])) + _split128(int(st["state"]["inc"]))
    words += [int(st["has_uint32"]), _to_signed32(int(st["uinteger"]) & _MASK32)]
    return tuple(words)


def rng_from_words(words) -> np.random.Generator:
    """Inverse of :func:`rng_state_to_words`: a new ``Generator(PCG64)`` in exactly that state.

    words : sequence of 10 integers (ints, or integral floats as stored in a state vector).
    Raises ParameterError listing every malformed word (wrong count, non-integral, outside the
    32-bit signed range, has_uint32 not 0/1, even increment -- PCG64 increments are odd).
    """
    words = list(words)
    problems: list[str] = []
    if len(words) != N_RNG_WORDS:
        raise ParameterError(f"got {len(words)} words, expected {N_RNG_WORDS} ({', '.join(RNG_WORD_NAMES)})",
                             "PCG64 state words")
    ints: list[int] = []
    for name, w in zip(RNG_WORD_NAMES, words):
        try:
            ok = math.isfinite(float(w)) and float(w) == int(w)
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            problems.append(f"{name} = {w!r} is not an integer")
            ints.append(0)
            continue
        iw = int(w)
        if not _INT32_MIN <= iw <= _INT32_MAX:
            problems.append(f"{name} = {w!r} is outside the 32-bit signed range [{_INT32_MIN}, {_INT32_MAX}]")
        ints.append(iw)
    if not problems:
        if ints[8] not in (0, 1):
            problems.append(f"rng_has_uint32 = {ints[8]!r} is outside the allowed set {{0, 1}}")
        if ints[4] % 2 == 0:
            problems.append(f"rng_inc_w0 = {ints[4]!r} is even (a PCG64 increment is odd)")
    if problems:
        raise ParameterError(problems, "PCG64 state words")
    bg = np.random.PCG64(0)
    bg.state = {
        "bit_generator": "PCG64",
        "state": {"state": _join128(ints[0:4]), "inc": _join128(ints[4:8])},
        "has_uint32": ints[8],
        "uinteger": ints[9] & _MASK32,
    }
    return np.random.Generator(bg)


def seeded_rng(seed: int) -> np.random.Generator:
    """The block's generator for ``seed``: ``numpy.random.Generator(PCG64(seed))``."""
    return np.random.Generator(np.random.PCG64(seed))


# --------------------------------------------------------------------------------------------
# Noise, gravity, accelerometer
# --------------------------------------------------------------------------------------------


def draw_noise(rng: np.random.Generator, cfg: SensorConfig, n: int = 1) -> np.ndarray:
    """Noise of ``n`` consecutive samples, shape (n, 9), channel order :class:`Channel`.

    Consumes exactly 9 n variates of ``rng`` (advancing it), row i holding sample i. Each entry is
    ``gain * (2 U - 1)``, U ~ Uniform[0, 1), gain = bound (0 for a disabled channel), so
    |eta| <= bound, E[eta] = 0, E[eta^2] = bound^2 / 3. :func:`sensor_step` uses exactly this.
    """
    z = 2.0 * rng.random((int(n), N_CHANNELS)) - 1.0  # exact in binary floating point, in [-1, 1)
    return z * cfg.noise_gain


def gravity_g1(q, g: float) -> np.ndarray:
    """Gravity term of the accelerometer, eq. (6): g1(q) = [g s(theta), -g c(theta) s(phi), -g c(theta) c(phi)].

    q : array_like, shape (3,) -- [phi, theta, psi] (rad; psi does not enter)
    g : float (m/s^2); returns ndarray shape (3,) (m/s^2, body axes). Level: [0, 0, -g].
    """
    sphi, cphi = math.sin(q[0]), math.cos(q[0])
    sth, cth = math.sin(q[1]), math.cos(q[1])
    return np.array([g * sth, -g * cth * sphi, -g * cth * cphi])


def accelerometer(nu1, omega, nu1_dot, omega_dot, q, r_a, g: float) -> np.ndarray:
    """Linear accelerometer output in 6 DOF, eq. (5).

        a = nu1' + omega x nu1 + omega' x r_a + omega x (omega x r_a) + g1(q)

    nu1, nu1_dot : shape (3,) -- [u, v, w] (m/s) and its body-frame derivative (m/s^2)
    omega, omega_dot : shape (3,) -- [p, q, r] (rad/s) and its derivative (rad/s^2)
    q : shape (3,) -- [phi, theta, psi] (rad);  r_a : shape (3,) -- sensor location (m), eq. (4)
    returns : ndarray shape (3,) (m/s^2, body axes)
    """
    # on Python floats, the cross products written out as np.cross computes them (a1 b2 - a2 b1, ...)
    u, v, w_ = (float(c) for c in nu1)
    p, q_, r = (float(c) for c in omega)
    ud, vd, wd = (float(c) for c in nu1_dot)
    pd, qd, rd = (float(c) for c in omega_dot)
    xa, ya, za = (float(c) for c in r_a)
    c0, c1, c2 = q_ * za - r * ya, r * xa - p * za, p * ya - q_ * xa             # omega x r_a
    g0, g1, g2 = gravity_g1(q, g).tolist()
    return np.array([ud + (q_ * w_ - r * v) + (qd * za - rd * ya) + (q_ * c2 - r * c1) + g0,
                     vd + (r * u - p * w_) + (rd * xa - pd * za) + (r * c0 - p * c2) + g1,
                     wd + (p * v - q_ * u) + (pd * ya - qd * xa) + (p * c1 - q_ * c0) + g2])


def accelerometer_3dof(nu, nu_dot, r_a, g: float) -> np.ndarray:
    """Eq. (5) in the horizontal plane: nu1 = [u, v, 0], omega = [0, 0, r], q = [0, 0, psi].

    nu : shape (3,) -- [u, v, r];  nu_dot : shape (3,) -- [u', v', r'] (from the plant)
    r_a : shape (3,) -- [x_a, y_a, z_a] (m);  returns ndarray shape (3,) -- [a_x, a_y, a_z] (m/s^2)

        a_x = u' - r v - r' y_a - r^2 x_a
        a_y = v' + r u + r' x_a - r^2 y_a
        a_z = -g
    """
    return np.array(_accelerometer_3dof(float(nu[0]), float(nu[1]), float(nu[2]),
                                        float(nu_dot[0]), float(nu_dot[1]), float(nu_dot[2]), r_a, g))


def _accelerometer_3dof(u: float, v: float, r: float, ud: float, vd: float, rd: float, r_a, g: float) -> list:
    """:func:`accelerometer_3dof` on Python floats, as a list [a_x, a_y, a_z]."""
    xa, ya = float(r_a[0]), float(r_a[1])
    return [ud - r * v - rd * ya - r * r * xa,   # surge + Coriolis + tangential + centripetal
            vd + r * u + rd * xa - r * r * ya,   # sway + Coriolis + tangential + centripetal
            -g]                                  # g1 level, eq. (6)


def true_output(truth, cfg: SensorConfig) -> np.ndarray:
    """Noise-free measurement (shape (9,), layout MEASUREMENT_NAMES) for a truth vector (TRUTH_NAMES)."""
    tr = np.asarray(truth, dtype=float)
    if tr.shape != (len(TRUTH_NAMES),):
        raise ValueError(f"truth has shape {tr.shape}, expected ({len(TRUTH_NAMES)},) = {TRUTH_NAMES}")
    acc = accelerometer_3dof(tr[3:6], tr[6:9], cfg.r_a, cfg.g)
    return np.concatenate((tr[0:6], acc))


def stack_truth(x, nu_dot, n_dof: int) -> np.ndarray:
    """The truth input of an ``n_dof``-DOF sensor block: the vehicle state [eta, nu], shape (2 n_dof,), then
    nu', shape (n_dof,); ValueError naming both shapes otherwise."""
    x = np.asarray(x, dtype=float).reshape(-1)
    nu_dot = np.asarray(nu_dot, dtype=float).reshape(-1)
    if x.shape != (2 * n_dof,) or nu_dot.shape != (n_dof,):
        raise ValueError(f"x shape {x.shape} / nu_dot shape {nu_dot.shape}, expected ({2 * n_dof},) / ({n_dof},)")
    return np.concatenate((x, nu_dot))


def truth_vector(x_plant, nu_dot) -> np.ndarray:
    """Assemble the truth input from the plant state [x, y, psi, u, v, r] and nu_dot [u', v', r']."""
    return stack_truth(x_plant, nu_dot, 3)


# --------------------------------------------------------------------------------------------
# The block
# --------------------------------------------------------------------------------------------


def sensor_initial_state(cfg: SensorConfig) -> np.ndarray:
    """Initial state (shape (STATE_SIZE,)): held measurement 0, next sample index 0, words of PCG64(cfg.seed)."""
    state = np.zeros(STATE_SIZE)
    state[_I_WORDS] = rng_state_to_words(seeded_rng(cfg.seed))
    return state


def state_rng_words(state) -> tuple[int, ...]:
    """The ten generator words stored in a sensor state vector, as ints."""
    return tuple(int(w) for w in np.asarray(state, dtype=float)[_I_WORDS])


def held_measurement(state) -> np.ndarray:
    """The measurement currently held in a sensor state vector (shape (9,), a copy)."""
    return np.array(np.asarray(state, dtype=float)[_I_HELD])


def next_sample_index(state) -> int:
    """Index k of the next sample instant k * T_s stored in a sensor state vector."""
    return int(np.asarray(state, dtype=float)[_I_NEXT])


# A memo of generators parked at the state they will next be asked for: sensor_step pops the one
# whose state equals the stored words (exclusive use, so nobody else can advance it) and, after
# drawing, parks it under the new words. A hit and a miss (a rebuild with rng_from_words) give the
# same generator state, so results never depend on it; it only saves the rebuild (~45 us -> ~1 us).
# Bounded; the oldest entries go first. Shared with the 6-DOF sensor block (sensors6), whose second
# generator is parked here too (words of different generators never coincide in practice; a
# coincidence would only hand back a generator in exactly the requested state).
_PARKED: dict = {}
_PARKED_MAX = 256


def take_generator(words) -> np.random.Generator:
    """A Generator(PCG64) in exactly the state of ``words`` (a float ndarray of 10 words), for exclusive
    use by the caller until it hands it back with :func:`park_generator` under its new words."""
    gen = _PARKED.pop(tuple(words.tolist()), None)
    return rng_from_words(words) if gen is None else gen


def park_generator(gen: np.random.Generator, words: tuple) -> None:
    """Keep ``gen`` (whose state is ``words``, a tuple of 10 ints) for the next :func:`take_generator`."""
    while len(_PARKED) >= _PARKED_MAX:
        try:
            _PARKED.pop(next(iter(_PARKED)))
        except (KeyError, RuntimeError, StopIteration):  # another thread changed it meanwhile
            break
    _PARKED[words] = gen


def skip_variates(rng: np.random.Generator, n: int) -> None:
    """Advance ``rng`` exactly as drawing ``n`` doubles would (n >= 0), without drawing them."""
    if n > 0:
        bg = rng.bit_generator
        saved = bg.state
        bg.advance(n)  # one PCG64 step per double; advance() clears the buffer...
        advanced = bg.state
        advanced["has_uint32"], advanced["uinteger"] = saved["has_uint32"], saved["uinteger"]
        bg.state = advanced  # ...which drawing doubles would have kept, so restore it


def due_samples(state, t: float, size: int, sample_period: float, i_next: int, what: str,
                step: str) -> tuple[np.ndarray, int, int]:
    """The checked state (shape ``(size,)``), the stored next sample index k (``state[i_next]``) and
    the latest sample instant k_last reached by t; the 3- and 6-DOF sensors' shared check (``what``
    names the state's layout, ``step`` the function, in the messages)."""
    st = np.asarray(state, dtype=float)
    if st.shape != (size,):
        raise ValueError(f"{what} has shape {st.shape}, expected ({size},)")
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f"{step}: t = {t!r} is not finite")
    k_next = int(st[i_next])
    k_last = math.floor((t + SAMPLE_TIME_TOL * sample_period) / sample_period)  # latest sample instant reached by t
    if k_last >= k_next and k_last + 1 >= _MAX_INDEX:
        raise ValueError(f"{step}: t = {t!r} s gives sample index {k_last} beyond 2**53")
    return st, k_next, k_last


def _due(state, t: float, cfg: SensorConfig) -> tuple[np.ndarray, int, int]:
    return due_samples(state, t, STATE_SIZE, cfg.sample_period, _I_NEXT, "sensor state (STATE_NAMES)", "sensor_step")


def _measure(truth, k_next: int, k_last: int, cfg: SensorConfig, rng: np.random.Generator) -> list:
    """The held measurement followed by the next index (10 floats) for a sample due at k_last; advances
    ``rng`` by the skipped instants and the sample's own 9 variates.

    ``true_output(truth, cfg) + draw_noise(rng, cfg, 1)[0]``, the same operations elementwise on Python
    floats (numpy's elementwise +, -, * are the IEEE operations of Python floats)."""
    tr = np.asarray(truth, dtype=float)
    if tr.shape != (len(TRUTH_NAMES),):   # (checked before rng moves: nothing below raises)
        raise ValueError(f"truth has shape {tr.shape}, expected ({len(TRUTH_NAMES)},) = {TRUTH_NAMES}")
    skip_variates(rng, (k_last - k_next) * N_CHANNELS)  # instants passed between two communication points
    x = tr.tolist()
    clean = x[:6] + _accelerometer_3dof(x[3], x[4], x[5], x[6], x[7], x[8], cfg.r_a, cfg.g)
    out = [c + (2.0 * z - 1.0) * b for c, z, b in zip(clean, rng.random(N_CHANNELS).tolist(), cfg._gains)]
    out.append(float(k_last + 1))
    return out


def sensor_step(state, truth, t: float, cfg: SensorConfig) -> tuple[np.ndarray, np.ndarray]:
    """One call of the sample-and-hold sensor at communication point t.

    state : shape (STATE_SIZE,), layout STATE_NAMES (not mutated)
    truth : shape (9,), layout TRUTH_NAMES, the true signals at t (not mutated)
    t     : float (s), the communication point
    returns (new_state, measurement): new arrays, measurement shape (9,) (MEASUREMENT_NAMES),
    valid from t on. A sample is taken iff t >= k * T_s - tol for the stored next index k
    (module docstring); then ``measurement = true_output(truth) + eta_{k_last}``, else the held
    measurement is returned unchanged. Deterministic in (state, truth, t, cfg).
    """
    st, k_next, k_last = _due(state, t, cfg)
    if k_last < k_next:  # between samples: hold
        new_state = st.copy()
        return new_state, new_state[_I_HELD].copy()
    rng = take_generator(st[_I_WORDS])
    head = _measure(truth, k_next, k_last, cfg, rng)
    words = rng_state_to_words(rng)
    park_generator(rng, words)
    new_state = np.array(head + list(words), dtype=float)
    return new_state, new_state[_I_HELD].copy()


def sensor_step_with(state, truth, t: float, cfg: SensorConfig,
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sensor_step` for a caller that keeps the generator itself: bit for bit the same
    measurement and state, except that the generator words of the new state are those of ``state``.

    rng : the Generator(PCG64) in the state that the words of an up-to-date ``state`` would hold (for
    the first call: ``rng_from_words`` of its words); advanced in place when a sample is taken. The
    words then lag behind ``rng``: ``rng_state_to_words(rng)`` gives them when they are needed (an FMU
    when its state is read), instead of at every sample.
    """
    st, k_next, k_last = _due(state, t, cfg)
    if k_last < k_next:  # between samples: hold
        new_state = st.copy()
        return new_state, new_state[_I_HELD].copy()
    new_state = np.array(_measure(truth, k_next, k_last, cfg, rng) + st[_I_WORDS].tolist(), dtype=float)
    return new_state, new_state[_I_HELD].copy()
