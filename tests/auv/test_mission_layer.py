"""The mission layer's shape: one layout per DOF set built from the facts in models/, each fact written
once in orchestrator/, the scenario reader's own checks, the command line's choices taken from the enums."""
import ast
from pathlib import Path

import pytest

from auvcosim.models import controllers as ctl
from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.models.indices import INDEX_NAMES
from auvcosim.models.indices6 import INDEX6_NAMES
from auvcosim.models.npsauv6 import Plant6
from auvcosim.models.sixdof import HORIZONTAL_STATE_INDICES, INPUT_NAMES
from auvcosim.orchestrator.auv import layout as lay
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.mission import ControllerCase, Mission6Config, MissionConfig, ObserverKind
from auvcosim.orchestrator.auv.scenario import load_scenario
from auvcosim.orchestrator.cosim.tomlfile import read_toml
from auvcosim.orchestrator.cli import build_parser, command_parsers, main
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.limits import FMI_VERSIONS
from auvcosim.orchestrator.cosim.master import Algorithm

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("layout", [lay.PLANAR, lay.SPATIAL], ids=["3dof", "6dof"])
def test_each_layout_is_consistent(layout):
    """Columns, signal map and connections agree: every recorded signal has one FMU variable, every input
    of the wiring is fed once, the indices' signals are recorded, the plant state is the truth's head."""
    n = 8 if layout.dof == 3 else 31
    names = layout.signal_names(n)
    assert names[0] == "t" and len(set(names)) == len(names)
    assert set(layout.signal_map(n)) == set(names[1:])
    assert set(layout.index_signals) <= set(names)
    assert layout.truth[:len(layout.state_names)] == layout.state_names
    for use_observer in (False, True):
        ends = [c.end for c in layout.connections(use_observer)]
        assert len(ends) == len(set(ends))
        assert {c.start[0] for c in layout.connections(use_observer)} | {e[0] for e in ends} == set(layout.fmus)
    assert layout.index_names == (INDEX_NAMES if layout.dof == 3 else INDEX6_NAMES)


def test_the_layouts_come_from_the_models_facts():
    assert lay.CHANNELS == tuple(c.name.lower() for c in sn.Channel)
    assert lay.SPATIAL.tau == tuple(f"tau_{n}" for n in INPUT_NAMES)
    assert lay.PLANAR.tau == tuple(lay.SPATIAL.tau[i] for i in (0, 1, 5))
    assert lay.PLANAR.state_names == tuple(lay.SPATIAL.state_names[i] for i in HORIZONTAL_STATE_INDICES)
    assert lay.SPATIAL.measurements == s6.MEASUREMENT6_NAMES and lay.PLANAR.desired == tuple(
        (n, n) for n in ctl.DESIRED_NAMES)


def test_one_loop_driver_for_both_dof_sets():
    """The same function runs both configurations; the 3-DOF embedding through the 6-DOF path gives the
    3-DOF indices (the test oracle), and the 6-DOF mission has the run limits of the 3-DOF one."""
    c3 = MissionConfig(duration=60.0)
    r3, r6 = run_closed_loop(c3), run_closed_loop(Mission6Config.from_3dof(c3))
    assert set(r3.signals) == set(lay.SIGNALS) and set(r6.indices) == set(INDEX6_NAMES)
    for k in INDEX_NAMES:
        assert r6.indices[k] == pytest.approx(r3.indices[k], rel=1e-9)
    with pytest.raises(Exception, match="more than the limit of 2000000 steps"):
        Mission6Config(duration=1.0e6, step=0.1)


def _string_constants(path: Path) -> list:
    tree = ast.parse(path.read_text())
    return [n for n in ast.walk(tree) if isinstance(n, (ast.Constant, ast.Tuple))]


def test_facts_are_written_once_in_orchestrator():
    """The sensor channel tuple, the force letters, the planar state indices are imported, not rewritten."""
    channels = tuple(c.name.lower() for c in sn.Channel)
    found = []
    for path in sorted((ROOT / "orchestrator").rglob("*.py")):
        for node in _string_constants(path):
            if isinstance(node, ast.Constant) and node.value == "XYZKMN":
                found.append(f"{path.name}:{node.lineno}: 'XYZKMN'")
            if isinstance(node, ast.Tuple) and all(isinstance(e, ast.Constant) for e in node.elts):
                values = tuple(e.value for e in node.elts)
                if values == channels or values == HORIZONTAL_STATE_INDICES:
                    found.append(f"{path.name}:{node.lineno}: {values}")
    assert found == []


def test_cli_choices_are_the_enums():
    parser = build_parser()
    sub = command_parsers(parser)
    opts = {name: {a.dest: a.choices for a in p._actions} for name, p in sub.items()}
    assert opts["mission"]["case"] == ["all"] + [c.key for c in ControllerCase]
    assert opts["mission"]["observer"] == ["none"] + [k.value for k in ObserverKind]
    assert opts["mission"]["plant"] == [p.value for p in Plant6]
    assert tuple(opts["mission"]["dof"]) == tuple(opts["reproduce"]["dof"]) == lay.DOF_CHOICES
    for verb in ("run", "export-fmu"):
        assert opts[verb]["algorithm"] == [a.value for a in Algorithm]
    for verb in ("run", "export-ssp", "export-fmu", "build-fmus"):
        assert opts[verb]["fmi"] == FMI_VERSIONS, verb
    assert "FMI 2.0 co-simulation testbed" not in parser.description
    assert all("the five FMUs" not in (p.description or "") for p in sub.values())


def test_a_folder_given_as_scenario_file_is_named_a_folder(tmp_path, capsys):
    """read_toml checked is_dir() after not is_file(): a folder was reported as missing."""
    with pytest.raises(ConfigurationError, match="is a directory, not a TOML file"):
        read_toml(tmp_path, "scenario")
    with pytest.raises(ConfigurationError, match="does not exist"):
        read_toml(tmp_path / "none.toml", "scenario")
    assert main(["run", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_scenario_problems_are_placed_by_section_not_by_parsing_messages(tmp_path):
    """Each section is checked with the others at their defaults: the problems of [run] and [controller]
    are theirs, whatever the message's first word (was: a message starting with "duration" went to [run])."""
    path = tmp_path / "s.toml"
    path.write_text("[controller]\ntheta0_factor = -1e400\n[run]\nstep = 0\n[observer]\nmethod = 'x'\n")
    with pytest.raises(ConfigurationError) as info:
        load_scenario(path)
    problems = info.value.problems
    assert any(p.startswith("[controller] theta0_factor") for p in problems), problems
    assert any(p.startswith("[run] step") for p in problems), problems
    assert any(p.startswith("[observer] observer = 'x'") for p in problems), problems
    assert all(p.startswith("[") for p in problems), problems
