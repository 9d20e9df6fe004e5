"""Checks that apply to every FMU alike: validation, byte-identical rebuilds and the README tables (the five
FMUs of the AUV system -- fmus/plant, sensors, observer, guidance, controller -- and the reference FMU), the
cross-check references (fmpy, libcosim, all instances side by side), the plain C host and bad parameter
values (the five, which have reference sets and inputs).

Each FMU's own behaviour through FMI -- what it computes against its models/ function, its parameters and
selectors, its timing, its FMU state -- is in its own module ``test_<folder>_fmu.py`` (plant, sensors,
observer, guidance, controller, reference); bad values of every variable of every FMU are in
test_bad_input.py. The FMUs are built once per session (``built_fmus``, tests/conftest.py); the reference
data and the way fmpy drives an FMU are in fmu_helpers.py.
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard, fmi2Error
from fmpy.util import read_csv, read_ref_opt_file
from fmpy.validation import validate_fmu

from auvcosim.fmus import references as refs
from auvcosim.fmus.build import build_fmu, discover, is_stale
from auvcosim.fmus.interface import Causality, VarType, check_value, interface_table
from fmu_helpers import (DEFAULT, FOLDERS, SETS, assert_bits_equal, assert_close_to_scale, check_c_host_run, committed,
                         expected, folder_file, inputs, output_names, outputs, row, run, set_id, start, start_c_host)

HERE = Path(__file__).parent
REFERENCE_FMU = "reference"   # the observer study's heading profile: an FMU folder without reference sets
ALL_FMUS = FOLDERS + (REFERENCE_FMU,)


def test_every_fmu_has_its_own_test_module():
    """Someone adding an FMU finds where its own tests go: one ``test_<folder>_fmu.py`` per FMU folder."""
    assert set(ALL_FMUS) <= {f.name for f in discover()}
    missing = sorted(f for f in ALL_FMUS if not (HERE / f"test_{f}_fmu.py").is_file())
    assert missing == [], f"no tests/fmus/test_<folder>_fmu.py for {missing}"


# -- the build ----------------------------------------------------------------------------------------------

_BUILDS = {2: "built_fmus", 3: "built_fmus3"}   # the session's build of each standard (tests/conftest.py)


@pytest.mark.parametrize("fmi, folder", [(2, f) for f in ALL_FMUS] + [(3, f) for f in sorted(p.name for p in discover())],
                         ids=lambda v: f"fmi{v}" if isinstance(v, int) else v)
def test_validate_fmu_finds_no_problem(request, fmi, folder):
    assert validate_fmu(str(request.getfixturevalue(_BUILDS[fmi])[folder])) == []


@pytest.mark.parametrize("fmi", sorted(_BUILDS))
def test_rebuild_in_another_process_is_byte_identical(request, fmi, rebuilt_in_another_process):
    built = request.getfixturevalue(_BUILDS[fmi])
    again = rebuilt_in_another_process(fmi)    # build_all(force=True, fmi=fmi) in another process (tests/conftest.py)
    assert sorted(p.stem for p in again) == sorted(f.name for f in discover())   # every folder, the reference FMU
    assert set(FOLDERS) <= {p.stem for p in again}
    for path in again:
        assert path.read_bytes() == built[path.stem].read_bytes(), path.stem
        assert not is_stale(refs.FMUS_ROOT / path.stem, path, fmi=fmi)
        assert is_stale(refs.FMUS_ROOT / path.stem, path, fmi=5 - fmi)   # the other standard's hash differs


def test_build_in_a_process_that_already_runs_the_fmu(fmu_dirs, fmi_instance, built_fmus, tmp_path):
    """build_fmu sets the running FMU's modules aside and restores them: same bytes as a fresh build."""
    fmi_instance(fmu_dirs["controller"], "already_running")
    path = build_fmu(refs.FMUS_ROOT / "controller", tmp_path)
    assert path.read_bytes() == built_fmus["controller"].read_bytes()


@pytest.mark.parametrize("folder", ALL_FMUS)
def test_readme_interface_table_is_the_generated_one(built_fmus, folder):
    text = folder_file(folder, "README.md").read_text()
    i = text.index(refs.INTERFACE_BEGIN) + len(refs.INTERFACE_BEGIN) + 1
    j = text.index(refs.INTERFACE_END)
    assert text[i:j] == interface_table(refs.load_interface(folder))
    if folder in FOLDERS:
        assert refs.readme_text(folder, text) == text  # the reference block too
    with zipfile.ZipFile(built_fmus[folder]) as zf:  # and the FMU ships this README
        assert zf.read("documentation/README.md").decode() == text


