"""The sensor FMU's own behaviour through FMI (fmus/sensors, models/sensors.py).

* what it computes: the measurement sequence equals ``sensor_step`` of the model, bit for bit, for any
  communication grid (steps shorter and longer than the sample period, not dividing it), and between
  sample instants the outputs are held;
* the noise: every channel's error stays within its bound (and comes near it), switching the noise off --
  all of it or channel by channel -- passes the truth through bit for bit, one channel's switch leaves every
  other channel's noise unchanged, the seed alone decides the noise;
* its FMU state: the PCG64 generator words travel with it, so a restored instance continues the noise.

Checks common to all FMUs are in test_all_fmus.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from auvcosim.models import sensors as sn
from fmu_helpers import DEFAULT, assert_bits_equal, check_state_restore, committed, inputs, set_id, sets_of

CHANNELS = ("x", "y", "psi", "u", "v", "r", "ax", "ay", "az")
# every channel noisy with its own bound, a lever arm and a non-standard g: the accelerometer path is used too
NOISY = {"bound_x": 1.0, "bound_y": 0.5, "bound_psi": 0.02, "bound_u": 0.1, "bound_v": 0.2, "bound_r": 0.003,
         "bound_ax": 0.05, "bound_ay": 0.03, "bound_az": 0.02, "seed": 11, "r_a_x": 0.5, "r_a_y": -0.2,
         "r_a_z": 0.1, "g": 9.8}


def config(params: dict) -> sn.SensorConfig:
    """The models' configuration for FMU parameters ``params`` (FMU defaults for the others)."""
    kw = {k: v for k, v in params.items() if not k.startswith("r_a_")}
    return sn.SensorConfig(r_a=tuple(params.get(f"r_a_{c}", 0.0) for c in "xyz"),
                           **kw)


def truths(n: int, seed: int = 5) -> np.ndarray:
    """n truth rows (TRUTH_NAMES) of typical magnitudes."""
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, len(sn.TRUTH_NAMES))) * [100, 100, 3, 2, 1, 0.2, 0.1, 0.1, 0.01]


def fmu_measurements(fmu_dirs, fmi_instance, params: dict, truth: np.ndarray, steps, name="inst") -> np.ndarray:
    """Measurements after initialisation (truth[0] at t = 0) and after each doStep of size steps[k], the
    truth row k + 1 set before it: one row per communication point."""
    inst = fmi_instance(fmu_dirs["sensors"], name, **params, **dict(zip(sn.TRUTH_NAMES, truth[0])))
    out = [inst.get(*sn.MEASUREMENT_NAMES)]
    for k, h in enumerate(steps):
        inst.set(**dict(zip(sn.TRUTH_NAMES, truth[k + 1])))
        inst.step(h)
        out.append(inst.get(*sn.MEASUREMENT_NAMES))
    assert inst.errors() == []
    return np.array(out, dtype=float)


def model_measurements(cfg: sn.SensorConfig, truth: np.ndarray, steps) -> np.ndarray:
    """The same sequence from models.sensors: sample at t_0, then at the end of each step."""
    state = sn.sensor_initial_state(cfg)
    state, m = sn.sensor_step(state, truth[0], 0.0, cfg)
    out, t = [m], 0.0
    for k, h in enumerate(steps):
        t += h
        state, m = sn.sensor_step(state, truth[k + 1], t, cfg)
        out.append(m)
    return np.array(out)


# -- what it computes, and when ---------------------------------------------------------------------------

def test_measurements_are_the_models_on_any_communication_grid(fmu_dirs, fmi_instance):
    """T_s = 1 s under steps of 0.25, 0.5, 0.3, 0.95 and 1.7 s: the model's sequence bit for bit; a new
    sample exactly when a communication point reaches an instant k T_s, otherwise the last one held."""
    params = {**NOISY, "sample_period": 1.0}
    steps = [0.25, 0.25, 0.5, 0.3, 0.95, 1.7, 0.25, 0.5, 0.3, 0.3, 0.4] * 4
    truth = truths(len(steps) + 1)
    got = fmu_measurements(fmu_dirs, fmi_instance, params, truth, steps)
    assert_bits_equal(got, model_measurements(config(params), truth, steps), "sensors on a mixed grid")
    t = np.concatenate(([0.0], np.cumsum(steps)))
    new_instant = np.floor(t[1:] + 1e-9) > np.floor(t[:-1] + 1e-9)     # an instant k T_s in (t_k, t_k+1]
    changed = np.any(got[1:] != got[:-1], axis=1)
    assert np.array_equal(changed, new_instant)
    assert 0 < new_instant.sum() < len(steps)


