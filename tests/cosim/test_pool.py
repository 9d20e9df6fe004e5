"""The core's process pool: what a spawned worker imports, and how it leaves."""
from __future__ import annotations

import subprocess
import sys
import textwrap

PROBE = '''
import sys

def run(task):
    """Whether this worker re-ran the parent's main script (which imports script_only)."""
    return (task, "script_only" in sys.modules)

def write_at_exit(task):
    import atexit
    atexit.register(open(task, "w").close)   # a worker's exit functions still run
    return (task, True)

def die_on_first(task):
    import os
    if task == 1:
        os._exit(3)
    return (task, os.getpid())

def died(task, proc):
    return (task, "died", proc.exitcode)
'''

SCRIPT = '''
import sys
sys.path.insert(0, {folder!r})
import probe
import script_only  # what a re-run of this script in a worker would import
from auvcosim.orchestrator.cosim.pool import run_pool

def local_run(task):
    return (task, "script_only" in sys.modules)

if __name__ == "__main__":
    out = []
    run_pool({tasks!r}, out.append, 2, {run}, probe.died)
    print(sorted(out))
'''


def _run_script(tmp_path, run: str, tasks=(1, 2, 3)) -> str:
    (tmp_path / "probe.py").write_text(PROBE)
    (tmp_path / "script_only.py").write_text("")
    script = tmp_path / "main_script.py"
    script.write_text(textwrap.dedent(SCRIPT.format(folder=str(tmp_path), run=run, tasks=list(tasks))))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


def test_workers_do_not_rerun_the_main_script_for_a_module_function(tmp_path):
    # the auv-cosim console script imports the whole CLI: a worker must not pay for that again
    assert _run_script(tmp_path, "probe.run") == "[(1, False), (2, False), (3, False)]"


def test_a_run_function_of_the_main_script_still_works(tmp_path):
    assert _run_script(tmp_path, "local_run") == "[(1, True), (2, True), (3, True)]"


def test_a_worker_runs_its_exit_functions(tmp_path):
    marks = [str(tmp_path / f"mark{i}") for i in range(3)]
    _run_script(tmp_path, "probe.write_at_exit", marks)
    assert all((tmp_path / f"mark{i}").exists() for i in range(3))


def test_a_dying_worker_is_charged_its_task_and_the_one_waiting_in_its_pipe_runs_elsewhere(tmp_path):
    # 6 tasks, 2 workers: task 2 waits in the pipe of the worker that dies running task 1
    out = eval(_run_script(tmp_path, "probe.die_on_first", (1, 2, 3, 4, 5, 6)))
    assert [r[0] for r in out] == [1, 2, 3, 4, 5, 6]            # each task reported once
    assert out[0][1:] == ("died", 3)
    assert all(isinstance(r[1], int) for r in out[1:])
