"""Command line entry point ``auv-cosim``.

Verbs (more arrive with the co-simulation master):

- ``auv-cosim mission`` -- run the default way-point mission in-process (no FMI) for the paper's
  four controller cases and print the J indices.
"""
from __future__ import annotations

import argparse
import json
import sys

from auvcosim.models.errors import ModelError


def _cmd_mission(args) -> int:
    from auvcosim.models import sensors as sn
    from auvcosim.orchestrator.closed_loop import ControllerCase, MissionConfig, run_closed_loop

    noise = sn.SensorConfig(seed=args.seed) if args.noise else sn.NO_NOISE
    if args.position_noise and args.noise:
        noise = noise.with_values(bound_x=args.position_noise, bound_y=args.position_noise)
    base = MissionConfig(parameter_set=args.parameter_set, sensors=noise, duration=args.duration,
                         observer=args.observer if args.observer != "none" else "nonlinear",
                         use_observer=args.observer != "none")
    cases = list(ControllerCase) if args.case == "all" else [ControllerCase[args.case.upper()]]
    rows = {}
    print(f"in-process mission: parameter set {args.parameter_set!r}, noise {'on (seed %d)' % args.seed if args.noise else 'off'}, "
          f"observer {base.observer.value if base.use_observer else 'not used'}, {base.duration:g} s at {1 / base.step:g} Hz, {base.n_steps} samples")
    print(f"{'case':<16}{'J_uv (m/s)^2':>14}{'J_r (deg/s)^2':>15}{'J_psi deg^2':>13}{'J_tau 1e6':>12}{'wall s':>8}")
    for case in cases:
        res = run_closed_loop(base.with_case(case))
        J = res.indices
        rows[case.name.lower()] = dict(J, wall_time_s=res.wall_time)
        print(f"{case.label:<16}{J['J_uv']:>14.4e}{J['J_r']:>15.4e}{J['J_psi']:>13.4e}{J['J_tau']:>12.4e}"
              f"{res.wall_time:>8.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="auv-cosim",
        description="FMI 2.0 co-simulation testbed reproducing Fossen & Fjellstad's comparison of the ASB and "
                    "DCAL adaptive controllers on the NPS AUV II.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    m = sub.add_parser("mission", help="run the default way-point mission in-process (no FMI) and print the J indices",
                       description="Run the default way-point mission in-process (guidance -> controller -> plant "
                                   "at 2 Hz, no FMI) for the paper's controller cases and print J_uv, J_r, J_psi, "
                                   "J_tau over 800 samples.")
    m.add_argument("--case", default="all", choices=["all", "asb_adaptive", "asb_perfect", "dcal_adaptive",
                                                     "dcal_perfect"], help="controller case (default: all four)")
    m.add_argument("--parameter-set", default="paper", choices=["paper", "healey_lienard"],
                   help="vehicle parameter set (default: paper)")
    m.add_argument("--noise", action="store_true", help="add the measurement noise (51)-(54)")
    m.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    m.add_argument("--observer", default="none", choices=["none", "nonlinear", "kalman", "acc-filter"],
                   help="estimate u, v with an observer from positions and accelerations (default: measured u, v)")
    m.add_argument("--position-noise", type=float, default=0.0, metavar="M",
                   help="with --noise: bound of the position noise in m (the observer study uses 1.0)")
    m.add_argument("--duration", type=float, default=400.0, help="mission length in s (default 400)")
    m.add_argument("--json", metavar="FILE", help="also write the indices to FILE as JSON")
    m.set_defaults(func=_cmd_mission)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except ModelError as exc:
        print(f"auv-cosim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
