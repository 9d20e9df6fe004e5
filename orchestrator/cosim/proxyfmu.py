"""Blocks in their own processes or on other machines: an SSP run in ecos through its ``proxyfmu``.

ecos (``ecospy``) runs an SSP archive as an independent Jacobi master; a component whose ``source`` is
``proxyfmu://localhost?file=PATH`` runs in its own ``proxyfmu`` process on this machine (a Unix socket),
one whose source is ``proxyfmu://HOST:PORT?file=PATH`` is sent over TCP to the booter at HOST:PORT
(``proxyfmu boot --port PORT``), which starts a ``proxyfmu`` process for it there and hands back that
process's own port (the booter picks a free one in :data:`INSTANCE_PORTS`).

* :class:`Placement` -- where each block runs (in-process, isolated, remote), parsed from the command
  line's ``--isolate`` and ``--remote BLOCK=HOST:PORT``.
* :func:`proxyfmu_program` -- the ``proxyfmu`` binary of the ecospy wheel has no execute bit: it is
  copied once into a per-user cache with the bit set (named by its content's SHA-256).
* :func:`proxy_environment` -- the environment a ``proxyfmu`` process needs for pythonfmu FMUs (a C++
  host: libpython preloaded, this Python's home and site-packages, see :func:`.hosts.c_host_env`) and
  the cached program first on PATH, where ecos looks for it.
* :func:`run_ecos` -- the run: the system exported as an SSP (:func:`.ssp.export_ssp`, one parameter
  set named ``parameter_set``), its component sources pointed at their placement, run in ecos in a
  child process (its own process group, so every ``proxyfmu`` process it starts goes with it) that
  streams each recorded row to this process. ecos steps one communication step per call; with
  ``exp.realtime_factor`` the child paces those calls against absolute deadlines (step k due at
  ``start + k * step_size / factor``) and counts the steps that end after theirs.
* :class:`Booter` -- the booter as a child process of ours (``auv-cosim serve``), stopped with its group.

What ecos does not check, this module does. ecos ignores every FMI status and every failed transfer
of a proxied block (it logs "Failed to read data from client" and goes on with stale values), so after
every step the child polls the socket of each proxied block: a peer that closed (its process died,
was killed, or its machine's booter was stopped) ends the run with :class:`BlockLost` naming the block,
where it ran and the simulation time; the rows before that step are kept. A step that does not come
back within ``step_timeout`` (a hung FMU, a stopped process, a lost network) is a
:class:`BlockTimeout`: the child is killed with its group; the block is the one whose socket the
stepping thread waits on (read from ``/proc``). ecos's own FMI status checks are absent: a discard or
an error from an FMU is not seen by ecos (our master stops on it); non-finite recorded values are.

The child's working folder (the SSP, ``ecos.log``, proxyfmu's ``logs/``) is removed after the run; with
the environment variable ``AUVCOSIM_KEEP_ECOS_DIR`` set it is kept, for debugging.
"""
from __future__ import annotations

import hashlib
import math
import multiprocessing as mp
import os
import re
import select
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from .errors import ConfigurationError, CosimError, Interrupted, SimulationError
from .fmu_paths import safe_temp_root
from .hosts import HostMissing, c_host_env, require
from .interrupt import STOP, stop_on_signals
from .output import process_alive
from .pool import die_with_parent
from .system import CosimResult, Experiment, RealtimeStats, RunStatus, System, recorded_variables

#: the ports a booter gives its proxyfmu processes (proxyfmu's tool/proxyfmu.cpp: 7000-9999)
INSTANCE_PORTS = (7000, 9999)
#: how long starting and initialising every block may take (a proxied pythonfmu FMU: 2-3 s each)
START_TIMEOUT = 120.0
#: the step timeout of a run with proxied blocks when none is given (s wall, at least 10 steps' time)
DEFAULT_STEP_TIMEOUT = 30.0
_LOST_EVENTS = select.POLLHUP | select.POLLERR | select.POLLNVAL | getattr(select, "POLLRDHUP", 0x2000)
_RECV_SYSCALLS = {0, 45, 47}        # x86_64 read, recvfrom, recvmsg: a thread waiting for a block's answer


