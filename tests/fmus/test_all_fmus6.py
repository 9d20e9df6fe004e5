"""Checks that apply to the five 6-DOF FMUs alike (fmus/plant6, sensors6, observer6, guidance6, controller6):
validation, the README tables, the plain C host and the cross-check references (fmpy and libcosim give the
models' bits). Each FMU's own behaviour is in its ``test_<folder>_fmu.py``. (Bad inputs of every
variable: tests/fmus/test_bad_input.py; byte-reproducible builds: test_all_fmus.py; the 6-DOF system
against the in-process loop: tests/auv/test_cosim6.py.)"""
import functools
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.util import read_csv, read_ref_opt_file
from fmpy.validation import validate_fmu

from auvcosim.fmus import references6 as refs6
from auvcosim.fmus.references import FMUS_ROOT, Table
from fmu_helpers import check_c_host_run, start_c_host


FOLDERS6 = ("plant6", "sensors6", "observer6", "guidance6", "controller6")
HERE = Path(__file__).parent


def test_every_6dof_fmu_has_its_own_test_module():
    missing = sorted(f for f in FOLDERS6 if not (HERE / f"test_{f}_fmu.py").is_file())
    assert missing == [], f"no tests/fmus/test_<folder>_fmu.py for {missing}"


@pytest.mark.parametrize("folder", FOLDERS6)
def test_validate_fmu_finds_no_problem(built_fmus, folder):
    assert validate_fmu(str(built_fmus[folder])) == []


@pytest.mark.parametrize("folder", FOLDERS6)
def test_readme_interface_table_is_the_declaration(folder):
    from auvcosim.fmus.interface import interface_table
    from auvcosim.fmus.references import INTERFACE_BEGIN, INTERFACE_END, load_interface

    text = (FMUS_ROOT / folder / "README.md").read_text()
    block = text[text.index(INTERFACE_BEGIN) + len(INTERFACE_BEGIN):text.index(INTERFACE_END)]
    assert block == "\n" + interface_table(load_interface(folder))




def test_c_host_runs_each_6dof_fmu_twice_and_exits_cleanly(c_host, fmu_dirs):
    procs = start_c_host(c_host, fmu_dirs, FOLDERS6)
    for folder in FOLDERS6:
        check_c_host_run(c_host, procs, fmu_dirs, folder)


# -- cross-check references (fmus/references6.py) -----------------------------------------------------------

DEFAULT6 = {s.folder: s for s in refs6.REFERENCE_SETS6 if not s.variant}


@functools.lru_cache(maxsize=None)
def _expected6(ref):
    """The reference computed now from the models, with the committed inputs."""
    return refs6.reference_outputs6(ref, Table.from_csv((FMUS_ROOT / ref.folder / ref.in_file).read_text()))


def test_committed_6dof_references_are_current():
    assert refs6.check_references6() == []
    assert {r.folder for r in refs6.REFERENCE_SETS6} == set(FOLDERS6)


@pytest.mark.parametrize("ref", refs6.REFERENCE_SETS6, ids=lambda r: r.name)
def test_fmpy_simulate_fmu_reproduces_the_6dof_reference(fmu_dirs, ref):
    """fmpy.simulate_fmu with the committed _in.csv and _ref.opt gives the models' outputs bit for bit."""
    opts = read_ref_opt_file(str(FMUS_ROOT / ref.folder / ref.opt_file))
    res = fmpy.simulate_fmu(str(fmu_dirs[ref.folder]), start_time=opts["StartTime"], stop_time=opts["StopTime"],
                            output_interval=opts["StepSize"], relative_tolerance=opts["RelTol"],
                            input=read_csv(str(FMUS_ROOT / ref.folder / ref.in_file)), start_values=ref.start())
    exp = _expected6(ref)
    got = np.column_stack([np.asarray(res[n], dtype=float) for n in exp.names])
    assert got.tobytes() == exp.values.tobytes(), ref.name
    assert np.ptp(exp.values[:, 1:], axis=0).max() > 0.0                          # the outputs move


@pytest.mark.parametrize("folder", FOLDERS6)
def test_libcosimpy_gives_the_6dof_reference(built_fmus, folder):
    """libcosim steps the FMU alone, inputs of t_k through an override manipulator: the same bits."""
    cosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    ref = DEFAULT6[folder]
    inputs = Table.from_csv((FMUS_ROOT / folder / ref.in_file).read_text())
    exp = _expected6(ref)
    var = {v.name: v for v in fmpy.read_model_description(str(built_fmus[folder])).modelVariables}
    log_output_level(CosimLogLevel.ERROR)
    ex = cosim.CosimExecution.from_step_size(step_size=int(0.5e9))
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(built_fmus[folder]), instance_name=folder))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    override = CosimManipulator.create_override()
    ex.add_manipulator(manipulator=override)
    names = inputs.names[1:]
    for n, v in zip(names, inputs.values[0, 1:]):
        assert ex.real_initial_value(slave_index=idx, variable_reference=var[n].valueReference, value=float(v))
    getters = {"Real": obs.last_real_values, "Integer": obs.last_integer_values, "Boolean": obs.last_boolean_values}
    got = []
    for k in range(len(inputs.values) - 1):
        assert override.slave_real_values(idx, [var[n].valueReference for n in names],
                                          [float(v) for v in inputs.values[k, 1:]])
        assert ex.step(step_count=1)
        got.append([float(getters[var[n].type](slave_index=idx, variable_references=[var[n].valueReference])[0])
                    for n in exp.names[1:]])
    assert np.array(got).tobytes() == exp.values[1:, 1:].tobytes(), folder
