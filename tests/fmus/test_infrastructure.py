"""Tests of the FMU infrastructure (fmus/interface.py, build.py, normalize.py) on the demo FMU.

Shared helpers (the fmpy ``Instance`` factory ``fmi_instance``, the compiled C host ``c_host``) live in
tests/fmus/conftest.py.

The demo FMU (tests/fmus/demo_fmu) is a first-order lag x1' = (K g u - x1)/T with g = demo_helpers.GAIN = 2
and an integrator x2' = u, discretised exactly for a held input, so for u = U from x = 0:
    y(t_k) = K g U (1 - exp(-t_k / T)),   x2(t_k) = U t_k.
"""
from __future__ import annotations

import math
import shutil
import sys
import types
import uuid
import warnings
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard, fmi2Error
from fmpy.validation import validate_fmu

from auvcosim.fmus import build, interface
from auvcosim.fmus.build import BuildError, build_all, build_fmu, is_stale, read_build_record, rewrite_imports
from auvcosim.fmus.interface import (Causality, InterfaceError, Var, Variability, VarType, check_value,
                                     interface_table, output_dependencies)

DEMO = Path(__file__).parent / "demo_fmu"
GAIN = 2.0
VR = {"T": 0, "K": 1, "n_sub": 2, "enabled": 3, "u": 4, "y": 5, "e": 6, "steps": 7, "x[1]": 8, "x[2]": 9}


def lag(t, U, K=1.0, T=2.0):
    return K * GAIN * U * (1.0 - math.exp(-t / T))


@pytest.fixture(scope="module")
def demo_fmu(tmp_path_factory) -> Path:
    return build_fmu(DEMO, tmp_path_factory.mktemp("build1"))


@pytest.fixture(scope="module")
def demo_dir(demo_fmu, tmp_path_factory) -> Path:
    return Path(fmpy.extract(str(demo_fmu), unzipdir=str(tmp_path_factory.mktemp("demo_extracted"))))


def demo_outputs(inst):
    """(y, e, steps, x[1], x[2]) of a demo FMU instance (tests/fmus/conftest.py ``Instance``)."""
    y, e, x1, x2 = inst.fmu.getReal([VR["y"], VR["e"], VR["x[1]"], VR["x[2]"]])
    return y, e, inst.fmu.getInteger([VR["steps"]])[0], x1, x2


# -- the declaration --------------------------------------------------------------------------------

def test_var_rejects_illegal_declarations_listing_every_problem():
    with pytest.raises(InterfaceError) as err:
        Var("n", Causality.parameter, Variability.continuous, VarType.Integer, 5, unit="s", min=6, max=9)
    text = str(err.value)
    assert len(err.value.problems) == 3, text  # parameter+continuous, Integer continuous, unit on Integer
    assert "continuous" in text and "unit" in text
    with pytest.raises(InterfaceError, match=r"T = 500.0 s is outside the allowed range \[0.1, 100.0\] s"):
        Var("T", Causality.parameter, Variability.fixed, VarType.Real, 500.0, unit="s", min=0.1, max=100.0)
    with pytest.raises(InterfaceError, match="depends_on names 'v', which is not an input"):
        interface.check_interface((
            Var("u", Causality.input, Variability.continuous, VarType.Real, 0.0),
            Var("y", Causality.output, Variability.continuous, VarType.Real, 0.0, depends_on=("v",))))
    with pytest.raises(InterfaceError, match=r"elements \[1\]..\[2\]"):
        interface.check_interface((Var("x[1]", Causality.local, Variability.discrete, VarType.Real, 0.0),
                                   Var("x[3]", Causality.local, Variability.discrete, VarType.Real, 0.0)))


def test_check_value_names_variable_value_and_range():
    T = Var("T", Causality.parameter, Variability.fixed, VarType.Real, 2.0, unit="s", min=0.1, max=100.0)
    n = Var("n", Causality.parameter, Variability.fixed, VarType.Integer, 1, min=1, max=100)
    assert check_value(T, 2.0) is None and check_value(n, 100) is None
    assert check_value(T, 0.05) == "T = 0.05 s is outside the allowed range [0.1, 100.0] s"
    assert check_value(T, float("nan")) == "T = nan is not finite (allowed range [0.1, 100.0] s)"
    assert check_value(T, float("inf")) == "T = inf is not finite (allowed range [0.1, 100.0] s)"
    assert check_value(n, 0) == "n = 0 is outside the allowed range [1, 100]"
    assert "not an integer" in check_value(n, 1.5)


