"""A controller FMU not written with this project (plain pythonfmu) swapped in by one scenario entry."""
from pathlib import Path

import numpy as np
import pytest

from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.mission import ControllerCase, MissionConfig
from auvcosim.orchestrator.auv.runner import run_scenario, scenario_experiment, scenario_system
from auvcosim.orchestrator.auv.scenario import parse_scenario

PLAIN = Path(__file__).resolve().parent / "plain_controller"


@pytest.fixture(scope="module")
def plain_pd(tmp_path_factory):
    from pythonfmu.builder import FmuBuilder

    return Path(FmuBuilder.build_FMU(PLAIN / "plain_pd.py", dest=tmp_path_factory.mktemp("plain")))


def test_one_scenario_entry_swaps_in_a_foreign_controller(built_fmus, plain_pd, tmp_path):
    """No parameter of the project's controller is set on it, theta_hat is not recorded, and the run
    equals the in-process loop with the PD law bit for bit (the plain FMU implements the same law)."""
    sc = parse_scenario({"run": {"duration": 60.0}, "components": {"controller": {"fmu": str(plain_pd)}}})
    system = scenario_system(sc, built_fmus)
    assert system.component("controller").parameters == {}
    record = scenario_experiment(sc, system).record
    assert ("controller", "tau_N") in record and not any(v.startswith("theta_hat") for _, v in record)
    out = run_scenario(sc, tmp_path, fmu_dir=built_fmus["plant"].parent)
    assert out.result.status == "ok"
    ref = run_closed_loop(MissionConfig(duration=60.0).with_case(ControllerCase.PD))
    assert out.indices == ref.indices
    np.testing.assert_array_equal(out.result["controller.tau_N"], ref["tau_N"])
    assert (tmp_path / "states.png").is_file()


def test_a_swapped_project_fmu_keeps_the_scenario_parameters(built_fmus):
    """The same rule keeps every parameter for a (copy of a) project FMU: it declares them all."""
    sc = parse_scenario({"controller": {"law": "dcal"}, "components": {"controller": {"fmu": str(built_fmus["controller"])}}})
    swapped = scenario_system(sc, built_fmus).component("controller").parameters
    default = scenario_system(parse_scenario({"controller": {"law": "dcal"}}), built_fmus).component("controller").parameters
    assert swapped == default and swapped["law"] == 1
