"""Shared fixtures: the five FMUs are built once per test session."""
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    """{name: path} of the five AUV FMUs, freshly built for this session."""
    from auvcosim.orchestrator.auv.auv_system import ensure_fmus

    return ensure_fmus(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="session")
def built_fmus3(tmp_path_factory):
    """{name: path} of the FMI 3.0 builds of every FMU folder, freshly built for this session, in the
    ``fmi3/`` sub-folder of an FMU folder (``run_scenario(..., fmu_dir=path.parent.parent, fmi=3)``)."""
    from auvcosim.fmus.build import build_all

    return {p.stem: p for p in build_all(tmp_path_factory.mktemp("fmus3") / "fmi3", fmi=3)}


@pytest.fixture(scope="session")
def fmu_dir(built_fmus) -> Path:
    """The folder of ``built_fmus`` (what ``AUVCOSIM_FMU_DIR`` or ``--fmu-dir`` name for a command)."""
    return Path(built_fmus["plant"]).parent
