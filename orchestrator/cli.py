"""Command line entry point ``auv-cosim``."""
import sys


def main(argv=None) -> int:
    print("auv-cosim: not yet", file=sys.stderr)
    return 2
