"""Helpers of the FMU tests: the reference sets, bit-exact comparison, and driving an instance the way
``fmpy.simulate_fmu`` drives a co-simulation FMU.

Imported by the shared module test_all_fmus.py and by the per-FMU modules ``test_<folder>_fmu.py`` (pytest puts
this folder on ``sys.path``; the name is unique under tests/). Fixtures (``fmu_dirs``, ``fmi_instance``,
``c_host``) are in conftest.py; the C host's cases and checks (:func:`start_c_host`) are here.

The reference results (auvcosim.fmus.references; ``<Model>_in.csv``, ``<Model>[_<variant>]_ref.csv``,
``<Model>_ref.opt`` in each FMU folder) are computed from the pure models/ functions by emulating how
fmpy.simulate_fmu drives a co-simulation FMU. Two kinds of comparison:

* an FMU against the reference computed *now* from the committed inputs: bit for bit. The FMU runs
  the same models code with the same numpy in the same process, so anything else is a bug (timing,
  a parameter not passed on, state lost in a save/restore ...);
* the FMU and a fresh generation against the committed ``_ref.csv``: within ``RTOL``
  (:data:`auvcosim.fmus.tolerance.REFERENCE_RTOL`, 1e-12) of each column's largest magnitude, the rule
  of ``python -m auvcosim.fmus.references --check``. This is what keeps the committed files from going
  stale; another CPU's BLAS kernel or SIMD loops move last bits (tests/fmus/test_cross_kernel.py),
  hence a tolerance and not equality.
"""
from __future__ import annotations

import functools

import fmpy
import numpy as np
import pytest

from auvcosim.fmus import references as refs
from auvcosim.fmus.tolerance import REFERENCE_RTOL, deviation

FOLDERS = refs.FMU_FOLDERS
SETS = refs.REFERENCE_SETS
DEFAULT = {s.folder: s for s in SETS if not s.variant}
RTOL = REFERENCE_RTOL


def set_id(ref):
    return ref.name


def sets_of(folder: str) -> tuple:
    """The reference sets of one FMU folder (its default set first)."""
    return tuple(s for s in SETS if s.folder == folder)


# -- reference data -------------------------------------------------------------------------------------

def folder_file(folder, file):
    """A file of the FMU folder fmus/<folder>/."""
    return refs.FMUS_ROOT / folder / file


@functools.lru_cache(maxsize=None)
def inputs(folder: str) -> refs.Table:
    """The committed ``_in.csv``."""
    return refs.Table.from_csv(folder_file(folder, DEFAULT[folder].in_file).read_text())


@functools.lru_cache(maxsize=None)
def committed(ref: refs.ReferenceSet) -> refs.Table:
    return refs.Table.from_csv(folder_file(ref.folder, ref.ref_file).read_text())


@functools.lru_cache(maxsize=None)
def expected(ref: refs.ReferenceSet) -> refs.Table:
    """The reference computed now from the models, with the committed inputs."""
    return refs.reference_outputs(ref, inputs(ref.folder))


def output_names(ref) -> tuple[str, ...]:
    return expected(ref).names[1:]


def assert_bits_equal(actual, wanted, what: str):
    """Same shape and the same bytes (so -0.0 != 0.0); the message names the first differing entry."""
    actual, wanted = np.asarray(actual, dtype=float), np.asarray(wanted, dtype=float)
    assert actual.shape == wanted.shape, what
    if actual.tobytes() != wanted.tobytes():
        a, w = actual.reshape(max(actual.shape[:1] or [1]), -1), wanted.reshape(max(wanted.shape[:1] or [1]), -1)
        bad = np.argwhere(a.view(np.int64) != w.view(np.int64))
        i, j = bad[0]
        worst = float(np.max(np.abs(actual - wanted)))
        pytest.fail(f"{what}: {len(bad)} values differ, first at row {i} column {j}: "
                    f"{float(a[i, j])!r} != {float(w[i, j])!r} (max |diff| {worst!r})")


def assert_close_to_scale(actual, wanted, what: str, rtol: float = RTOL):
    """|actual - wanted| <= rtol * max|wanted| per column (so near-zero entries of a column are judged
    against the column's scale, not against themselves): :func:`auvcosim.fmus.tolerance.deviation`."""
    dev = deviation(actual, wanted)
    assert not dev.shape_mismatch, f"{what}: shapes {np.shape(actual)} != {np.shape(wanted)}"
    assert dev.within(rtol), f"{what}: max deviation {dev.worst!r} of the column scale > {rtol!r}"


# -- driving an instance the way fmpy.simulate_fmu does ------------------------------------------------------

def row(folder: str, k: int) -> dict:
    table = inputs(folder)
    return dict(zip(table.names[1:], (float(v) for v in table.values[k, 1:])))


def start(fmi_instance, fmu_dirs, ref, name="inst"):
    """An instance of ``ref``'s FMU initialised with its start values and the inputs of t_0."""
    return fmi_instance(fmu_dirs[ref.folder], name, **ref.start(), **row(ref.folder, 0))


def outputs(inst, ref) -> list[float]:
    return [float(v) for v in inst.get(*output_names(ref))]