def test_interface_table_and_dependencies_come_from_the_declaration():
    from importlib.util import module_from_spec, spec_from_file_location

    sys.path.insert(0, str(DEMO))
    try:
        spec = spec_from_file_location("demo_slave_source", DEMO / "slave.py")
        mod = module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(DEMO))
        sys.modules.pop("demo_helpers", None)
    table = interface_table(mod.INTERFACE).splitlines()
    assert len(table) == 2 + len(mod.INTERFACE)
    assert table[2].startswith("| 0 | `T` | parameter | fixed | Real | 2.0 | s | [0.1, 100.0] |")
    assert "| 6 | `e` | output | continuous | Real |  | m |  | u |" in table[8]
    assert output_dependencies(mod.INTERFACE) == {"y": (), "e": ("u",), "steps": ()}


# -- the build --------------------------------------------------------------------------------------

def test_validate_fmu_finds_no_problem(demo_fmu):
    assert validate_fmu(str(demo_fmu)) == []


def test_model_description_follows_the_declaration(demo_fmu):
    md = fmpy.read_model_description(str(demo_fmu))
    v = {x.name: x for x in md.modelVariables}
    assert [x.name for x in md.modelVariables] == list(VR)
    assert [x.valueReference for x in md.modelVariables] == list(VR.values())
    assert (v["n_sub"].variability, v["enabled"].variability, v["steps"].variability) == \
        ("fixed", "tunable", "discrete")
    assert (v["T"].unit, v["T"].min, v["T"].max, v["u"].unit) == ("s", "0.1", "100.0", "m")
    assert sorted(u.name for u in md.unitDefinitions) == ["m", "m.s", "s"]
    deps = {o.variable.name: sorted(d.name for d in o.dependencies) for o in md.outputs}
    assert deps == {"y": [], "e": ["u"], "steps": []}
    init = {o.variable.name: sorted(d.name for d in o.dependencies) for o in md.initialUnknowns}
    assert init["e"] == sorted(["K", "T", "enabled", "n_sub", "u", "x[1]", "x[2]"])
    assert init["y"] == sorted(["K", "T", "enabled", "n_sub", "x[1]", "x[2]"])
    assert (md.defaultExperiment.startTime, md.defaultExperiment.stepSize) == ("0.0", "0.5")
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    record = read_build_record(demo_fmu)
    assert md.guid == record["guid"] == str(uuid.uuid5(build.GUID_NAMESPACE,
                                                       f"demo_fmu:{build.source_hash(DEMO)}"))
    assert md.generationDateAndTime == "1980-01-01T00:00:00Z"


def test_rebuild_is_byte_identical_and_staleness_follows_sources(demo_fmu, tmp_path):
    again = build_fmu(DEMO, tmp_path / "build2")
    assert again.read_bytes() == demo_fmu.read_bytes()
    with zipfile.ZipFile(again) as zf:
        names = zf.namelist()
        assert names == sorted(names)
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        assert not any("__pycache__" in n or n.startswith("resources/pythonfmu/") for n in names)
    assert not is_stale(DEMO, again)
    assert is_stale(DEMO, tmp_path / "missing.fmu")
    copy = shutil.copytree(DEMO, tmp_path / "src" / "demo_fmu")
    assert not is_stale(copy, again)  # content, not location, decides
    (copy / "demo_helpers.py").write_text("GAIN = 2.5\n")
    assert is_stale(copy, again)


def test_build_all_discovers_folders_and_rebuilds_only_stale_ones(tmp_path):
    root = tmp_path / "fmus"
    shutil.copytree(DEMO, root / "lag")
    (root / "not_an_fmu").mkdir()
    out = tmp_path / "out"
    first = build_all(out, root=root)
    assert first == [out / "lag.fmu"] and validate_fmu(str(first[0])) == []
    stamp = first[0].stat().st_mtime_ns
    assert build_all(out, root=root) == first and first[0].stat().st_mtime_ns == stamp
    (root / "lag" / "demo_helpers.py").write_text("GAIN = 4.0\n")
    build_all(out, root=root)
    assert read_build_record(first[0])["source_hash"] == build.source_hash(root / "lag")


