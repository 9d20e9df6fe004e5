"""Command-line values checked where they are parsed: every count has a limit, every number is finite.

Argparse ``type=`` functions: a value out of range is refused before anything runs, with the option's
name, the value and the allowed range (argparse prints ``error: argument --seeds: ...`` and exits 2).
The commands that run many co-simulations share :func:`add_step_timeout` (``--step-timeout``)."""
from __future__ import annotations

import argparse
import math

#: the FMI versions the commands build, run and export (--fmi)
FMI_VERSIONS = (2, 3)
#: most worker processes a command may start
MAX_WORKERS = 256
#: most noise seeds of one Monte Carlo (reproduce, compare)
MAX_SEEDS = 10_000
#: largest real-time factor (--realtime: pace steps to FACTOR x the wall clock; beyond, no pacing is felt)
MAX_REALTIME = 1.0e6
#: largest position-noise bound [m] (--position-noise; the observer study uses 1 m)
MAX_NOISE_BOUND = 1.0e3
#: longest simulated time a command line and a mission accept [s] (auv/closed_loop.MAX_DURATION)
MAX_DURATION = 1.0e6
#: most seconds of wall time one FMI call may be given by --step-timeout (a day)
MAX_STEP_TIMEOUT = 86_400.0


def count(low: int, high: int):
    """An integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} must be an integer in [{low}, {high}]") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{value} must be an integer in [{low}, {high}]")
        return value

    parse.__name__ = "integer"
    return parse


def number(low: float, high: float = math.inf, low_open: bool = True, high_open: bool = False):
    """A finite float in (low, high] (``low_open``/``high_open`` choose the ends); NaN and inf refused."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} must be a finite number") from None
        lo_ok = value > low if low_open else value >= low
        hi_ok = value < high if high_open else value <= high
        if not (math.isfinite(value) and lo_ok and hi_ok):
            rng = (("(" if low_open else "[") + f"{low:g}, " + (f"{high:g}" if math.isfinite(high) else "inf")
                   + (")" if high_open or not math.isfinite(high) else "]"))
            raise argparse.ArgumentTypeError(f"{text} must be a finite number in {rng}")
        return value

    parse.__name__ = "number"
    return parse


#: --workers N
workers = count(1, MAX_WORKERS)
#: --step-timeout S
step_timeout = number(0.0, MAX_STEP_TIMEOUT)
#: --duration S
duration = number(0.0, MAX_DURATION)


def add_step_timeout(parser) -> None:
    """``--step-timeout S`` on a command that runs co-simulations (see :func:`.watchdog.run_maybe_watched`)."""
    parser.add_argument("--step-timeout", type=step_timeout, default=None, metavar="S",
                        help="run each co-simulation in a watched child process and stop it when one FMI call "
                             "takes longer than S seconds (a hung FMU costs only its run, named)")