def run(inst, ref, k_from: int = 0, k_to: int | None = None) -> np.ndarray:
    """Steps k_from .. k_to-1: inputs of t_k, doStep(t_k, t_k+1 - t_k); outputs at t_k+1, one row per step."""
    times = inputs(ref.folder).column("time")
    k_to = len(times) - 1 if k_to is None else k_to
    out = []
    for k in range(k_from, k_to):
        inst.set(**row(ref.folder, k))
        inst.fmu.doStep(currentCommunicationPoint=times[k], communicationStepSize=times[k + 1] - times[k])
        out.append(outputs(inst, ref))
    return np.array(out).reshape(-1, len(output_names(ref)))


# -- checks every FMU module applies to its own reference sets ----------------------------------------------

def check_state_restore(fmu_dirs, fmi_instance, ref):
    """getFMUstate at mid-run, continue, setFMUstate, continue again: same bits. Then serialize, and
    deserialize into a fresh instance initialised with *default* parameters and zero inputs that has
    already run a little: it continues like the original (parameters, generator words, held samples,
    estimates -- whatever the FMU keeps -- all travel with the state)."""
    n = len(inputs(ref.folder).values) - 1
    mid = n // 2
    inst = start(fmi_instance, fmu_dirs, ref)
    first = run(inst, ref, 0, mid)
    state = inst.fmu.getFMUstate()
    second = run(inst, ref, mid, n)
    assert_bits_equal(np.vstack([first, second]), expected(ref).values[1:, 1:], ref.name)
    inst.fmu.setFMUstate(state)
    assert_bits_equal(run(inst, ref, mid, n), second, f"{ref.name} after setFMUstate")
    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    fresh = fmi_instance(fmu_dirs[ref.folder], "fresh")
    run(fresh, DEFAULT[ref.folder], 0, 3)  # a fresh instance that has already run a little, with defaults
    restored = fresh.fmu.deSerializeFMUstate(blob)
    fresh.fmu.setFMUstate(restored)
    fresh.fmu.freeFMUstate(restored)
    assert_bits_equal(run(fresh, ref, mid, n), second, f"{ref.name} deserialized into a fresh instance")
    assert fresh.errors() == [] and inst.errors() == []


# -- the plain C host ---------------------------------------------------------------------------------------

#: folder: (input, value, output, steps) -- the C host sets the input, steps and prints the output
C_HOST_CASES = {
    "plant": ("tau_X", 400.0, "u", 6),
    "sensors": ("u", 1.5, "u_m", 6),
    "observer": ("x_m", 10.0, "x_hat", 6),
    "guidance": ("y_m", 30.0, "psi_d", 6),
    "controller": ("u_d", 1.0, "tau_X", 6),
    "plant6": ("tau_Z", 400.0, "w", 6),
    "sensors6": ("w", 1.5, "w_m", 6),
    "observer6": ("z_m", 10.0, "z_hat", 6),
    "guidance6": ("y_m", 30.0, "pos_d_yaw", 6),
    "controller6": ("rate_d_surge", 1.0, "tau_X", 6),
}


def start_c_host(host, dirs, folders) -> dict:
    """The C host ``host`` (conftest's CHost) started on the FMUs of ``folders`` at once, each process
    instantiating, stepping and freeing its FMU twice (C_HOST_CASES); {folder: process}."""
    procs = {}
    for folder in folders:
        inp, value, out, steps = C_HOST_CASES[folder]
        var = {v.name: v for v in fmpy.read_model_description(str(dirs[folder])).modelVariables}
        procs[folder] = host.run(dirs[folder], var[inp].valueReference, value, var[out].valueReference, steps)
    return procs


def check_c_host_run(host, procs, dirs, folder) -> None:
    """The process of ``folder`` exited cleanly and printed, in both cycles, fmpy's output of the same run."""
    inp, value, out, steps = C_HOST_CASES[folder]
    values = host.values(procs[folder])
    ref = fmpy.simulate_fmu(str(dirs[folder]), start_values={inp: value}, stop_time=0.5 * steps,
                            output_interval=0.5)[out][-1]
    assert ref != 0.0, folder  # the chosen input reaches the output
    assert values == [ref, ref], folder


# -- an fmpy slave driven by variable names ------------------------------------------------------------------

class NamedAccess:
    """``set``/``get`` by variable name, ``step`` and the logged ``errors`` of an fmpy slave ``self.fmu`` with
    ``self.variables`` (name -> model variable), ``self.messages`` ((status, text)) and the time ``self.t``. A
    subclass names its standard's calls: ``CALLS`` {type name: (set call, get call, conversion of a value set
    or None)}, ``REAL_CALLS`` those of the remaining (real) type, ``ERROR`` its error status."""

    CALLS: dict = {}
    REAL_CALLS: tuple = ()
    ERROR: int = 3

    def set(self, **values):
        """Set variables by name (``inst.set(**{"K10[1]": 0.1})`` for structured names)."""
        for name, value in values.items():
            v = self.variables[name]
            setter, _, convert = self.CALLS.get(v.type, self.REAL_CALLS)
            getattr(self.fmu, setter)([v.valueReference], [value if convert is None else convert(value)])

    def get(self, *names) -> list:
        out = []
        for name in names:
            v = self.variables[name]
            out.extend(getattr(self.fmu, self.CALLS.get(v.type, self.REAL_CALLS)[1])([v.valueReference]))
        return out

    def step(self, h: float = 0.5):
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s == self.ERROR]
