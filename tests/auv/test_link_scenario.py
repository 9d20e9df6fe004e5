"""[link.NAME] scenario tables: parsed with every problem at once, put on the AUV system's connections, and
run: docs/examples/dcal_delay.toml (one step controller -> plant) differs from dcal_noise.toml, and with
its delay set to zero it writes results.csv byte for byte as dcal_noise.toml does."""
from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auvcosim.orchestrator.auv.runner import run_scenario, scenario_system
from auvcosim.orchestrator.auv.scenario import load_scenario, parse_scenario
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.master import Algorithm

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"
DELAY = EXAMPLES / "dcal_delay.toml"


def test_every_problem_of_the_link_tables_is_reported_at_once():
    data = {"link": {"a": {"from": "rudder", "to": "plant", "delay_steps": -1, "colour": "red"},
                     "b": {"from": "controller", "drop_rate": 1.0, "jitter_probability": 0.5},
                     "c": "not a table"}}
    with pytest.raises(ConfigurationError) as info:
        parse_scenario(data)
    text = str(info.value)
    for part in ("[link.a] unknown key 'colour'", "[link.b] needs 'to'", "[link.c] must be a table"):
        assert part in text, text
    with pytest.raises(ConfigurationError) as info:
        parse_scenario({"link": {"b": {"from": "controller", "to": "plant", "drop_rate": 1.0,
                                       "jitter_probability": 0.5, "delay_steps": True}}})
    text = str(info.value)
    assert "[link.b] delay_steps = True must be an integer" in text
    with pytest.raises(ConfigurationError) as info:
        parse_scenario({"link": {"b": {"from": "controller", "to": "plant", "drop_rate": 1.0,
                                       "jitter_probability": 0.5}}})
    text = str(info.value)
    assert "[link.b] drop_rate = 1.0 must be a number in [0, 1)" in text and "needs jitter_max_steps >= 1" in text


def test_a_link_puts_its_effect_on_exactly_the_connections_between_its_blocks(built_fmus):
    sc = load_scenario(DELAY)
    system = scenario_system(sc, built_fmus)
    linked = [c for c in system.connections if c.has_link_effect]
    assert sorted(c.end[1] for c in linked) == ["tau_N", "tau_X", "tau_Y"]
    assert all(c.start[0] == "controller" and c.link.delay_steps == 1 for c in linked)
    one = parse_scenario({"link": {"yaw": {"from": "controller.tau_N", "to": "plant", "delay_steps": 2}}})
    (c,) = [c for c in scenario_system(one, built_fmus).connections if c.has_link_effect]
    assert c.end == ("plant", "tau_N")
    unconnected = parse_scenario({"link": {"x": {"from": "plant", "to": "controller", "delay_steps": 1}}})
    with pytest.raises(ConfigurationError, match=r"\[link.x\] no connection from plant to controller"):
        scenario_system(unconnected, built_fmus)
    unknown = parse_scenario({"link": {"y": {"from": "rudder", "to": "plant", "delay_steps": 1}}})
    with pytest.raises(ConfigurationError, match=r"\[link.y\] 'rudder' is not a block of the system"):
        scenario_system(unknown, built_fmus)


def test_a_link_with_every_effect_zero_is_no_link():
    data = tomllib.loads(DELAY.read_text())
    data["link"]["command"]["delay_steps"] = 0
    data["link"]["command"].update(seed=9, jitter_max_steps=3)
    assert parse_scenario(data).links == ()


def test_the_one_step_delay_example_differs_and_with_zero_delay_is_byte_identical(built_fmus, tmp_path):
    fmu_dir = built_fmus["plant"].parent
    plain = run_scenario(load_scenario(EXAMPLES / "dcal_noise.toml"), tmp_path / "plain", fmu_dir, plots=False)
    delayed_sc = load_scenario(DELAY)
    delayed = run_scenario(delayed_sc, tmp_path / "delay", fmu_dir, plots=False)
    data = tomllib.loads(DELAY.read_text())
    data["link"]["command"]["delay_steps"] = 0              # the same file with the delay set to zero
    zero = run_scenario(parse_scenario(data, DELAY.parent), tmp_path / "zero", fmu_dir, plots=False)
    assert plain.result.status == delayed.result.status == "ok"
    a, b, z = ((tmp_path / d / "results.csv").read_bytes() for d in ("plain", "delay", "zero"))
    assert a == z and a != b
    # the plant applies tau one step later: tau_k of the delayed run reaches the plant over [t_k+1, t_k+2]
    assert plain.indices["J_psi"] != delayed.indices["J_psi"]
    meta = json.loads((tmp_path / "delay" / "indices.json").read_text())
    (link,) = meta["links"]
    assert link["link"] == "controller -> plant" and link["samples"] == 800
    assert link["delayed"] == 800 and link["in_flight"] == 1      # the last sample never arrives
    assert link["dropped"] == link["late"] == link["stale_steps"] == 0
    assert "links" not in json.loads((tmp_path / "zero" / "indices.json").read_text())


def test_the_jacobi_master_runs_the_link_too(built_fmus):
    sc = replace(load_scenario(DELAY), algorithm=Algorithm.JACOBI)
    sc = replace(sc, mission=replace(sc.mission, duration=50.0))
    fmu_dir = built_fmus["plant"].parent
    delayed = run_scenario(sc, None, fmu_dir).result
    plain = run_scenario(replace(sc, links=()), None, fmu_dir).result
    assert delayed.status == plain.status == "ok"
    tau, tau0 = delayed["controller.tau_N"], plain["controller.tau_N"]
    assert not np.array_equal(tau, tau0)
    assert np.array_equal(delayed["plant.x"][:2], plain["plant.x"][:2])   # nothing differs before the link acts
