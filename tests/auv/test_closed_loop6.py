"""The in-process 6-DOF loop (orchestrator/auv/closed_loop.py on a Mission6Config) and ``mission --dof 6``."""
import json
import math

import numpy as np
import pytest

from auvcosim.models import sensors as sn
from auvcosim.models.errors import ParameterError
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.mission import DIVE_WAYPOINTS, ControllerCase, Mission6Config, MissionConfig
from auvcosim.orchestrator.cli import main

PLANAR = ("J_uv", "J_r", "J_psi", "J_tau")


@pytest.mark.parametrize("noise", [False, True], ids=["no-noise", "noise"])
def test_planar_mission_through_the_6dof_path_gives_the_3dof_indices(noise):
    """Item 9: a 3-DOF parameter set through the 6-DOF code path, all four cases, to 1e-9 relative;
    depth, roll and pitch stay exactly zero."""
    base = MissionConfig(parameter_set="healey_lienard" if noise else "paper",
                         sensors=sn.PAPER_NOISE.with_values(seed=3) if noise else sn.NO_NOISE)
    for case in ControllerCase:
        c3 = base.with_case(case)
        r3, r6 = run_closed_loop(c3), run_closed_loop(Mission6Config.from_3dof(c3))
        for k in PLANAR:
            assert r6.indices[k] == pytest.approx(r3.indices[k], rel=1e-9, abs=0.0), (case, k)
        assert r6.indices["J_z"] == r6.indices["J_phi"] == r6.indices["J_theta"] == 0.0
        for n in ("z", "phi", "theta", "w", "p", "q", "tau_Z", "tau_K", "tau_M"):
            assert not np.any(r6[n]), n
        np.testing.assert_allclose(r6["x"], r3["x"], rtol=1e-9, atol=1e-9)


def test_diving_mission_tracks_depth_attitude_and_heading():
    res = run_closed_loop(Mission6Config().with_case(ControllerCase.ASB_PERFECT))
    J = res.indices
    assert res["finished"][-1] == 1.0                                           # every way-point reached
    assert res["z"].max() > 19.0 and abs(res["z"][-1] - DIVE_WAYPOINTS[-1][2]) < 0.1
    assert J["J_z"] < 1e-3 and J["J_theta"] < 0.1 and J["J_phi"] < 0.01 and J["J_psi"] < 0.1
    assert np.degrees(np.abs(res["theta"])).max() > 5.0                           # it really pitches to dive
    assert all(math.isfinite(v) for v in J.values())


def test_true_vehicle_robustness_and_reproducibility():
    """The Healey & Lienard plant under the controllers' Appendix-A model: ASB still tracks; two runs are
    bit-identical."""
    cfg = Mission6Config(plant="healey_lienard", duration=150.0).with_case(ControllerCase.ASB_PERFECT)
    a, b = run_closed_loop(cfg), run_closed_loop(cfg)
    for n in a.signals:
        assert np.array_equal(a[n], b[n]), n
    assert a.indices["J_z"] < 0.05 and a.indices["J_theta"] < 5.0 and a.indices["J_psi"] < 1.0
    assert a.indices["J_theta"] > 0.01                                          # the model error shows (ideal: 0.005)


def test_mission6_config_errors_are_listed_together():
    with pytest.raises(ParameterError) as exc:
        Mission6Config(parameter_set="nope", plant="wrong", duration=-1.0, initial_state=(0.0,) * 6)
    text = str(exc.value)
    for word in ("parameter_set", "plant", "duration", "initial_state"):
        assert word in text
    with pytest.raises(ParameterError, match="healey_lienard"):
        Mission6Config(parameter_set="paper", plant="healey_lienard")


def test_cli_mission_dof6_equals_dof3_and_runs_the_diving_mission(tmp_path, capsys):
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    common = ["--case", "dcal_adaptive", "--noise", "--duration", "100"]
    assert main(["mission", "--dof", "6", "--parameter-set", "paper", "--json", str(a)] + common) == 0
    assert main(["mission", "--parameter-set", "paper", "--json", str(b)] + common) == 0
    A, B = json.loads(a.read_text()), json.loads(b.read_text())
    for k in PLANAR:
        assert A["dcal_adaptive"][k] == pytest.approx(B["dcal_adaptive"][k], rel=1e-9)
    assert main(["mission", "--dof", "6", "--case", "asb_perfect", "--duration", "50", "--json", str(c)]) == 0
    C = json.loads(c.read_text())["asb_perfect"]
    assert set(C) >= set(PLANAR) | {"J_z", "J_phi", "J_theta"}
    assert "6-DOF diving mission" in capsys.readouterr().out
    assert main(["mission", "--plant", "healey_lienard"]) != 0
    assert "need --dof 6" in capsys.readouterr().err
