"""The build record's facts that hosts read without loading the builder (pythonfmu's builder is heavy and
must not be imported into processes that only run FMUs).

A built FMU's GUID is ``uuid5(GUID_NAMESPACE, "<fmu>:<source hash>")``; ``BUILD_RECORD`` is the file in the
archive that names the source hash, the slave module and its private package (see :mod:`.build`).
"""
import re
import uuid

BUILD_RECORD = "resources/auvcosim_build.json"
GUID_NAMESPACE = uuid.UUID("6f1c2a52-7b0e-5d3c-9a41-2d5e8c7b9f10")


def slave_module_name(fmu: str, digest: str) -> str:
    """The slave module of FMU ``fmu`` built from sources of hash ``digest``: ``fmu_<name>_<hash12>``, the
    name lower-cased with every character that is not a word character replaced by ``_`` (a folder named
    ``ünï %#`` gives ``fmu_ünï____<hash12>``)."""
    safe = re.sub(r"\W", "_", fmu.lower())
    return f"fmu_{safe}_{digest[:12]}"
