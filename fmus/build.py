"""Build FMU folders into normalised, reproducible co-simulation .fmu files: FMI 2.0 (pythonfmu 0.7.0, the
default) or FMI 3.0 (pythonfmu3), from the same folder.

An FMU folder (``fmus/<name>/``; discovered by :func:`discover`) holds

* ``slave.py``  -- exactly one concrete :class:`~auvcosim.fmus.interface.InterfaceSlave` subclass with its
  ``INTERFACE`` tuple; it imports project code with absolute imports
  (``from auvcosim.fmus.interface import Var``, ``from auvcosim.models.plant import vehicle_rhs``);
* ``fmu.toml``  -- optional::

      embed = ["auvcosim.models"]     # import names copied into the FMU (a top-level name is looked up
                                      # in the folder first, e.g. a local helper module or package)
      [default_experiment]            # optional, defaults: start_time 0, step_size 0.5 (2 Hz)
      stop_time = 200.0

* ``README.md`` -- optional, shipped as ``documentation/README.md``.

The FMU is written to ``<out_dir>/<name>.fmu``. How the code is embedded (see fmus/README.md):
every module the FMU executes, except the standard library and numpy/scipy from the host's environment,
lives under one private package ``P = fmu_<name>_<hash12>_lib`` in ``resources/``: ``P.core`` (core.py),
``P.interface`` (the adapter of the standard built: fmi2.py or fmi3.py -- the one module that differs),
``P.pythonfmu`` or ``P.pythonfmu3`` (the runtime part of the package) and ``P.<last name component>`` for
each embed. The slave is ``P.slave``; the top-level module ``fmu_<name>_<hash12>`` (the name the package's
loader imports) only imports its class (see :func:`_entry_module`, :func:`_entry_module3`).
Absolute imports of embedded names are rewritten to the private names in every embedded file (``import
a.b`` without ``as`` must be written ``from a import b`` or ``import a.b as b``); an import of any other
``auvcosim`` module is a :class:`BuildError` (it would silently come from the host). ``<hash12>`` is the
head of :func:`source_hash`, so two FMUs -- or two versions of one -- never share a module name, and
nothing the host imported can shadow an FMU's code.
"""
from __future__ import annotations

import ast
import contextlib
import hashlib
import importlib
import importlib.util
import inspect
import json
import re
import sys
import tempfile
import uuid
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Iterator, Mapping, Sequence

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

import pythonfmu
import pythonfmu3
from pythonfmu.builder import FmuBuilder
from pythonfmu3.builder import FmuBuilder as Fmu3Builder

from . import core as host_core
from .core import START_OVERRIDES, InterfaceError, Var, with_starts
from .normalize import Experiment, normalize_fmu, normalize_fmu3
from .record import BUILD_RECORD, GUID_NAMESPACE, slave_module_name

__all__ = ["BuildError", "FmuConfig", "Standard", "STANDARDS", "BUILD_RECORD", "GUID_NAMESPACE", "FMUS_ROOT",
           "discover", "read_config", "source_hash", "build_fmu", "read_build_record", "is_stale", "build_all",
           "rewrite_imports"]

FORMAT_VERSION = 2                    # bump when the layout of a built FMU changes
FMUS_ROOT = Path(__file__).resolve().parent
_HERE = Path(__file__).resolve().parent
_RESERVED = {"interface", "core", "pythonfmu", "pythonfmu3"}


@dataclass(frozen=True)
class Standard:
    """What differs between an FMI 2.0 and an FMI 3.0 build: the pythonfmu package, its runtime modules
    embedded under the FMU's private package, and the adapter staged as the FMU's ``interface`` module."""

    fmi: int                     # 2 or 3
    package: str                 # import name of the pythonfmu package
    runtime: tuple[str, ...]     # its runtime modules (its command-line tools import it absolutely)
    adapter: str                 # file in fmus/ staged as P/interface.py
    directory: Path              # where the package was imported from (its runtime files and binaries)

    @property
    def module(self):
        return pythonfmu if self.fmi == 2 else pythonfmu3