class BlockLost(SimulationError):
    """A proxied block's process ended during the run (``instance``: the block, ``host``: where)."""

    def __init__(self, message: str, *, instance: str | None, time: float, host: str):
        self.host = host
        super().__init__(message, instance=instance, time=time)


class BlockTimeout(SimulationError):
    """A step did not come back within the step timeout; ``instance`` is the block waited on (if known)."""

    def __init__(self, message: str, *, instance: str | None, time: float, host: str, timeout: float):
        self.host, self.timeout = host, timeout
        super().__init__(message, instance=instance, time=time)


# -- where blocks run ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Remote:
    """A booter's address."""

    host: str
    port: int

    @classmethod
    def parse(cls, text: str, what: str = "") -> "Remote":
        host, sep, port = text.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 32768:
            raise ConfigurationError(f"{what}{text}: expected HOST:PORT with a port 1..32767 (proxyfmu "
                                     "stores ports as 16-bit signed integers)", "placement")
        return cls(host, int(port))

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


@dataclass(frozen=True)
class Placement:
    """Where each block runs: ``remote`` maps block -> booter; the others run in their own proxyfmu
    process on this machine with ``isolate`` (True: every block; a set: those blocks), else inside ecos's
    process."""

    isolate: bool | frozenset = False
    remote: Mapping[str, Remote] = field(default_factory=dict)

    @classmethod
    def parse(cls, isolate: bool, remote_args=()) -> "Placement":
        """From ``--isolate`` and the ``--remote BLOCK=HOST:PORT`` arguments (every problem at once)."""
        remote, problems, seen = {}, [], set()
        for arg in remote_args or ():
            block, sep, addr = arg.partition("=")
            if not sep or not block:
                problems.append(f"--remote {arg}: expected BLOCK=HOST:PORT")
                continue
            if block in seen:
                problems.append(f"--remote names block {block!r} twice")
            seen.add(block)
            try:
                remote[block] = Remote.parse(addr, f"--remote {block}=")
            except ConfigurationError as exc:
                problems += exc.problems
        if problems:
            raise ConfigurationError(problems, "placement")
        return cls(bool(isolate), remote)

    def check(self, system: System) -> None:
        names = [c.name for c in system.components]
        unknown = [b for b in [*self.remote, *(() if isinstance(self.isolate, bool) else self.isolate)]
                   if b not in names]
        if unknown:
            raise ConfigurationError([f"--remote {b}=...: the system has no block {b!r} (it has {names})"
                                      for b in unknown], "placement")

    def where(self, block: str) -> str:
        """'in-process', 'isolated' or 'HOST:PORT'."""
        if block in self.remote:
            return str(self.remote[block])
        chosen = self.isolate is True or (not isinstance(self.isolate, bool) and block in self.isolate)
        return "isolated" if chosen else "in-process"

    def describe(self, block: str) -> str:
        w = self.where(block)
        return {"in-process": "in ecos's process", "isolated": "in its own process on this machine"}.get(
            w, f"on the booter at {w}")

    def source(self, block: str, path: str) -> str:
        w = self.where(block)
        if w == "in-process":
            return path
        return f"proxyfmu://{'localhost' if w == 'isolated' else w}?file={path}"

    @property
    def proxied(self) -> bool:
        return bool(self.isolate) or bool(self.remote)


# -- the program and its environment ---------------------------------------------------------------------

def _cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "auv-cosim" / "proxyfmu"


def proxyfmu_program() -> Path:
    """The ecospy wheel's ``proxyfmu``, copied (once per content) into a cache with the execute bit."""
    require("ecospy")
    import ecospy

    src = Path(ecospy.__file__).resolve().parent / "binaries" / "proxyfmu"
    if not src.is_file():
        raise HostMissing("proxyfmu", "pip install ecospy", f"{src} is missing")
    data = src.read_bytes()
    folder = _cache_root() / hashlib.sha256(data).hexdigest()[:16]
    exe = folder / "proxyfmu"
    if exe.is_file() and os.access(exe, os.X_OK):
        return exe
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".proxyfmu.")
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.chmod(tmp, 0o755)
    os.replace(tmp, exe)          # atomic: a copy being run by another process is never rewritten in place
    return exe


