"""Sweeps: a Monte Carlo over noise seeds and/or a grid over scenario parameters, run through the FMUs
(either DOF set: a 6-DOF base scenario gives the seven indices of the 6-DOF system as columns).

A sweep file is a scenario file (see :mod:`.scenario`) with three extra top-level keys::

    name = "gamma-seeds"
    base = "dcal-noise.toml"          # optional: start from this scenario file (keys below override it)
    seeds = [0, 1, 2, 3]              # or n_seeds = 40 (seeds 0 .. 39), optionally seed_start = 100
    [grid]                            # dotted keys "section.key" of the scenario, each with a list of values
    "controller.Gamma" = [10.0, 100.0]
    "guidance.u_c" = [1.0, 1.5]
    "link.command.delay_steps" = [0, 1, 2]   # a [link.NAME] key: "link.NAME.key"
    [controller]                      # the usual scenario sections
    law = "dcal"
    [run]
    duration = 100.0

Runs are the Cartesian product of the grid (in file order, the last key varying fastest) and the
seeds (fastest of all). A seed sets ``[noise] seed`` and switches the noise on unless the file says
``[noise] enabled`` explicitly. Each run is parsed in the parent first: a run whose parameters are
invalid is reported (status ``invalid``) and the others go ahead; if every run is invalid the
sweep is refused with all problems at once.

Engines (:class:`Engine`): ``serial`` (this process), ``pool`` (local worker processes, the
default) and ``dask`` (a ``dask.distributed`` scheduler). Every run is deterministic, so the
table is the same whatever the engine and the number of workers (tests assert it bit for bit).
A run that fails (an FMU error, a divergence, an exception) gives a row with its status and error;
a worker process that dies takes only its current run with it (status ``worker-died``): the pool
starts a new worker and the others' results are kept.

The FMUs are built (or found up to date) once in the parent, and so is every run's system and experiment;
a worker gets them (:mod:`.sweep_task`) and sends back the run's status and the signals of its indices,
which the parent computes: a worker imports the co-simulation core, not the mission layer or the models. A
Dask worker that cannot see the FMU folder builds its own copy in a private folder.
"""
from __future__ import annotations

import copy
import csv
import enum
import io
import itertools
import json
import math
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from auvcosim.models.indices import INDEX_NAMES
from auvcosim.orchestrator.cosim import limits
from auvcosim.orchestrator.cosim.errors import ConfigurationError, OutputError
from auvcosim.orchestrator.cosim.interrupt import exit_status, stop_on_signals
from auvcosim.orchestrator.cosim.output import OutputFile, check_target, publish_file
from auvcosim.orchestrator.cosim.pool import ranges, run_batch, worker_count
from auvcosim.orchestrator.cosim.tomlfile import read_toml, tomllib

from .auv_system import ensure_fmus, index_columns, indices_of
from .layout import layout_of
from .runner import scenario_experiment, scenario_system
from .scenario import parse_scenario
from .sweep_task import SweepTask, one_line, run_task

SWEEP_KEYS = ("base", "seeds", "n_seeds", "seed_start", "grid")
#: most runs one sweep may have (grid points x seeds), checked before any run is built
MAX_RUNS = 100_000
STATUS_COLUMNS = ("status", "error")
#: the status of a run not done when a signal stopped the sweep
INTERRUPTED = "interrupted"


class Engine(enum.Enum):
    SERIAL = "serial"
    POOL = "pool"
    DASK = "dask"


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its position and the values it sets ({dotted key: value})."""

    index: int
    params: dict
    scenario: dict = field(repr=False)   # the complete scenario table of this run


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep: the base scenario table, the grid and the seeds."""

    name: str
    base: dict = field(repr=False)
    grid: tuple = ()                    # ((dotted key, (values, ...)), ...)
    seeds: tuple | None = None
    base_dir: Path | None = None

    @property
    def columns(self) -> tuple:
        return tuple(k for k, _ in self.grid) + (("noise.seed",) if self.seeds is not None else ())

    def runs(self) -> list[Run]:
        keys = [k for k, _ in self.grid]
        axes = [vals for _, vals in self.grid]
        seeds = self.seeds if self.seeds is not None else (None,)
        out = []
        for combo in itertools.product(*axes):
            for seed in seeds:
                data = copy.deepcopy(self.base)
                params = {}
                for key, value in zip(keys, combo):
                    _set_dotted(data, key, value)
                    params[key] = value
                if seed is not None:
                    noise = data.setdefault("noise", {})
                    if isinstance(noise, dict):
                        noise["seed"] = seed
                        noise.setdefault("enabled", True)
                    params["noise.seed"] = seed
                out.append(Run(len(out), params, data))
        return out