# -- reference files ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("folder", FOLDERS)
def test_committed_references_are_current(folder):
    fresh_in = refs.reference_inputs(folder)
    assert inputs(folder).names == fresh_in.names
    assert_close_to_scale(inputs(folder).values, fresh_in.values, f"{folder} inputs")
    opt = folder_file(folder, DEFAULT[folder].opt_file)
    assert opt.read_text() == refs.opt_text(refs.EXPERIMENTS[folder])
    opts = read_ref_opt_file(str(opt))
    assert (opts["StartTime"], opts["StopTime"], opts["StepSize"]) == (
        inputs(folder).values[0, 0], inputs(folder).values[-1, 0], 0.5)
    t = inputs(folder).column("time")
    assert np.array_equal(t, refs.EXPERIMENTS[folder].times()) and np.all(np.diff(t) == 0.5)  # no repeated rows
    for ref in (s for s in SETS if s.folder == folder):
        fresh = refs.reference_outputs(ref, fresh_in)
        assert committed(ref).names == fresh.names
        assert_close_to_scale(committed(ref).values, fresh.values, ref.name)


# -- running the FMUs ------------------------------------------------------------------------------------

@pytest.mark.parametrize("ref", SETS, ids=set_id)
def test_fmpy_simulate_fmu_reproduces_the_reference(fmu_dirs, ref):
    """fmpy.simulate_fmu with the committed _in.csv and _ref.opt: bit-equal to the models, and within
    RTOL of the committed _ref.csv."""
    opts = read_ref_opt_file(str(folder_file(ref.folder, ref.opt_file)))
    res = fmpy.simulate_fmu(str(fmu_dirs[ref.folder]), start_time=opts["StartTime"], stop_time=opts["StopTime"],
                            output_interval=opts["StepSize"], relative_tolerance=opts["RelTol"],
                            input=read_csv(str(folder_file(ref.folder, ref.in_file))), start_values=ref.start())
    names = expected(ref).names
    got = np.column_stack([np.asarray(res[n], dtype=float) for n in names])
    assert_bits_equal(got, expected(ref).values, ref.name)
    assert_close_to_scale(got, committed(ref).values, f"{ref.name} vs committed")


@pytest.mark.parametrize("folder", FOLDERS)
def test_libcosimpy_gives_the_outputs_of_fmpy(built_fmus, folder):
    """libcosim steps the FMU alone; inputs of t_k through an override manipulator before each step."""
    cosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    ref = DEFAULT[folder]
    md = fmpy.read_model_description(str(built_fmus[folder]))
    var = {v.name: v for v in md.modelVariables}
    log_output_level(CosimLogLevel.ERROR)
    ex = cosim.CosimExecution.from_step_size(step_size=int(0.5e9))  # ns
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(built_fmus[folder]), instance_name=folder))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    override = CosimManipulator.create_override()
    ex.add_manipulator(manipulator=override)
    for name, value in ref.start().items():
        setter = {bool: ex.boolean_initial_value, int: ex.integer_initial_value}.get(type(value), ex.real_initial_value)
        assert setter(slave_index=idx, variable_reference=var[name].valueReference, value=value)
    first = row(folder, 0)
    for name, value in first.items():
        assert ex.real_initial_value(slave_index=idx, variable_reference=var[name].valueReference, value=value)
    getters = {"Real": obs.last_real_values, "Integer": obs.last_integer_values, "Boolean": obs.last_boolean_values}
    got = []
    for k in range(len(inputs(folder).values) - 1):
        values = row(folder, k)
        assert override.slave_real_values(idx, [var[n].valueReference for n in values], list(values.values()))
        assert ex.step(step_count=1)
        got.append([float(getters[var[n].type](slave_index=idx, variable_references=[var[n].valueReference])[0])
                    for n in output_names(ref)])
    assert_bits_equal(got, expected(ref).values[1:, 1:], f"{folder} in libcosim")


