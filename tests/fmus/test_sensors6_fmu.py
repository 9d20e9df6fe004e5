"""The 6-DOF sensor FMU (fmus/sensors6) through FMI: both noise generators in the FMU state, the model's samples."""
import numpy as np

from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6


def _samples(inst, truth, n: int) -> list:
    """``n`` steps of the sensor block under the constant ``truth``: the measurements after each."""
    out = []
    for _ in range(n):
        inst.set(**truth)
        inst.step()
        out.append(inst.get(*s6.MEASUREMENT6_NAMES))
    return out


def test_sensors6_state_with_both_generators_restores_bit_for_bit(fmu_dirs, fmi_instance):
    inst = fmi_instance(fmu_dirs["sensors6"], seed=5, bound_x=1.0, bound_z=0.2)
    truth = dict(zip(s6.TRUTH6_NAMES, np.linspace(0.1, 1.8, 18)))
    for _ in range(10):
        inst.set(**truth)
        inst.step()
    saved = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(saved)
    first = _samples(inst, truth, 20)
    inst.fmu.setFMUstate(saved)
    inst.t = 5.0
    again = _samples(inst, truth, 20)
    assert first == again and len(set(map(tuple, first))) == 20            # fresh noise every sample
    other = fmi_instance(fmu_dirs["sensors6"], "fresh", seed=99)
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
    other.t = 5.0
    third = _samples(other, truth, 20)
    assert third == first
    # the model: the same 30 samples from the same seed (planar channels also the 3-DOF block's)
    cfg = s6.Sensor6Config(planar=sn.PAPER_NOISE.with_values(seed=5, bound_x=1.0), bound_z=0.2)
    st = s6.sensor6_initial_state(cfg)
    tr = np.array(list(truth.values()))
    st, _ = s6.sensor6_step(st, np.zeros(18), 0.0, cfg)
    for k in range(1, 31):
        st, m = s6.sensor6_step(st, tr, 0.5 * k, cfg)
    assert m.tolist() == first[-1]