#: sections whose tables are named tables ([link.NAME]): their grid keys are "section.NAME.key"
_NAMED_TABLES = ("link",)


def _set_dotted(data: dict, key: str, value) -> None:
    section, _, name = key.partition(".")
    if not name:
        data[section] = value
        return
    table = data.setdefault(section, {})
    if section in _NAMED_TABLES and "." in name and isinstance(table, dict):   # "link.command.delay_steps"
        label, _, name = name.partition(".")
        table = table.setdefault(label, {})
    if isinstance(table, dict):
        table[name] = copy.deepcopy(value)


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def parse_sweep(data: dict, base_dir: Path | None = None, source: Path | None = None) -> SweepSpec:
    """Validate a sweep table (parsed TOML; ``source``: the file it was read from); raise
    ConfigurationError listing every problem."""
    problems = []
    data = dict(data)
    sweep = {k: data.pop(k) for k in SWEEP_KEYS if k in data}
    if "base" in sweep:
        path = Path(sweep["base"]) if isinstance(sweep["base"], str) else None
        if path is not None and not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        if path is None or not path.is_file():
            problems.append(f"base = {sweep['base']!r} is not an existing scenario file")
        elif source is not None and Path(source).is_file() and os.path.samefile(path, source):
            problems.append(f"base = {sweep['base']!r} names this sweep file itself; base must be a scenario file")
            path = None
        if path is not None and path.is_file() and not problems:
            try:
                data = _merge(tomllib.loads(path.read_text()), data)
            except tomllib.TOMLDecodeError as exc:
                problems.append(f"base = {str(path)!r} is not valid TOML: {exc}")
    seeds = None
    if "seeds" in sweep and "n_seeds" in sweep:
        problems.append("give either seeds = [...] or n_seeds = N, not both")
    if "seeds" in sweep:
        s = sweep["seeds"]
        if not (isinstance(s, list) and s and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in s)):
            problems.append(f"seeds = {s!r} must be a non-empty list of integers >= 0")
        else:
            seeds = tuple(s)
    elif "n_seeds" in sweep:
        n, start = sweep["n_seeds"], sweep.get("seed_start", 0)
        if not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= MAX_RUNS):
            problems.append(f"n_seeds = {n!r} must be an integer in [1, {MAX_RUNS}] (the limit of runs per sweep)")
        elif not (isinstance(start, int) and not isinstance(start, bool) and start >= 0):
            problems.append(f"seed_start = {start!r} must be an integer >= 0")
        else:
            seeds = tuple(range(start, start + n))
    elif "seed_start" in sweep:
        problems.append("seed_start needs n_seeds")
    grid = []
    g = sweep.get("grid", {})
    if not isinstance(g, dict):
        problems.append("[grid] must be a table of dotted keys, each with a list of values")
        g = {}
    for key, values in g.items():
        if not isinstance(values, list) or not values:
            problems.append(f"[grid] {key!r} = {values!r} must be a non-empty list of values")
            continue
        if key in ("noise.seed",) and seeds is not None:
            problems.append("[grid] 'noise.seed' together with seeds / n_seeds")
        grid.append((key, tuple(values)))
    n_runs = math.prod(len(v) for _, v in grid) * (len(seeds) if seeds is not None else 1)
    if n_runs > MAX_RUNS:
        sizes = " x ".join([str(len(v)) for _, v in grid] + ([f"{len(seeds)} seeds"] if seeds is not None else []))
        problems.append(f"the sweep has {n_runs} runs ({sizes}), more than the limit of {MAX_RUNS}")
    problems += _seed_without_noise(data, grid, seeds)
    if problems:
        raise ConfigurationError(problems, "sweep")
    name = data.get("name", "sweep") if isinstance(data.get("name", "sweep"), str) else "sweep"
    return SweepSpec(name=name, base=data, grid=tuple(grid), seeds=seeds, base_dir=base_dir)


def _seed_without_noise(data: dict, grid: list, seeds) -> list:
    """A sweep over the noise seed in which the noise stays off would give identical rows."""
    noise = data.get("noise", {}) if isinstance(data.get("noise", {}), dict) else {}
    keys = {k for k, _ in grid}
    varies_seed = seeds is not None or "noise.seed" in keys
    if not varies_seed or "noise.enabled" in keys:
        return []
    enabled = noise.get("enabled")
    if enabled is False:
        what = "seeds / n_seeds" if seeds is not None else "[grid] 'noise.seed'"
        return [f"{what} varies the noise seed, but [noise] enabled = false: every run would give the same "
                "result (remove enabled = false, or vary something else)"]
    if seeds is None and enabled is not True:
        return ["[grid] 'noise.seed' varies the noise seed, but the noise is off (the default): every run would "
                "give the same result; set [noise] enabled = true (seeds / n_seeds switch it on by themselves)"]
    return []