STANDARDS = {
    2: Standard(2, "pythonfmu", ("__init__.py", "_version.py", "builder.py", "default_experiment.py", "enums.py",
                                 "fmi2slave.py", "logmsg.py", "osutil.py", "variables.py"), "fmi2.py",
                 Path(pythonfmu.__file__).resolve().parent),
    3: Standard(3, "pythonfmu3", ("__init__.py", "_version.py", "builder.py", "cosimulation.py",
                                  "default_experiment.py", "enums.py", "fmi3slave.py", "logmsg.py",
                                  "modelexchange.py", "osutil.py", "unit.py", "variable_types.py",
                                  "variables.py"), "fmi3.py", Path(pythonfmu3.__file__).resolve().parent),
}


def _standard(fmi: int) -> Standard:
    if isinstance(fmi, bool) or fmi not in STANDARDS:
        raise BuildError(f"fmi = {fmi!r} is not a supported FMI version (allowed: 2, 3)")
    return STANDARDS[fmi]


class BuildError(Exception):
    """An FMU folder cannot be built; ``problems`` lists every problem found."""

    def __init__(self, problems: Sequence[str] | str, folder: Path | str = ""):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        self.folder = str(folder)
        head = f"cannot build FMU {self.folder}: " if self.folder else "cannot build FMU: "
        if len(self.problems) == 1:
            msg = head + self.problems[0]
        else:
            msg = head + f"{len(self.problems)} problems\n" + "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(msg)


@dataclass(frozen=True)
class FmuConfig:
    """What :func:`read_config` found in an FMU folder."""

    folder: Path
    name: str                      # folder name: FMU file name and part of the module names
    embed: tuple[str, ...]         # import names embedded under the private package
    experiment: Experiment


def discover(root: Path | None = None) -> list[Path]:
    """FMU folders under ``root`` (default fmus/): direct sub-folders with a ``slave.py``, sorted."""
    root = FMUS_ROOT if root is None else Path(root)
    return sorted(p for p in root.iterdir()
                  if p.is_dir() and not p.name.startswith((".", "_")) and (p / "slave.py").is_file())