def test_rewrite_imports_maps_embedded_names_and_refuses_host_imports():
    mapping = {"auvcosim.models": "P.models", "helpers": "P.helpers"}
    src = ("import numpy as np\nfrom auvcosim.models.plant import (vehicle_rhs,\n    nu_dot)\n"
           "import helpers\nimport auvcosim.models.kinematics as kin\n")
    out = rewrite_imports(src, mapping)
    assert out == ("import numpy as np\nfrom P.models.plant import (vehicle_rhs,\n    nu_dot)\n"
                   "import P.helpers as helpers\nimport P.models.kinematics as kin\n")
    with pytest.raises(BuildError, match="binds 'auvcosim'"):
        rewrite_imports("import auvcosim.models.plant\n", mapping)
    with pytest.raises(BuildError, match="auvcosim.orchestrator, which is not embedded"):
        rewrite_imports("from auvcosim.orchestrator import cli\n", mapping)


def test_build_refuses_a_slave_that_imports_unembedded_project_code(tmp_path):
    folder = shutil.copytree(DEMO, tmp_path / "bad")
    (folder / "fmu.toml").write_text("")  # demo_helpers no longer embedded; also import the orchestrator
    text = (folder / "slave.py").read_text()
    (folder / "slave.py").write_text(text.replace("import numpy as np", "import numpy as np\n"
                                                  "from auvcosim.orchestrator import cli"))
    with pytest.raises(BuildError, match="auvcosim.orchestrator, which is not embedded"):
        build_fmu(folder, tmp_path / "out")


# -- running it -------------------------------------------------------------------------------------