def load_sweep(path) -> SweepSpec:
    """Read and validate a TOML sweep file."""
    path = Path(path)
    data = read_toml(path, "sweep")
    spec = parse_sweep(data, base_dir=path.parent, source=path)
    if "name" not in data:
        spec = SweepSpec(path.stem, spec.base, spec.grid, spec.seeds, spec.base_dir)
    return spec


# --------------------------------------------------------------------------------------------
# One run (in whichever process)
# --------------------------------------------------------------------------------------------

def _row(result: dict, missions: dict) -> dict:
    """A table row from what a run sent back (:func:`.sweep_task.run_task`; a worker's death, a Dask
    failure): its status, error and indices, which are computed here from the signals it recorded."""
    row = {k: result[k] for k in ("index", "status", "error")}
    sig = result.get("signals")
    if sig is not None:
        try:
            row.update(indices_of(sig, result["status"], missions[result["index"]]))
        except Exception as exc:  # noqa: BLE001 -- as a failure inside the run: a row, not the end of the sweep
            row["status"], row["error"] = "failed", one_line(f"{type(exc).__name__}: {exc}")
    return row


# --------------------------------------------------------------------------------------------
# Engines
# --------------------------------------------------------------------------------------------

def _died(task: SweepTask, proc) -> dict:
    code = proc.exitcode
    return {"index": task.index, "status": "worker-died",
            "error": f"the worker process died while running this run (exit code {code})"}


def _dask(tasks, on_row, scheduler):
    """Submit every task; a task lost with a dying worker (KilledWorker: the scheduler also blames
    the tasks that were queued on that worker) is retried alone, after the others, and reported as
    ``worker-died`` only if it kills its worker again."""
    from distributed import Client, as_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    prefix = f"auvcosim-sweep-{os.getpid()}-{time.time_ns()}"

    def outcome(fut, task):
        try:
            return fut.result()
        except Exception as exc:  # noqa: BLE001 -- KilledWorker, a cancelled future, a lost scheduler
            if type(exc).__name__ == "KilledWorker":
                return None
            return {"index": task.index, "status": "failed", "error": one_line(f"{type(exc).__name__}: {exc}")}

    try:
        futures = {client.submit(run_task, t, pure=False, key=f"{prefix}-{t.index}"): t for t in tasks}
        lost = []
        for fut in as_completed(futures):
            row = outcome(fut, futures[fut])
            if row is None:
                lost.append(futures[fut])
            else:
                on_row(row)
        for task in sorted(lost, key=lambda t: t.index):
            fut = client.submit(run_task, task, pure=False, key=f"{prefix}-{task.index}-retry")
            row = outcome(fut, task)
            on_row(row if row is not None else {
                "index": task.index, "status": "worker-died",
                "error": "the worker process died while running this run (KilledWorker, also when retried alone)"})
    finally:
        if client is not scheduler:
            client.close()


# --------------------------------------------------------------------------------------------
# The sweep
# --------------------------------------------------------------------------------------------

@dataclass
class SweepResult:
    """One row per run, in run order: the parameters, the four indices, status and error."""

    spec: SweepSpec
    columns: tuple
    rows: list
    wall_time: float = 0.0
    engine: str = ""
    workers: int = 0
    stopped_by: str | None = None   # the signal that interrupted the sweep; its rows not done say so
    run_seconds: dict = field(default_factory=dict)   # index -> the run's own wall time (not in the table)

    @property
    def failed(self) -> list:
        return [r for r in self.rows if r["status"] not in ("ok", INTERRUPTED)]

    @property
    def not_done(self) -> list:
        return [r["index"] for r in self.rows if r["status"] == INTERRUPTED]

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([_cell(r.get(c, "")) for c in self.columns])
        return buf.getvalue()

    def write_csv(self, path) -> Path:
        """Write the table to ``path`` atomically (a staged copy renamed into place)."""
        text = self.to_csv()
        return publish_file(path, lambda tmp: tmp.write_text(text))


def _cell(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict, tuple)):
        return json.dumps(v, sort_keys=True)
    return str(v)