def proxy_environment() -> dict:
    """The environment of a proxyfmu process (or a booter) running pythonfmu FMUs: see the docstring."""
    env = c_host_env()
    if not env.get("LD_PRELOAD") or env["LD_PRELOAD"] == "None":
        raise HostMissing("a shared libpython", "a Python built with --enable-shared",
                          "proxyfmu (C++) must preload it for pythonfmu FMUs")
    env["PATH"] = os.pathsep.join([str(proxyfmu_program().parent), env.get("PATH", "")])
    return env


def proxied_ssp(ssp, out, placement: Placement) -> Path:
    """A copy of the SSP archive ``ssp`` at ``out`` whose component sources follow ``placement``."""
    out = Path(out)
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "SystemStructure.ssd":
                text = data.decode("utf-8")

                def point(m):
                    tag = m.group(0)
                    name = re.search(r'\bname="([^"]*)"', tag).group(1)
                    return re.sub(r'\bsource="([^"]*)"', lambda s: f'source="{placement.source(name, s.group(1))}"',
                                  tag, count=1)

                data = re.sub(r"<ssd:Component\b[^>]*>", point, text).encode("utf-8")
            zout.writestr(info, data)
    return out


# -- the child process ----------------------------------------------------------------------------------

_START, _TIME, _PHASE, _STOP_ASKED = range(4)


def _socket_inodes() -> dict:
    """{fd: socket inode} of this process."""
    out = {}
    for name in os.listdir("/proc/self/fd"):
        try:
            link = os.readlink(f"/proc/self/fd/{name}")
        except OSError:
            continue
        if link.startswith("socket:["):
            out[int(name)] = int(link[8:-1])
    return out


def _tcp_peers() -> dict:
    """{socket inode: (remote IPv4 as /proc/net/tcp writes it, remote port)} of this network namespace."""
    out = {}
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            ip, port = f[2].split(":")
            out[int(f[9])] = (ip[-8:], int(port, 16))     # an IPv4-mapped IPv6 address ends in the IPv4
    return out


def _ipv4_hex(host: str) -> str | None:
    try:
        return socket.inet_aton(socket.gethostbyname(host))[::-1].hex().upper()
    except OSError:
        return None


def _remote_sockets(new: dict, remote: list) -> dict:
    """{fd: block} of the remote blocks' connections: matched by the booter host's address; several
    blocks on one booter in the order of their ports (the booter gives ascending free ports in turn)."""
    peers = _tcp_peers()
    out: dict = {}
    hosts: dict = {}
    for block, host, _ in remote:
        hosts.setdefault(_ipv4_hex(host), []).append(block)
    for ip, blocks in hosts.items():
        fds = sorted((peers[ino][1], fd) for fd, ino in new.items() if ino in peers and peers[ino][0] == ip)
        if len(fds) == len(blocks):
            out.update({fd: b for (_, fd), b in zip(fds, blocks)})
        else:
            out.update({fd: " or ".join(blocks) for _, fd in fds})
    return out