def test_the_default_reference_noise_is_on_and_bounded():
    """The committed default reference: heading noise on within 1 deg; no position noise by default."""
    s, truth = committed(DEFAULT["sensors"]), inputs("sensors")
    err = s.column("psi_m")[1:] - truth.column("psi")[:-1]   # standalone: the output at t_k+1 sees row t_k
    assert 0.0 < np.max(np.abs(err)) <= math.radians(1.0)
    assert np.array_equal(s.column("x_m")[1:], truth.column("x")[:-1])  # no position noise by default


# -- the noise ---------------------------------------------------------------------------------------------

def test_every_channel_error_stays_within_its_bound_and_comes_near_it(fmu_dirs, fmi_instance):
    n = 400
    truth = truths(n + 1)
    cfg = config(NOISY)
    got = fmu_measurements(fmu_dirs, fmi_instance, NOISY, truth, [0.5] * n)
    # the output at t_k+1 is the sample of the truth set before that step (row k + 1)
    err = got - np.array([sn.true_output(tr, cfg) for tr in truth])
    bounds = np.array([NOISY[f"bound_{c}"] for c in CHANNELS])
    assert np.all(np.abs(err) <= bounds * (1 + 1e-12) + 1e-12 * np.abs(got))    # rounding of (truth + eta) - truth
    assert np.all(np.max(np.abs(err), axis=0) >= 0.9 * bounds)   # P(401 uniform draws all inside 0.9 b) ~ 1e-18


@pytest.mark.parametrize("switch", [{"noise_enabled": False}, {f"enable_{c}": False for c in CHANNELS}],
                         ids=["master_switch", "every_channel_switch"])
def test_noise_off_passes_the_truth_bit_for_bit(fmu_dirs, fmi_instance, switch):
    """With every bound non-zero, noise off means x_m = x ... and the accelerometer of eq. (5) exactly."""
    params = {**NOISY, **switch}
    truth = truths(41)
    got = fmu_measurements(fmu_dirs, fmi_instance, params, truth, [0.5] * 40)
    assert_bits_equal(got, [sn.true_output(tr, config(params)) for tr in truth], "noise off")


def test_one_channel_switch_leaves_the_other_channels_noise_unchanged(fmu_dirs, fmi_instance):
    truth = truths(41)
    on = fmu_measurements(fmu_dirs, fmi_instance, NOISY, truth, [0.5] * 40, "on")
    off = fmu_measurements(fmu_dirs, fmi_instance, {**NOISY, "enable_psi": False}, truth, [0.5] * 40, "psi_off")
    psi = CHANNELS.index("psi")
    others = [i for i in range(len(CHANNELS)) if i != psi]
    assert_bits_equal(off[:, others], on[:, others], "the other channels")
    assert np.array_equal(off[:, psi], truth[:, sn.TRUTH_NAMES.index("psi")])
    assert np.all(on[:, psi] != off[:, psi])


def test_the_seed_alone_decides_the_noise(fmu_dirs, fmi_instance):
    """Two instances with one seed: the same bits; another seed: other noise on every channel and sample."""
    truth = truths(21)
    a = fmu_measurements(fmu_dirs, fmi_instance, NOISY, truth, [0.5] * 20, "a")
    b = fmu_measurements(fmu_dirs, fmi_instance, NOISY, truth, [0.5] * 20, "b")
    c = fmu_measurements(fmu_dirs, fmi_instance, {**NOISY, "seed": 12}, truth, [0.5] * 20, "c")
    assert_bits_equal(a, b, "same seed")
    assert np.all(a != c)


# -- FMU state ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("ref", sets_of("sensors"), ids=set_id)
def test_fmu_state_restore_continues_bit_identically(fmu_dirs, fmi_instance, ref):
    """The noisy sets restore the generator words: a fresh instance (seed 0) continues their noise."""
    check_state_restore(fmu_dirs, fmi_instance, ref)