def run_sweep(spec: SweepSpec, engine=Engine.POOL, workers: int | None = None, scheduler=None,
              fmu_dir=None, progress: bool | None = None, start_method: str = "spawn",
              _exit_on: Sequence[int] = (), step_timeout: float | None = None) -> SweepResult:
    """Run every run of ``spec`` and collect the table.

    engine : Engine or its value; ``scheduler`` (a ``tcp://`` address or a distributed.Client)
             implies Engine.DASK.  workers : pool size (default: the CPU count, at most the runs).
    progress : a tqdm bar on stderr (default: when stderr is a terminal).
    _exit_on : test hook, indices of runs whose worker calls ``os._exit(3)`` instead of running.
    step_timeout : s, each run watched (:func:`.cosim.watchdog.run_maybe_watched`).

    A signal (serial and pool engines, :func:`.cosim.pool.run_batch`) stops the sweep within a second or
    two: the runs not done get status ``interrupted`` and ``stopped_by`` names the signal.
    """

    engine = Engine(engine) if not isinstance(engine, Engine) else engine
    if scheduler is not None:
        engine = Engine.DASK
    runs = spec.runs()
    index_names = INDEX_NAMES
    rows: dict = {}
    tasks = []
    problems = []
    fmus = {k: str(v) for k, v in ensure_fmus(fmu_dir).items()}   # built once, here
    missions = {}
    for run in runs:
        try:
            sc = parse_scenario(run.scenario, spec.base_dir)
        except ConfigurationError as exc:
            msg = "; ".join(exc.problems) if getattr(exc, "problems", None) else str(exc)
            rows[run.index] = {"index": run.index, "status": "invalid", "error": msg}
            problems.append(f"run {run.index} {run.params}: {msg}")
            continue
        names = layout_of(sc.mission).index_names      # a grid over [vehicle] dof: the 6-DOF columns
        index_names = names if len(names) > len(index_names) else index_names
        try:     # each run's system is built here, once: a worker needs only the co-simulation core
            system = scenario_system(sc, fmus)
            task = SweepTask(run.index, system, scenario_experiment(sc, system), index_columns(sc.mission), fmus,
                             3 if run.index in set(_exit_on) else None, step_timeout)
        except Exception as exc:  # noqa: BLE001 -- a run whose system cannot be made fails alone, as before
            rows[run.index] = {"index": run.index, "status": "failed", "error": one_line(f"{type(exc).__name__}: {exc}")}
            continue
        missions[run.index] = sc.mission
        tasks.append(task)
    if runs and not tasks and problems:
        raise ConfigurationError(problems, "sweep")
    columns = ("index",) + spec.columns + index_names + STATUS_COLUMNS
    bar = _progress_bar(len(runs), progress, spec.name)
    if bar is not None:
        bar.update(len(rows))
    lock = threading.Lock()

    run_seconds = {}

    def on_row(result):
        row = _row(result, missions)
        with lock:
            rows[row["index"]] = row
            if result.get("wall_s") is not None:
                run_seconds[row["index"]] = result["wall_s"]
            if bar is not None:
                bar.update(1)

    t0 = time.perf_counter()
    n_workers = 1
    stopped_by = None
    try:
        if engine is Engine.SERIAL or not tasks:
            stopped_by = run_batch(tasks, run_task, _died, 1, on_row).stopped_by
        elif engine is Engine.POOL:
            n_workers = worker_count(workers, len(tasks))
            stopped_by = run_batch(tasks, run_task, _died, n_workers, on_row, start_method).stopped_by
        else:
            if scheduler is None:
                raise ConfigurationError("the dask engine needs a scheduler address (--scheduler tcp://...)", "sweep")
            _dask(tasks, on_row, scheduler)
            n_workers = 0
    finally:
        if bar is not None:
            bar.close()
    table = []
    missing = ({"status": INTERRUPTED, "error": f"not done: the sweep was interrupted by {stopped_by}"}
               if stopped_by else {"status": "failed", "error": "no result"})
    for run in runs:
        row = dict(rows.get(run.index, dict(missing, index=run.index)))
        row.update(run.params)
        table.append(row)
    return SweepResult(spec, columns, table, time.perf_counter() - t0, engine.value, n_workers, stopped_by,
                       run_seconds)


def _progress_bar(total: int, progress: bool | None, name: str):
    if progress is None:
        progress = sys.stderr.isatty()
    if not progress:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency of the sweep
        return None
    return tqdm(total=total, desc=name, unit="run", file=sys.stderr)


