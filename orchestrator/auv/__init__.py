"""The AUV system on top of the core: mission configuration, in-process loop, FMU system, scenarios, sweeps.

On import it registers with the core how the project's FMU builder derives GUIDs, so the core's integrity
check (``auvcosim.orchestrator.cosim.integrity``) recomputes them without importing the builder.
"""
from auvcosim.fmus.record import GUID_NAMESPACE, slave_module_name
from auvcosim.orchestrator.cosim.integrity import register_guid_namespace

register_guid_namespace(GUID_NAMESPACE, slave_module_name)
