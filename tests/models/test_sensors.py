"""Properties of the sensor block (models/sensors.py): noise law, reproducibility, sample-and-hold,
generator save/restore, accelerometer eq. (5)-(6), configuration validation."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvcosim.models.errors import ParameterError
from auvcosim.models import sensors as S
from auvcosim.models.sensors import Channel, SensorConfig

N_STAT = 200_000  # samples per channel for the statistical tests

# all channels noisy, distinct bounds; g = 0 so that, with zero truth, measurement == noise exactly
ALL_NOISY = SensorConfig(bound_x=1.0, bound_y=0.5, bound_psi=math.radians(1.0), bound_u=0.1, bound_v=0.2,
                         bound_r=math.radians(0.1), bound_ax=0.05, bound_ay=0.03, bound_az=0.02, g=0.0, seed=7)
ZERO_TRUTH = np.zeros(len(S.TRUTH_NAMES))


def run(cfg, times, truth_of_t=lambda t: ZERO_TRUTH, state=None):
    """Call sensor_step at each communication time; return (final state, measurements (n, 9))."""
    state = S.sensor_initial_state(cfg) if state is None else state
    out = []
    for t in times:
        state, m = S.sensor_step(state, truth_of_t(t), t, cfg)
        out.append(m)
    return state, np.array(out)


# ---------------------------------------------------------------------------------- noise law

def test_noise_never_exceeds_bound_and_fills_it():
    eta = S.draw_noise(S.seeded_rng(1), ALL_NOISY, N_STAT)
    b = ALL_NOISY.bounds
    assert eta.shape == (N_STAT, S.N_CHANNELS)
    assert np.all(np.abs(eta) <= b)
    # the support is the whole interval: extremes within 1e-3 b of +-b for 2e5 draws
    assert np.all(eta.max(axis=0) >= b * (1 - 1e-3)) and np.all(eta.min(axis=0) <= -b * (1 - 1e-3))


def test_sensor_step_error_within_bound_on_moving_truth():
    cfg = ALL_NOISY.with_values(g=9.81, r_a=(0.5, -0.2, 0.1))
    rng = np.random.default_rng(3)
    truths = rng.normal(size=(2000, 9)) * [100, 100, 3, 2, 1, 0.2, 0.1, 0.1, 0.01]
    state = S.sensor_initial_state(cfg)
    for k, tr in enumerate(truths):
        state, m = S.sensor_step(state, tr, k * cfg.sample_period, cfg)
        err = m - S.true_output(tr, cfg)
        assert np.all(np.abs(err) <= cfg.bounds * (1 + 1e-12) + 1e-12 * np.abs(m))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1),
       bounds=st.lists(st.floats(0.0, 1e3, allow_nan=False), min_size=9, max_size=9))
def test_noise_bounded_for_any_bounds_and_seed(seed, bounds):
    names = ["bound_x", "bound_y", "bound_psi", "bound_u", "bound_v", "bound_r", "bound_ax", "bound_ay", "bound_az"]
    cfg = SensorConfig(seed=seed, **dict(zip(names, bounds)))
    eta = S.draw_noise(S.seeded_rng(seed), cfg, 500)
    assert np.all(np.abs(eta) <= cfg.bounds)


def test_noise_zero_mean_within_5_sigma():
    eta = S.draw_noise(S.seeded_rng(11), ALL_NOISY, N_STAT)
    b = ALL_NOISY.bounds
    sigma_mean = b / math.sqrt(3 * N_STAT)
    assert np.all(np.abs(eta.mean(axis=0)) <= 5 * sigma_mean)


def test_noise_second_moment_is_b2_over_3():
    eta = S.draw_noise(S.seeded_rng(12), ALL_NOISY, N_STAT)
    b = ALL_NOISY.bounds
    m2 = (eta ** 2).mean(axis=0)
    # Var(eta^2) = E eta^4 - (E eta^2)^2 = b^4/5 - b^4/9 = 4 b^4 / 45
    sigma_m2 = b ** 2 * math.sqrt(4.0 / 45.0 / N_STAT)
    assert np.all(np.abs(m2 - b ** 2 / 3) <= 5 * sigma_m2)


def test_noise_white_and_channels_uncorrelated():
    eta = S.draw_noise(S.seeded_rng(13), ALL_NOISY, N_STAT)
    z = eta / ALL_NOISY.bounds
    tol = 5 / math.sqrt(N_STAT)  # std of a sample correlation of independent series ~ 1/sqrt(N)
    for c in range(S.N_CHANNELS):
        lag1 = np.corrcoef(z[:-1, c], z[1:, c])[0, 1]
        assert abs(lag1) <= tol
    corr = np.corrcoef(z.T)
    off = corr[~np.eye(S.N_CHANNELS, dtype=bool)]
    assert np.all(np.abs(off) <= tol)


# ---------------------------------------------------------------------------------- reproducibility

def test_same_seed_identical_different_seed_different():
    times = np.arange(200) * 0.5
    _, a = run(ALL_NOISY, times)
    _, b = run(ALL_NOISY, times)
    _, c = run(ALL_NOISY.with_values(seed=8), times)
    assert np.array_equal(a, b)
    assert not np.any(a == c)  # continuous draws: no coincident values in 1800 entries


def test_sensor_step_noise_is_draw_noise_sequence():
    n = 50
    _, m = run(ALL_NOISY, np.arange(n) * 0.5)
    assert np.array_equal(m, S.draw_noise(S.seeded_rng(ALL_NOISY.seed), ALL_NOISY, n))


@pytest.mark.parametrize("channel", list(Channel))
def test_disabling_one_channel_leaves_others_bit_identical(channel):
    times = np.arange(100) * 0.5
    st_all, m_all = run(ALL_NOISY, times)
    cfg_off = ALL_NOISY.with_values(**{"enable_" + channel.name.lower(): False})
    st_off, m_off = run(cfg_off, times)
    others = [c for c in range(S.N_CHANNELS) if c != channel]
    assert np.array_equal(m_all[:, others], m_off[:, others])
    assert np.all(m_off[:, channel] == 0.0)  # zero truth: disabled channel reads the truth exactly
    assert S.state_rng_words(st_all) == S.state_rng_words(st_off)  # same number of variates drawn


def test_changing_a_bound_or_master_switch_keeps_stream():
    times = np.arange(60) * 0.5
    _, m_all = run(ALL_NOISY, times)
    _, m_b = run(ALL_NOISY.with_values(bound_psi=0.5), times)
    assert np.array_equal(np.delete(m_all, Channel.PSI, axis=1), np.delete(m_b, Channel.PSI, axis=1))
    st_off, m_off = run(ALL_NOISY.with_values(noise_enabled=False), times)
    assert np.all(m_off == 0.0)
    st_on, _ = run(ALL_NOISY, times)
    assert S.state_rng_words(st_off) == S.state_rng_words(st_on)


def test_disabled_channel_passes_nonzero_truth_exactly():
    cfg = SensorConfig(noise_enabled=False, r_a=(0.3, 0.1, 0.0))
    tr = np.array([12.5, -3.25, 0.7, 1.1, -0.2, 0.03, 0.01, -0.02, 0.004])
    _, m = S.sensor_step(S.sensor_initial_state(cfg), tr, 0.0, cfg)
    assert np.array_equal(m, S.true_output(tr, cfg))


# ---------------------------------------------------------------------------------- sample and hold

def constant_truth_noise(cfg, n):
    return S.draw_noise(S.seeded_rng(cfg.seed), cfg, n)


@pytest.mark.parametrize("h, divisor", [(0.1, 5), (0.25, 2), (0.5, 1)])
def test_hold_between_samples_and_renew_at_k_Ts(h, divisor):
    n_steps = 400
    times_mult = [n * h for n in range(n_steps)]  # master computes t = n h
    times_acc = np.cumsum([0.0] + [h] * (n_steps - 1)).tolist()  # master accumulates t += h
    eta = constant_truth_noise(ALL_NOISY, n_steps // divisor + 1)
    for times in (times_mult, times_acc):
        state, m = run(ALL_NOISY, times)
        for n in range(n_steps):
            k = n // divisor  # latest instant k T_s <= t_n
            assert np.array_equal(m[n], eta[k])  # renewed at n = k*divisor, held in between
        changed = np.flatnonzero(np.any(m[1:] != m[:-1], axis=1)) + 1
        assert changed.tolist() == list(range(divisor, n_steps, divisor))
        assert S.next_sample_index(state) == (n_steps - 1) // divisor + 1


def test_non_divisor_step_samples_at_first_point_after_instant():
    """h = 0.3 s, T_s = 0.5 s: instant k is sampled at the first point t >= k T_s, with its own noise."""
    h, n_steps = 0.3, 100
    times = [n * h for n in range(n_steps)]
    truth_of_t = lambda t: np.array([t, 0, 0, 0, 0, 0, 0, 0, 0])  # x = t reveals when it was sampled
    cfg = ALL_NOISY.with_values(enable_x=False)
    _, m = run(cfg, times, truth_of_t)
    eta = constant_truth_noise(cfg, 70)
    for n, t in enumerate(times):
        k = math.floor(t / 0.5 + 1e-6)
        t_sampled = min(tt for tt in times if tt >= k * 0.5 - 1e-9)
        assert m[n, Channel.X] == t_sampled
        assert np.array_equal(m[n, 1:], eta[k, 1:])
    assert m[2, Channel.X] == times[2] and m[3, Channel.X] == times[2]  # 0.6 sampled (k=1), 0.9 held
    assert m[5, Channel.X] == times[5]  # 1.5 (k=3) sampled right at its instant


def test_long_step_skips_instants_but_keeps_noise_aligned():
    """h = 1.0 s > T_s: instants 1, 3, 5, ... are skipped; the sample at t = 2j carries eta_{2j}."""
    times = [float(n) for n in range(40)]
    state, m = run(ALL_NOISY, times)
    eta = constant_truth_noise(ALL_NOISY, 80)
    for n in range(40):
        assert np.array_equal(m[n], eta[2 * n])
    # and the generator ended where 79 samples of drawing would leave it
    rng = S.seeded_rng(ALL_NOISY.seed)
    S.draw_noise(rng, ALL_NOISY, 79)
    assert S.state_rng_words(state) == S.rng_state_to_words(rng)


def test_no_sample_before_first_instant_and_integer_counter_over_long_run():
    cfg = ALL_NOISY
    state = S.sensor_initial_state(cfg)
    st2, m = S.sensor_step(state, ZERO_TRUTH, -0.1, cfg)
    assert np.array_equal(m, np.zeros(9)) and np.array_equal(st2, state)
    # 800 s at 0.1 s (8001 points): exactly one renewal every 5 points, counter ends at 1601
    times = [n * 0.1 for n in range(8001)]
    state, m = run(cfg, times)
    n_renew = 1 + int(np.count_nonzero(np.any(m[1:] != m[:-1], axis=1)))
    assert n_renew == 1601 and S.next_sample_index(state) == 1601


def test_step_does_not_mutate_arguments():
    state = S.sensor_initial_state(ALL_NOISY)
    tr = np.arange(9.0)
    s0, t0 = state.copy(), tr.copy()
    new, m = S.sensor_step(state, tr, 0.0, ALL_NOISY)
    assert np.array_equal(state, s0) and np.array_equal(tr, t0)
    new2, m2 = S.sensor_step(new, tr, 0.1, ALL_NOISY)  # hold: still new arrays
    assert new2 is not new and not np.shares_memory(m2, new2)
    m2[:] = 0.0
    assert np.array_equal(S.held_measurement(new2), m)


# ---------------------------------------------------------------------------------- RNG words

def test_state_layout_names():
    assert len(S.STATE_NAMES) == S.STATE_SIZE == 9 + 1 + 10 == len(set(S.STATE_NAMES))
    assert len(S.MEASUREMENT_NAMES) == len(S.MEASUREMENT_UNITS) == S.N_CHANNELS
    assert len(S.TRUTH_NAMES) == len(S.TRUTH_UNITS) == 9


def test_rng_words_round_trip_reproduces_stream_including_uint32_buffer():
    gen = S.seeded_rng(2024)
    gen.random(17)
    gen.integers(0, 2 ** 32, size=3, dtype=np.uint32)  # odd count of 32-bit draws: half-word buffered
    words = S.rng_state_to_words(gen)
    assert words[8] == 1
    assert len(words) == S.N_RNG_WORDS and all(isinstance(w, int) for w in words)
    assert all(-(2 ** 31) <= w <= 2 ** 31 - 1 for w in words)
    clone = S.rng_from_words(words)
    assert clone.bit_generator.state == gen.bit_generator.state
    for draw in (lambda g: g.integers(0, 2 ** 32, size=5, dtype=np.uint32), lambda g: g.random(7),
                 lambda g: g.integers(0, 2 ** 32, size=1, dtype=np.uint32), lambda g: g.normal(size=4)):
        assert np.array_equal(draw(gen), draw(clone))
    # float-stored words (as in the state vector) round-trip too
    assert S.rng_state_to_words(S.rng_from_words([float(w) for w in words])) == words


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2 ** 63), n=st.integers(0, 40))
def test_rng_words_round_trip_any_seed(seed, n):
    gen = np.random.Generator(np.random.PCG64(seed))
    gen.random(n)
    clone = S.rng_from_words(S.rng_state_to_words(gen))
    assert np.array_equal(gen.random(20), clone.random(20))


def test_rng_from_words_rejects_bad_words_listing_all():
    good = list(S.rng_state_to_words(S.seeded_rng(0)))
    with pytest.raises(ParameterError) as e:
        S.rng_from_words(good[:9])
    assert "expected 10" in str(e.value)
    bad = good.copy()
    bad[0], bad[1], bad[2] = 2 ** 31, 1.5, "x"
    with pytest.raises(ParameterError) as e:
        S.rng_from_words(bad)
    assert len(e.value.problems) == 3 and "rng_state_w0" in str(e.value) and "rng_state_w2" in str(e.value)
    bad = good.copy()
    bad[4] &= ~1  # even increment
    bad[8] = 2
    with pytest.raises(ParameterError) as e:
        S.rng_from_words(bad)
    assert len(e.value.problems) == 2 and "rng_inc_w0" in str(e.value) and "rng_has_uint32" in str(e.value)


def test_save_restore_mid_run_bit_identical():
    cfg = ALL_NOISY.with_values(g=9.81, r_a=(0.4, 0.1, 0.0))
    times = [n * 0.1 for n in range(300)]
    truth_of_t = lambda t: np.array([t, 2 * t, 0.5 * math.sin(0.03 * t), 1.0, 0.1, 0.01, 0.0, 0.0, 0.001])
    _, ref = run(cfg, times, truth_of_t)
    for cut in (0, 7, 10, 123):  # on and between sample instants
        state, first = run(cfg, times[:cut], truth_of_t)
        saved = [float(x) for x in state]  # plain numbers, e.g. FMI variables
        _, rest = run(cfg, times[cut:], truth_of_t, state=np.array(saved))
        assert np.array_equal(np.vstack([first.reshape(-1, 9), rest]), ref)


def test_restore_in_new_process_bit_identical():
    cfg = ALL_NOISY.with_values(g=9.81, r_a=(0.4, 0.1, 0.0))
    times = [n * 0.1 for n in range(60)]
    truth_of_t = lambda t: np.array([t, -t, 0.1 * t, 1.0, 0.1, 0.01, 0.02, 0.0, 0.001])
    state, _ = run(cfg, times[:23], truth_of_t)
    _, rest = run(cfg, times[23:], truth_of_t, state=state)
    script = """