def test_all_reference_sets_side_by_side_in_one_process(fmu_dirs, fmi_instance):
    """All five FMUs, and several instances of each with different parameters, instantiated together and
    stepped interleaved in one process: each gives its reference (= what fmpy gives it alone), bit for bit."""
    insts = [(ref, start(fmi_instance, fmu_dirs, ref, ref.name)) for ref in SETS]
    got = {ref.name: [outputs(inst, ref)] for ref, inst in insts}
    n_max = max(len(inputs(f).values) for f in FOLDERS) - 1
    for k in range(n_max):
        for ref, inst in insts:
            if k < len(inputs(ref.folder).values) - 1:
                got[ref.name].extend(run(inst, ref, k, k + 1).tolist())
    for ref, _ in insts:
        assert_bits_equal(got[ref.name], expected(ref).values[:, 1:], f"{ref.name} side by side")


@pytest.fixture(scope="module", params=(2, 3), ids=("fmi2", "fmi3"))
def c_host_runs(request):
    """(host, extracted FMUs, processes): the plain C host of one standard started on its builds of the five
    FMUs at once (each process: instantiate, step, free, twice)."""
    names = {2: ("c_host", "fmu_dirs"), 3: ("c_host3", "fmu3_dirs")}[request.param]
    host, dirs = (request.getfixturevalue(n) for n in names)
    return host, dirs, start_c_host(host, dirs, FOLDERS)


@pytest.mark.parametrize("folder", FOLDERS)
def test_c_host_runs_each_fmu_twice_and_exits_cleanly(c_host_runs, folder):
    host, dirs, procs = c_host_runs
    check_c_host_run(host, procs, dirs, folder)


# -- bad values -------------------------------------------------------------------------------------------

def _bad_values(var) -> list:
    if var.type == VarType.Integer:  # only values an fmi2Integer (int32) can carry
        return [b for b in ((var.min - 1) if var.min is not None else None,
                            (var.max + 1) if var.max is not None else None)
                if b is not None and -2 ** 31 <= b < 2 ** 31]
    bad = [math.nan, math.inf]
    if var.min is not None:
        bad.append(var.min - max(1.0, abs(var.min)))
    if var.max is not None:
        bad.append(var.max + max(1.0, abs(var.max)))
    return bad


@pytest.mark.parametrize("folder", FOLDERS)
def test_bad_parameter_values_are_rejected_naming_variable_value_and_range(fmu_dirs, fmi_instance, folder):
    """Every Real parameter: NaN, inf and values beyond min/max; every bounded Integer parameter: min - 1 and
    max + 1. Each is rejected (the old value kept) with an fmi2Error message naming variable, value and
    range; the next doStep returns fmi2Discard; a valid value clears it and the run goes on unharmed."""
    ref = DEFAULT[folder]
    params = [v for v in refs.load_interface(folder)
              if v.causality == Causality.parameter and v.type in (VarType.Real, VarType.Integer)]
    inst = start(fmi_instance, fmu_dirs, ref)
    checked = 0
    for var in params:
        for bad in _bad_values(var):
            n_seen = len(inst.messages)
            inst.set(**{var.name: bad})
            problem = check_value(var, bad)
            shown = repr(bad if var.type == VarType.Integer else float(bad))
            assert problem is not None and var.name in problem and shown in problem and "range" in problem
            new = inst.messages[n_seen:]
            assert len(new) == 1 and new[0][0] == fmi2Error, new
            assert new[0][1].startswith(f"fmi2Set{var.type.value}: {problem}; value rejected"), new
            with pytest.raises(FMICallException) as exc:
                inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.5)
            assert exc.value.status == fmi2Discard
            assert any(s == fmi2Error and "refused" in m and problem in m for s, m in inst.messages[n_seen:])
            inst.set(**{var.name: var.start})  # a valid value clears the problem
            checked += 1
    assert checked >= len(params)
    assert_bits_equal(run(inst, ref, 0, 4), expected(ref).values[1:5, 1:], f"{folder} after the rejections")


def test_simulate_fmu_with_a_bad_start_value_stops_at_the_start(fmu_dirs):
    """What a user of fmpy.simulate_fmu sees: fmpy takes the fmi2Discard of the first doStep as 'the FMU
    terminated' and returns only the start time -- no wrong numbers; the reason is in the log."""
    messages = []

    def logger(component, instance, status, category, message):
        messages.append((status, message.decode()))

    res = fmpy.simulate_fmu(str(fmu_dirs["guidance"]), start_values={"rho0": -1.0}, stop_time=5.0,
                            output_interval=0.5, debug_logging=True, logger=logger)
    assert set(res["time"]) == {0.0}
    assert any(s == fmi2Error and "rho0 = -1.0 m is outside the allowed range [1e-06, 1000000.0] m" in m
               for s, m in messages), messages
