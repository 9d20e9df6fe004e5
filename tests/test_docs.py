"""The front door: README.md stays short, and every page or file it (and the docs/ pages) link to exists."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_readme_fits_two_screens():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_exists(page):
    missing = [target for target in _LINK.findall(page.read_text())
               if "://" not in target and not (page.parent / target).exists()]
    assert not missing, f"{page.relative_to(ROOT)} links to missing files: {missing}"


def test_readme_quick_start_is_what_ci_runs():
    """.ci/run installs and tests exactly as the README's Quick start command 2 says."""
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    assert "python3 -m venv .venv && .venv/bin/pip install '.[test]' && .venv/bin/python -m pytest" in readme
    assert "python3 -m venv .venv\n" in ci and ".venv/bin/pip install '.[test]'\n" in ci
    assert ".venv/bin/python -m pytest\n" in ci


def test_no_history_in_the_user_docs():
    """History (rounds, issue numbers, before/after) belongs in commit messages, not in the manual."""
    for page in PAGES:
        text = page.read_text()
        assert not re.search(r"\bround [0-9]\b|\bissue [0-9]+\b", text, re.I), page.name


def test_the_readme_python_runs(built_fmus, monkeypatch):
    """The README's Python snippets run as printed (the in-process loop, then a scenario through the FMUs),
    and give what their comments say: the J indices and the recorded signals."""
    import re

    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    assert len(blocks) == 2, "the README shows the in-process loop and the scenario through the FMUs"
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(next(iter(built_fmus.values())).parent))
    monkeypatch.chdir(ROOT)
    scope: dict = {}
    exec(compile(blocks[0], "README.md (in-process)", "exec"), scope)
    assert set(scope["res"].indices) == {"J_uv", "J_r", "J_psi", "J_tau"}
    assert len(scope["res"]["psi_d"]) == 801          # 400 s sampled at 2 Hz, t_0 included
    exec(compile(blocks[1], "README.md (through the FMUs)", "exec"), scope)
    assert scope["result"].result.status == "ok"
