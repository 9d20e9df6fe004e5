"""docs/your-controller.md, end to end exactly as written: its ```sh blocks run in order from a copy of the
files they use, its code listing is the example file, its tables are what the commands wrote, and the
refusal it shows is what the command prints."""
import csv
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "your-controller.md"


def _blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```\n", text, re.S | re.M)


def _marked(text: str, tag: str) -> list[tuple[str, str]]:
    """(argument, body) of every <!-- tag:begin ARG --> ... <!-- tag:end --> section."""
    return re.findall(rf"<!-- {tag}:begin ?(.*?) -->\n(.*?)<!-- {tag}:end -->", text, re.S)


def _cells(csv_path: Path) -> dict:
    """{index: [cell text per controller]} formatted as the doc shows them: mean .4g [± half-width .2g]."""
    with open(csv_path) as fh:
        rows = list(csv.reader(fh))
    paired = rows[0][1].endswith(" mean")
    out = {}
    for r in rows[1:]:
        vals = r[1:]
        if paired:
            out[r[0]] = [f"{float(m):.4g} ± {float(h):.2g}" for m, h in zip(vals[::2], vals[1::2])]
        else:
            out[r[0]] = [f"{float(m):.4g}" for m in vals]
    return out


def _doc_table(body: str) -> dict:
    lines = [ln for ln in body.strip().splitlines() if ln.startswith("|")][2:]
    names = {"J_uv": "J_uv", "J_r": "J_r", "J_ψ": "J_psi", "J_τ": "J_tau"}
    out = {}
    for ln in lines:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        out[names[cells[0].split(" ")[0]]] = cells[1:]
    return out


@pytest.fixture(scope="module")
def tutorial_run(built_fmus, tmp_path_factory):
    """Run every ```sh block of the tutorial in a fresh folder holding what the tutorial starts from."""
    work = tmp_path_factory.mktemp("tutorial")
    shutil.copytree(ROOT / "docs" / "examples" / "pid_controller", work / "docs" / "examples" / "pid_controller")
    shutil.copy(ROOT / "docs" / "examples" / "pid_scenario.toml", work / "docs" / "examples")
    env = dict(os.environ, AUVCOSIM_FMU_DIR=str(built_fmus["plant"].parent),
               PATH=str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", ""))
    text = DOC.read_text()
    runs = []
    for block in _blocks(text, "sh"):
        proc = subprocess.run(["bash", "-euo", "pipefail", "-c", block], cwd=work, env=env, capture_output=True,
                              text=True, timeout=600)
        assert proc.returncode == 0, (block, proc.stdout, proc.stderr)
        runs.append(proc)
    return work, env, text, runs


def test_the_tutorial_commands_run_as_written(tutorial_run):
    work, _, _, runs = tutorial_run
    assert len(runs) >= 4
    assert (work / "docs" / "examples" / "pid_controller.fmu").is_file()
    assert "valid FMU" in runs[1].stdout
    for out in ("compare", "compare-noise"):
        for f in ("compare.csv", "compare.md", "compare_errors.png", "compare_tau.png"):
            assert (work / out / f).stat().st_size > 0


def test_the_listing_is_the_example_file():
    sections = _marked(DOC.read_text(), "example")
    assert sections
    for path, body in sections:
        code = _blocks(body, "python")
        assert len(code) == 1 and code[0] == (ROOT / path).read_text(), path
    assert len((ROOT / sections[0][0]).read_text().splitlines()) <= 60   # "about 50 lines"


def test_the_scenario_shown_is_the_example_file_and_its_run_has_indices(tutorial_run):
    work, _, text, runs = tutorial_run
    (toml,) = _blocks(text, "toml")
    assert toml in (ROOT / "docs" / "examples" / "pid_scenario.toml").read_text()
    assert "J_psi = " in runs[-1].stdout
    for f in ("results.csv", "indices.json", "path.png", "states.png"):
        assert (work / "results" / f).stat().st_size > 0


def test_the_tables_are_what_the_commands_wrote(tutorial_run):
    work, _, text, _ = tutorial_run
    sections = _marked(text, "table")
    assert len(sections) == 2
    for csv_name, body in sections:
        assert _doc_table(body) == _cells(work / csv_name), csv_name


def test_the_refusal_is_what_the_command_prints(tutorial_run, built_fmus):
    work, env, text, _ = tutorial_run
    (body,) = [b for _, b in _marked(text, "refusal")]
    lines = _blocks(body, "text")[0].splitlines()
    assert lines[0].startswith("$ ")
    cmd = lines[0][2:].replace("~/.cache/auv-cosim/fmus", str(built_fmus["plant"].parent))
    before = (work / "compare" / "compare.csv").stat().st_mtime_ns
    proc = subprocess.run(shlex.split(cmd), cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    for line in lines[1:]:
        if line.strip() != "...":
            assert line in proc.stderr.splitlines(), line
    assert (work / "compare" / "compare.csv").stat().st_mtime_ns == before   # refused before anything ran