def test_fmpy_simulation_matches_the_analytic_answer(demo_fmu):
    U, K, T = 1.5, 0.8, 2.0
    res = fmpy.simulate_fmu(str(demo_fmu), start_values={"u": U, "K": K, "T": T, "n_sub": 3},
                            stop_time=5.0, output=["y", "e", "steps", "x[2]"])
    assert len(res) == 11
    expected = np.array([lag(t, U, K, T) for t in res["time"]])
    np.testing.assert_allclose(res["y"], expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(res["e"], U - expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(res["x[2]"], U * res["time"], rtol=1e-15)
    assert list(res["steps"]) == list(range(11))
    frozen = fmpy.simulate_fmu(str(demo_fmu), start_values={"u": U, "enabled": False}, stop_time=2.0)
    assert list(frozen["y"]) == [0.0] * 5


@pytest.mark.parametrize("name, value, message", [
    ("T", 500.0, "T = 500.0 s is outside the allowed range [0.1, 100.0] s"),
    ("T", float("nan"), "T = nan is not finite (allowed range [0.1, 100.0] s)"),
    ("n_sub", 0, "n_sub = 0 is outside the allowed range [1, 100]"),
    ("u", float("inf"), "u = inf is not finite (allowed range [-inf, inf] m)"),
])
def test_bad_value_is_rejected_with_an_error_naming_it_and_the_instance_survives(demo_dir, fmi_instance, name, value,
                                                                                  message):
    inst = fmi_instance(demo_dir, u=1.0)
    inst.set(**{name: value})
    errors = [m for s, m in inst.messages if s == fmi2Error]
    assert len(errors) == 1 and message in errors[0], inst.messages
    with pytest.raises(FMICallException) as exc:
        inst.step()
    assert exc.value.status == fmi2Discard
    assert any(s == fmi2Error and "refused" in m and message in m for s, m in inst.messages)
    inst.set(**{name: {"T": 2.0, "n_sub": 1, "u": 1.0}[name]})  # a valid value clears the problem
    inst.step()
    assert demo_outputs(inst)[0] == pytest.approx(lag(0.5, 1.0), rel=1e-14)
    inst.free()


@pytest.mark.parametrize("warnings_as", ["ignore", "error"])
def test_overflow_in_a_step_gives_discard_not_fatal(demo_dir, warnings_as, fmi_instance):
    """The FMU runs in the host's interpreter, so the host's warning filters apply inside it: with
    'ignore' the step overflows to inf (caught by the output check), with 'error' numpy's overflow
    RuntimeWarning is an exception inside step (caught by the guard). Both end in fmi2Discard."""
    inst = fmi_instance(demo_dir, u=1.0)
    inst.step()
    inst.fmu.setReal([VR["x[1]"]], [1e308])  # x[1] may be set by the host (local, initial exact)
    inst.set(K=10.0, u=1e308)
    with warnings.catch_warnings():
        warnings.simplefilter(warnings_as, RuntimeWarning)
        with pytest.raises(FMICallException) as exc:
            inst.step()
    assert exc.value.status == fmi2Discard
    expected = "produced non-finite y, e" if warnings_as == "ignore" else "RuntimeWarning: overflow"
    assert any(s == fmi2Error and expected in m for s, m in inst.messages), inst.messages
    with pytest.raises(FMICallException) as exc:  # sticky: the instance stays usable but refuses to go on
        inst.step()
    assert exc.value.status == fmi2Discard
    # the overflowing step was applied (its outputs are what is non-finite); the raising one was not
    assert demo_outputs(inst)[2] == (2 if warnings_as == "ignore" else 1)
    inst.free()


def test_an_exception_in_step_is_reported_and_returns_false():
    class Boom(interface.InterfaceSlave):
        INTERFACE = (Var("y", Causality.output, Variability.discrete, VarType.Real, 0.0, depends_on=()),)

        def step(self, current_time, step_size):
            raise ZeroDivisionError("boom")

    slave = Boom(instance_name="boom")
    assert slave.do_step(0.0, 0.5) is False
    assert [(m.status, m.msg) for m in slave.log_queue] == [
        (interface.Status.error, "fmi2DoStep(t=0.0, h=0.5) failed: ZeroDivisionError: boom")]
    assert slave.do_step(0.5, 0.5) is False  # the failure is sticky


def test_fmu_code_runs_under_its_private_names_with_the_exit_fix_installed(demo_fmu, demo_dir, fmi_instance):
    record = read_build_record(demo_fmu)
    inst = fmi_instance(demo_dir, u=1.0)
    slave_mod = sys.modules[record["slave_module"]]
    private = sys.modules[record["package"] + ".interface"]
    # the first extraction of this FMU in the process (any earlier test's) provides the modules
    assert Path(slave_mod.__file__).parent.name == "resources"
    assert private is not interface
    assert Path(private.__file__).parts[-3:] == ("resources", record["package"], "interface.py")
    pfmu = Path(sys.modules[record["package"] + ".pythonfmu.fmi2slave"].__file__)
    assert pfmu.parts[-4:] == ("resources", record["package"], "pythonfmu", "fmi2slave.py")
    assert private.PYTHONFMU_EXIT_FIX is True  # loaded inside an FMU: the exit fix is registered
    assert interface.PYTHONFMU_EXIT_FIX is False  # the host copy found no pythonfmu wrapper at import
    inst.free()


def test_repeated_instantiation_reuses_the_slave_class_and_keeps_the_entry_module(demo_fmu, demo_dir, fmi_instance):
    """pythonfmu 0.7.0 runs the FMU's entry module again at every fmi2Instantiate, keeps the class of that run
    alive and releases one reference to the module's namespace each time: the entry module only imports the
    slave class, so no class is rebuilt (or leaked) and the namespace keeps its references (without the ones
    it holds it would be freed after the first instantiation -- the host crashes)."""
    import gc

    record = read_build_record(demo_fmu)
    fmi_instance(demo_dir, "first").free()
    entry = sys.modules[record["slave_module"]]
    (cls,) = [v for v in vars(entry).values() if isinstance(v, type)]
    assert cls.__module__ == record["package"] + ".slave"
    namespace = vars(entry)
    gc.collect()
    refs = sys.getrefcount(namespace)
    for i in range(25):
        fmi_instance(demo_dir, f"again{i}", u=float(i)).free()
    gc.collect()
    after = sys.getrefcount(namespace)
    assert after == refs
    assert [o for o in gc.get_objects() if isinstance(o, type) and o.__name__ == cls.__name__] == [cls]


def test_two_instances_in_one_process_do_not_interfere(demo_dir, fmi_instance):
    a = fmi_instance(demo_dir, "a", u=1.0, K=1.0)
    b = fmi_instance(demo_dir, "b", u=-3.0, K=0.5, T=4.0)
    for k in range(1, 5):
        a.step()
        b.step()
        assert demo_outputs(a)[0] == pytest.approx(lag(0.5 * k, 1.0), rel=1e-14)
        assert demo_outputs(b)[0] == pytest.approx(lag(0.5 * k, -3.0, 0.5, 4.0), rel=1e-14)
        assert demo_outputs(a)[2] == demo_outputs(b)[2] == k
    a.free()
    b.free()


def test_fmus_embedding_modules_of_the_same_name_do_not_collide(demo_fmu, demo_dir, tmp_path, fmi_instance):
    other_src = shutil.copytree(DEMO, tmp_path / "src" / "demo_fmu")  # same folder, slave and module names
    (other_src / "demo_helpers.py").write_text("GAIN = 3.0\n")
    other_fmu = build_fmu(other_src, tmp_path / "out")
    other = Path(fmpy.extract(str(other_fmu), unzipdir=str(tmp_path / "x")))
    rec_a, rec_b = read_build_record(demo_fmu), read_build_record(other_fmu)
    assert rec_a["slave_module"] != rec_b["slave_module"] and rec_a["package"] != rec_b["package"]
    # a host that already imported its own 'demo_helpers' must not leak it into either FMU
    sys.modules["demo_helpers"] = types.SimpleNamespace(GAIN=-1.0)
    try:
        a, b = fmi_instance(demo_dir, "a", u=1.0), fmi_instance(other, "b", u=1.0)
        a.step()
        b.step()
        assert demo_outputs(a)[0] == pytest.approx(2.0 * (1 - math.exp(-0.25)), rel=1e-14)
        assert demo_outputs(b)[0] == pytest.approx(3.0 * (1 - math.exp(-0.25)), rel=1e-14)
        a.free()
        b.free()
    finally:
        del sys.modules["demo_helpers"]


def _steps(inst, n: int) -> list:
    """The demo outputs after each of ``n`` steps."""
    out = []
    for _ in range(n):
        inst.step()
        out.append(demo_outputs(inst))
    return out


def test_fmu_state_round_trip_reproduces_outputs(demo_dir, fmi_instance):
    inst = fmi_instance(demo_dir, u=1.0, K=0.7)
    for _ in range(3):
        inst.step()
    state = inst.fmu.getFMUstate()
    t_saved = inst.t
    first = _steps(inst, 3)
    inst.fmu.setFMUstate(state)
    inst.t = t_saved
    again = _steps(inst, 3)
    assert again == first  # bit for bit, including the Integer step counter and the state vector
    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    fresh = fmi_instance(demo_dir, "fresh")  # default parameters and u = 0: everything comes from the blob
    restored = fresh.fmu.deSerializeFMUstate(blob)
    fresh.fmu.setFMUstate(restored)
    fresh.fmu.freeFMUstate(restored)
    fresh.t = t_saved
    replay = _steps(fresh, 3)
    assert replay == first
    inst.free()
    fresh.free()


def test_libcosimpy_steps_to_the_same_outputs_as_fmpy(demo_fmu):
    cosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = cosim.CosimExecution.from_step_size(step_size=int(0.5e9))  # ns
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(demo_fmu), instance_name="lag"))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    ex.real_initial_value(slave_index=idx, variable_reference=VR["u"], value=1.5)
    ex.real_initial_value(slave_index=idx, variable_reference=VR["K"], value=0.8)
    assert ex.step(step_count=6)
    y, e = obs.last_real_values(slave_index=idx, variable_references=[VR["y"], VR["e"]])
    steps = obs.last_integer_values(slave_index=idx, variable_references=[VR["steps"]])[0]
    ref = fmpy.simulate_fmu(str(demo_fmu), start_values={"u": 1.5, "K": 0.8}, stop_time=3.0)
    assert (y, e, steps) == (ref["y"][-1], ref["e"][-1], 6)


