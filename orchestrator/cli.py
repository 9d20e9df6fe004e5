"""Command line entry point ``auv-cosim`` (a stable contract: other tools call it).

- ``auv-cosim build-fmus [--fmi 2|3] [--out DIR] [--force] [--source DIR] [--scenario FILE]`` -- build every
  FMU of fmus/ (or your FMU folder) into DIR (missing/stale only), FMI 2.0 (default) or 3.0; with a scenario,
  the five FMUs of its DOF set with its parameters as their start values
- ``auv-cosim export-ssp [SCENARIO] OUT.ssp [--fmi 2|3]`` -- the AUV system as an SSP 1.0 archive
- ``auv-cosim export-fmu [SCENARIO] OUT.fmu [--fmi 2|3] [--algorithm ...]`` -- the closed loop as one FMU
- ``auv-cosim interop [SCENARIO] [--out DIR] [--duration S]`` -- the scenario in every importer installed
- ``auv-cosim run [SCENARIO] [--algorithm gauss-seidel|jacobi] [--out DIR]`` -- co-simulate through
  the FMUs of the scenario's DOF set (3 or 6, ``[vehicle] dof``); writes DIR/results.csv, DIR/indices.json
  and plots
- ``auv-cosim validate PATH`` -- check an FMU or an SSP archive
- ``auv-cosim mission [--dof 3|6]`` -- the same mission in-process (no FMI), the four controller cases;
  ``--dof 6`` runs the 6-DOF code path (the diving mission, or the planar one of a 3-DOF set)
- ``auv-cosim reproduce [--out DIR]`` -- the paper's Tables 1-2, figures and report, through the FMUs
- ``auv-cosim bench [--json]`` -- performance figures measured in one run (ratios, medians)
- ``auv-cosim sweep SPEC [--scheduler tcp://...]`` -- Monte Carlo / grid studies on a pool or a Dask cluster
- ``auv-cosim compare --controller NAME[=FMU] ...`` -- controllers side by side on one scenario (docs/your-controller.md)
- ``auv-cosim hil-study [--out DIR] [--full]`` -- the laws against controller -> plant delay, jitter and drops,
  measured delay margins beside the linearised loop's (docs/hil-study.md)

Each command imports what it runs when it runs: ``auv-cosim --help`` and ``--version`` declare no command's
options and import no numpy; a command declares its options when it is parsed (``_commands``), and one refused
for bad input imports none of scipy, matplotlib, fmpy or dask (a scenario file that is not there: not even
numpy; tests/test_cli_imports.py). Import a heavy module inside the command's function, after its input is
checked.
"""
from __future__ import annotations

import signal
import sys


def _loading_interrupted(signum, frame):
    raise SystemExit(128 + signum)       # a Ctrl-C while the command line loads: 130, no traceback