def read_config(folder: Path, embed: Sequence[str] | None = None) -> FmuConfig:
    """Read ``fmu.toml`` of ``folder``; ``embed`` (if given) is added to the file's list."""
    folder = Path(folder).resolve()
    problems = []
    if not (folder / "slave.py").is_file():
        raise BuildError("no slave.py", folder)
    data = {}
    if (folder / "fmu.toml").is_file():
        try:
            data = tomllib.loads((folder / "fmu.toml").read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise BuildError(f"fmu.toml: {exc}", folder) from None
    unknown = sorted(set(data) - {"embed", "default_experiment"})
    if unknown:
        problems.append(f"fmu.toml: unknown keys {unknown} (allowed: embed, default_experiment)")
    names = list(data.get("embed", [])) + list(embed or [])
    if not all(isinstance(n, str) and re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", n) for n in names):
        problems.append(f"embed must list import names, got {names!r}")
    exp_data = data.get("default_experiment", {})
    bad = sorted(set(exp_data) - {"start_time", "step_size", "stop_time"})
    if bad:
        problems.append(f"fmu.toml [default_experiment]: unknown keys {bad}")
    if problems:
        raise BuildError(problems, folder)
    try:
        experiment = Experiment(**exp_data)
    except ValueError as exc:
        raise BuildError(f"fmu.toml [default_experiment]: {exc}", folder) from None
    return FmuConfig(folder, folder.name, tuple(dict.fromkeys(names)), experiment)


# -- sources ------------------------------------------------------------------------------------------

def _py_files(path: Path) -> list[tuple[str, Path]]:
    """(relative posix path, file) of a module file or of every .py file of a package, sorted."""
    if path.is_file():
        return [(path.name, path)]
    out = []
    for f in sorted(path.rglob("*.py")):
        rel = f.relative_to(path)
        if any(part.startswith(".") or part == "__pycache__" for part in rel.parts):
            continue
        out.append((rel.as_posix(), f))
    return out


def _locate(name: str, folder: Path) -> Path:
    """File (module) or directory (package) that import name ``name`` refers to for this FMU."""
    if "." not in name:
        for candidate in (folder / f"{name}.py", folder / name):
            if candidate.is_file() or (candidate / "__init__.py").is_file():
                return candidate
    spec = importlib.util.find_spec(name)
    if spec is None:
        raise BuildError(f"embed: cannot find {name!r} (not in the folder, not importable)", folder)
    if spec.submodule_search_locations:
        locations = [Path(p) for p in spec.submodule_search_locations]
        if len(locations) != 1:
            raise BuildError(f"embed: {name!r} is a namespace package spread over {locations}", folder)
        return locations[0]
    if not spec.origin or not spec.origin.endswith(".py"):
        raise BuildError(f"embed: {name!r} is not a pure-Python module ({spec.origin})", folder)
    return Path(spec.origin)


@dataclass(frozen=True)
class _Sources:
    slave: Path
    docs: tuple[tuple[str, Path], ...]
    embeds: tuple[tuple[str, str, tuple[tuple[str, Path], ...]], ...]  # (import name, private name, files)
    is_package: dict


def _sources(cfg: FmuConfig) -> _Sources:
    problems = []
    embeds = []
    is_package = {}
    private_names = {}
    for name in cfg.embed:
        short = name.rsplit(".", 1)[-1]
        if short in _RESERVED:
            problems.append(f"embed: {name!r} would take the reserved private name {short!r}")
            continue
        if short in private_names:
            problems.append(f"embed: {name!r} and {private_names[short]!r} both end in {short!r}")
            continue
        private_names[short] = name
        path = _locate(name, cfg.folder)
        is_package[name] = path.is_dir()
        embeds.append((name, short, tuple(_py_files(path))))
    if problems:
        raise BuildError(problems, cfg.folder)
    docs = tuple((p.name, p) for p in [cfg.folder / "README.md"] if p.is_file())
    return _Sources(cfg.folder / "slave.py", docs, tuple(embeds), is_package)


def _starts_bytes(starts: Mapping[str, object] | None) -> bytes | None:
    """The canonical JSON of start overrides (None: a default build)."""
    if not starts:
        return None
    return (json.dumps(dict(starts), indent=1, sort_keys=True, default=lambda x: x.item())  # numpy scalars
            + "\n").encode()


def _hash_items(cfg: FmuConfig, src: _Sources, std: Standard, starts: Mapping[str, object] | None = None
                ) -> Iterator[tuple[str, bytes]]:
    yield "format", str(FORMAT_VERSION).encode()
    yield "fmi", str(std.fmi).encode()
    if _starts_bytes(starts) is not None:   # only then: a default build keeps its hash
        yield "starts", _starts_bytes(starts)
    yield "slave.py", src.slave.read_bytes()
    if (cfg.folder / "fmu.toml").is_file():
        yield "fmu.toml", (cfg.folder / "fmu.toml").read_bytes()
    for rel, p in src.docs:
        yield f"doc/{rel}", p.read_bytes()
    for name, short, files in src.embeds:
        for rel, p in files:
            yield f"embed/{name}/{rel}", p.read_bytes()
    for infra in ("core.py", std.adapter, "interface.py", "normalize.py", "build.py"):
        yield f"infra/{infra}", (_HERE / infra).read_bytes()
    for rel in std.runtime:
        yield f"{std.package}/{rel}", (std.directory / rel).read_bytes()
    for lib in sorted((std.directory / "resources" / "binaries").rglob("*")):
        if lib.is_file():
            yield f"binaries/{lib.relative_to(std.directory).as_posix()}", lib.read_bytes()


def _check_pythonfmu(std: Standard) -> None:
    """Refuse to hash or build with a pythonfmu (or pythonfmu3) that is not an installed one.

    Every plain pythonfmu FMU ships a copy of the ``pythonfmu`` package in its ``resources`` folder,
    and pythonfmu puts that folder at the front of sys.path when the FMU is instantiated; a process
    that imports pythonfmu afterwards (or a child that inherits that sys.path) can get the copy,
    which has no builder binaries. Hashing it would call every FMU stale and rebuild it wrongly."""
    libs = list((std.directory / "resources" / "binaries").rglob("*"))
    if not libs or not (std.directory / "builder.py").is_file():
        raise BuildError(f"{std.package} was imported from {std.directory}, which has no builder binaries: "
                         "probably an FMU's embedded copy found first on sys.path (pythonfmu puts "
                         "an instantiated FMU's resources folder at its front). Import pythonfmu "
                         "before loading FMUs, or remove that folder from sys.path.")


def source_hash(folder: Path, embed: Sequence[str] | None = None, fmi: int = 2,
                starts: Mapping[str, object] | None = None) -> str:
    """sha256 (hex) of everything that goes into the FMI ``fmi`` FMU: its folder's sources, the embedded
    packages, this build machinery (core, the adapter), the pythonfmu package's runtime and binaries, and
    the start overrides of a scenario build. Equal hashes give byte-identical FMUs."""
    std = _standard(fmi)
    _check_pythonfmu(std)
    cfg = read_config(folder, embed)
    h = hashlib.sha256()
    for name, data in _hash_items(cfg, _sources(cfg), std, starts):
        h.update(len(name).to_bytes(8, "little") + name.encode() + len(data).to_bytes(8, "little") + data)
    return h.hexdigest()


# -- import rewriting ---------------------------------------------------------------------------------

def _target(module: str, mapping: dict[str, str]) -> str | None:
    for old in sorted(mapping, key=len, reverse=True):
        if module == old or module.startswith(old + "."):
            return mapping[old] + module[len(old):]
    return None


def rewrite_imports(source: str, mapping: dict[str, str], filename: str = "<source>") -> str:
    """Rewrite absolute imports of the modules in ``mapping`` (old prefix -> new prefix) in ``source``.

    Only the module names are replaced, so line numbers are kept. Raises :class:`BuildError` for
    ``import a.b`` without ``as`` of a mapped name (it binds ``a``, which cannot be rewritten) and for a
    remaining import of an unmapped ``auvcosim`` module.
    """
    tree = ast.parse(source, filename)
    lines = source.encode("utf-8").splitlines(keepends=True)
    edits: list[tuple[int, int, int, str]] = []  # (line index, start byte, end byte, text)
    problems = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            new = _target(node.module, mapping)
            if new is None:
                continue
            line = lines[node.lineno - 1]
            m = re.compile(rb"from\s+([\w.]+)").match(line, node.col_offset)
            if not m or m.group(1).decode() != node.module:
                problems.append(f"{filename}:{node.lineno}: write 'from {node.module} import ...' on one line")
                continue
            edits.append((node.lineno - 1, m.start(1), m.end(1), new))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                new = _target(alias.name, mapping)
                if new is None:
                    continue
                if alias.asname is None and "." in alias.name:
                    problems.append(f"{filename}:{node.lineno}: 'import {alias.name}' binds "
                                    f"'{alias.name.split('.')[0]}'; write 'from ... import ...' or use 'as'")
                    continue
                if alias.lineno != alias.end_lineno:
                    problems.append(f"{filename}:{alias.lineno}: import of {alias.name} spans lines")
                    continue
                text = new if alias.asname else f"{new} as {alias.name}"
                start = alias.col_offset
                end = start + len(alias.name.encode())
                if lines[alias.lineno - 1][start:end].decode() != alias.name:
                    problems.append(f"{filename}:{alias.lineno}: unusual formatting of 'import {alias.name}'")
                    continue
                edits.append((alias.lineno - 1, start, end, text))
    for i, start, end, text in sorted(edits, reverse=True):
        lines[i] = lines[i][:start] + text.encode() + lines[i][end:]
    out = b"".join(lines).decode("utf-8")
    for node in ast.walk(ast.parse(out, filename)):
        names = []
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        for n in names:
            if n == "auvcosim" or n.startswith("auvcosim."):
                problems.append(f"{filename}:{node.lineno}: imports {n}, which is not embedded "
                                "(add it to 'embed' in fmu.toml)")
    if problems:
        raise BuildError(problems)
    return out


# -- building -----------------------------------------------------------------------------------------

def _module_names(cfg: FmuConfig, digest: str) -> tuple[str, str]:
    slave_module = slave_module_name(cfg.name, digest)
    return slave_module, slave_module + "_lib"


def _stage(cfg: FmuConfig, src: _Sources, stage: Path, slave_module: str, package: str, std: Standard) -> None:
    """Write the FMU's private package into ``stage`` (the entry module is written by :func:`build_fmu`)."""
    mapping = {std.package: f"{package}.{std.package}", "auvcosim.fmus.interface": f"{package}.interface",
               f"auvcosim.fmus.{std.adapter[:-3]}": f"{package}.interface",
               "auvcosim.fmus.core": f"{package}.core"}
    for name, short, _ in src.embeds:
        mapping[name] = f"{package}.{short}"
    pkg = stage / package
    files: dict[Path, tuple[str, str]] = {}  # destination -> (source text, label)
    files[pkg / "__init__.py"] = (f'"""Private code of FMU {cfg.name!r}: see auvcosim fmus/README.md."""\n',
                                  "__init__.py")
    files[pkg / "core.py"] = ((_HERE / "core.py").read_text("utf-8"), "core.py")
    files[pkg / "interface.py"] = ((_HERE / std.adapter).read_text("utf-8"), std.adapter)
    for rel in std.runtime:
        files[pkg / std.package / rel] = ((std.directory / rel).read_text("utf-8"), f"{std.package}/{rel}")
    for name, short, entries in src.embeds:
        for rel, p in entries:
            dest = pkg / short / rel if src.is_package[name] else pkg / f"{short}.py"
            files[dest] = (p.read_text("utf-8"), f"{name}:{rel}")
    problems = []
    for dest, (text, label) in files.items():
        try:
            text = rewrite_imports(text, mapping, label)
        except BuildError as exc:
            problems.extend(exc.problems)
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_text(text, "utf-8")
    try:
        (pkg / "slave.py").write_text(rewrite_imports(src.slave.read_text("utf-8"), mapping, "slave.py"), "utf-8")
    except BuildError as exc:
        problems.extend(exc.problems)
    if problems:
        raise BuildError(problems, cfg.folder)


def _entry_module(name: str, package: str, class_name: str) -> str:
    """Source of the FMU's top-level module, the one pythonfmu 0.7.0 loads: an import of the slave class.

    pythonfmu's wrapper, at every fmi2Instantiate, imports this module, then compiles its file from source
    (not from the bytecode cache) and runs it once more, in the module's namespace with fresh locals, to
    find the class; it keeps the class of that run alive for good (a list of the class's MRO is never
    released) and releases one reference to the module's namespace that it never took. With the slave's
    own source here each instantiation compiled it again (0.7-1.1 ms), rebuilt its interface table and
    leaked that class with its table; with this module (the slave lives in ``P.slave``, imported once per
    process) it finds the same class every time, and the last line holds one more reference to the
    namespace per run, so the released ones never free it."""
    return (f'"""Entry module of FMU {name!r}: the slave class lives in {package}.slave.\n\n'
            f"pythonfmu runs this file again at every instantiation (see auvcosim.fmus.build._entry_module).\n"
            f'"""\n'
            f"from {package}.slave import {class_name}  # noqa: F401\n\n"
            f"# each run holds one reference to this namespace: pythonfmu 0.7.0 releases one it never took\n"
            f'globals().setdefault("_held_by_runs", []).append(globals())\n')


def _entry_module3(name: str, package: str, class_name: str) -> str:
    """Source of an FMI 3.0 FMU's top-level module, the one pythonfmu3 loads.

    pythonfmu3 imports it once per process (cached), and finds the slave class -- in its builder and again
    in the FMU's C wrapper at every instantiation -- by the first line of this file matching
    ``class X(... Fmi3Slave ...):``; a slave deriving from ``InterfaceSlave`` has no such line. So the
    class is named here once more, a subclass adding nothing, and ``slave.py`` stays as written. The
    class statement is the second line: the wrapper builds its regular expression anew for every line
    it reads (~55 us a line, measured: 9 lines before it cost ~0.4 ms per instantiation), so the two
    imports share the first line and the explanation comes after the class."""
    return (f"from {package}.pythonfmu3 import Fmi3Slave; from {package}.slave import {class_name} as _Slave\n"
            f"class {class_name}(_Slave, Fmi3Slave):\n"
            f"    __doc__ = _Slave.__doc__\n\n\n"
            f"# Entry module of FMU {name!r} (FMI 3.0): the slave class lives in {package}.slave. pythonfmu3\n"
            f"# finds the class by the first class statement naming Fmi3Slave; it reads this file line by line\n"
            f"# at every instantiation, hence the two lines above (see auvcosim.fmus.build._entry_module3).\n")


@contextlib.contextmanager
def _staged_import(stage: Path, slave_module: str, package: str, std: Standard):
    """Make the staged code importable in this process, with ``P.pythonfmu`` (``P.pythonfmu3``) aliased to
    the host's package (its builder checks ``issubclass(..., Fmi2Slave)`` with its own class);
    on exit remove every trace from sys.modules and sys.path."""
    aliases = {f"{package}.{std.package}": std.module}
    for rel in std.runtime:
        if rel != "__init__.py":
            mod = importlib.import_module(f"{std.package}.{rel[:-3]}")
            aliases[f"{package}.{std.package}.{rel[:-3]}"] = mod
    def ours(name: str) -> bool:
        return name == slave_module or name == package or name.startswith(package + ".")

    # An instance of this very FMU may already run in the process: pythonfmu then holds the slave
    # module (and its private package) in sys.modules under the same names. Set them aside for the
    # staged import and put them back afterwards, so the running instance is not disturbed.
    parked = {name: mod for name, mod in sys.modules.items() if ours(name)}
    for name in parked:
        del sys.modules[name]
    saved_path = list(sys.path)
    saved_bytecode = sys.dont_write_bytecode
    sys.dont_write_bytecode = True
    sys.modules.update(aliases)
    sys.path.insert(0, str(stage))
    try:
        yield
    finally:
        sys.path[:] = [p for p in saved_path]
        sys.dont_write_bytecode = saved_bytecode
        for name in list(sys.modules):
            if ours(name):
                del sys.modules[name]
        sys.modules.update(parked)
        importlib.invalidate_caches()


def _host_var(v) -> Var:
    """The host-side Var equal to a Var of the staged (private) interface module."""
    values = {f.name: getattr(v, f.name) for f in fields(Var)}
    values["causality"] = host_core.Causality[v.causality.name]
    values["variability"] = host_core.Variability[v.variability.name]
    values["type"] = host_core.VarType(v.type.value)
    values["initial"] = None if v.initial is None else host_core.Initial[v.initial.name]
    return Var(**values)


def _slave_class(module, folder: Path, std: Standard = STANDARDS[2]):
    base = pythonfmu.Fmi2Slave if std.fmi == 2 else pythonfmu3.Fmi3SlaveBase
    candidates = [obj for _, obj in inspect.getmembers(module, inspect.isclass)
                  if obj.__module__ == module.__name__ and issubclass(obj, base)
                  and not inspect.isabstract(obj)]
    if len(candidates) != 1:
        raise BuildError(f"slave.py must define exactly one {base.__name__} subclass, found "
                         f"{[c.__name__ for c in candidates]}", folder)
    cls = candidates[0]
    if not isinstance(getattr(cls, "INTERFACE", None), tuple) or not cls.INTERFACE:
        raise BuildError(f"{cls.__name__} has no INTERFACE tuple (subclass InterfaceSlave)", folder)
    return cls


def build_fmu(folder: Path, out_dir: Path, embed: Sequence[str] | None = None, fmi: int = 2,
              starts: Mapping[str, object] | None = None, scenario: str | None = None) -> Path:
    """Build the FMU folder into ``<out_dir>/<folder name>.fmu`` for FMI ``fmi`` (2 or 3); return that path.

    ``embed`` adds import names to those listed in ``fmu.toml``. ``starts`` ({parameter: value})
    replaces declared start values -- in modelDescription.xml and, through
    ``resources/auvcosim_starts.json``, in the slave's own defaults -- so a host that sets no
    parameters runs them; the build record names ``scenario``. The result validates with
    ``fmpy.validation.validate_fmu`` and is byte-identical for identical sources and starts (see
    :func:`source_hash`, which includes the starts: a scenario build never passes for a default one).
    """
    std = _standard(fmi)
    cfg = read_config(folder, embed)
    src = _sources(cfg)
    digest = source_hash(cfg.folder, embed, fmi, starts)
    slave_module, package = _module_names(cfg, digest)
    guid = str(uuid.uuid5(GUID_NAMESPACE, f"{cfg.name}:{digest}"))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="auvcosim_fmu_") as tmp:
        stage, raw_dir, doc_dir = Path(tmp) / "stage", Path(tmp) / "raw", Path(tmp) / "doc"
        stage.mkdir()
        _stage(cfg, src, stage, slave_module, package, std)
        for rel, p in src.docs:
            doc_dir.mkdir(exist_ok=True)
            (doc_dir / rel).write_bytes(p.read_bytes())
        with _staged_import(stage, slave_module, package, std):
            try:
                module = importlib.import_module(f"{package}.slave")
            except Exception as exc:
                raise BuildError(f"importing slave.py failed: {type(exc).__name__}: {exc}", cfg.folder) from exc
            cls = _slave_class(module, cfg.folder, std)
            entry = _entry_module if std.fmi == 2 else _entry_module3
            (stage / f"{slave_module}.py").write_text(entry(cfg.name, package, cls.__name__), "utf-8")
            variables = tuple(_host_var(v) for v in cls.INTERFACE)
            if starts:
                try:
                    variables = with_starts(variables, starts, cfg.name)
                except InterfaceError as exc:
                    raise BuildError(exc.problems, cfg.folder) from None
            model_identifier = getattr(cls, "MODEL_NAME", cls.__name__)
            if std.fmi == 2:
                raw = FmuBuilder.build_FMU(stage / f"{slave_module}.py", dest=raw_dir,
                                           project_files=[stage / package],
                                           documentation_folder=doc_dir if src.docs else None)
            else:
                raw = Fmu3Builder.build_FMU(stage / f"{slave_module}.py", dest=raw_dir,
                                            project_files=[stage / package],
                                            documentation_folder=doc_dir if src.docs else None)
        record = {
            "format": FORMAT_VERSION, "fmu": cfg.name, "model_identifier": model_identifier,
            "guid": guid, "source_hash": digest, "slave_module": slave_module, "package": package,
            "embed": list(cfg.embed), std.package: std.module.__version__,
        }
        if std.fmi != 2:
            record["fmi"] = std.fmi
        extra = {}
        if starts:
            record.update(scenario=scenario, start_overrides=sorted(starts))
            extra[f"resources/{START_OVERRIDES}"] = _starts_bytes(starts)
        normalize = normalize_fmu if std.fmi == 2 else normalize_fmu3
        tool = "PythonFMU" if std.fmi == 2 else "PythonFMU3"
        out = normalize(
            raw, out_dir / f"{cfg.name}.fmu", variables, guid=guid,
            generation_tool=f"{tool} {std.module.__version__} + auvcosim.fmus.build {FORMAT_VERSION}",
            experiment=cfg.experiment,
            extra_entries={BUILD_RECORD: (json.dumps(record, indent=1, sort_keys=True) + "\n").encode(), **extra},
            drop_prefixes=(f"resources/{std.package}/",))  # the package's shared copy; ours is private
    return out


def read_build_record(fmu: Path) -> dict | None:
    """The build record of a built FMU, or None if the file is missing or not one of ours."""
    import zipfile

    try:
        with zipfile.ZipFile(fmu) as zf:
            return json.loads(zf.read(BUILD_RECORD))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def is_stale(folder: Path, fmu: Path, embed: Sequence[str] | None = None, fmi: int = 2,
             starts: Mapping[str, object] | None = None) -> bool:
    """True if ``fmu`` is missing, unreadable, or was built from other sources than ``folder`` now has
    for FMI ``fmi`` (an FMU of the other standard is stale too: its hash differs), or with other start
    overrides (a scenario build is stale as a default build and vice versa)."""
    record = read_build_record(Path(fmu))
    return record is None or record.get("source_hash") != source_hash(folder, embed, fmi, starts)


def build_all(out_dir: Path, root: Path | None = None, force: bool = False, fmi: int = 2) -> list[Path]:
    """Build every FMU folder under ``root`` (default fmus/) that is missing or stale in ``out_dir``,
    for FMI ``fmi`` (2 or 3).

    Returns the paths of all FMUs (built or already current), in :func:`discover` order.
    """
    out_dir = Path(out_dir)
    paths = []
    for folder in discover(root):
        target = out_dir / f"{folder.name}.fmu"
        if force or is_stale(folder, target, fmi=fmi):
            build_fmu(folder, out_dir, fmi=fmi)
        paths.append(target)
    return paths
