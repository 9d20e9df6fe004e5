"""The reference FMU's own behaviour through FMI (fmus/reference: the heading profile of the observer study).

* what it computes: at every communication point t -- from the start time on, on a grid of unequal steps --
  psi_d = A sin(w t), r_d = A w cos(w t), rdot_d = -A w^2 sin(w t), u_d = u_c, v_d = v_c, udot_d = vdot_d = 0
  with A, w, u_c, v_c its parameters, bit for bit; r_d and rdot_d are the time derivatives of psi_d and r_d;
* it can replace the guidance FMU: each of its outputs is a guidance output of the same name and unit, and it
  has no inputs;
* its FMU state: the parameters and the outputs of the saved point travel with it (the time of a step is
  the host's communication point).

It has no reference sets (fmus/references.py); checks common to all FMUs are in test_all_fmus.py and
test_bad_input.py.
"""
from __future__ import annotations

import math

import fmpy
import numpy as np

from fmu_helpers import assert_bits_equal

OUTPUTS = ("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d")
PARAMS = {"amplitude": 0.7, "omega": 0.05, "u_c": 1.3, "v_c": -0.2}


def profile(t: float, amplitude=0.5, omega=0.03, u_c=1.0, v_c=0.0) -> list[float]:
    """The profile of the README, written out."""
    a, w = amplitude, omega
    return [a * math.sin(w * t), a * w * math.cos(w * t), -a * w * w * math.sin(w * t), u_c, 0.0, v_c, 0.0]


def fmu_run(fmu_dirs, fmi_instance, steps, start_time=0.0, name="inst", **params):
    """(times, outputs) at the start time and after each doStep of size steps[k]."""
    inst = fmi_instance(fmu_dirs["reference"], name, start_time=start_time, **params)
    times, out = [inst.t], [inst.get(*OUTPUTS)]
    for h in steps:
        inst.step(h)
        times.append(inst.t)
        out.append(inst.get(*OUTPUTS))
    assert inst.errors() == []
    return np.array(times), np.array(out, dtype=float)


def test_outputs_are_the_profile_at_each_communication_point(fmu_dirs, fmi_instance):
    steps = [0.5, 0.25, 0.3, 1.0, 0.1, 0.75] * 10
    times, got = fmu_run(fmu_dirs, fmi_instance, steps, start_time=12.5, **PARAMS)
    assert_bits_equal(got, [profile(t, **PARAMS) for t in times], "reference profile")
    _, default = fmu_run(fmu_dirs, fmi_instance, [0.5] * 4, name="default")
    assert_bits_equal(default, [profile(0.5 * k) for k in range(5)], "the paper's profile (defaults)")


def test_the_rates_are_the_derivatives_of_the_profile(fmu_dirs, fmi_instance):
    """Central differences over 0.1 s steps: error at most A w^3 h^2 / 6 (psi_d) and A w^4 h^2 / 6 (r_d)."""
    h = 0.1
    _, got = fmu_run(fmu_dirs, fmi_instance, [h] * 600, **PARAMS)
    psi_d, r_d, rdot_d = got[:, 0], got[:, 1], got[:, 2]
    a, w = PARAMS["amplitude"], PARAMS["omega"]
    assert np.max(np.abs((psi_d[2:] - psi_d[:-2]) / (2 * h) - r_d[1:-1])) <= a * w ** 3 * h * h / 6 + 1e-13
    assert np.max(np.abs((r_d[2:] - r_d[:-2]) / (2 * h) - rdot_d[1:-1])) <= a * w ** 4 * h * h / 6 + 1e-13
    assert np.ptp(psi_d) > 0.9 * a    # half a period (w t from 0 to 3 rad): not a flat piece


def test_it_offers_the_guidance_outputs_it_replaces(fmu_dirs):
    ref = {v.name: v for v in fmpy.read_model_description(str(fmu_dirs["reference"])).modelVariables}
    guidance = {v.name: v for v in fmpy.read_model_description(str(fmu_dirs["guidance"])).modelVariables}
    outputs = [n for n, v in ref.items() if v.causality == "output"]
    assert sorted(outputs) == sorted(OUTPUTS)
    assert [n for n, v in ref.items() if v.causality == "input"] == []
    for name in outputs:
        assert guidance[name].causality == "output" and guidance[name].unit == ref[name].unit, name


def test_fmu_state_restore_continues_bit_identically(fmu_dirs, fmi_instance):
    """Saved at t = 5 s: continuing, restoring, and a fresh instance with default parameters and another
    start time restoring the serialized state all give the same bits from t = 5 s on."""
    inst = fmi_instance(fmu_dirs["reference"], **PARAMS)
    for _ in range(10):
        inst.step(0.5)
    state = inst.fmu.getFMUstate()

    def go_on(instance):
        instance.t = 5.0
        out = []
        for _ in range(6):
            instance.step(0.5)
            out.append(instance.get(*OUTPUTS))
        return np.array(out, dtype=float)

    first = go_on(inst)
    assert_bits_equal(first, [profile(5.0 + 0.5 * k, **PARAMS) for k in range(1, 7)], "after t = 5 s")
    inst.fmu.setFMUstate(state)
    assert_bits_equal(go_on(inst), first, "after setFMUstate")
    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    fresh = fmi_instance(fmu_dirs["reference"], "fresh", start_time=100.0)
    fresh.step(0.5)
    restored = fresh.fmu.deSerializeFMUstate(blob)
    fresh.fmu.setFMUstate(restored)
    fresh.fmu.freeFMUstate(restored)
    assert fresh.get(*OUTPUTS) == profile(5.0, **PARAMS)       # the outputs saved at t = 5 s
    assert_bits_equal(go_on(fresh), first, "deserialized into a fresh instance")
    assert fresh.errors() == [] and inst.errors() == []