if (sys.argv and sys.argv[0].endswith(("auv-cosim", "cli.py"))
        and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
    signal.signal(signal.SIGINT, _loading_interrupted)      # (main() puts Python's handler back)

import argparse  # noqa: E402 -- after the handler: these imports are what a Ctrl-C may interrupt
import functools  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
from pathlib import Path  # noqa: E402

from auvcosim.models.errors import ModelError, ParameterError  # noqa: E402
from auvcosim.orchestrator.cosim import limits  # noqa: E402
from auvcosim.orchestrator.cosim.errors import ArchiveError, ConfigurationError, CosimError  # noqa: E402
from auvcosim.orchestrator.cosim.interrupt import STOP, exit_status, stop_on_signals  # noqa: E402
from auvcosim.orchestrator.cosim.output import OutputDir, OutputFile, check_target  # noqa: E402

#: exit statuses: bad input (nothing ran) and a failed run; an interrupted run exits 128 + the signal
EXIT_BAD_INPUT, EXIT_FAILED = 2, 1


def _needs_noise(args) -> None:
    """--seed and --position-noise act on the noise: without --noise they are refused (as compare refuses
    --seeds without --noise), not silently ignored."""
    given = [f"--{name.replace('_', '-')}" for name in ("seed", "position_noise")
             if getattr(args, name, None) is not None]
    if given and not args.noise:
        raise ConfigurationError(f"{' and '.join(given)} {'need' if len(given) > 1 else 'needs'} --noise (without it "
                                 "there is no measurement noise to seed or bound)", "mission options")


def _write_json(target, rows) -> None:
    if target is not None:
        target.publish(lambda tmp: tmp.write_text(json.dumps(rows, indent=2)))


def _cmd_mission(args) -> int:
    _needs_noise(args)
    if args.json is None:
        return _cmd_mission_to(args, None)
    with OutputFile(args.json, option="--json") as target:      # checked and locked before the mission
        return _cmd_mission_to(args, target)


def _cmd_mission_to(args, target) -> int:
    from auvcosim.models.npsauv6 import SIXDOF_SET

    if args.dof == 6:
        return _cmd_mission6(args, target)
    if args.parameter_set == SIXDOF_SET or args.plant is not None:
        raise ParameterError(f"--parameter-set {SIXDOF_SET} and --plant need --dof 6", "mission options")
    base = _mission3_config(args, args.parameter_set or "paper")
    return _mission_table(args, base, f"mission: parameter set {base.parameter_set!r}", target)


#: the J columns of ``mission``'s table: index -> (header, width)
_J_COLUMNS = {"J_uv": ("J_uv (m/s)^2", 14), "J_r": ("J_r (deg/s)^2", 15), "J_psi": ("J_psi deg^2", 13),
              "J_tau": ("J_tau 1e6", 12), "J_z": ("J_z m^2", 12), "J_phi": ("J_phi deg^2", 13),
              "J_theta": ("J_theta deg^2", 15)}


def _mission_table(args, base, what: str, target) -> int:
    """Run ``base`` for each case of ``--case`` in-process and print its J indices (the columns of its DOF
    layout), one row per case; the rows go to ``--json``."""
    from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
    from auvcosim.orchestrator.auv.layout import layout_of

    columns = layout_of(base).index_names
    print(f"in-process {what}, noise {'on (seed %d)' % (args.seed or 0) if args.noise else 'off'}, observer "
          f"{base.observer.value if base.use_observer else 'not used'}, {base.duration:g} s at {1 / base.step:g} Hz, "
          f"{base.n_steps} samples")
    print(f"{'case':<16}" + "".join(f"{_J_COLUMNS[j][0]:>{_J_COLUMNS[j][1]}}" for j in columns) + f"{'wall s':>8}")
    rows = {}
    for case in _cases(args):
        res = run_closed_loop(base.with_case(case))
        J = res.indices
        rows[case.name.lower()] = dict(J, wall_time_s=res.wall_time)
        print(f"{case.label:<16}" + "".join(f"{J[j]:>{_J_COLUMNS[j][1]}.4e}" for j in columns)
              + f"{res.wall_time:>8.2f}")
    _write_json(target, rows)
    return 0


def _cases(args) -> list:
    from auvcosim.orchestrator.auv.mission import ControllerCase

    return list(ControllerCase) if args.case == "all" else [ControllerCase[args.case.upper()]]


def _mission3_config(args, parameter_set: str):
    from auvcosim.models import sensors as sn
    from auvcosim.orchestrator.auv.mission import MissionConfig

    noise = sn.SensorConfig(seed=args.seed or 0) if args.noise else sn.NO_NOISE
    if args.position_noise and args.noise:
        noise = noise.with_values(bound_x=args.position_noise, bound_y=args.position_noise)
    return MissionConfig(parameter_set=parameter_set, sensors=noise, duration=args.duration,
                         observer=args.observer if args.observer != "none" else "nonlinear",
                         use_observer=args.observer != "none")


def _cmd_mission6(args, target=None) -> int:
    """``mission --dof 6``: the 6-DOF mission of the item-1 set, or a 3-DOF set's planar mission through
    the 6-DOF code path (the same indices as ``--dof 3`` to rounding)."""
    from auvcosim.models.npsauv6 import SIXDOF_SET, Plant6
    from auvcosim.orchestrator.auv.mission import Mission6Config

    name = args.parameter_set or SIXDOF_SET
    plant = Plant6.parse(args.plant or "appendix_a")
    if name == SIXDOF_SET:
        base3 = _mission3_config(args, "paper")      # noise, observer, duration as for --dof 3
        from auvcosim.models.sensors6 import Sensor6Config

        base = Mission6Config(plant=plant, sensors=Sensor6Config(planar=base3.sensors), duration=base3.duration,
                              observer=base3.observer, use_observer=base3.use_observer)
        what = f"6-DOF diving mission, parameter set {name!r}, plant {plant.value!r}"
    else:
        if plant is not Plant6.APPENDIX_A:
            raise ParameterError(f"--plant {plant.value} needs --parameter-set {SIXDOF_SET}", "mission options")
        base = Mission6Config.from_3dof(_mission3_config(args, name))
        what = f"planar mission of parameter set {name!r} through the 6-DOF code path"
    return _mission_table(args, base, what, target)


def _progress(total_label: str):
    """A progress callback drawing a bar on a terminal (tqdm), or None when not on a terminal."""
    if not sys.stderr.isatty():
        return None, lambda: None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None, lambda: None
    bar = tqdm(total=1, desc=total_label, unit="step", leave=False)

    def update(k, n):
        if bar.total != n:
            bar.total = n
        bar.n = k
        bar.refresh()

    return update, bar.close


def _load(args):
    from auvcosim.orchestrator.cosim.tomlfile import read_toml

    data = read_toml(args.scenario, "scenario") if args.scenario else None   # a missing file: refused before
    from auvcosim.orchestrator.auv.scenario import Scenario, load_scenario   # the models load

    return load_scenario(args.scenario, data) if args.scenario else Scenario()


def check_waypoints_fit(sc) -> None:
    """A scenario built into the guidance FMU may have at most its MAX_WAYPOINTS way-points (checked
    before anything is built, as a run checks it against a built FMU's n_waypoints maximum)."""
    from auvcosim.fmus.guidance.slave import MAX_WAYPOINTS   # the FMU's own limit (one home)

    n = len(sc.mission.waypoints)
    if n > MAX_WAYPOINTS and "guidance" not in sc.components:
        raise ConfigurationError(f"[guidance] waypoints has {n} way-points; the guidance FMU holds at most "
                                 f"{MAX_WAYPOINTS} (its n_waypoints maximum)", "scenario")


def _cmd_build(args) -> int:
    from auvcosim.orchestrator.auv.auv_system import default_fmu_dir

    if args.out is not None:
        check_target(args.out, "dir", inputs=(args.scenario, args.source))
    if args.scenario:
        problems = []
        if not args.out:
            problems.append("build-fmus --scenario needs --out DIR (the default folder holds the default build)")
        elif Path(args.out).resolve() == Path(default_fmu_dir()).resolve():
            problems.append(f"--out {args.out!r} is the default FMU folder ({default_fmu_dir()}): the FMUs every "
                            "plain run and compare use; give --scenario builds their own folder")
        if args.fmi != 2:
            problems.append("--scenario builds the five FMI 2.0 FMUs; --fmi 3 is not available with it")
        if args.source:
            problems.append("--scenario builds the project's five FMUs with the scenario's start values; "
                            "--source cannot be combined with it")
        if problems:
            raise ConfigurationError(problems, "build-fmus")
        sc = _load(args)
        check_waypoints_fit(sc)
    from auvcosim.fmus.build import BuildError, build_all, build_fmu, is_stale
    from auvcosim.orchestrator.auv.auv_system import ensure_fmus
    from auvcosim.orchestrator.auv.interop import build_scenario_fmus
    from auvcosim.orchestrator.cosim import extraction

    if args.scenario:
        try:
            paths = build_scenario_fmus(sc, args.out, force=args.force)
        except BuildError as exc:
            print(f"auv-cosim build-fmus: {exc}", file=sys.stderr)
            return 2
        skipped = sorted(sc.components)
        print(f"scenario {sc.name!r}: its parameters are the start values of these FMUs"
              + (f" (not built: {', '.join(skipped)}, swapped for the scenario's own FMUs)" if skipped else ""))
        for name, path in paths.items():
            print(f"{name}: {path}")
        return 0
    out = args.out or default_fmu_dir()
    if args.source:
        src, out = Path(args.source), Path(out)
        if not src.is_dir():
            print(f"auv-cosim build-fmus: --source {args.source!r} is not a folder", file=sys.stderr)
            return 2
        try:   # one FMU folder (it has a slave.py), or every FMU folder under it
            if (src / "slave.py").is_file():
                paths = [out / f"{src.resolve().name}.fmu"]
                if args.force or is_stale(src, paths[0], fmi=args.fmi):
                    build_fmu(src, out, fmi=args.fmi)
            else:
                paths = build_all(out, src, force=args.force, fmi=args.fmi)
        except BuildError as exc:
            print(f"auv-cosim build-fmus: {exc}", file=sys.stderr)
            return 2
        except SyntaxError as exc:     # the slave module does not compile: bad input, like an import error
            print(f"auv-cosim build-fmus: {exc.filename or args.source}: line {exc.lineno}: {exc.msg} (the FMU's "
                  "Python source does not compile; nothing was built)", file=sys.stderr)
            return 2
        if not paths:
            print(f"auv-cosim build-fmus: no FMU folder (a folder with a slave.py) in {args.source!r}", file=sys.stderr)
            return 2
        for path in paths:
            print(f"{path.stem}: {path}")
        return 0
    if args.out and args.fmi == 3:   # an explicit folder holds exactly what was asked for
        paths = {p.stem: p for p in build_all(args.out, force=args.force, fmi=3)}
    else:
        paths = ensure_fmus(out, force=args.force, fmi=args.fmi)
    if args.force:   # same content, same cache entry: a damaged extraction must not outlive a rebuild
        removed = extraction.forget(paths.values())
        if removed:
            print(f"removed {len(removed)} cached extraction(s) of these FMUs")
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0


def _cmd_cache(args) -> int:
    from auvcosim.orchestrator.cosim import extraction

    root = extraction.EXTRACTED.root()
    if args.action == "path":
        print(root)
        return 0
    if args.action == "clean":
        count, size = extraction.clean_cache(root)
        print(f"removed {count} cached extraction(s), {size / 1e6:.1f} MB, from {root}")
        return 0
    entries = extraction.cache_entries(root)
    bad = extraction.verify_cache(root)
    for folder, files in bad.items():
        print(f"damaged: {folder.name}: {', '.join(files[:5])}{' ...' if len(files) > 5 else ''}")
    print(f"{len(entries)} cached extraction(s) in {root}, {len(bad)} damaged"
          + (" (run 'auv-cosim cache clean', or just run: damaged entries are extracted again)" if bad else ""))
    return 1 if bad else 0


def _file_target(args, suffix: str, option: str) -> OutputFile:
    """OUT of export-ssp / export-fmu: it must end in ``suffix`` (``export-fmu mine.toml`` -- OUT forgotten --
    must not replace the scenario by an archive), may not be the scenario, and is checked and locked
    before anything is built."""
    if args.out and not Path(args.out).is_dir() and Path(args.out).suffix.lower() != suffix:
        hint = (" (the one argument given is taken as OUT: give SCENARIO and OUT)" if args.scenario is None else "")
        raise ConfigurationError(f"{option} {args.out!r} must be a {suffix} file{hint}", "output")
    return OutputFile(args.out, option=option, inputs=(args.scenario,))


def _cmd_export(args) -> int:
    with _file_target(args, ".ssp", "OUT.ssp") as target:
        sc = _load(args)
        from auvcosim.orchestrator.auv.auv_system import ensure_fmus
        from auvcosim.orchestrator.auv.runner import scenario_experiment, scenario_system
        from auvcosim.orchestrator.cosim.ssp import export_ssp

        fmus = ensure_fmus(args.fmu_dir, fmi=args.fmi)
        system = scenario_system(sc, fmus)
        exp = scenario_experiment(sc, system)
        path = target.publish(lambda tmp: export_ssp(system, exp, tmp, name=sc.name))
    print(f"wrote {path} (parameter set {sc.name!r} on every component)")
    return 0


def _cmd_export_fmu(args) -> int:
    with _file_target(args, ".fmu", "OUT.fmu") as target:
        sc = _load(args)
        from auvcosim.orchestrator.auv.interop import export_fmu
        from auvcosim.orchestrator.cosim.system import Algorithm

        alg = Algorithm.parse(args.algorithm) if args.algorithm else None
        builds = []       # the FMU is built under its own name in a staging folder, then moved into place
        target.publish(lambda tmp: builds.append(export_fmu(sc, tmp, fmi_version=args.fmi, algorithm=alg,
                                                            fmu_dir=args.fmu_dir)))
    build = builds[0]
    print(f"wrote {target.path}: scenario {sc.name!r}, FMI {args.fmi}, {(alg or sc.algorithm).value} "
          f"(fmu-manipulation-toolbox {build.toolbox_version})")
    for w in build.warnings:
        print(f"  toolbox: {w}")
    return 0


def _cmd_interop(args) -> int:
    out = args.out or "interop"
    target = OutputDir(out, inputs=(args.scenario,))      # checked before anything runs
    sc = _load(args)
    from auvcosim.orchestrator.auv.interop import format_rows, interop

    with target, stop_on_signals():                        # locked while it runs; a signal stops it cleanly
        print(f"scenario {sc.name!r} in every importer installed ({args.duration or sc.mission.duration:g} s):")
        rows = interop(sc, out, duration=args.duration, fmu_dir=args.fmu_dir, step_timeout=args.step_timeout)
        stopped = STOP.signal
    print(format_rows(rows))
    print(f"written: {out}/interop.csv")
    if stopped:
        left = [r.importer for r in rows if r.status == "not run"]
        print(f"auv-cosim interop: interrupted by {stopped}: {len(rows) - len(left)} importers done (in "
              f"interop.csv), not run: {', '.join(left)}", file=sys.stderr)
        return exit_status(stopped)
    bad = [r.importer for r in rows if r.status in ("failed", "timeout")
           or (r.max_rel_diff is not None and not r.max_rel_diff <= args.tolerance)]
    if bad:
        print(f"auv-cosim: {len(bad)} importer(s) failed or differ by more than {args.tolerance:g}: {bad}",
              file=sys.stderr)
        return 1
    return 0


def _cmd_run(args) -> int:
    from dataclasses import replace

    from auvcosim.orchestrator.cosim.system import Algorithm

    sc = _load(args)
    if args.algorithm:
        sc = replace(sc, algorithm=Algorithm.parse(args.algorithm))
    sc, placement = _engine(args, sc)
    formats = tuple(dict.fromkeys([f for f in args.format if f != "csv"] + (["html"] if args.html else [])))
    if args.mcap:                     # checked before anything runs, like --out
        from auvcosim.orchestrator.cosim.formats import require

        require("mcap_ros2", "--mcap")
        check_target(args.mcap, "file", option="--mcap", inputs=(args.scenario,))
    from auvcosim.orchestrator.auv.runner import run_scenario

    progress, close = _progress(f"{sc.name} ({sc.algorithm.value})")
    extra = {"realtime_factor": args.realtime} if args.realtime is not None else {}
    try:
        with stop_on_signals():   # SIGINT / SIGTERM: the run stops at its next step and keeps its rows
            out = run_scenario(sc, args.out, args.fmu_dir, progress=progress, step_timeout=args.step_timeout,
                               fmi=args.fmi, ecos=placement, formats=formats, **extra)
    finally:
        close()
    res = out.result
    if args.mcap and len(res.time):   # what was recorded, also of a run that failed
        from auvcosim.orchestrator.auv.auv_system import signals_and_indices
        from auvcosim.orchestrator.auv.exports import write_mcap

        sig = signals_and_indices(res, sc.mission)[0]
        with OutputFile(args.mcap, option="--mcap", inputs=(args.scenario,)) as target:   # locked while written
            target.publish(lambda tmp: write_mcap(sig, tmp))
        print(f"ROS 2 messages in {args.mcap} (MCAP)")
    steps = f"{len(res.time) - 1} steps" if len(res.time) else "no step"
    engine = "" if placement is None else ", ecos: " + ", ".join(f"{b} {w}" for b, w in res.placement.items())
    print(f"scenario {sc.name!r}: {res.status}, {steps} of {sc.mission.step:g} s "
          f"({sc.algorithm.value}{engine}) in {res.wall_time:.2f} s wall")
    if res.realtime is not None:
        rt = res.realtime
        print(f"real time x{rt.factor:g}: {rt.deadline_misses} deadline misses (max lateness {rt.max_lateness * 1e3:.2f} ms), "
              f"step time {rt.step_time_mean * 1e3:.2f} +- {rt.step_time_std * 1e3:.3f} ms (max {rt.step_time_max * 1e3:.2f} ms)")
    for k, v in out.indices.items():
        print(f"  {k} = {v:.6g}")
    for link in res.links:
        print(f"  link {link['link']}: {link['samples']} samples, {link['delayed']} delayed, {link['late']} late "
              f"(jitter), {link['dropped']} dropped, {link['overtaken']} overtaken")
    if args.out:
        print(f"results in {args.out}/ ({', '.join(p.name for p in out.files)})")
    if res.status == "interrupted":
        print(f"auv-cosim: {res.error}", file=sys.stderr)
        return exit_status(getattr(res, "stopped_by", None))
    if res.status != "ok":
        print(f"auv-cosim: run stopped: {res.error}", file=sys.stderr)
        return 1
    return 0


def _engine(args, sc):
    """``--engine ecos`` (Jacobi only), ``--isolate``, ``--remote``: the scenario and the Placement (None:
    our master)."""
    from dataclasses import replace

    from auvcosim.orchestrator.cosim.proxyfmu import Placement
    from auvcosim.orchestrator.cosim.system import Algorithm

    if args.engine != "ecos":
        if args.isolate or args.remote:
            raise ConfigurationError("--isolate and --remote need --engine ecos", "run options")
        return sc, None
    if args.algorithm == "gauss-seidel":
        raise ConfigurationError("--engine ecos runs Jacobi only (every block steps on the previous step's "
                                 "outputs); drop --algorithm gauss-seidel", "run options")
    if args.fmi != 2:
        raise ConfigurationError("--engine ecos runs the FMI 2.0 builds (proxyfmu has no FMI 3.0)", "run options")
    return replace(sc, algorithm=Algorithm.JACOBI), Placement.parse(args.isolate, args.remote)


def _cmd_serve(args) -> int:
    """``serve``: proxyfmu's booter on this machine, for ``run --engine ecos --remote BLOCK=HOST:PORT``."""
    import shutil
    import time

    from auvcosim.orchestrator.cosim.interrupt import STOP
    from auvcosim.orchestrator.cosim.proxyfmu import Booter, exposure

    out = OutputDir(args.out) if args.out else None     # checked (and later locked) before anything else
    print(f"auv-cosim serve: {exposure(args.port)}", file=sys.stderr)
    if not args.allow_remote:
        print("auv-cosim serve: refusing to start without --allow-remote (limit the port to the simulator's "
              "address with a firewall rule first: docs/hil.md)", file=sys.stderr)
        return EXIT_BAD_INPUT
    with tempfile.TemporaryDirectory(prefix="auvcosim-serve-") as work, stop_on_signals():
        if out is not None:
            out.__enter__()
        try:
            booter = Booter(args.port, work).start()
            print(f"serving proxyfmu's booter on 0.0.0.0:{args.port} (pid {booter.proc.pid}); blocks get ports "
                  f"in 7000-9999; stop with Ctrl-C" + (f" (or after {args.duration:g} s)" if args.duration else ""),
                  flush=True)
            end = time.monotonic() + args.duration if args.duration else None
            try:
                while booter.alive() and STOP.signal is None and (end is None or time.monotonic() < end):
                    time.sleep(0.1)
            finally:
                died, stopped_by = booter.proc.poll(), STOP.signal
                booter.stop()
            if out is not None:
                staging = out.staging_folder()
                for f in Path(work).rglob("*.txt"):
                    shutil.copy2(f, staging / f.name)
                shutil.copy2(Path(work) / "booter.log", staging / "booter.log")
                out.commit()
        finally:
            if out is not None:
                out.__exit__(None, None, None)
    if died is not None:
        print(f"auv-cosim serve: the booter exited by itself with status {died}", file=sys.stderr)
        return EXIT_FAILED
    print(f"stopped{' (' + stopped_by + ')' if stopped_by else ''}; no proxyfmu process left")
    return 0


def _cmd_validate(args) -> int:
    import tempfile

    from auvcosim.orchestrator.cosim.archive import check_archive
    from auvcosim.orchestrator.cosim.integrity import check_fmu_integrity
    from auvcosim.orchestrator.cosim.ssp import load_ssp

    path = Path(args.path)
    if path.suffix == ".ssp":
        with tempfile.TemporaryDirectory() as tmp:
            system, exp = load_ssp(path, tmp)
        print(f"{path}: valid SSP, {len(system.components)} components, {len(system.connections)} connections, "
              f"{exp.stop_time:g} s at {exp.step_size:g} s ({exp.algorithm.value})")
        return 0
    from fmpy.validation import validate_fmu

    check_archive(path)
    problems = check_fmu_integrity(path) + validate_fmu(str(path))
    if problems:
        print(f"{path}: {len(problems)} problem(s)", file=sys.stderr)
        for p in problems:
            print(f"  - {p}", file=sys.stderr)
        return 1
    print(f"{path}: valid FMU")
    return 0


def _cmd_reproduce(args) -> int:
    if args.dof == 6:
        return _cmd_reproduce6(args)
    target = OutputDir(args.out)       # checked before anything runs (or is imported)
    from auvcosim.orchestrator.study.reproduce import ReproduceConfig, reproduce

    cfg = ReproduceConfig(seeds=20 if args.seeds is None else args.seeds, workers=args.workers,
                          step_timeout=args.step_timeout)
    with target, stop_on_signals():    # locked while it runs; a signal stops it cleanly
        progress, close = _progress("reproduce")
        try:
            summary = reproduce(args.out, cfg, args.fmu_dir, progress=progress)
        finally:
            close()
    if summary.get("interrupted"):
        return _study_interrupted(args.out, summary)
    t1, t2 = summary["tables"]["paper/t1"], summary["tables"]["paper/t2deg"]
    print(f"reproduction written to {args.out}/ in {summary['wall_time_s']:.1f} s ({summary['jobs']} co-simulations)")
    return _print_tables(args.out, (("Table 1 (no noise)", t1), ("Table 2 (noise, yaw Gamma in degrees)", t2)), 8,
                         sorted(summary["failed_jobs"]))


def _print_tables(out, tables, label_width: int, failed) -> int:
    """A study's Tables 1-2 after the run (both DOF sets): each title, the four cases' header and its rows;
    where the report is; the failed runs (exit 1) if any."""
    for title, rows in tables:
        print(title)
        print(f"{'':{label_width}}{'ASB adapt.':>12}{'ASB perf.':>12}{'DCAL adapt.':>12}{'DCAL perf.':>12}")
        for row, cells in rows.items():
            print(f"{row:<{label_width}}" + "".join(f"{c:>12.12}" for c in cells))
    print(f"report: {out}/report.md")
    if failed:
        print(f"auv-cosim: {len(failed)} runs failed: {failed}", file=sys.stderr)
        return 1
    return 0


def _study_interrupted(out, summary: dict) -> int:
    """A study stopped by a signal: say what was kept and what was not done; 128 + the signal."""
    left = summary["not_done"]
    print(f"auv-cosim reproduce: interrupted by {summary['interrupted']} after {summary['wall_time_s']:.1f} s: "
          f"what finished is in {out}/{summary['files'][0]} (marked interrupted), {len(left)} runs not done "
          f"(listed in {out}/{summary['files'][1]})", file=sys.stderr)
    return exit_status(summary["interrupted"])


def _cmd_reproduce6(args) -> int:
    target = OutputDir(args.out)       # checked before anything runs
    from auvcosim.orchestrator.study import reproduce6 as r6

    cfg = r6.Reproduce6Config(seeds=20 if args.seeds is None else args.seeds, workers=args.workers,
                              step_timeout=args.step_timeout)
    with target, stop_on_signals():    # locked while it runs; a signal stops it cleanly
        progress, close = _progress("reproduce --dof 6")
        try:
            summary = r6.reproduce6(args.out, cfg, args.fmu_dir, progress=progress)
        finally:
            close()
    if summary.get("interrupted"):
        return _study_interrupted(args.out, summary)
    print(f"6-DOF study written to {args.out}/ in {summary['wall_time_s']:.1f} s ({summary['cosimulations']} co-simulations)")
    return _print_tables(args.out, (("Table 1 (no noise)", summary["tables"]["table1"]),
                                    ("Table 2 (noise)", summary["tables"]["table2"])), 21, summary["failed"])


def _lazy(module: str, name: str):
    """``module.name`` as a function that imports ``module`` when it is first called."""
    def call(*args, **kwargs):
        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    call.__name__ = call.__qualname__ = name
    return call


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose arguments may be declared by another module, added when the parser is
    first used (``deferred(parser)``): the top-level help and the other commands never import it."""

    deferred = None

    def _declare(self) -> None:
        if self.deferred is not None:
            declare, self.deferred = self.deferred, None
            declare(self)

    def parse_known_args(self, args=None, namespace=None):
        self._declare()
        return super().parse_known_args(args, namespace)

    def format_help(self):
        self._declare()
        return super().format_help()

    def format_usage(self):
        self._declare()
        return super().format_usage()

    def error(self, message):
        """A bad option is one line naming it, the value and the allowed range (exit 2), as every other
        refusal of bad input; the usage is one ``--help`` away."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Version(argparse.Action):
    """``--version``: the distribution's version (``auvcosim.orchestrator.__version__``, which pyproject.toml
    reads: no metadata scan, which costs 0.1 s)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from auvcosim.orchestrator import __version__

        print(f"auv-cosim {__version__}")
        parser.exit()


def _mission_arguments(p) -> None:
    from auvcosim.models.npsauv6 import SIXDOF_SET, Plant6
    from auvcosim.models.params import PARAMETER_SET_NAMES
    from auvcosim.orchestrator.auv.layout import DOF_CHOICES
    from auvcosim.orchestrator.auv.mission import ControllerCase, ObserverKind

    p.add_argument("--case", default="all", choices=["all"] + [c.key for c in ControllerCase],
                   help="controller case (default: all: the paper's four and the PD baseline)")
    p.add_argument("--dof", type=int, default=3, choices=DOF_CHOICES,
                   help="3: the planar loop (default); 6: the 6-DOF code path -- the diving mission of the 6-DOF "
                        "NPS AUV II, or with a 3-DOF --parameter-set its planar mission")
    p.add_argument("--parameter-set", default=None, choices=list(PARAMETER_SET_NAMES) + [SIXDOF_SET],
                   help=f"vehicle parameter set (default: paper; with --dof 6: {SIXDOF_SET}, the 6-DOF NPS AUV II)")
    p.add_argument("--plant", default=None, choices=[p.value for p in Plant6],
                   help="with --dof 6 and the 6-DOF set: integrate the Appendix-A model (default) or the full "
                        "Healey & Lienard equations (the true vehicle)")
    p.add_argument("--noise", action="store_true", help="add the measurement noise (51)-(54)")
    p.add_argument("--seed", type=limits.count(0, 2**32 - 1), default=None, help="with --noise: noise seed (default 0)")
    p.add_argument("--observer", default="none", choices=["none"] + [k.value for k in ObserverKind],
                   help="estimate u, v with an observer from positions and accelerations (default: measured u, v)")
    p.add_argument("--position-noise", type=limits.number(0.0, limits.MAX_NOISE_BOUND, low_open=False), default=None,
                   metavar="M",
                   help="with --noise: bound of the position noise in m (the observer study uses 1.0)")
    p.add_argument("--duration", type=limits.duration, default=400.0, help="mission length in s (default 400)")
    p.add_argument("--json", metavar="FILE", help="also write the indices to FILE as JSON")


def _build_arguments(p) -> None:
    p.add_argument("--out", metavar="DIR", help="output folder (default: $AUVCOSIM_FMU_DIR or ~/.cache/auv-cosim/fmus)")
    p.add_argument("--force", action="store_true", help="rebuild even if up to date")
    p.add_argument("--fmi", type=int, choices=limits.FMI_VERSIONS, default=2,
                   help="FMI version: 2 (pythonfmu, the default) or 3 (pythonfmu3; default folder: the fmi3/ "
                        "sub-folder of the FMU folder)")
    p.add_argument("--source", metavar="DIR", help="build the FMU folder DIR (a folder with a slave.py), or every "
                   "FMU folder under DIR, instead of the project's (see docs/your-controller.md)")
    p.add_argument("--scenario", metavar="FILE", help="build the five FMUs of this scenario's DOF set with its "
                   "parameters as their start values (in modelDescription.xml and in the FMUs' own defaults), so a host that sets no "
                   "parameters runs the scenario; needs --out")


def _export_fmu_arguments(p) -> None:
    from auvcosim.orchestrator.cosim.system import Algorithm

    p.add_argument("scenario", nargs="?", metavar="SCENARIO", help="scenario TOML file (default: the default mission)")
    p.add_argument("out", metavar="OUT.fmu", help="FMU to write")
    p.add_argument("--fmi", type=int, choices=limits.FMI_VERSIONS, default=2, help="FMI version of the container's own interface "
                   "(the FMUs inside stay FMI 2.0; default 2)")
    p.add_argument("--algorithm", choices=[a.value for a in Algorithm], help="how the container steps the FMUs: "
                   "gauss-seidel (its sequential mode, causal order) or jacobi (its parallel mode); default: the "
                   "scenario's")
    p.add_argument("--fmu-dir", metavar="DIR", help="where the FMUs are built (default as for build-fmus)")


def _interop_arguments(p) -> None:
    p.add_argument("scenario", nargs="?", metavar="SCENARIO", help="scenario TOML file (default: the default mission)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: ./interop)")
    p.add_argument("--duration", type=limits.duration, metavar="S", help="simulated time (default: the scenario's)")
    p.add_argument("--tolerance", type=limits.number(0.0, 1.0, low_open=False), default=1e-9,
                    help="largest relative difference accepted (default 1e-9)")
    p.add_argument("--fmu-dir", metavar="DIR", help="where the FMUs are built (default as for build-fmus)")
    limits.add_step_timeout(p)



def _scenario_arguments(p, export: bool) -> None:
    """``run`` (export False) and ``export-ssp`` (True): a scenario and how its system runs or is written."""
    from auvcosim.orchestrator.cosim.system import Algorithm

    p.add_argument("scenario", nargs="?", metavar="SCENARIO", help="scenario TOML file (default: the default mission)")
    if export:
        p.add_argument("out", metavar="OUT.ssp", help="archive to write")
    else:
        p.add_argument("--algorithm", choices=[a.value for a in Algorithm], help="master algorithm (default: the "
                       "scenario's, gauss-seidel)")
        p.add_argument("--out", metavar="DIR", help="write results.csv, indices.json and plots into DIR")
        p.add_argument("--format", action="append", default=[], choices=["csv", "mat"],
                       help="also write the results in this format into DIR: mat = results.mat (MATLAB: "
                            "one variable per signal, time, eta/nu/tau, the indices and the scenario as "
                            "structs); csv (results.csv) is always written; repeatable")
        p.add_argument("--html", action="store_true",
                       help="also write results.html into DIR: every signal, interactive, offline (needs "
                            "plotly: pip install 'auv-cosim[html]')")
        p.add_argument("--mcap", metavar="FILE",
                       help="write the run as ROS 2 messages (nav_msgs/Odometry, geometry_msgs/WrenchStamped, "
                            "...) in the MCAP file FILE (needs mcap-ros2-support: pip install 'auv-cosim[ros2]'; "
                            "docs/outputs.md)")
        p.add_argument("--step-timeout", type=limits.step_timeout, metavar="S",
                       help="run the FMUs in a watched child process and stop the run when one FMI call takes "
                            "longer than S seconds (a hung FMU); partial results are kept")
        p.add_argument("--realtime", nargs="?", type=limits.number(0.0, limits.MAX_REALTIME), const=1.0,
                       metavar="FACTOR",
                       help="pace steps to the wall clock (FACTOR x real time, default 1) and report deadline "
                            "misses and step-time jitter (also in indices.json)")
        p.add_argument("--engine", choices=["auv-cosim", "ecos"], default="auv-cosim",
                       help="auv-cosim: our master (default); ecos: the scenario's SSP in ecos (Jacobi), "
                            "results equal to --algorithm jacobi (docs/hil.md)")
        p.add_argument("--isolate", action="store_true",
                       help="with --engine ecos: every block in its own proxyfmu process")
        p.add_argument("--remote", action="append", default=[], metavar="BLOCK=HOST:PORT",
                       help="with --engine ecos: run BLOCK on the booter at HOST:PORT (auv-cosim serve there); "
                            "repeatable")
    p.add_argument("--fmu-dir", metavar="DIR", help="where the FMUs are built (default as for build-fmus)")
    p.add_argument("--fmi", type=int, choices=limits.FMI_VERSIONS, default=2,
                   help="run the FMI 2.0 (default) or the FMI 3.0 builds of the FMUs")


def _serve_arguments(p) -> None:
    p.add_argument("--port", type=limits.count(1, 32767), required=True, help="the booter's TCP port (1..32767)")
    p.add_argument("--allow-remote", action="store_true",
                    help="start although the port is open to anyone who can reach it (see the firewall rule)")
    p.add_argument("--duration", type=limits.duration, metavar="S", help="stop by itself after S seconds")
    p.add_argument("--out", metavar="DIR", help="keep the booter's and its blocks' logs in DIR at exit")


def _reproduce_arguments(p) -> None:
    from auvcosim.orchestrator.auv.layout import DOF_CHOICES

    p.add_argument("--out", default="reproduction", metavar="DIR", help="output folder (default: ./reproduction)")
    p.add_argument("--dof", type=int, default=3, choices=DOF_CHOICES,
                   help="3: the paper's planar study (default); 6: the 6-DOF study of the diving NPS AUV II "
                        "(tables, robustness, drift, figures, report)")
    p.add_argument("--seeds", type=limits.count(2, limits.MAX_SEEDS), default=None,
                   help="noise seeds of the Monte Carlo table (default 20)")
    p.add_argument("--workers", type=limits.workers, default=None,
                   help="worker processes (default: CPU count)")
    limits.add_step_timeout(p)
    p.add_argument("--fmu-dir", metavar="DIR", help="where the FMUs are built (default as for build-fmus)")


def _cache_arguments(p) -> None:
    p.add_argument("action", choices=["verify", "clean", "path"])


def _validate_arguments(p) -> None:
    p.add_argument("path", metavar="PATH")





def _commands():
    """Every command: its name, one-line help, description, the function that declares its arguments (called
    when the command is parsed or its help is asked for: ``auv-cosim --help`` declares none of them, so it
    imports no numpy) and the function that runs it."""
    return (
    ('mission',
     'run the default way-point mission in-process (no FMI) and print the J indices',
     "Run the default way-point mission in-process (guidance -> controller -> plant at 2 Hz, no FMI) for the paper's "
     'controller cases and print J_uv, J_r, J_psi, J_tau (800 samples for the default 400 s).',
     _mission_arguments, _cmd_mission),
    ('build-fmus',
     'build every FMU of fmus/, FMI 2.0 or 3.0 (only missing or stale ones)',
     'Build the FMUs of fmus/ (3-DOF and 6-DOF) with pythonfmu (FMI 2.0) or pythonfmu3 (FMI 3.0) and normalise them '
     '(validated, reproducible). Missing or stale FMUs only, unless --force.',
     _build_arguments, _cmd_build),
    ('export-fmu',
     'the closed loop of a scenario as one FMU (FMU Container)',
     "Export the scenario's system as an SSP archive and pack it into one co-simulation FMU with "
     "fmu-manipulation-toolbox's FMU Container: outputs the mission signals (true state, measurements, desired "
     "states, tau, theta^, observer estimates), exposes the parameters worth tuning, starts from the scenario's "
     'values. Without SCENARIO the default mission.',
     _export_fmu_arguments, _cmd_export_fmu),
    ('interop',
     'run a scenario in every co-simulation importer installed and compare',
     'Run one scenario in our Gauss-Seidel and Jacobi masters, libcosim, ecos and fmpy.ssp (the exported SSP), and '
     'the closed loop as one FMU in fmpy, libcosim, ecos and a plain C host; compare each with the reference run of '
     'matching semantics; write DIR/interop.csv and print it. An importer that is not installed is listed as skipped '
     'with its install command. Exit status 1 if one fails or differs by more than --tolerance.',
     _interop_arguments, _cmd_interop),
    ('run',
     'co-simulate a scenario through the FMUs of its DOF set',
     'co-simulate a scenario through the FMUs of its DOF set. Without SCENARIO the documented default mission runs '
     '(docs/cosimulation.md).',
     functools.partial(_scenario_arguments, export=False), _cmd_run),
    ('export-ssp',
     'write the AUV system of a scenario as an SSP 1.0 archive',
     'write the AUV system of a scenario as an SSP 1.0 archive. Without SCENARIO the documented default mission runs '
     '(docs/cosimulation.md).',
     functools.partial(_scenario_arguments, export=True), _cmd_export),
    ('serve',
     "run proxyfmu's booter here, for run --engine ecos --remote on another machine",
     "Start proxyfmu's booter (proxyfmu boot --port PORT) with the environment pythonfmu FMUs need. It listens on "
     'every interface with no authentication: anyone who reaches the port can run code on this machine; it refuses to'
     ' start without --allow-remote. Limit the port with a firewall rule (docs/hil.md).',
     _serve_arguments, _cmd_serve),
    ('reproduce',
     "reproduce the paper's Tables 1-2 and figures through the FMUs",
     "Run the paper's four controller cases with and without noise for both parameter sets, the drift study, the "
     'modifications, the observer study and a Monte Carlo over noise seeds through the FMUs, and write table1.csv, '
     'table2.csv, the figures and report.md into DIR.',
     _reproduce_arguments, _cmd_reproduce),
    ('bench',
     'measure the performance figures (one run, medians, ratios)',
     'Measure cosim_over_inprocess, master_over_libcosim, realtime_factor, the per-step breakdown, reproduce_seconds '
     'and sweep_efficiency on this machine, each the median of several repetitions, and print them beside their '
     'targets.',
     _lazy("auvcosim.orchestrator.study.bench", "add_bench_arguments"), _lazy("auvcosim.orchestrator.study.bench", "bench_command")),
    ('sweep',
     'run a Monte Carlo over seeds and/or a parameter grid',
     'Run a sweep spec (TOML: a base scenario plus seeds and/or a [grid] of dotted keys) through the FMUs on a local '
     'process pool, or on a Dask distributed cluster with --scheduler; one CSV row per run.',
     _lazy("auvcosim.orchestrator.auv.sweep", "add_sweep_arguments"), _lazy("auvcosim.orchestrator.auv.sweep", "sweep_command")),
    ('compare',
     'run controllers side by side on one scenario through the FMUs',
     "Run one scenario (default: the reproduction's) once per controller -- built-in cases or your controller FMUs "
     '(label=path.fmu) -- through the FMUs, optionally over noise seeds, and write compare.csv (J_uv, J_r, J_psi, '
     'J_tau per controller), figures and compare.md. A controller FMU that does not fit the controller interface '
     '(docs/controller-interface.md) is refused before anything runs.',
     _lazy("auvcosim.orchestrator.study.compare", "add_compare_arguments"), _lazy("auvcosim.orchestrator.study.compare", "compare_command")),
    ('hil-study',
     'what a delayed, jittery, lossy controller -> plant link does to the laws',
     'Run ASB and DCAL (adaptive and perfect) and PD through the FMUs with the controller -> plant link delayed by 0,'
     ' 1, 2, ... steps, with jitter and with drops, without and with noise, on a process pool; set the delay at which'
     ' each law loses the mission beside the delay margin of the linearised loop; write hil.csv, margins.csv, figures'
     ' and report.md (docs/hil-study.md).',
     _lazy("auvcosim.orchestrator.study.hil", "add_hil_arguments"), _lazy("auvcosim.orchestrator.study.hil", "hil_command")),
    ('cache',
     'check or empty the cache of extracted FMUs',
     "The extracted FMUs shared by all runs of this user: 'verify' hashes every file of every entry against the "
     "record made at extraction (exit 1 if one differs), 'clean' removes them all (they are extracted again when "
     "needed), 'path' prints the cache folder.",
     _cache_arguments, _cmd_cache),
    ('validate',
     'check an FMU (.fmu) or an SSP archive (.ssp)',
     "Validate an FMU with fmpy's checks, or an SSP archive against the SSP schema and its components' interfaces. "
     'Exit status 0 when valid.',
     _validate_arguments, _cmd_validate),
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="auv-cosim",
        description="FMI 2.0 / 3.0 co-simulation testbed reproducing Fossen & Fjellstad's comparison of the ASB "
                    "and DCAL adaptive controllers on the NPS AUV II (3 and 6 DOF).")
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, helptext, description, declare, func in _commands():
        command = sub.add_parser(name, help=helptext, description=description)
        command.deferred = declare
        command.set_defaults(func=func)
    return parser


def command_parsers(parser: argparse.ArgumentParser | None = None) -> dict:
    """Every command's parser by name, its arguments declared (for what reads the options: docs, tests)."""
    parser = parser or build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    for command in commands.values():
        command._declare()
    return dict(commands)


class _Terminated(BaseException):
    """SIGTERM outside a run (within one, the run stops by itself and reports it)."""


def _terminated(signum, frame):
    raise _Terminated()


class _PipeSafe:
    """stdout for a command: when the reader goes away (``auv-cosim ... | head -1``) the rest of the output
    is dropped (the stream is pointed at /dev/null) and the command goes on: its files are written, its
    exit status is its own. Without this a print raises BrokenPipeError in the middle of the work."""

    def __init__(self, stream):
        self._stream = stream
        self.broken = False

    def write(self, text):
        if not self.broken:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._drop()
        return len(text)

    def flush(self):
        if not self.broken:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._drop()

    def _drop(self) -> None:
        self.broken = True
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass

    def __getattr__(self, name):
        return getattr(self._stream, name)


def main(argv=None) -> int:
    if signal.getsignal(signal.SIGINT) is _loading_interrupted:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:       # a bad option (argparse printed why) is bad input: 2; --help exits 0
        if exc.code in (0, None):
            raise
        return EXIT_BAD_INPUT
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    previous = None
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        previous = signal.signal(signal.SIGTERM, _terminated)
    stdout, sys.stdout = sys.stdout, _PipeSafe(sys.stdout)
    STOP.last = None
    try:
        return _dispatch(args)
    finally:
        sys.stdout = stdout
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _dispatch(args) -> int:
    try:
        return args.func(args)
    except (ConfigurationError, ArchiveError, ModelError) as exc:     # bad input: nothing ran
        print(f"auv-cosim: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CosimError as exc:                            # a run or its output failed
        print(f"auv-cosim: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:                            # outside a run (a run stops by itself)
        print("auv-cosim: interrupted (SIGINT)", file=sys.stderr)
        return 128 + signal.SIGINT
    except _Terminated:
        print("auv-cosim: interrupted (SIGTERM)", file=sys.stderr)
        return 128 + signal.SIGTERM
    except OSError as exc:
        where = f" {exc.filename!r}" if exc.filename else ""
        print(f"auv-cosim: error:{where} {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED
    except Exception as exc:  # noqa: BLE001 -- the contract is one message, never a traceback
        if STOP.last is not None or STOP.signal is not None:   # a half-done step after a signal: the interruption
            name = STOP.signal or STOP.last
            print(f"auv-cosim: interrupted ({name})", file=sys.stderr)
            return exit_status(name)
        import traceback

        log = Path(tempfile.gettempdir()) / f"auv-cosim-error-{os.getpid()}.txt"
        try:
            log.write_text(traceback.format_exc())
            where = f" (traceback in {log})"
        except OSError:
            where = ""
        print(f"auv-cosim: internal error: {type(exc).__name__}: {exc}{where}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
