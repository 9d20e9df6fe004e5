"""The build record's facts that hosts read without loading the builder (pythonfmu's builder is heavy and
must not be imported into processes that only run FMUs).

A built FMU's GUID is ``uuid5(GUID_NAMESPACE, "<fmu>:<source hash>")``; ``BUILD_RECORD`` is the file in the
archive that names the source hash, the slave module and its private package (see :mod:`.build`).
"""
import uuid

BUILD_RECORD = "resources/auvcosim_build.json"
GUID_NAMESPACE = uuid.UUID("6f1c2a52-7b0e-5d3c-9a41-2d5e8c7b9f10")
