"""The notebooks of docs/notebooks run headless, without an error, and print the numbers committed with them.

Each notebook is executed in a fresh kernel (nbclient); every number in its text outputs must equal the
committed one within :data:`auvcosim.fmus.tolerance.RESULTS_RTOL` of its magnitude (the suite's bound for the
reproduction's committed indices), and the outputs must have the same shape (figures are not compared).
Regenerate the committed outputs after a change: ``python tests/test_notebooks.py --write``.
"""
from __future__ import annotations

import copy
import os
import re
import sys
from pathlib import Path

import pytest

NB_DIR = Path(__file__).resolve().parents[1] / "docs" / "notebooks"
NOTEBOOKS = sorted(NB_DIR.glob("*.ipynb"))
_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def execute(path: Path, timeout: int = 600):
    """The notebook at ``path`` executed in a fresh kernel, from its own folder."""
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    return nb


def text_outputs(nb) -> list[tuple[int, str]]:
    """(cell index, text) of every text output: streams and text/plain results, in order."""
    out = []
    for i, cell in enumerate(nb.cells):
        for o in cell.get("outputs", []):
            if o.get("output_type") == "stream":
                out.append((i, o["text"]))
            elif o.get("output_type") in ("execute_result", "display_data") and "text/plain" in o.get("data", {}):
                if "image/png" not in o["data"]:          # a figure's repr is not a result
                    out.append((i, o["data"]["text/plain"]))
    return out


def numbers_differ(fresh: str, committed: str, rtol: float) -> str | None:
    """None when both texts are the same apart from numbers within ``rtol`` of the committed magnitude (and
    the blanks that align them)."""
    if _NUMBER.sub("#", fresh).split() != _NUMBER.sub("#", committed).split():
        return f"text differs:\n{fresh}\n--- committed ---\n{committed}"
    for a, b in zip(_NUMBER.findall(fresh), _NUMBER.findall(committed)):
        x, y = float(a), float(b)
        if abs(x - y) > rtol * (abs(y) if y != 0 else 1.0):
            return f"{a} against the committed {b} (relative {abs(x - y) / (abs(y) or 1.0):.3g} > {rtol:g})"
    return None


@pytest.fixture
def fmu_env(built_fmus, monkeypatch):
    """The kernel finds this session's FMUs (the notebooks build them on first use otherwise)."""
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(next(iter(built_fmus.values())).parent))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_and_gives_its_committed_numbers(path, fmu_env):
    import nbformat
    from auvcosim.fmus.tolerance import RESULTS_RTOL

    committed = nbformat.read(path, as_version=4)
    fresh = execute(path)          # raises CellExecutionError on any error in a cell
    errors = [o for c in fresh.cells for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
    got, want = text_outputs(fresh), text_outputs(committed)
    assert [i for i, _ in got] == [i for i, _ in want], "the notebook's text outputs changed shape"
    assert want, "the committed notebook has no outputs (run: python tests/test_notebooks.py --write)"
    for (i, a), (_, b) in zip(got, want):
        problem = numbers_differ(a, b, RESULTS_RTOL)
        assert problem is None, f"{path.name}, cell {i}: {problem}"


def test_the_three_notebooks_are_there():
    assert {p.stem for p in NOTEBOOKS} >= {"quick-start", "your-controller", "sixdof-mission"}


def test_numbers_differ_sees_a_changed_digit():
    assert numbers_differ("J_uv 1.0000000000005e-3", "J_uv 1e-3", 1e-12) is None
    assert numbers_differ("J_uv 1.00001e-3", "J_uv 1e-3", 1e-12) is not None
    assert numbers_differ("J_r 2", "J_psi 2", 1e-12) is not None
    assert numbers_differ("J_r   0.25", "J_r 0.25000000000000006", 1e-12) is None      # aligned by blanks


if __name__ == "__main__" and "--write" in sys.argv:
    import time

    import nbformat

    for path in NOTEBOOKS:
        t = time.perf_counter()
        nb = execute(path)
        for cell in nb.cells:             # no execution timestamps: the files change only with their results
            cell.get("metadata", {}).pop("execution", None)
        nbformat.write(nb, path)
        print(f"{path.name}: executed in {time.perf_counter() - t:.1f} s")