def test_c_host_runs_the_fmu_twice_and_exits_cleanly(demo_fmu, demo_dir, c_host):
    run = c_host.run(demo_dir, VR["u"], 1.5, VR["y"], 6, 0.5)
    ref = fmpy.simulate_fmu(str(demo_fmu), start_values={"u": 1.5}, stop_time=3.0)["y"][-1]
    assert c_host.values(run) == [ref, ref]


class _Block(interface.InterfaceSlave):
    """A slave for the accessor tests: a bounded input, an array state, a computed output, an Integer."""

    INTERFACE = (
        Var("u", Causality.input, Variability.continuous, VarType.Real, 0.0, min=-1.0, max=1.0),
        Var("w", Causality.input, Variability.continuous, VarType.Real, 0.0),
        Var("y", Causality.output, Variability.continuous, VarType.Real, 0.0, depends_on=()),
        Var("n", Causality.output, Variability.discrete, VarType.Integer, 0, depends_on=()),
        Var("x[1]", Causality.local, Variability.continuous, VarType.Real, 0.0, initial=interface.Initial.exact),
        Var("x[2]", Causality.local, Variability.continuous, VarType.Real, 0.0, initial=interface.Initial.exact),
    )
    y = property(lambda self: float(self.x[0]) + float(self.x[1]))

    def step(self, current_time, step_size):
        self.x = np.array([self.u, self.w])
        self.n += 1
        return True


