"""The floors of the code and the one import rule between them (orchestrator/README.md, "Layers").

Every import arrow -- at module level or inside a function, absolute or relative -- must point to the
same floor or one below it: models <- fmus <- auv -> cosim, auv <- study <- cli. The generic core
``orchestrator/cosim`` knows nothing of the AUV. The scan reads the source (AST), it imports nothing.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# floor -> the floors it may import from (itself included)
ALLOWED = {
    "models": {"models"},
    "fmus": {"fmus", "models"},
    "cosim": {"cosim"},
    "auv": {"auv", "cosim", "models", "fmus"},
    "study": {"study", "auv", "cosim", "models"},
    "cli": {"cli", "study", "auv", "cosim", "models", "fmus", "orchestrator"},
    "orchestrator": {"orchestrator"},
}


def floor_of(dotted: str) -> str | None:
    """The floor of a module ``auvcosim.<...>``; None for anything outside the project."""
    parts = dotted.split(".")
    if parts[0] != "auvcosim" or len(parts) < 2:
        return None
    if parts[1] in ("models", "fmus"):
        return parts[1]
    if parts[1] == "orchestrator":
        if len(parts) == 2:
            return "orchestrator"
        return parts[2] if parts[2] in ("cosim", "auv", "study", "cli") else "orchestrator"
    return None


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(["auvcosim"] + parts)


def imports_of(path: Path, name: str | None = None) -> list[tuple[int, str]]:
    """(line, absolute module) of every project import in ``path`` (the module ``name``, default: the one
    its place in the repository makes it), relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    here = (name or module_name(path)).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.append((node.lineno, target))
            # ``from auvcosim.orchestrator import cosim`` names a floor as an imported name
            found += [(node.lineno, f"{target}.{a.name}") for a in node.names if floor_of(f"{target}.{a.name}")
                      and floor_of(target) == "orchestrator"]
    return [(line, mod) for line, mod in found if floor_of(mod) is not None]


def sources() -> list[Path]:
    out = []
    for top in ("models", "fmus", "orchestrator"):
        out += sorted((ROOT / top).rglob("*.py"))
    return [p for p in out if "__pycache__" not in p.parts]


def violations(paths, names: dict | None = None) -> list[str]:
    """Every import arrow of ``paths`` that runs up; ``names`` ({path: module}) places a file that is not
    in the repository (a probe) on a floor."""
    bad = []
    for path in paths:
        name = (names or {}).get(path) or module_name(path)
        own = floor_of(name)
        for line, mod in imports_of(path, name):
            target = floor_of(mod)
            if target not in ALLOWED[own]:
                bad.append(f"{path}:{line}: {own} imports {mod} ({target})")
    return bad


def test_every_import_arrow_points_down_or_sideways():
    assert violations(sources()) == []


def test_the_scan_sees_the_floors_and_the_imports_inside_functions(tmp_path):
    names = {floor_of(module_name(p)) for p in sources()}
    assert {"models", "fmus", "cosim", "auv", "study", "cli"} <= names
    # an import inside a function of the core counts as much as one at the top (the probe is placed on
    # the core's floor by name: nothing is written into the source tree)
    sample = tmp_path / "_probe_for_test.py"
    sample.write_text("def f():\n    from auvcosim.models import params\n    from ..auv import runner\n")
    assert len(violations([sample], {sample: "auvcosim.orchestrator.cosim._probe_for_test"})) == 2
    assert not list((ROOT / "orchestrator" / "cosim").glob("_probe*"))


def _private_imports(path: Path) -> list[str]:
    """``from <project module> import _name`` in ``path``: a private name used across modules."""
    tree = ast.parse(path.read_text(), str(path))
    return [f"{path.relative_to(ROOT)}:{node.lineno}: {a.name} from {node.module or '.'}"
            for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
            and (node.level or floor_of(node.module or "")) for a in node.names if a.name.startswith("_")
            and not a.name.startswith("__")]


def test_orchestrator_modules_import_no_private_name_of_another_module():
    """A name another module needs is public (or moved): no ``from .x import _y`` in orchestrator/."""
    bad = [p for path in sorted((ROOT / "orchestrator").rglob("*.py")) for p in _private_imports(path)]
    assert bad == []


@pytest.mark.parametrize("floor", ["cosim", "auv", "study"])
def test_each_floor_is_a_package_of_the_install(floor):
    text = (ROOT / "pyproject.toml").read_text()
    assert f'"auvcosim.orchestrator.{floor}"' in text and (ROOT / "orchestrator" / floor / "__init__.py").is_file()
