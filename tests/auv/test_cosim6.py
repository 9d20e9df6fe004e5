"""The 6-DOF FMU system (orchestrator/auv/auv_system.py, dof = 6) against the in-process 6-DOF loop and, with a
3-DOF parameter set, against the 3-DOF FMU system."""
import numpy as np
import pytest

from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.orchestrator.auv.auv_system import run_cosim
from auvcosim.orchestrator.auv.mission import ControllerCase, Mission6Config, MissionConfig
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop

NOISE6 = s6.Sensor6Config(planar=sn.PAPER_NOISE.with_values(seed=4))


@pytest.mark.parametrize("case", list(ControllerCase), ids=lambda c: c.name.lower())
def test_gauss_seidel_equals_the_in_process_6dof_loop_bit_for_bit(built_fmus, case):
    """Noise on every channel (both generators), 100 s of the diving mission."""
    cfg = Mission6Config(sensors=NOISE6, duration=100.0).with_case(case)
    a = run_closed_loop(cfg)
    b, raw = run_cosim(cfg, built_fmus)
    assert raw.status == "ok"
    for n in a.signals:
        assert np.array_equal(a[n], b[n]), n
    assert a.indices == b.indices


def test_true_vehicle_and_observer_in_the_loop_bit_for_bit(built_fmus):
    cfg = Mission6Config(plant="healey_lienard", sensors=NOISE6, observer="kalman", use_observer=True,
                         duration=60.0).with_case(ControllerCase.DCAL_ADAPTIVE)
    a = run_closed_loop(cfg)
    b, raw = run_cosim(cfg, built_fmus)
    assert raw.status == "ok"
    for n in a.signals:
        assert np.array_equal(a[n], b[n]), n


@pytest.mark.parametrize("noise", [False, True], ids=["no-noise", "noise"])
def test_6dof_fmus_with_a_3dof_set_equal_the_3dof_fmus(built_fmus, noise):
    base = MissionConfig(sensors=sn.PAPER_NOISE.with_values(seed=8) if noise else sn.NO_NOISE, duration=150.0)
    for case in (ControllerCase.ASB_ADAPTIVE, ControllerCase.DCAL_PERFECT):
        c3 = base.with_case(case)
        r3, _ = run_cosim(c3, built_fmus)
        r6, _ = run_cosim(Mission6Config.from_3dof(c3), built_fmus)
        for k in ("J_uv", "J_r", "J_psi", "J_tau"):
            assert r6.indices[k] == pytest.approx(r3.indices[k], rel=1e-9, abs=0.0), (case, k)
        assert r6.indices["J_z"] == r6.indices["J_phi"] == r6.indices["J_theta"] == 0.0