def _vr(slave, name):
    return next(vr for vr, v in slave.vars.items() if v.name == name)


def test_generated_setter_stores_valid_values_and_leaves_every_bad_one_to_the_checked_path():
    s = _Block(instance_name="b")
    u, w = _vr(s, "u"), _vr(s, "w")
    s.set_real([u, w], [0.5, -3.0])
    assert (s.u, s.w) == (0.5, -3.0) and not s._problems
    for bad in (1.5, math.nan, math.inf, -math.inf):
        kept = s.u
        s.set_real([w, u], [7.0, bad])
        # the valid value is stored, the bad one rejected with the checked path's message, old value kept
        assert s.w == 7.0 and s.u == kept
        assert "u" in s._problems and "allowed range [-1.0, 1.0]" in s._problems["u"], s._problems
        assert s.do_step(0.0, 0.5) is False
        s.set_real([u], [0.25])                      # a valid value clears the problem
        assert not s._problems and s.u == 0.25
    s.set_real([w], [math.inf])                      # unbounded: still finite only
    assert "w" in s._problems and s.w == 7.0
    s.set_real([w], [1.0])
    s.set_real([u, w], [1, 2])                       # ints: coerced by the checked path, as before
    assert (s.u, s.w) == (1.0, 2.0) and type(s.u) is float and not s._problems
    s.set_real([u, w], [0.1])                        # length mismatch: no exception escapes
    assert s.u == 0.1


def test_generated_getters_match_the_declared_bindings_and_wrong_references_are_reported():
    s = _Block(instance_name="b")
    s.set_real([_vr(s, "u"), _vr(s, "w")], [0.5, 0.25])
    assert s.do_step(0.0, 0.5) is True
    y, x1, x2, n, u = (_vr(s, k) for k in ("y", "x[1]", "x[2]", "n", "u"))
    assert s.get_real([y, x2, x1, u]) == [0.75, 0.25, 0.5, 0.5]
    assert all(type(v) is float for v in s.get_real([y, x2, x1, u]))
    assert s.get_integer([n]) == [1] and type(s.get_integer([n])[0]) is int
    assert math.isnan(s.get_real([y, n])[1])        # an Integer asked for as Real: reported, NaN
    assert any("fmi2GetReal" in m.msg for m in s.log_queue)
    assert s.get_integer([y]) == [0]                 # a Real asked for as Integer: reported, blank


def test_instances_share_their_class_plan_but_no_values_and_register_pythonfmu_variables_on_first_use():
    a, b = _Block(instance_name="a"), _Block(instance_name="b")
    assert a._plan is b._plan and a.x is not b.x
    a.set_real([0], [0.5])
    a.x[0] = 3.0                                       # in place: b's array is its own
    assert (b.u, float(b.x[0])) == (0.0, 0.0)
    # the package's registry, filled on first use: the layout's references and names, bound per instance
    assert [(vr, v.name) for vr, v in a.vars.items()] == [(fv.vr, fv.name) for fv in a._plan.layout]
    assert a.vars[0].getter() == 0.5 and b.vars[0].getter() == 0.0 and a.vars[5].getter() == 0.0
    a.vars[0].setter(2.0)                              # a package-level set is still checked
    assert a.u == 0.5 and "u" in a._problems and not b._problems


def test_array_elements_set_in_one_call_replace_the_array_once_and_keep_each_bad_one_out():
    s = _Block(instance_name="b")
    x1, x2 = _vr(s, "x[1]"), _vr(s, "x[2]")
    handed_out = s.x
    s.set_real([x2, x1, x2], [2.0, 1.0, math.nan])     # the last x[2] is bad: the earlier 2.0 stands
    assert s.x.tolist() == [1.0, 2.0] and handed_out.tolist() == [0.0, 0.0] and s.x is not handed_out
    assert "x[2]" in s._problems and "not finite" in s._problems["x[2]"]
    s.set_real([x2], [3.0])
    assert s.x.tolist() == [1.0, 3.0] and not s._problems


