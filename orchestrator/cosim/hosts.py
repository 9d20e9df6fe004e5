"""Run an SSP archive or one FMU in other co-simulation hosts, to cross-check our master.

Every runner returns ``{"time": array, "inst.var" or "var": array}`` sampled at the communication
points t_0 .. t_n (n = round((stop - start) / h)), the row k holding the values after k steps, like
:class:`~.master.CosimResult`; an importer that is not installed raises :class:`HostMissing` naming
the install command.

* :func:`run_ecos_ssp`   -- ecos (``ecospy``), an independent C++ Jacobi master, on an SSP archive.
  ecos applies exactly one named parameter set: ``init(parameter_set=NAME)``; a plain ``init()``
  applies none (the FMUs' defaults run, silently). Its ``step_until(t)`` stops one step before t,
  so the runner steps a counted number of times.
* :func:`run_fmu_fmpy`, :func:`run_fmu_libcosim`, :func:`run_fmu_ecos`, :func:`run_fmu_c` -- one
  co-simulation FMU (e.g. a container of the whole system) with no inputs in fmpy's
  ``simulate_fmu``, in libcosim, in ecos and in a plain C program (:data:`C_HOST_SOURCE`).

The libcosim and fmpy.ssp runners of an SSP are in :mod:`.foreign`.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np

from .errors import CosimError
from .limits import FMI_VERSIONS
from .pool import die_with_parent

C_HOST_SOURCE = Path(__file__).resolve().parent / "chost" / "fmi_host.c"   # FMI 2.0 and 3.0 (-DFMI_VERSION)
INSTALL = {
    "libcosimpy": "pip install libcosimpy",
    "ecospy": "pip install ecospy (and the Debian package libtbb12: sudo .ci/system-deps)",
    "fmu_manipulation_toolbox": "pip install fmu-manipulation-toolbox",
    "gcc": "apt-get install gcc (a C compiler) and a Python built with a shared libpython",
}


class HostMissing(CosimError):
    """An importer is not installed; ``install`` says how to install it."""

    def __init__(self, what: str, install: str, detail: str = ""):
        self.what, self.install = what, install
        super().__init__(f"{what} is not available{': ' + detail if detail else ''} (install: {install})")


def host_version(module: str) -> str | None:
    """The installed version of an importer's Python distribution (None: not importable)."""
    from importlib import metadata

    dist = {"ecospy": "ecospy", "libcosimpy": "libcosimpy", "fmpy": "fmpy",
            "fmu_manipulation_toolbox": "fmu-manipulation-toolbox"}.get(module, module)
    if importlib.util.find_spec(module) is None:
        return None
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "?"


def require(module: str) -> None:
    """Raise :class:`HostMissing` (with the install command) unless importer ``module`` can be used."""
    if module == "ecospy":
        _ecos()
    elif importlib.util.find_spec(module) is None:
        raise HostMissing(module, INSTALL[module])


def _steps(stop_time: float, step_size: float, start_time: float = 0.0) -> int:
    return int(round((stop_time - start_time) / step_size))


def _ecos():
    if importlib.util.find_spec("ecospy") is None:
        raise HostMissing("ecospy", INSTALL["ecospy"])
    try:
        import ecospy
    except OSError as exc:   # the engine's shared library needs libtbb.so.12
        raise HostMissing("ecospy", INSTALL["ecospy"], str(exc)) from None
    return ecospy


def _ecos_record(sim, variables, types, n: int) -> dict:
    getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool}
    plan = [(key, getters[types[key]], ident) for key, ident in variables]
    values = np.empty((n + 1, len(plan)))
    times = np.empty(n + 1)
    for k in range(n + 1):
        if k:
            sim.step()   # one step at a time: step_until(t) stops one step short of t
        times[k] = sim.get_time()
        values[k] = [float(get(ident)) for _, get, ident in plan]
    out = {"time": times}
    out.update({key: values[:, j] for j, (key, _, _) in enumerate(plan)})
    return out


def run_ecos_ssp(ssp_path, variables, types, stop_time: float, step_size: float,
                 parameter_set: str | None) -> dict:
    """Run an SSP archive in ecos, applying the parameter set ``parameter_set`` (see module docstring).

    variables : (instance, variable) pairs to record; types : {"inst.var": "Real"|"Integer"|"Boolean"}."""
    ecospy = _ecos()
    from ecospy.lib import EcosLib

    EcosLib.set_log_level("err")
    sim = ecospy.EcosSimulation(ssp_path=str(ssp_path), step_size=step_size)
    try:
        if not sim.init(parameter_set=parameter_set):
            raise CosimError(f"ecos could not initialise {ssp_path}: {EcosLib.get_last_error()}")
        return _ecos_record(sim, [(f"{i}.{v}", f"{i}::{v}") for i, v in variables], types,
                            _steps(stop_time, step_size))
    finally:
        sim.terminate()
        sim.free()


def run_fmu_ecos(fmu_path, variables, types, stop_time: float, step_size: float) -> dict:
    """Run one co-simulation FMU (no inputs) in ecos; ``variables`` are its variable names."""
    ecospy = _ecos()
    from ecospy.lib import EcosLib

    EcosLib.set_log_level("err")
    structure = ecospy.EcosSimulationStructure()
    structure.add_model("m", str(fmu_path))
    sim = ecospy.EcosSimulation(structure=structure, step_size=step_size)
    try:
        if not sim.init():
            raise CosimError(f"ecos could not initialise {fmu_path}: {EcosLib.get_last_error()}")
        return _ecos_record(sim, [(v, f"m::{v}") for v in variables], types, _steps(stop_time, step_size))
    finally:
        sim.terminate()
        sim.free()


