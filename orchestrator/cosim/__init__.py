"""The generic co-simulation core: system model, FMI master, step loop, watchdog, archives, SSP.

Imports nothing from auvcosim.models, auvcosim.fmus or the AUV packages (tests/test_layers.py checks it).
"""