def test_finiteness_screen_does_not_discard_huge_finite_outputs_and_catches_non_finite():
    s = _Block(instance_name="b")
    s.set_real([_vr(s, "w")], [1.7e308])
    s.set_real([_vr(s, "u")], [1.0])
    assert s.do_step(0.0, 0.5) is True               # x sums to 1.7e308 + 1 + y: finite values only
    s.set_real([_vr(s, "u")], [-1.0])
    s.w = 1.7e308
    s.x = np.array([1.7e308, 1.7e308])               # the sum overflows; the exact scan finds y = inf
    assert s._outputs_finite() is False
    s.step = lambda t, h: True
    assert s.do_step(0.5, 0.5) is False
    assert "non-finite y" in s._problems["<diverged>"]


def test_odd_outputs_and_large_interfaces_never_raise_out_of_the_slave():
    class Odd(interface.InterfaceSlave):
        INTERFACE = tuple(Var(f"y{i}", Causality.output, Variability.continuous, VarType.Real, 0.0, depends_on=())
                          for i in range(3500))          # a long generated screen must still compile

        def step(self, current_time, step_size):
            self.y7 = self._next
            return True

    s = Odd(instance_name="odd")
    for value in (None, "x", 1j, 10 ** 400, np.zeros(3)):
        s._problems.clear()
        s._next = value
        assert s.do_step(0.0, 0.5) is False                # reported, not raised
        assert "non-finite y7" in s._problems["<diverged>"]
    s._problems.clear()
    s._next = 1.0
    assert s.do_step(0.5, 0.5) is True


def test_names_follow_the_fmi_structured_convention_in_ascii():
    with pytest.raises(InterfaceError):
        Var("u\ufb01", Causality.input, Variability.continuous, VarType.Real, 0.0)   # 'ufi' ligature


def test_an_integer_bound_that_is_not_a_float_is_checked_exactly():
    class Big(interface.InterfaceSlave):
        INTERFACE = (Var("u", Causality.input, Variability.continuous, VarType.Real, 0.0, min=0, max=2 ** 53 - 1),)

        def step(self, current_time, step_size):
            return True

    s = Big(instance_name="big")
    s.set_real([0], [float(2 ** 53)])          # float(max) rounds up to 2**53: the value must still be refused
    assert s.u == 0.0 and "u" in s._problems
    s.set_real([0], [float(2 ** 52)])
    assert s.u == float(2 ** 52) and not s._problems


_MODELS_LOADED = """
import json, sys
from auvcosim.orchestrator.auv.auv_system import run_cosim
from auvcosim.orchestrator.auv.mission import MissionConfig
fmus = json.loads(sys.argv[1])
run_cosim(MissionConfig(duration=1.0), fmus)
loaded = {}
for name in sys.modules:
    head, _, rest = name.partition("_lib.models.")
    if rest and head.startswith("fmu_"):
        loaded.setdefault(head.split("_")[1], []).append(rest)
print(json.dumps(loaded))
"""


def test_each_fmu_loads_only_the_models_its_block_runs(built_fmus):
    """The shared slave pieces (fmus/blocks) are split by kind of block: a fresh process running the five
    3-DOF FMUs loads, in each FMU's private package, only the models that FMU uses."""
    import json
    import subprocess

    paths = {k: str(v) for k, v in built_fmus.items()}
    proc = subprocess.run([sys.executable, "-c", _MODELS_LOADED, json.dumps(paths)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    loaded = {k: set(v) for k, v in json.loads(proc.stdout.strip().splitlines()[-1]).items()}
    assert set(loaded) == {"plant", "sensors", "observer", "guidance", "controller"}
    not_used = {"plant": {"observers", "controllers", "sensors", "guidance"},
                "sensors": {"observers", "controllers", "guidance"},
                "observer": {"controllers", "guidance"},
                "guidance": {"observers", "controllers", "sensors", "sensors6"},
                "controller": {"observers", "sensors", "sensors6", "guidance"}}
    for fmu, models in not_used.items():
        assert not loaded[fmu] & models, (fmu, sorted(loaded[fmu]))
    assert "observers" in loaded["observer"] and "controllers" in loaded["controller"]
    assert "guidance" in loaded["guidance"] and "sensors" in loaded["sensors"]
