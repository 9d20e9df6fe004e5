"""The example files under docs/examples are valid and do what their comments say."""
from pathlib import Path

import pytest

from auvcosim.orchestrator.auv.runner import run_scenario
from auvcosim.orchestrator.auv.scenario import load_scenario
from auvcosim.orchestrator.auv.sweep import load_sweep

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"


def test_example_scenarios_and_sweep_parse():
    assert load_scenario(EXAMPLES / "dcal_noise.toml").mission.controller.law.value == "dcal"
    assert load_scenario(EXAMPLES / "asb_drift.toml").mission.controller.law.value == "asb"
    spec = load_sweep(EXAMPLES / "gamma_seeds_sweep.toml")
    assert len(spec.runs()) == 16     # 2 gains x 8 seeds


def test_asb_drift_example_stops_at_its_bound(built_fmus):
    res = run_scenario(load_scenario(EXAMPLES / "asb_drift.toml"), fmu_dir=built_fmus["plant"].parent, plots=False)
    assert res.result.status == "diverged" and "theta_hat[3]" in str(res.result.error)
