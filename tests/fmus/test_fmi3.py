"""The FMI 3.0 builds of the FMUs (pythonfmu3; fmus/fmi3.py, normalize.normalize_fmu3).

Built once per session from the same folders as the FMI 2.0 FMUs (``built_fmus3``, tests/conftest.py).
What is checked: fmpy's validation finds nothing; a rebuild in another process is byte-identical; the
model description is FMI 3.0 as declared (independent ``time``, types, units, arrays, ModelStructure);
``fmpy.simulate_fmu`` reproduces every cross-check reference bit for bit (computed now from the models;
the committed file, written on another machine, within the ``--check`` tolerance); FMU state
save/restore and serialisation continue bit for bit (the sensors' noise generator included); bad
values, unknown references and a wrong start time give fmi3Error with a message and the instance stays
usable; a plain C host instantiates, steps and frees each FMU twice and exits 0.
"""
from __future__ import annotations

import functools
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3Error, fmi3LogMessageCallback
from fmpy.util import read_csv, read_ref_opt_file

from auvcosim.fmus import references as refs
from auvcosim.fmus import references6 as refs6
from auvcosim.fmus.build import discover, read_build_record
from auvcosim.fmus.core import Causality, VarType
from auvcosim.fmus.fmi3 import TIME, TIME_VR, fmi3_layout
from auvcosim.fmus.tolerance import REFERENCE_RTOL, deviation
from fmu_helpers import NamedAccess

FOLDERS = refs.FMU_FOLDERS
ALL_FOLDERS = tuple(sorted(f.name for f in discover()))        # 3-DOF, 6-DOF and the reference FMU
SETS = refs.REFERENCE_SETS + refs6.REFERENCE_SETS6


@functools.lru_cache(maxsize=None)
def md(path: str):
    return fmpy.read_model_description(path)


