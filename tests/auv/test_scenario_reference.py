"""docs/scenarios.md against the scenario parser: the documented keys are the parser's declared keys (a key
added to the parser fails here until it is documented), each documented default parses to the scenario of
the key left out, each documented refused value is refused, and the page's example parses."""
from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from auvcosim.orchestrator.auv.scenario import SCHEMA, parse_scenario
from auvcosim.orchestrator.cosim.errors import ConfigurationError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

DOC = Path(__file__).resolve().parents[2] / "docs" / "scenarios.md"
#: the keys of a [components.NAME] table (the parser checks them itself, they are not in SCHEMA)
COMPONENT_KEYS = ("fmu", "parameters")
_ROW = re.compile(r"^\| `(?:\[(?P<section>[^\]]+)\] )?(?P<key>[A-Za-z_0-9]+)` \|")


def _rows() -> dict:
    """{(section, key): [type, default, allowed, refused]} of the page's key table."""
    rows = {}
    for line in DOC.read_text().splitlines():
        m = _ROW.match(line)
        if m:
            section = m["section"] or ""
            section = section.split(".")[0] if section.startswith(("components.", "link.")) else section
            cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
            assert len(cells) == 5, f"docs/scenarios.md row {line!r} has {len(cells)} cells, expected 5"
            assert (section, m["key"]) not in rows, f"{section} {m['key']} documented twice"
            rows[(section, m["key"])] = cells[1:]
    return rows


ROWS = _rows()
DECLARED = {(s, k) for s, keys in SCHEMA.items() if s != "components" for k in keys} | {
    ("components", k) for k in COMPONENT_KEYS}


def test_every_declared_key_is_documented_and_nothing_else():
    missing = sorted(DECLARED - set(ROWS))
    extra = sorted(set(ROWS) - DECLARED)
    assert not missing, f"scenario keys the parser declares but docs/scenarios.md does not document: {missing}"
    assert not extra, f"docs/scenarios.md documents keys the parser does not know: {extra}"


def _literal(cell: str):
    """The TOML value of a cell that is one `...` literal (optionally followed by a remark in brackets), else None."""
    m = re.fullmatch(r"`([^`]+)`(?: \(.*\))?", cell)
    return tomllib.loads(f"v = {m[1]}")["v"] if m else None


def _data(section: str, key: str, value, dummy_fmu: Path) -> dict:
    if section == "":
        return {key: value}
    if section == "components":
        table = {"fmu": str(dummy_fmu)}
        table[key] = value
        return {"components": {"controller": table}}
    if section == "link":             # a [link.NAME] table needs its two ends
        return {"link": {"command": {"from": "controller", "to": "plant", key: value}}}
    if section == "run" and key == "bounds":
        return {"run": {"bounds": value}}
    return {section: {key: value}}


@pytest.fixture
def dummy_fmu(tmp_path) -> Path:
    path = tmp_path / "mine.fmu"
    path.write_bytes(b"")        # the parser checks that the file exists; nothing loads it
    return path


@pytest.mark.parametrize("section,key", sorted(k for k, cells in ROWS.items()
                                               if k[0] != "components" and _literal(cells[1]) is not None))
def test_documented_default_is_the_parsers(section, key, dummy_fmu):
    default = _literal(ROWS[(section, key)][1])
    assert parse_scenario(_data(section, key, default, dummy_fmu)) == parse_scenario({})


def test_most_defaults_are_checked_values():
    literal = [k for k, cells in ROWS.items() if _literal(cells[1]) is not None]
    assert len(literal) >= 0.6 * len(ROWS)


@pytest.mark.parametrize("section,key", sorted(ROWS))
def test_documented_refused_value_is_refused(section, key, dummy_fmu):
    bad = _literal(ROWS[(section, key)][3])
    assert bad is not None, f"docs/scenarios.md: give {section} {key} a refused value as one `literal`"
    with pytest.raises(ConfigurationError) as info:
        parse_scenario(_data(section, key, bad, dummy_fmu))
    text = str(info.value)
    assert key in text or (section and section in text), text


def test_the_page_example_parses():
    block = re.search(r"```toml\n(.*?)```", DOC.read_text(), re.S)[1]
    sc = parse_scenario(tomllib.loads(block))
    assert sc.name == "dcal-noise" and sc.mission.duration == 200.0
