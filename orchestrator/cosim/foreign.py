"""Run an SSP archive in independent hosts, to cross-check our master.

* :func:`run_libcosim` -- OSP's libcosim through ``libcosimpy`` (a C++ Jacobi master with fixed step).
* :func:`run_fmpy_ssp` -- fmpy's experimental ``simulate_ssp``.

Semantics compared with ours (see docs/interop.md: the SSP export runs in other hosts):
libcosim initialises by propagating values while every FMU is in initialisation mode, then steps
all FMUs on the outputs of the previous communication point -- our Jacobi mode; the results agree
to the last bit. fmpy's simulate_ssp (fmpy 0.3.x, read in its source and measured): it sets no
input during initialisation (each FMU initialises with its inputs' start values) and starts every
connector at 0.0, so the first step sees 0 on every connected input; each step it sets every FMU's
inputs from the connectors, steps all FMUs, reads their outputs, then copies outputs to inputs
(Jacobi); it records one row per step, after the step, labelled with the time *before* it (no row
at t0, the last row labelled stop - h); and it applies parameters only when they are passed as
``parameter_set`` with component-prefixed names: it parses the SSD's ParameterBindings (file or
inline values) but never applies them, so no way of writing the SSP makes it apply them.
:func:`fmpy_ssp_semantics` reproduces its numbers with our master (``InitialInputs.ZERO``, Jacobi).
"""
from __future__ import annotations

import numpy as np

from .master import Algorithm, CoSimulation, Experiment, InitialInputs, System
from .ssp import NS, read_ssv


def run_libcosim(ssp_path, stop_time: float, step_size: float, variables) -> dict:
    """Run ``ssp_path`` in libcosim; returns {'time': array, 'inst.var': array} for ``variables``
    ((instance, variable) pairs of type Real or Integer), sampled at every communication point t0..stop."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ns = int(round(step_size * 1e9))
    ex = CosimExecution.from_ssp_file(str(ssp_path), step_size=ns)
    obs = CosimObserver.create_time_series()
    ex.add_observer(obs)

    def _s(x):
        return x.decode() if isinstance(x, bytes) else x

    idx = {_s(i.name): i.index for i in ex.slave_infos()}
    refs = {name: {_s(v.name): (v.reference, v.type) for v in ex.slave_variables(i)} for name, i in idx.items()}
    plan = []
    for inst, var in variables:
        ref, vtype = refs[inst][var]
        ctype = CosimVariableType.REAL if vtype == CosimVariableType.REAL.value else CosimVariableType.INTEGER
        obs.start_time_series(idx[inst], ref, ctype)
        plan.append((inst, var, ref, ctype))
    n = int(round(stop_time / step_size))
    # libcosim's time-series observer has no sample for the last step of simulate_until(stop):
    # run one step further and keep the samples of steps 0 .. n
    ex.simulate_until(int(round((stop_time + step_size) * 1e9)))
    out = {}
    for inst, var, ref, ctype in plan:
        get = obs.time_series_real_samples if ctype == CosimVariableType.REAL else obs.time_series_integer_samples
        # (asking for exactly n + 1 samples returns n: ask for more and keep steps 0 .. n)
        times, steps, values = get(idx[inst], ref, 0, n + 8)
        if len(values) < n + 1 or list(steps[:n + 1]) != list(range(n + 1)):
            raise RuntimeError(f"libcosim returned {len(values)} samples of {inst}.{var}, expected steps 0..{n}")
        out["time"] = np.asarray(times[:n + 1], dtype=float) * 1e-9
        out[f"{inst}.{var}"] = np.asarray(values[:n + 1], dtype=float)
    return out


def run_fmpy_ssp(ssp_path, stop_time: float, step_size: float) -> np.ndarray:
    """Run ``ssp_path`` with fmpy's simulate_ssp, passing every component's SSV parameters as one
    component-prefixed parameter set (simulate_ssp ignores the SSD's ParameterBindings)."""
    import zipfile

    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    params = []
    with zipfile.ZipFile(ssp_path) as zf:
        from xml.etree import ElementTree as ET

        root = ET.fromstring(zf.read("SystemStructure.ssd"))
        for comp in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
            for b in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
                for pname, value in read_ssv(zf.read(b.get("source"))).items():
                    typ = {bool: "Boolean", int: "Integer", float: "Real", str: "String"}[type(value)]
                    params.append(Parameter(name=f"{comp.get('name')}.{pname}", type=typ,
                                            value=float(value) if typ != "String" else value))
    pset = ParameterSet(name="all", parameters=params)
    return simulate_ssp(str(ssp_path), stop_time=stop_time, step_size=step_size, parameter_set=pset)


def fmpy_ssp_semantics(system: System, exp: Experiment) -> dict:
    """Our master run the way fmpy's ``simulate_ssp`` runs ``system``: Jacobi, every connected input 0
    for the first step, no propagation at initialisation (``InitialInputs.ZERO``), and its results
    relabelled as simulate_ssp labels them: the row after step k+1 under t_k, no row at t0.
    Returns {'time': array, 'inst.var': array} for ``exp.record``."""
    from dataclasses import replace

    res = CoSimulation(system).run(replace(exp, algorithm=Algorithm.JACOBI, initial_inputs=InitialInputs.ZERO))
    if res.status != "ok":
        raise RuntimeError(f"the fmpy.ssp-semantics run stopped: {res.status}: {res.error}")
    out = {"time": res.time[:-1]}
    out.update({name: res[name][1:] for name in res.names})
    return out