class Instance3(NamedAccess):
    """An fmpy FMU3Slave with a logger that records (status, message); ``initialize`` as in fmpy."""

    CALLS = {"Boolean": ("setBoolean", "getBoolean", None), "Int32": ("setInt32", "getInt32", None)}
    REAL_CALLS = ("setFloat64", "getFloat64", None)
    ERROR = fmi3Error

    def __init__(self, unzip_dir: Path, name: str = "inst", *, initialize: bool = True, **start):
        d = md(str(unzip_dir))
        self.variables = {v.name: v for v in d.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self._cb = fmi3LogMessageCallback(self._log)
        self.fmu = FMU3Slave(guid=d.guid, unzipDirectory=str(unzip_dir),
                             modelIdentifier=d.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(loggingOn=True, logMessage=self._log)
        self.t = 0.0
        if initialize:
            self.fmu.enterInitializationMode(startTime=0.0)
            self.set(**start)
            self.fmu.exitInitializationMode()

    def _log(self, env, status, category, message):
        self.messages.append((status, message.decode()))

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def _committed(ref) -> np.ndarray:
    return refs.Table.from_csv((refs.FMUS_ROOT / ref.folder / ref.ref_file).read_text())


# -- the build ----------------------------------------------------------------------------------------------

def test_every_folder_is_built_for_fmi3(built_fmus3):
    assert sorted(built_fmus3) == sorted(f.name for f in discover())


# validated and rebuilt byte for byte in another process: test_all_fmus.py, for both standards


def test_one_slave_source_serves_both_standards(built_fmus, built_fmus3):
    """The FMI 3 FMU's slave module is the FMI 2 one (private names aside); only the staged ``interface``
    module (fmi2.py vs fmi3.py) and the entry module (pythonfmu3's class statement) differ."""
    for folder in FOLDERS:
        r2, r3 = read_build_record(built_fmus[folder]), read_build_record(built_fmus3[folder])
        assert r3["fmi"] == 3 and "fmi" not in r2 and r2["guid"] != r3["guid"]
        with zipfile.ZipFile(built_fmus[folder]) as z2, zipfile.ZipFile(built_fmus3[folder]) as z3:
            s2 = z2.read(f"resources/{r2['package']}/slave.py").decode().replace(r2["package"], "P")
            s3 = z3.read(f"resources/{r3['package']}/slave.py").decode().replace(r3["package"], "P")
            assert s3 == s2
            entry = z3.read(f"resources/{r3['slave_module']}.py").decode()
            assert f"class {r3['model_identifier']}(_Slave, Fmi3Slave):" in entry or "(_Slave, Fmi3Slave):" in entry
            core2 = z2.read(f"resources/{r2['package']}/core.py")
            assert core2 == z3.read(f"resources/{r3['package']}/core.py")
            assert z3.read(f"resources/{r3['package']}/interface.py") == \
                (refs.FMUS_ROOT / "fmi3.py").read_bytes().replace(b"auvcosim.fmus.core", r3["package"].encode()
                                                                   + b".core").replace(
                    b"from pythonfmu3", b"from " + r3["package"].encode() + b".pythonfmu3")


@pytest.mark.parametrize("folder", ALL_FOLDERS)
def test_model_description_is_fmi3_as_declared(fmu3_dirs, folder):
    d = md(str(fmu3_dirs[folder]))
    decl = refs.load_interface(folder)
    layout = fmi3_layout(decl)
    assert d.fmiVersion == "3.0"
    assert d.coSimulation.canGetAndSetFMUstate and d.coSimulation.canSerializeFMUstate   # (fmpy's spelling)
    time = d.modelVariables[0]
    assert (time.name, time.valueReference, time.causality, time.unit) == (TIME, TIME_VR, "independent", "s")
    by_name = {v.name: v for v in d.modelVariables}
    assert [v.name for v in d.modelVariables[1:]] == [fv.name for fv in layout]
    fmi_type = {VarType.Real: "Float64", VarType.Integer: "Int32", VarType.Boolean: "Boolean"}
    for fv in layout:
        v, var = fv.members[0], by_name[fv.name]
        assert (var.type, var.causality, var.valueReference) == (fmi_type[v.type], v.causality.name, fv.vr)
        assert (var.unit or "") == v.unit
        if fv.is_array:      # a local vector with one unit: one FMI 3 array variable
            assert [int(dim.start) for dim in var.dimensions] == [fv.size]
            assert v.causality == Causality.local and len({m.unit for m in fv.members}) == 1
        else:
            assert not var.dimensions
    outputs = [v.name for v in decl if v.causality == Causality.output]
    assert [u.variable.name for u in d.outputs] == outputs
    assert {u.variable.name for u in d.initialUnknowns} == set(outputs)


def test_vectors_become_arrays_only_with_one_unit(fmu3_dirs):
    """Where the standard allows it (one unit, range, variability for all elements) a state vector is an
    FMI 3 array; the plant's state [m, m, rad, m/s, m/s, rad/s] cannot be one and stays six scalars."""
    arrays = {f: [v.name for v in md(str(fmu3_dirs[f])).modelVariables if v.dimensions] for f in FOLDERS}
    assert arrays["sensors"] == ["state"] and arrays["observer"] == ["xi"] and arrays["plant"] == []
    names = {v.name for v in md(str(fmu3_dirs["plant"])).modelVariables}
    assert {f"state[{i}]" for i in range(1, 7)} <= names


# -- running: references bit for bit ------------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def _expected(ref) -> "refs.Table":
    """The reference computed now from the models (this machine), with the committed inputs."""
    inputs = refs.Table.from_csv((refs.FMUS_ROOT / ref.folder / ref.in_file).read_text())
    return refs6.reference_outputs6(ref, inputs) if isinstance(ref, refs6.ReferenceSet6) else refs.reference_outputs(ref, inputs)


@pytest.mark.parametrize("ref", SETS, ids=lambda r: r.name)
def test_fmpy_simulate_fmu_reproduces_the_reference_bit_for_bit(fmu3_dirs, ref):
    """Bit for bit the models' outputs computed now (same machine); within the --check tolerance of the
    committed file (written on another machine)."""
    opts = read_ref_opt_file(str(refs.FMUS_ROOT / ref.folder / ref.opt_file))
    res = fmpy.simulate_fmu(str(fmu3_dirs[ref.folder]), start_time=opts["StartTime"], stop_time=opts["StopTime"],
                            output_interval=opts["StepSize"], relative_tolerance=opts["RelTol"],
                            input=read_csv(str(refs.FMUS_ROOT / ref.folder / ref.in_file)),
                            start_values=ref.start())
    want, committed = _expected(ref), _committed(ref)
    assert want.names == committed.names
    got = np.column_stack([np.asarray(res[n], dtype=float) for n in want.names])
    assert got.shape == want.values.shape
    assert got.tobytes() == np.asarray(want.values, dtype=float).tobytes(), ref.name
    dev = deviation(got, committed.values)
    assert dev.within(REFERENCE_RTOL), f"{ref.name} vs committed: {dev.describe(want.names)}"


# -- FMU state --------------------------------------------------------------------------------------------

def _ramp_steps(inst, outs, n: int) -> list:
    """``n`` steps with x = t, u = 0.1 t set before each: the outputs ``outs`` after each."""
    got = []
    for _ in range(n):
        inst.set(x=inst.t, u=0.1 * inst.t)
        inst.step()
        got.append(inst.get(*outs))
    return got


def test_fmu_state_and_its_serialisation_continue_bit_for_bit_noise_included(fmu3_dirs):
    """The noisy sensors (the PCG64 words are part of the state): save after 5 steps, run 5 more, restore,
    run them again; then serialise, deserialise into a fresh default instance: the same 5 steps."""
    d = fmu3_dirs["sensors"]
    a = Instance3(d, "a", seed=7, bound_x=1.0, u=1.0, x=3.0)
    outs = [n for n in ("x_m", "u_m", "psi_m", "r_m")]
    for _ in range(5):
        a.step()
    state = a.fmu.getFMUState()
    first = _ramp_steps(a, outs, 5)
    a.fmu.setFMUState(state)
    a.t = 2.5
    again = _ramp_steps(a, outs, 5)
    assert np.array(again).tobytes() == np.array(first).tobytes()
    assert len({tuple(r) for r in first}) == 5   # the noise moves
    blob = a.fmu.serializeFMUState(state)
    a.fmu.freeFMUState(state)
    b = Instance3(d, "b")
    restored = b.fmu.deserializeFMUState(blob)
    b.fmu.setFMUState(restored)
    b.fmu.freeFMUState(restored)
    b.t = 2.5
    assert b.get(TIME) == [2.5]
    fresh = _ramp_steps(b, outs, 5)
    assert np.array(fresh).tobytes() == np.array(first).tobytes()
    a.free()
    b.free()


# -- bad input ---------------------------------------------------------------------------------------------

def test_a_bad_value_is_an_error_status_with_variable_value_and_range(fmu3_dirs):
    inst = Instance3(fmu3_dirs["plant"])
    inst.set(max_step=500.0)        # the host's set call cannot fail in pythonfmu3: logged, step refused
    assert inst.errors() == ["fmi3SetFloat64: max_step = 500.0 s is outside the allowed range [1e-06, 10.0] s; "
                             "value rejected, keeping 0.05"]
    with pytest.raises(FMICallException) as exc:
        inst.step()
    assert exc.value.status == fmi3Error
    assert any("fmi3DoStep(t=0.0) refused: max_step = 500.0 s" in m for m in inst.errors())
    inst.set(tau_X=float("nan"))
    assert "tau_X = nan is not finite" in inst.errors()[-1]
    inst.set(max_step=0.05, tau_X=100.0)   # valid values clear the problems
    inst.step()
    assert inst.get("u")[0] > 0.0
    inst.fmu.setInt32([9999], [1])  # an unknown reference: an error, not an exception into the host
    assert inst.errors()[-1] == "fmi3SetInt32: valueReference 9999 is not a Int32 variable"
    with pytest.raises(FMICallException):
        inst.step()
    inst.free()


def test_a_first_step_not_from_the_assumed_start_time_is_refused(fmu3_dirs):
    """pythonfmu3 0.3.4 drops fmi3EnterInitializationMode's startTime; the FMU says so instead of
    computing from the wrong start."""
    inst = Instance3(fmu3_dirs["sensors"])
    inst.t = 10.0
    with pytest.raises(FMICallException):
        inst.step()
    assert any("the first step must start at t = 0.0" in m for m in inst.errors())
    inst.free()


# the plain C host on the FMI 3.0 builds: test_all_fmus.py, for both standards

def test_an_exception_in_step_is_an_error_status_not_an_exception():
    """In-process, no build: the FMI 3 adapter turns an exception of the model into fmi3Error (sticky),
    a step the slave rejects into fmi3Discard, and a good step into fmi3OK with time advanced."""
    from auvcosim.fmus import fmi3
    from auvcosim.fmus.core import Var, Variability

    class Boom(fmi3.InterfaceSlave):
        INTERFACE = (Var("y", Causality.output, Variability.discrete, VarType.Real, 0.0, depends_on=()),
                     Var("mode", Causality.parameter, Variability.fixed, VarType.Integer, 0, min=0, max=2))

        def step(self, current_time, step_size):
            if self.mode == 1:
                return False
            if self.mode == 2:
                raise ZeroDivisionError("boom")
            self.y = current_time + step_size
            return True

    slave = Boom(instance_name="boom")
    assert slave.do_step(0.0, 0.5).status == fmi3.Status.ok and slave.time == 0.5 and slave.get_float64([1]) == [0.5]
    slave.mode = 1
    assert slave.do_step(0.5, 0.5).status == fmi3.Status.discard and slave.time == 0.5
    slave.mode = 2
    assert slave.do_step(0.5, 0.5).status == fmi3.Status.error
    assert [(m.status, m.msg) for m in slave.log_queue] == [
        (fmi3.Status.error, "fmi3DoStep(t=0.5, h=0.5) failed: ZeroDivisionError: boom")]
    slave.mode = 0
    assert slave.do_step(0.5, 0.5).status == fmi3.Status.error   # sticky
    assert slave.get_int64([1]) == [0] and "fmi3GetInt64([1]): this FMU has no variables of that type" in \
        slave.log_queue[-1].msg


def test_the_exit_fix_is_registered_for_the_library_of_each_instantiated_fmu(built_fmus3, fmu3_dirs):
    """(valgrind on the C host without it: invalid reads in finalizePythonInterpreter at exit.) The fix
    finds the library by its path, not by the soname every pythonfmu(3) library shares."""
    record = read_build_record(built_fmus3["guidance"])
    inst = Instance3(fmu3_dirs["guidance"])
    private = sys.modules[record["package"] + ".interface"]
    lib = fmu3_dirs["guidance"] / "binaries" / "x86_64-linux" / "AuvGuidance.so"
    assert str(lib.resolve()) in private._FIXED_LIBRARIES
    inst.free()


def test_the_entry_module_names_the_slave_class_on_its_second_line(built_fmus3, fmu3_dirs):
    """pythonfmu3's wrapper reads the entry module line by line at every instantiation, building its
    regular expression anew for each line, until a class statement naming Fmi3Slave: it is line 2."""
    wrapper = re.compile(r"^class (\w+)\(([^)]*\bFmi3Slave(?:Base)?\b[^)]*)\)\s*:")   # pythonfmu3 0.3.4's
    for name, folder in fmu3_dirs.items():
        module = (folder / "resources" / "slavemodule.txt").read_text().strip()
        lines = (folder / "resources" / f"{module}.py").read_text().splitlines()
        assert [bool(wrapper.search(line)) for line in lines[:2]] == [False, True], (name, lines[:3])
        assert wrapper.search(lines[1]).group(1) == read_build_record(built_fmus3[name])["model_identifier"]


_CYCLES = '''
import sys, fmpy
from fmpy.fmi3 import FMU3Slave

def rss_kb():
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS:"))

d = sys.argv[1]
md = fmpy.read_model_description(d)
marks = {}
for k in range(1, 401):
    f = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="i%d" % k)
    f.instantiate(); f.enterInitializationMode(); f.exitInitializationMode()
    f.doStep(0.0, 0.5); f.doStep(0.5, 0.5)
    s = f.getFMUState(); f.setFMUState(s); f.freeFMUState(s)
    f.terminate(); f.freeInstance()
    if k in (100, 400):
        marks[k] = rss_kb()
print(marks[100], marks[400], sum(p.rstrip("/").endswith("resources") for p in sys.path))
'''


def test_many_instantiations_in_one_process_keep_the_memory_flat_and_exit_cleanly(fmu3_dirs):
    """400 instantiate/step/state/free cycles of the plant in a fresh process. Unlike pythonfmu 0.7.0
    (which re-executes the slave module at every instantiation: ~89 KB more per cycle, see
    tests/auv/test_endurance.py), pythonfmu3 imports it once and the core drops the repeated sys.path
    entries: the memory stays flat, sys.path bounded, and the process exits 0 (the exit fix)."""
    out = subprocess.run([sys.executable, "-c", _CYCLES, str(fmu3_dirs["plant"])], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    at100, at400, fmu_folders = map(int, out.stdout.split())
    assert (at400 - at100) / 300 < 10.0, (at100, at400)      # KB per cycle
    assert fmu_folders == 1                                   # one entry, not one per instantiation