def _isolated_sockets(new: dict, isolated: list) -> dict:
    """{fd: block} of the isolated blocks' Unix-socket connections. Each proxyfmu process serves its block on
    /tmp/<block>_<uuid>; the kernel's socket table (``ss -x``, iproute2) names that socket's peer: ours."""
    try:
        table = subprocess.run(["ss", "-xn"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    peers = {}
    for line in table.splitlines():
        f = line.split()       # Netid State Recv-Q Send-Q Local-path Local-inode Peer Peer-inode
        if len(f) >= 8 and f[4].startswith("/tmp/") and f[7].isdigit():
            name = Path(f[4]).name.rsplit("_", 1)[0]
            if name in isolated:
                peers[int(f[7])] = name
    return {fd: peers[ino] for fd, ino in new.items() if ino in peers}


def _isolated_pids(isolated: list) -> dict:
    """{block: pid} of the proxyfmu processes this process started (their ``--instanceName``)."""
    me, out = os.getpid(), {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            if int(Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[1]) != me:
                continue
            args = Path(f"/proc/{d}/cmdline").read_bytes().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        if b"--instanceName" in args[:-1]:
            name = args[args.index(b"--instanceName") + 1].decode()
            if name in isolated:
                out[name] = int(d)
    return out


def _child(conn, shared, ssp: str, workdir: str, env: dict, ids: list, types: list, n: int, h: float,
           t0: float, parameter_set, isolated: list, remote: list, realtime) -> None:
    """The ecos run (module level: ``spawn`` imports it). Messages: ('row', k, values), ('blocks',
    sockets, pids), ('lost', blocks, t), ('failed', phase, text), ('done', stats)."""
    try:
        os.setpgid(0, 0)                 # our proxyfmu processes join this group; the parent kills it
    except OSError:
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # the parent handles signals and kills this group
    die_with_parent()
    log = os.open(os.path.join(workdir, "ecos.log"), os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(log, 1)                  # ecos and `proxyfmu -v` print on stdout
    os.dup2(log, 2)
    os.chdir(workdir)                # proxyfmu writes logs/<instance>.txt into its working folder
    os.environ.update(env)           # inherited by the proxyfmu processes ecos starts
    import ecospy
    from ecospy.lib import EcosLib

    EcosLib.set_log_level("warn")
    before = set(_socket_inodes().values())
    t_load = time.perf_counter()
    try:
        sim = ecospy.EcosSimulation(ssp_path=ssp, step_size=h)
    except Exception as exc:  # noqa: BLE001 -- ecospy raises a plain Exception with ecos's last error
        conn.send(("failed", "load", str(exc)))
        return
    if not sim.init(parameter_set=parameter_set):
        conn.send(("failed", "init", EcosLib.get_last_error()))
        return
    new = {fd: ino for fd, ino in _socket_inodes().items() if ino not in before}
    sockets = {**_remote_sockets(new, remote), **_isolated_sockets(new, isolated)}
    pids = _isolated_pids(isolated)
    conn.send(("blocks", sockets, pids))
    poller = select.poll()
    for fd in sockets:
        poller.register(fd, _LOST_EVENTS)

    def lost():
        gone = [sockets[fd] for fd, ev in poller.poll(0) if ev & _LOST_EVENTS] if sockets else []
        return gone + [b for b, pid in pids.items() if not process_alive(pid)]

    def row(k) -> bool:
        values = [float(get(i)) for get, i in plan]
        gone = lost()
        if gone:
            conn.send(("lost", gone, t0 + (k - 1) * h))
            return False
        conn.send(("row", k, values))
        return True

    getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool}
    plan = [(getters[t], i) for i, t in zip(ids, types)]
    row(0)
    shared[_PHASE] = 1.0
    started = time.perf_counter()
    # Lockstep, one step per call, paced by us when real time is asked for: step k is due at the absolute
    # deadline started + k * h / realtime (ecos's own runner adds up the lengths of its loop passes, so its
    # lateness grows step after step). As our master does: a step that ends after its deadline is a miss
    # (the next one starts at once), one that ends before it sleeps until the deadline.
    period = h / float(realtime) if realtime is not None else None
    ends = [started]
    misses, latest = 0, 0.0
    for k in range(1, n + 1):
        if shared[_STOP_ASKED]:
            conn.send(("stopped", k - 1))
            period = None                # an interrupted run reports no real-time figures
            break
        shared[_TIME] = t0 + (k - 1) * h
        shared[_START] = time.monotonic()
        sim.step()
        shared[_START] = 0.0
        gone = lost()
        if gone:
            conn.send(("lost", gone, t0 + (k - 1) * h))
            os._exit(0)                  # ecos's terminate would talk to the lost block
        if not row(k):
            os._exit(0)
        if period is not None:
            now = time.perf_counter()
            ends.append(now)
            due = started + k * period
            if now > due:
                misses += 1
                latest = max(latest, now - due)
            else:
                time.sleep(due - now)
    stats = (misses, latest, ends) if period is not None else None
    stepped = time.perf_counter() - started
    sim.terminate()
    sim.free()
    conn.send(("done", stats, {"start_s": started - t_load, "step_s": stepped, "steps": n}))


# -- the parent -----------------------------------------------------------------------------------------

def _syscall(path: str):
    """(number, first argument) of the system call a thread is in (/proc/.../syscall), or None."""
    try:
        fields = Path(path).read_text().split()
    except OSError:
        return None
    return (int(fields[0]), int(fields[1], 16)) if len(fields) > 1 and fields[0].isdigit() else None


def _waited_on(pid: int, sockets: dict, pids: dict) -> str | None:
    """The block a stuck step waits for: the block whose socket a thread of ``pid`` reads, else the one
    isolated block whose process is not waiting for its next request."""
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        tasks = []
    for tid in tasks:
        call = _syscall(f"/proc/{pid}/task/{tid}/syscall")
        if call and call[0] in _RECV_SYSCALLS and call[1] in sockets:
            return sockets[call[1]]
    busy = []
    for block, child in pids.items():
        call = _syscall(f"/proc/{child}/syscall")
        if call is None or call[0] not in _RECV_SYSCALLS:
            busy.append(block)
    return busy[0] if len(busy) == 1 else None


def _kill_group(proc) -> None:
    for target in (lambda: os.killpg(proc.pid, signal.SIGKILL), lambda: os.kill(proc.pid, signal.SIGKILL)):
        try:
            target()
        except (ProcessLookupError, PermissionError, OSError):
            pass
    proc.join(10)


def _reap_group(pgid: int, wait: float = 5.0) -> None:
    """Kill what is left of process group ``pgid`` (proxyfmu processes outlive a killed parent)."""
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        return
    end = time.monotonic() + wait
    while time.monotonic() < end:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.02)


def _recorded(system: System, exp: Experiment):
    from .interface import read_interface    # fmpy: only when a run starts (serve and refusals stay light)

    variables = {c.name: read_interface(c.fmu) for c in system.components}
    record = recorded_variables({name: md.modelVariables for name, (md, _) in variables.items()}, exp)
    types = []
    for a, b in record:
        v = variables.get(a, (None, {}))[1].get(b)
        if v is None:
            raise ConfigurationError(f"record: {a}.{b} is not a variable of the system", "experiment")
        types.append(v.type)
    return record, types


def run_ecos(system: System, exp: Experiment, placement: Placement | None = None, *, parameter_set: str = "run",
             step_timeout: float | None = None, start_timeout: float = START_TIMEOUT,
             progress: Callable[[int, int], None] | None = None) -> CosimResult:
    """Run ``exp`` on ``system`` in ecos with the blocks placed by ``placement``; see the module docstring.

    The result's rows are the values after 0 .. k steps (as our master's); with a lost block, a hang or a
    signal, the rows before the failing step, ``status`` 'error', 'timeout' or 'interrupted' and the
    error naming block, host and time. ``result.placement`` maps each block to where it ran."""
    placement = placement or Placement()
    placement.check(system)
    require("ecospy")
    if step_timeout is None and placement.proxied:
        step_timeout = max(DEFAULT_STEP_TIMEOUT, 10 * exp.step_size / (exp.realtime_factor or math.inf))
    record, types = _recorded(system, exp)
    names = [f"{a}.{b}" for a, b in record]
    n, h, t0 = exp.n_steps, float(exp.step_size), float(exp.start_time)
    env = proxy_environment() if placement.proxied else {}
    workdir = tempfile.mkdtemp(prefix="auvcosim-ecos-", dir=safe_temp_root())
    rows: dict = {}
    final = None
    error: SimulationError | None = None
    sockets: dict = {}
    pids: dict = {}
    stopped_at, asked = None, 0.0
    wall = time.perf_counter()
    ctx = mp.get_context("spawn")
    shared = ctx.Array("d", 4, lock=False)
    recv, send = ctx.Pipe(duplex=False)
    proc = None
    from .ssp import export_ssp

    try:
        ssp = export_ssp(system, exp, Path(workdir) / "system.ssp", name=parameter_set)
        if placement.proxied:
            ssp = proxied_ssp(ssp, Path(workdir) / "proxied.ssp", placement)
        isolated = [c.name for c in system.components if placement.where(c.name) == "isolated"]
        remote = [(c.name, placement.remote[c.name].host, placement.remote[c.name].port)
                  for c in system.components if c.name in placement.remote]
        proc = ctx.Process(target=_child, name="auv-cosim ecos run", daemon=True,
                           args=(send, shared, str(ssp), workdir, env, [f"{a}::{b}" for a, b in record], types,
                                 n, h, t0, parameter_set, isolated, remote, exp.realtime_factor))
        t_start = time.monotonic()
        with stop_on_signals():
            proc.start()
            send.close()
            while final is None:
                try:
                    if recv.poll(0.02):
                        msg = recv.recv()
                        if msg[0] == "row":
                            rows[msg[1]] = msg[2]
                            if progress is not None and msg[1] > 0:
                                progress(msg[1], n)
                        elif msg[0] == "blocks":
                            sockets, pids = msg[1], msg[2]
                        elif msg[0] == "stopped":
                            stopped_at = msg[1]
                        else:
                            final = msg
                        # no `continue`: rows can arrive faster than the poll's 20 ms, and the stop request
                        # and the timeouts below must still be looked at after every message
                except (EOFError, OSError):
                    break
                if not proc.is_alive() and not recv.poll(0):
                    break
                now = time.monotonic()
                if STOP.signal is not None:       # the child stops before its next step; killed if it does not
                    if not shared[_STOP_ASKED]:
                        shared[_STOP_ASKED], asked = 1.0, now
                    elif now - asked > 5.0:
                        break
                started = shared[_START]
                if shared[_PHASE] == 1.0 and started > 0 and step_timeout and now - started > step_timeout:
                    error = _timeout(system, placement, _waited_on(proc.pid, sockets, pids), shared[_TIME], step_timeout,
                                     _rows_kept(len(_contiguous(rows)), t0, h))
                    break
                if shared[_PHASE] == 0.0 and now - t_start > start_timeout:
                    error = BlockTimeout(f"starting the blocks did not finish within {start_timeout:g} s "
                                         f"({_placements(system, placement)}); the ecos process was killed",
                                         instance=None, time=t0, host="", timeout=start_timeout)
                    break
            stopped_by = STOP.signal
    finally:
        if proc is not None and proc.pid is not None:
            if final is None or final[0] != "done":
                _kill_group(proc)
            else:
                proc.join(10)
                if proc.is_alive():
                    _kill_group(proc)
            _reap_group(proc.pid)
        recv.close()
        ended = _ended_processes(Path(workdir) / "ecos.log")
        if not os.environ.get("AUVCOSIM_KEEP_ECOS_DIR"):
            shutil.rmtree(workdir, ignore_errors=True)
    kept = _contiguous(rows)
    res = CosimResult(names, t0 + h * np.arange(len(kept)), np.array(kept, dtype=float).reshape(len(kept), len(names)))
    res.placement = {c.name: placement.where(c.name) for c in system.components}
    res.wall_time = time.perf_counter() - wall
    if final is not None and final[0] == "failed":
        raise _start_error(final[1], final[2], system, placement)
    if stopped_by is not None and (final is None or stopped_at is not None):
        k = len(kept) - 1
        error = Interrupted(stopped_by, t0 + h * max(k, 0), max(k, 0))
    if final is not None and final[0] == "lost":
        error = _lost(final[1], final[2], placement, _rows_kept(len(kept), t0, h))
    if error is None and (final is None or final[0] != "done"):
        t = float(shared[_TIME])
        failed = [(b, status) for b, status in ended if status != 0 and placement.where(b) == "isolated"]
        if failed:      # a block's process ended and took ecos's process down with it
            error = _lost([failed[0][0]], t, placement, _rows_kept(len(kept), t0, h),
                          f"(exit status {failed[0][1]}; ecos's process failed with it, exit code {proc.exitcode})")
        else:
            error = SimulationError(f"the ecos process died (exit code {proc.exitcode}) during the step at t = {t:g} s "
                                    f"({_placements(system, placement)}); {_rows_kept(len(kept), t0, h)}",
                                    instance=None, time=t)
    if error is not None:
        res.error = error
        res.status = (RunStatus.INTERRUPTED if isinstance(error, Interrupted)
                      else RunStatus.TIMEOUT if isinstance(error, BlockTimeout) else RunStatus.ERROR)
        if isinstance(error, Interrupted):
            res.stopped_by = stopped_by
    else:
        res.phases = final[2]
    if error is None and final[1] is not None:
        misses, late, ends = final[1]
        rt = RealtimeStats(float(exp.realtime_factor), misses, late)
        if len(ends) > 1:
            dts = np.diff(ends)
            rt.step_time_mean, rt.step_time_std, rt.step_time_max = float(dts.mean()), float(dts.std()), float(dts.max())
        res.realtime = rt
    if res.status == RunStatus.OK:
        _check_finite(res, types)
    return res


def _contiguous(rows: dict) -> list:
    out = []
    while len(out) in rows:
        out.append(rows[len(out)])
    return out


def _rows_kept(k: int, t0: float, h: float) -> str:
    return f"{k} rows kept (t = {t0:g} .. {t0 + h * (k - 1):g} s)" if k else "no row recorded"


def _placements(system: System, placement: Placement) -> str:
    return ", ".join(f"{c.name}: {placement.where(c.name)}" for c in system.components)


def _ended_processes(log: Path) -> list:
    """[(block, exit status)] of the proxyfmu processes ecos saw end, from ecos's log: the one record of
    a block's process that died while ecos's own process went down with it."""
    try:
        text = log.read_text(errors="replace")
    except OSError:
        return []
    return [(m.group(1), int(m.group(2))) for m in _ENDED.finditer(text)]


#: ecos's log line when a proxyfmu process it started ends (src/proxyfmu/process_helper.hpp)
_ENDED = re.compile(r"External process for instance '([^']+)' returned with status (-?\d+)")


def _lost(gone: list, t: float, placement: Placement, kept: str, why: str = "(its connection closed)") -> BlockLost:
    block = gone[0]
    where = placement.where(block)
    host = "localhost" if where == "isolated" else where
    what = ("its own proxyfmu process on this machine ended" if where == "isolated"
            else f"the proxyfmu process on {where} ended or the booter there was stopped")
    also = f" (also lost: {', '.join(gone[1:])})" if len(gone) > 1 else ""
    return BlockLost(f"block {block!r} on {host}: {what} during the step at t = {t:g} s {why}{also}; {kept}",
                     instance=block, time=t, host=host)


def _timeout(system, placement, block, t, limit, kept: str) -> BlockTimeout:
    if block is not None:
        where = placement.where(block)
        host = "localhost" if where == "isolated" else where
        msg = (f"block {block!r} on {host}: no answer to the step at t = {t:g} s within the step timeout of "
               f"{limit:g} s (hung FMU, stopped process or lost link); the run was stopped; {kept}")
    else:
        host = ""
        inproc = [c.name for c in system.components if placement.where(c.name) == "in-process"]
        msg = (f"the step at t = {t:g} s did not come back within the step timeout of {limit:g} s "
               f"(in ecos's process: {', '.join(inproc) or 'no block'}); the run was stopped; {kept}")
    return BlockTimeout(msg, instance=block, time=t, host=host, timeout=limit)


def _start_error(phase: str, text: str, system: System, placement: Placement) -> CosimError:
    """ecos could not load or initialise: name the remote blocks whose booter address it names."""
    named = [b for b, r in placement.remote.items() if str(r) in (text or "")]
    if named:
        r = placement.remote[named[0]]
        return SimulationError(f"block {named[0]!r} on {r}: the booter there is not reachable (start, t = 0 s): "
                               f"{text.strip()}; is `auv-cosim serve --port {r.port} --allow-remote` running on "
                               f"{r.host}, and does the firewall let this machine in?", instance=named[0], time=0.0)
    return SimulationError(f"ecos could not {'load' if phase == 'load' else 'initialise'} the system "
                           f"({_placements(system, placement)}): {(text or '').strip()}", instance=None, time=0.0)


def _check_finite(res: CosimResult, types: list) -> None:
    from .errors import DivergenceError

    real = [j for j, t in enumerate(types) if t == "Real"]
    if not real or res.values.size == 0:
        return
    bad = ~np.isfinite(res.values[:, real])
    if bad.any():
        k, j = np.argwhere(bad)[0]
        inst, var = res.names[real[j]].split(".", 1)
        res.error = DivergenceError(inst, var, float(res.values[k, real[j]]), float(res.time[k]))
        res.status = RunStatus.DIVERGED
        res.time, res.values = res.time[:k + 1].copy(), res.values[:k + 1].copy()


# -- the booter ---------------------------------------------------------------------------------------

EXPOSURE = ("proxyfmu's booter listens on every network interface (0.0.0.0:{port}) with no authentication "
            "and no encryption: anyone who can reach port {port} -- and the ports {lo}-{hi} it hands out -- "
            "can send it an FMU, that is a program, and run it on this machine as {user}.")


def exposure(port: int) -> str:
    import getpass

    return EXPOSURE.format(port=port, lo=INSTANCE_PORTS[0], hi=INSTANCE_PORTS[1], user=getpass.getuser())


def port_in_use(port: int) -> bool:
    """Whether a TCP port of this machine is taken (tried by binding it, as the booter will)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return True
    return False


class Booter:
    """``proxyfmu boot --port PORT`` as a child of this process (its own session: every proxyfmu
    process it starts is stopped with it). ``with Booter(port, workdir) as b: ...``; ``b.wait()``."""

    def __init__(self, port: int, workdir=None, log=None):
        if not 0 < int(port) < 32768:
            raise ConfigurationError(f"--port {port}: must be 1..32767 (proxyfmu keeps ports as 16-bit signed)",
                                     "serve")
        self.port = int(port)
        self.workdir = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="auvcosim-serve-",
                                                                            dir=safe_temp_root()))
        self.log = log
        self.proc: subprocess.Popen | None = None

    def start(self) -> "Booter":
        if port_in_use(self.port):
            raise ConfigurationError(f"--port {self.port}: the port is in use on this machine (another booter or "
                                     "program listens there); choose another port or stop that program", "serve")
        self.workdir.mkdir(parents=True, exist_ok=True)
        out = self.log if self.log is not None else open(self.workdir / "booter.log", "ab")
        self.proc = subprocess.Popen([str(proxyfmu_program()), "boot", "--port", str(self.port)],
                                     stdin=subprocess.PIPE, stdout=out, stderr=subprocess.STDOUT,
                                     env=proxy_environment(), cwd=self.workdir, start_new_session=True)
        # the booter waits for a line on stdin to quit: the pipe stays open until stop()
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise CosimError(f"the booter exited at start with status {self.proc.returncode} (port {self.port}); "
                                 f"see {self.workdir / 'booter.log'}")
            if port_in_use(self.port):
                return self
            time.sleep(0.05)
        self.stop()
        raise CosimError(f"the booter did not listen on port {self.port} within 10 s")

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def wait(self, timeout: float | None = None) -> int | None:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self) -> None:
        """Stop the booter and every proxyfmu process it started (its process group)."""
        if self.proc is None:
            return
        _reap_group(self.proc.pid)
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            pass
        if self.proc.stdin:
            try:
                self.proc.stdin.close()
            except OSError:
                pass

    def __enter__(self) -> "Booter":
        return self.start()

    def __exit__(self, *exc) -> bool:
        self.stop()
        return False
