"""Running ``auv-cosim`` in a subprocess, signalling it and checking that it left nothing behind, and a stdout
whose reader has gone (shared by test_reliability_round3.py and test_command_matrix.py)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def cli_env(fmu_dir: Path, tmpdir: Path) -> dict:
    tmpdir.mkdir(parents=True, exist_ok=True)
    return dict(os.environ, AUVCOSIM_FMU_DIR=str(fmu_dir), PYTHONDONTWRITEBYTECODE="1", TMPDIR=str(tmpdir))


def live_processes(tmpdir: Path) -> list:
    """Live (not zombie) processes started for a command run with TMPDIR=tmpdir (or a folder in it: what
    a child given a private $TMPDIR inside the command's starts, e.g. interop's C host)."""
    mine, inside = f"TMPDIR={tmpdir}".encode(), f"TMPDIR={tmpdir}/".encode()
    found = []
    for env in Path("/proc").glob("[0-9]*/environ"):
        try:
            if any(v == mine or v.startswith(inside) for v in env.read_bytes().split(b"\0")):
                state = (env.parent / "stat").read_text().rsplit(")", 1)[1].split()[0]
                if state != "Z":
                    found.append(int(env.parent.name))
        except (OSError, IndexError):
            continue
    return found


def kill_and_wait_for_none_alive(proc, tmpdir: Path, within: float = 5.0) -> None:
    """``kill -9`` the command ``proc`` (run with TMPDIR=tmpdir), then assert that every process it started
    is gone within ``within`` seconds (its children die with it)."""
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + within
    while live_processes(tmpdir) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not live_processes(tmpdir), live_processes(tmpdir)


def leftovers(tmpdir: Path) -> list:
    """What a command left in its $TMPDIR besides the shared FMU extraction cache."""
    return sorted(p.name for p in tmpdir.iterdir() if not p.name.startswith("auvcosim-fmu-cache-"))


def loaded(tmpdir: Path, library: str) -> bool:
    """A live process of the command run with TMPDIR=tmpdir has mapped a file whose path holds ``library``
    (an FMU's model identifier: the FMU is loaded)."""
    for pid in live_processes(tmpdir):
        try:
            if library in Path(f"/proc/{pid}/maps").read_text():
                return True
        except OSError:
            continue
    return False


def stepping(tmpdir: Path) -> bool:
    """A process of the command has loaded the controller FMU (the last one instantiated): runs are under way."""
    return loaded(tmpdir, "AuvController")


def signal_command(argv, fmu_dir, tmp: Path, sig, delay: float, group: bool = True):
    """Start ``auv-cosim argv`` in its own session; once its co-simulations run (:func:`stepping`, at most
    90 s) wait ``delay`` s more and send ``sig`` (to the whole process group, as a terminal's Ctrl-C does,
    when ``group``); return (rc, stdout, stderr, seconds to exit after the signal, its TMPDIR)."""
    tmpdir = tmp / "tmpdir"
    proc = subprocess.Popen([sys.executable, "-m", "auvcosim.orchestrator.cli", *map(str, argv)], cwd=tmp,
                            env=cli_env(fmu_dir, tmpdir), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while not stepping(tmpdir) and proc.poll() is None and time.monotonic() - t0 < 90:
        time.sleep(0.05)
    time.sleep(delay)
    sent = time.monotonic()
    try:
        (os.killpg if group else os.kill)(proc.pid, sig)
    except ProcessLookupError:
        pass
    out, err = proc.communicate(timeout=120)
    waited = time.monotonic() - sent
    deadline = time.monotonic() + 3.0
    while live_processes(tmpdir) and time.monotonic() < deadline:
        time.sleep(0.05)
    return proc.returncode, out, err, waited, tmpdir


def assert_clean_interrupt(rc, out, err, waited, tmpdir, sig, grace=8.0):
    assert rc == 128 + sig, (rc, err[-2000:])
    for bad in ("Traceback", "KeyboardInterrupt", "fatal", "internal error"):
        assert bad not in err, err[-2000:]
    assert waited < grace, waited
    assert not live_processes(tmpdir), "processes left"
    assert not [x for x in leftovers(tmpdir) if x.startswith(("ecos_", "tmp", "auvcosim-watch", "pymp"))], \
        leftovers(tmpdir)


class ClosedPipe:
    """A stdout whose reader has gone (every write raises BrokenPipeError, as after ``| head -1``)."""

    def write(self, text):
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self):
        raise BrokenPipeError(32, "Broken pipe")

    def fileno(self):
        raise OSError("no file descriptor")
