"""Shared fixtures: the FMUs are built once per test session.

``built_fmus`` / ``built_fmus3`` build every FMU folder in this process (FMI 2.0 / 3.0).
``rebuilt_in_another_process(fmi)`` is the same build made in another Python process (the test that the
bytes do not depend on the process compares the two). That other build is started when this process's own
build of the same standard starts, if a test of the session uses it, so the two run side by side on two
cores.
"""
import subprocess
import sys
from pathlib import Path

import pytest

_REBUILD = ("import sys; from auvcosim.fmus.build import build_all; "
            "build_all(sys.argv[1], force=True, fmi=int(sys.argv[2]))")


class OtherProcessBuild:
    """``build_all(out, force=True, fmi=fmi)`` in another Python process, started at once; :meth:`paths`
    waits for it and returns the FMUs it built (sorted)."""

    def __init__(self, out: Path, fmi: int):
        self.out = out
        self.log = out.parent / f"{out.name}.log"
        with open(self.log, "wb") as log:     # a file, not a pipe: nobody reads it while the build runs
            self.proc = subprocess.Popen([sys.executable, "-c", _REBUILD, str(out), str(fmi)], stdout=log,
                                         stderr=subprocess.STDOUT)

    def paths(self) -> list:
        self.proc.wait(timeout=300)
        assert self.proc.returncode == 0, self.log.read_text()[-2000:]
        return sorted(self.out.glob("*.fmu"))

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture(scope="session")
def _other_process_builds(request, tmp_path_factory):
    """``start(fmi, needed)`` -> the :class:`OtherProcessBuild` of FMI ``fmi``, started on the first call;
    with ``needed`` False only if a test of this session uses ``rebuilt_in_another_process``."""
    builds = {}

    def start(fmi: int, needed: bool = True):
        if fmi not in builds and (needed or any("rebuilt_in_another_process" in getattr(item, "fixturenames", ())
                                                for item in request.session.items)):
            out = tmp_path_factory.mktemp(f"rebuilt_fmi{fmi}")
            builds[fmi] = OtherProcessBuild(out, fmi)
        return builds.get(fmi)

    yield start
    for build in builds.values():
        build.stop()


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory, _other_process_builds):
    """{name: path} of the five AUV FMUs, freshly built for this session."""
    from auvcosim.orchestrator.auv.auv_system import ensure_fmus

    _other_process_builds(2, needed=False)
    return ensure_fmus(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="session")
def built_fmus3(tmp_path_factory, _other_process_builds):
    """{name: path} of the FMI 3.0 builds of every FMU folder, freshly built for this session, in the
    ``fmi3/`` sub-folder of an FMU folder (``run_scenario(..., fmu_dir=path.parent.parent, fmi=3)``)."""
    from auvcosim.fmus.build import build_all

    _other_process_builds(3, needed=False)
    return {p.stem: p for p in build_all(tmp_path_factory.mktemp("fmus3") / "fmi3", fmi=3)}


@pytest.fixture(scope="session")
def rebuilt_in_another_process(_other_process_builds):
    """``rebuilt(fmi)`` -> the FMI ``fmi`` FMUs of every FMU folder built (``force``) in another Python
    process (sorted paths)."""
    return lambda fmi: _other_process_builds(fmi).paths()


@pytest.fixture(scope="session")
def fmu_dir(built_fmus) -> Path:
    """The folder of ``built_fmus`` (what ``AUVCOSIM_FMU_DIR`` or ``--fmu-dir`` name for a command)."""
    return Path(built_fmus["plant"]).parent