import json, math, sys
import numpy as np
from auvcosim.models import sensors as S
d = json.loads(sys.stdin.read())
cfg = S.SensorConfig(**d["cfg"])
state = np.array([float.fromhex(x) for x in d["state"]])
out = []
for t in d["times"]:
    tr = np.array([t, -t, 0.1 * t, 1.0, 0.1, 0.01, 0.02, 0.0, 0.001])
    state, m = S.sensor_step(state, tr, t, cfg)
    out.append([float(v).hex() for v in m])
print(json.dumps(out))
"""
    cfg_d = {k: getattr(cfg, k) for k in ("bound_x", "bound_y", "bound_psi", "bound_u", "bound_v", "bound_r",
                                          "bound_ax", "bound_ay", "bound_az", "seed", "sample_period", "g")}
    cfg_d["r_a"] = list(cfg.r_a)
    payload = json.dumps({"cfg": cfg_d, "state": [float(x).hex() for x in state], "times": times[23:]})
    proc = subprocess.run([sys.executable, "-c", script], input=payload, capture_output=True, text=True,
                          check=True, timeout=60)
    other = np.array([[float.fromhex(x) for x in row] for row in json.loads(proc.stdout)])
    assert np.array_equal(other, rest)


# ---------------------------------------------------------------------------------- accelerometer (5)

G = 9.81


def test_accelerometer_at_rest_level_is_gravity():
    a = S.accelerometer_3dof([0, 0, 0], [0, 0, 0], (1.0, -0.5, 0.2), G)
    assert np.array_equal(a, [0.0, 0.0, -G])
    assert np.array_equal(S.gravity_g1([0.0, 0.0, 1.3], G), [0.0, 0.0, -G])
    assert np.array_equal(S.accelerometer([0] * 3, [0] * 3, [0] * 3, [0] * 3, [0, 0, 2.0], (1, 2, 3), G),
                          [0.0, 0.0, -G])


def test_pure_yaw_rotation_centripetal_and_tangential():
    r, rd = 0.3, -0.05
    xa, ya, za = 0.8, -0.4, 0.25
    a = S.accelerometer_3dof([0, 0, r], [0, 0, rd], (xa, ya, za), G)
    centripetal = -r ** 2 * np.array([xa, ya, 0.0])
    tangential = np.cross([0, 0, rd], [xa, ya, za])
    np.testing.assert_allclose(a, centripetal + tangential + [0, 0, -G], rtol=0, atol=1e-15)
    # the 6-DOF form gives the same
    a6 = S.accelerometer([0, 0, 0], [0, 0, r], [0, 0, 0], [0, 0, rd], [0, 0, 0.4], (xa, ya, za), G)
    np.testing.assert_allclose(a6, a, rtol=0, atol=1e-15)


def test_straight_constant_speed_only_gravity():
    a = S.accelerometer_3dof([1.5, -0.3, 0.0], [0.0, 0.0, 0.0], (0.7, 0.2, -0.1), G)
    assert np.array_equal(a, [0.0, 0.0, -G])


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-5, 5, allow_nan=False), min_size=9, max_size=9))
def test_planar_accelerometer_equals_6dof_form(vals):
    nu, nud, ra = vals[0:3], vals[3:6], vals[6:9]
    a3 = S.accelerometer_3dof(nu, nud, ra, G)
    a6 = S.accelerometer([nu[0], nu[1], 0], [0, 0, nu[2]], [nud[0], nud[1], 0], [0, 0, nud[2]], [0, 0, 1.0], ra, G)
    np.testing.assert_allclose(a3, a6, rtol=1e-12, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(phi=st.floats(-3.2, 3.2), theta=st.floats(-1.5, 1.5))
def test_gravity_g1_has_magnitude_g(phi, theta):
    assert math.isclose(float(np.linalg.norm(S.gravity_g1([phi, theta, 0.0], G))), G, rel_tol=1e-12)


def test_accelerometer_channels_in_measurement():
    cfg = SensorConfig(noise_enabled=False, r_a=(0.5, 0.2, 0.0))
    tr = np.array([0, 0, 0.1, 1.2, -0.1, 0.05, 0.02, -0.01, 0.003])
    _, m = S.sensor_step(S.sensor_initial_state(cfg), tr, 0.0, cfg)
    assert np.array_equal(m[6:9], S.accelerometer_3dof(tr[3:6], tr[6:9], cfg.r_a, cfg.g))
    assert np.array_equal(S.truth_vector(tr[:6], tr[6:]), tr)


# ---------------------------------------------------------------------------------- configuration

def test_defaults_are_paper_bounds():
    cfg = SensorConfig()
    assert cfg == SensorConfig.from_degrees(1.0, 0.1) == S.PAPER_NOISE
    assert cfg.bound_psi == math.radians(1.0) and cfg.bound_r == math.radians(0.1)
    assert cfg.bound_u == 0.1 and cfg.bound_v == 0.1
    assert cfg.bound_x == cfg.bound_y == cfg.bound_ax == cfg.bound_ay == cfg.bound_az == 0.0
    assert cfg.sample_period == 0.5
    assert np.all(S.NO_NOISE.noise_gain == 0.0)
    obs = SensorConfig.observer_study()
    assert obs.bound_x == obs.bound_y == 1.0 and np.count_nonzero(obs.noise_gain) == 2


def test_bad_config_lists_all_problems():
    with pytest.raises(ParameterError) as e:
        SensorConfig(bound_u=-0.1, bound_psi=float("nan"), seed=-1, sample_period=0.0)
    msg = str(e.value)
    assert len(e.value.problems) == 4
    for name in ("bound_u", "bound_psi", "seed", "sample_period"):
        assert name in msg
    assert isinstance(e.value, ValueError)


@pytest.mark.parametrize("kwargs, field", [
    (dict(seed=1.5), "seed"), (dict(seed=True), "seed"), (dict(seed="3"), "seed"), (dict(seed=2 ** 31), "seed"),
    (dict(bound_r=float("inf")), "bound_r"), (dict(sample_period=-0.5), "sample_period"),
    (dict(r_a=(1.0, 2.0)), "r_a"), (dict(r_a=(0.0, float("nan"), 0.0)), "r_a"), (dict(g=-9.81), "g"),
    (dict(enable_u="yes"), "enable_u"), (dict(noise_enabled=1), "noise_enabled"),
])
def test_bad_single_field_raises_naming_it(kwargs, field):
    with pytest.raises(ParameterError) as e:
        SensorConfig(**kwargs)
    assert len(e.value.problems) == 1 and field in e.value.problems[0]


def test_config_accepts_numpy_int_seed_and_list_lever_arm():
    cfg = SensorConfig(seed=np.int64(5), r_a=[1, 2, 3])
    assert cfg.seed == 5 and type(cfg.seed) is int and cfg.r_a == (1.0, 2.0, 3.0)
    hash(cfg)  # frozen and hashable
    with pytest.raises(ParameterError):
        cfg.with_values(bound_x=-1.0)
