"""Shared fixtures and helpers of the FMU tests.

* ``fmu_dirs`` (session): the five FMUs of fmus/ (built once per session by ``built_fmus`` of
  tests/conftest.py), each extracted once -- fmpy accepts an extracted directory, so nothing is unzipped
  per test;
* ``fmi_instance`` (function): a factory of :class:`Instance` -- an fmpy ``FMU2Slave`` instantiated with
  ``loggingOn`` and a logger that records every message -- freeing what the test left open;
* ``c_host`` (session): the plain C host orchestrator/cosim/chost/fmi_host.c compiled once for FMI 2.0
  (its ``cycles`` mode), with the environment an embedded pythonfmu interpreter needs (skips without gcc or
  a shared libpython); ``c_host3`` (session): the same source compiled for FMI 3.0;
* test_cross_kernel.py's three processes are started with the first FMU test (they run beside the others).
"""
from __future__ import annotations

import functools
import subprocess
from pathlib import Path

import fmpy
import pytest
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Error

from auvcosim.orchestrator.cosim.hosts import HostMissing, c_host_env, compile_c_host
from fmu_helpers import NamedAccess


@functools.lru_cache(maxsize=None)
def model_description(path: str):
    """fmpy's model description of an FMU file or extracted directory (read once per path)."""
    return fmpy.read_model_description(path)


class Instance(NamedAccess):
    """An fmpy FMU2Slave instantiated with loggingOn and a logger that records (status, message).

    ``initialize=True`` runs setupExperiment(start_time), enterInitializationMode, sets ``start`` (name ->
    value, any causality; the FMI type comes from the model description) and exitInitializationMode.
    """

    def __init__(self, unzip_dir: Path, name: str = "inst", *, initialize: bool = True, start_time: float = 0.0,
                 **start):
        md = model_description(str(unzip_dir))
        self.variables = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        self._callbacks = callbacks  # keep the ctypes callback alive
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip_dir),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
        self.freed = False
        self.t = start_time
        if initialize:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
            self.set(**start)
            self.fmu.exitInitializationMode()

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, message.decode().replace("%%", "%")))

    CALLS = {"Boolean": ("setBoolean", "getBoolean", bool), "Integer": ("setInteger", "getInteger", int)}
    REAL_CALLS = ("setReal", "getReal", float)
    ERROR = fmi2Error

    def free(self):
        if not self.freed:
            self.freed = True
            self.fmu.terminate()
            self.fmu.freeInstance()


@pytest.fixture(scope="session", autouse=True)
def _cross_kernel_settings_early(request):
    """test_cross_kernel.py's three processes (the references under other BLAS kernels and SIMD settings)
    start with the first FMU test of a session that runs it, so they compute beside the tests before it."""
    module = next((item.module for item in request.session.items
                   if item.name == "test_references_hold_under_other_blas_kernels_and_simd_dispatch"), None)
    if module is not None and module.X86_64:
        module.start_settings()
    yield
    if module is not None:
        module.stop_settings()


@pytest.fixture
def fmi_instance():
    """Factory ``fmi_instance(unzip_dir, name="inst", **start) -> Instance``; frees left-over instances."""
    made: list[Instance] = []

    def make(unzip_dir, name: str = "inst", **kwargs) -> Instance:
        inst = Instance(unzip_dir, name, **kwargs)
        made.append(inst)
        return inst

    yield make
    for inst in made:
        inst.free()


@pytest.fixture(scope="session")
def fmu_dirs(built_fmus, tmp_path_factory) -> dict[str, Path]:
    """{folder name: extracted directory} of the built FMUs."""
    root = tmp_path_factory.mktemp("fmus_extracted")
    return {name: Path(fmpy.extract(str(path), unzipdir=str(root / name))) for name, path in built_fmus.items()}


@pytest.fixture(scope="session")
def fmu3_dirs(built_fmus3, tmp_path_factory) -> dict[str, Path]:
    """{folder name: extracted directory} of the FMI 3.0 builds."""
    root = tmp_path_factory.mktemp("fmus3_extracted")
    return {name: Path(fmpy.extract(str(path), unzipdir=str(root / name))) for name, path in built_fmus3.items()}


class CHost:
    """The compiled C host: ``run(unzip_dir, vr_in, value, vr_out, steps, h)`` starts it on an FMU
    (two instantiate/step/free cycles in one process) and returns the Popen; ``values(proc)`` waits,
    checks exit status 0 and the two output lines, and returns the two printed output values."""

    def __init__(self, exe: Path, fmi: int = 2):
        self.exe = exe
        self.fmi = fmi
        self.env = c_host_env()   # libpython preloaded (pythonfmu #202), this Python's home and site-packages

    def run(self, unzip_dir: Path, vr_in: int, value: float, vr_out: int, steps: int, h: float = 0.5):
        md = model_description(str(unzip_dir))
        platform, resources = (("linux64", Path(unzip_dir, "resources").as_uri()) if self.fmi == 2 else
                               ("x86_64-linux", str(Path(unzip_dir, "resources")) + "/"))
        lib = Path(unzip_dir) / "binaries" / platform / f"{md.coSimulation.modelIdentifier}.so"
        args = [str(self.exe), "cycles", str(lib), resources, md.guid,
                str(vr_in), repr(float(value)), str(vr_out), str(steps), repr(float(h))]
        return subprocess.Popen(args, env=self.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    @staticmethod
    def values(proc, timeout: float = 120.0) -> list[float]:
        out, err = proc.communicate(timeout=timeout)
        assert proc.returncode == 0, err
        lines = out.splitlines()
        assert [line.split()[:2] for line in lines] == [["cycle", "0"], ["cycle", "1"]], out
        return [float(line.split()[2]) for line in lines]  # printed with %.17g: round-trips exactly


def _compiled_host(fmi: int, tmp_path_factory) -> CHost:
    try:
        return CHost(compile_c_host(tmp_path_factory.mktemp("chost"), fmi), fmi)
    except HostMissing as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="session")
def c_host(tmp_path_factory) -> CHost:
    return _compiled_host(2, tmp_path_factory)


@pytest.fixture(scope="session")
def c_host3(tmp_path_factory) -> CHost:
    """The FMI 3.0 host."""
    return _compiled_host(3, tmp_path_factory)