# --------------------------------------------------------------------------------------------
# Command line: auv-cosim sweep SPEC [--out table.csv] [--workers N] [--scheduler tcp://...]
# --------------------------------------------------------------------------------------------

def add_sweep_arguments(parser) -> None:
    """The options of ``auv-cosim sweep`` on an argparse (sub)parser."""
    parser.add_argument("spec", help="sweep TOML file (a scenario plus seeds / n_seeds and [grid])")
    parser.add_argument("--out", default=None, help="write the table as CSV here (default: print it)")
    parser.add_argument("--workers", type=limits.workers, default=None, help="local worker processes (default: CPU count)")
    parser.add_argument("--scheduler", default=None, help="run on this dask.distributed scheduler (tcp://host:port)")
    parser.add_argument("--serial", action="store_true", help="run in this process, one run after the other")
    parser.add_argument("--fmu-dir", default=None, help="where the FMUs are built (default: the cache)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    limits.add_step_timeout(parser)
    parser.add_argument("--format", action="append", default=[], choices=["csv", "mat"],
                        help="mat: also write the table beside the CSV as a MATLAB file (--out's name with .mat: "
                             "one variable per column); csv is always written")


def sweep_main(argv=None) -> int:
    """``auv-cosim sweep``: returns 0 if every run is ok, 1 if some failed, 2 on a bad spec."""
    import argparse

    parser = argparse.ArgumentParser(prog="auv-cosim sweep", description=sweep_main.__doc__)
    add_sweep_arguments(parser)
    return sweep_command(parser.parse_args(argv))


def sweep_command(args) -> int:
    """Run the sweep described by parsed ``args`` (see :func:`add_sweep_arguments`)."""
    import contextlib

    try:
        with contextlib.ExitStack() as stack:
            out = (stack.enter_context(OutputFile(args.out, inputs=(args.spec,))) if args.out else None)
            spec = load_sweep(args.spec)
            if out is not None and spec.base_dir is not None:
                base = spec_base_path(args.spec)
                if base is not None:     # the output may not be the base scenario either
                    check_target(args.out, "file", inputs=(base,))
            if "mat" in args.format:
                if not args.out:
                    raise ConfigurationError("--format mat needs --out CSV (the .mat file goes beside it)", "output")
                check_target(Path(args.out).with_suffix(".mat"), "file", option="--format mat")
            engine = Engine.SERIAL if args.serial else Engine.POOL
            with stop_on_signals():
                res = run_sweep(spec, engine=engine, workers=args.workers, scheduler=args.scheduler,
                                fmu_dir=args.fmu_dir, progress=False if args.no_progress else None,
                                step_timeout=getattr(args, "step_timeout", None))
            if out is not None:
                try:
                    out.publish(lambda tmp: tmp.write_text(res.to_csv()))
                    if "mat" in args.format:
                        from auvcosim.orchestrator.cosim.formats import write_table_mat

                        mat = publish_file(Path(args.out).with_suffix(".mat"),
                                           lambda tmp: write_table_mat(res.columns, res.rows, tmp),
                                           option="--format mat")
                        print(f"MATLAB table: {mat}")
                except OutputError as exc:
                    sys.stdout.write(res.to_csv())
                    print(f"auv-cosim sweep: {exc} (the table is printed above)", file=sys.stderr)
                    return 1
    except ConfigurationError as exc:
        print(f"auv-cosim sweep: {exc}", file=sys.stderr)
        return 2
    if args.out:
        print(f"{len(res.rows)} runs ({len(res.failed)} not ok) in {res.wall_time:.1f} s -> {args.out}")
    else:
        sys.stdout.write(res.to_csv())
    for r in res.failed:
        params = {c: r[c] for c in spec.columns if c in r}
        print(f"run {r['index']} {params}: {r['status']}: {r['error']}", file=sys.stderr)
    if res.stopped_by:
        print(f"auv-cosim sweep: interrupted by {res.stopped_by}: {len(res.rows) - len(res.not_done)} runs done, "
              f"{len(res.not_done)} not done (status {INTERRUPTED} in the table): runs {ranges(res.not_done)}",
              file=sys.stderr)
        return exit_status(res.stopped_by)
    return 0 if not res.failed else 1


def spec_base_path(spec_path) -> Path | None:
    """The ``base`` scenario file a sweep file names (None: none or unreadable)."""
    try:
        base = read_toml(Path(spec_path), "sweep").get("base")
    except ConfigurationError:
        return None
    if not isinstance(base, str):
        return None
    path = Path(base)
    return path if path.is_absolute() else Path(spec_path).parent / path
