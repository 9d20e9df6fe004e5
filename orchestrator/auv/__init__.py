"""The AUV system on top of the core: mission configuration, in-process loop, FMU system, scenarios, sweeps."""