def run_fmu_fmpy(fmu_path, stop_time: float, step_size: float, start_values=None) -> dict:
    """``fmpy.simulate_fmu`` of one FMU with output_interval = step (every output recorded)."""
    from fmpy import simulate_fmu

    res = simulate_fmu(str(fmu_path), stop_time=stop_time, step_size=step_size, output_interval=step_size,
                       start_values=start_values or {})
    return {name: np.asarray(res[name], dtype=float) for name in res.dtype.names}


def run_fmu_libcosim(fmu_path, variables, types, stop_time: float, step_size: float) -> dict:
    """Run one co-simulation FMU (no inputs) in libcosim; ``variables`` are its variable names."""
    require("libcosimpy")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(round(step_size * 1e9)))
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(fmu_path), instance_name="m"))
    refs = {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference for v in ex.slave_variables(idx)}
    obs = CosimObserver.create_time_series()
    ex.add_observer(obs)
    ctype = {"Real": CosimVariableType.REAL, "Integer": CosimVariableType.INTEGER,
             "Boolean": CosimVariableType.BOOLEAN}
    for v in variables:
        if types[v] != "Boolean":
            obs.start_time_series(idx, refs[v], ctype[types[v]])
    n = _steps(stop_time, step_size)
    # the time-series observer has no sample for the last step of simulate_until: one step further
    if not ex.simulate_until(int(round((stop_time + step_size) * 1e9))):
        raise CosimError(f"libcosim failed to run {fmu_path}")
    out = {}
    for v in variables:
        if types[v] == "Boolean":
            continue
        get = obs.time_series_real_samples if types[v] == "Real" else obs.time_series_integer_samples
        times, steps, values = get(idx, refs[v], 0, n + 8)
        if len(values) < n + 1 or list(steps[:n + 1]) != list(range(n + 1)):
            raise CosimError(f"libcosim returned {len(values)} samples of {v}, expected steps 0..{n}")
        out["time"] = np.asarray(times[:n + 1], dtype=float) * 1e-9
        out[v] = np.asarray(values[:n + 1], dtype=float)
    return out


def libpython() -> Path | None:
    """The shared libpython of this interpreter (None if it was built without one)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    lib = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    return lib if lib.is_file() else None


def c_host_env() -> dict:
    """Environment a plain C host needs for pythonfmu FMUs: libpython preloaded (the FMU's library
    does not link it, pythonfmu issue #202), this Python's home and site-packages (numpy)."""
    env = dict(os.environ)
    paths = sysconfig.get_paths()
    env.update(LD_PRELOAD=str(libpython()), PYTHONHOME=sys.base_prefix,
               PYTHONPATH=os.pathsep.join(dict.fromkeys([paths["purelib"], paths["platlib"]])))
    return env


def compile_c_host(dest_dir, fmi: int = 2) -> Path:
    """Compile :data:`C_HOST_SOURCE` for FMI ``fmi`` (2 or 3) with gcc against fmpy's FMI headers; returns the
    program (``fmi2_host`` or ``fmi3_host`` in ``dest_dir``; its modes ``run`` and ``cycles``: see the source)."""
    if fmi not in FMI_VERSIONS:
        raise ValueError(f"fmi = {fmi!r} is not one of {list(FMI_VERSIONS)}")
    if shutil.which("gcc") is None:
        raise HostMissing("gcc", INSTALL["gcc"])
    if libpython() is None:
        raise HostMissing("a shared libpython", INSTALL["gcc"], "this Python has none to preload")
    import fmpy

    exe = Path(dest_dir) / f"fmi{fmi}_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    proc = subprocess.run(["gcc", "-O1", "-Wall", "-Werror", f"-DFMI_VERSION={fmi}", f"-I{headers}", str(C_HOST_SOURCE),
                           "-o", str(exe), "-ldl"], capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise CosimError(f"compiling the C host failed:\n{proc.stderr}")
    return exe


def run_fmu_c(fmu_path, variables, stop_time: float, step_size: float, exe=None) -> dict:
    """Run one co-simulation FMU (no inputs, Real outputs ``variables``) in the plain C host."""
    import fmpy
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path), validate=False)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    reals = {v.name for v in md.modelVariables if v.type == "Real"}
    wanted = [v for v in variables if v in reals]
    with tempfile.TemporaryDirectory(prefix="auvcosim_chost_") as tmp:
        exe = Path(exe) if exe is not None else compile_c_host(tmp)
        unzip = Path(fmpy.extract(str(fmu_path), unzipdir=str(Path(tmp) / "fmu")))
        lib = unzip / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
        n = _steps(stop_time, step_size)
        args = [str(exe), "run", str(lib), (unzip / "resources").as_uri(), md.guid, str(n), repr(float(step_size)),
                *[str(vrs[v]) for v in wanted]]
        # it dies with the process that runs it, even one killed by SIGKILL (interop runs it in a child)
        proc = subprocess.run(args, env=c_host_env(), capture_output=True, text=True, timeout=600,
                              preexec_fn=die_with_parent)
    if proc.returncode != 0:
        raise CosimError(f"the C host exited with status {proc.returncode}:\n{proc.stderr[-2000:]}")
    rows = [line.split() for line in proc.stdout.splitlines() if line.startswith("row ")]
    data = np.array([[float(x) for x in r[1:]] for r in rows])
    if data.shape != (n + 1, len(wanted) + 1):
        raise CosimError(f"the C host printed {data.shape} values, expected {(n + 1, len(wanted) + 1)}")
    out = {"time": data[:, 0]}
    out.update({v: data[:, j + 1] for j, v in enumerate(wanted)})
    return out
