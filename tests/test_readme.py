"""The README and the docs stay true to the repository.

* every relative link of README.md and docs/*.md names a file of the repository, and
  every ``#anchor`` names a heading of the page it points to;
* no link and no text points outside the repository (a user has only the repository);
* the README's config tables list every shipped config under ``configs/`` (the
  verification scenes and studies included), and nothing else.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]

#: [text](target) and ![alt](target), with an optional "title".
_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
_FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
_HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.M)
_CONFIG_CELL = re.compile(r"^\|\s*`(configs/[^`]+\.yaml)`\s*\|", re.M)


def _prose(text: str) -> str:
    """The page without its fenced code blocks (links there are code, not links)."""
    return _FENCE.sub("", text)


def _links(page: Path) -> list[str]:
    return _LINK.findall(_prose(page.read_text(encoding="utf-8")))


def _slug(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, markup and punctuation dropped,
    spaces to hyphens."""
    text = re.sub(r"[`*_]|\[([^\]]*)\]\([^)]*\)", r"\1", heading).strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for heading in _HEADING.findall(_prose(page.read_text(encoding="utf-8"))):
        slug = _slug(heading)
        n = seen.get(slug, 0)
        out.add(slug if n == 0 else f"{slug}-{n}")
        seen[slug] = n + 1
    return out


def _local_links():
    for page in PAGES:
        for target in _links(page):
            if not _SCHEME.match(target):
                yield page, target


def test_the_pages_have_links_to_check():
    """The link pattern finds the README's links (a broken pattern would pass vacuously)."""
    targets = _links(README)
    assert "docs/model.md" in targets
    assert any(t.endswith(".png") for t in targets)


def test_slugs_follow_github():
    assert _slug("Accuracy: time error control and nested meshes") == \
        "accuracy-time-error-control-and-nested-meshes"
    assert _slug("Weak form (eqs. 10-11) and time discretisation") == \
        "weak-form-eqs-10-11-and-time-discretisation"
    assert _slug("Does the 2 GPa stratum corneum decide the stress state?") == \
        "does-the-2-gpa-stratum-corneum-decide-the-stress-state"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve_inside_the_repository(page):
    bad = []
    for target in _links(page):
        if _SCHEME.match(target):
            continue
        path, _, anchor = target.partition("#")
        if path.startswith("/"):
            bad.append(f"{target}: absolute path")
            continue
        dest = (page.parent / path).resolve() if path else page
        if ROOT not in dest.parents and dest != ROOT:
            bad.append(f"{target}: outside the repository")
        elif not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    assert not bad, f"{page.relative_to(ROOT)}: " + "; ".join(bad)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_reference_to_files_outside_the_repository(page):
    text = page.read_text(encoding="utf-8")
    for outside in ("../shared", "/work/shared", "/work/main", "file://"):
        assert outside not in text, f"{page.relative_to(ROOT)} refers to {outside}"


def _readme_configs() -> list[str]:
    return _CONFIG_CELL.findall(README.read_text(encoding="utf-8"))


def test_every_config_in_the_readme_tables_exists():
    listed = _readme_configs()
    assert listed, "no config table found in README.md"
    missing = [c for c in listed if not (ROOT / c).is_file()]
    assert not missing, f"README.md lists configs that do not exist: {missing}"
    assert len(listed) == len(set(listed)), "a config is listed twice"


def test_every_shipped_config_is_in_the_readme_tables():
    shipped = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "configs").rglob("*.yaml"))
    assert shipped
    absent = sorted(set(shipped) - set(_readme_configs()))
    assert not absent, f"configs missing from the README's tables: {absent}"


def _model_table() -> dict[str, list[float]]:
    """The per-layer rows of docs/model.md's Table 1: key -> the four layers' values."""
    rows = {}
    text = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 8 and re.fullmatch(r"`\w+`", cells[1]):
            rows[cells[1].strip("`")] = [float(c) for c in cells[3:7]]
    return rows


def test_the_model_pages_table_1_is_the_codes():
    """docs/model.md gives the values of PAPER_LAYERS, layer by layer, and the blood and
    surface defaults of config.py."""
    from skin_fenicsx.config import KELVIN, PAPER_LAYERS, Blood, Surface

    rows = _model_table()
    keys = set(next(iter(PAPER_LAYERS.values())))
    assert set(rows) == keys, f"docs/model.md's layer table has keys {sorted(rows)}"
    for key, values in rows.items():
        code = [PAPER_LAYERS[name][key] for name in PAPER_LAYERS]
        assert values == pytest.approx(code, rel=1e-12), key
    text = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")
    blood, surface = Blood(), Surface()
    for symbol, code in (("ρ_b", blood.rho), ("c_b", blood.c), ("h", surface.h),
                         ("ϑ_ext", surface.T_ext - KELVIN), ("ϑ_art", blood.T_art - KELVIN)):
        stated = re.search(rf"(?<!\w){symbol} = ([0-9.]+(?:e[+-]?[0-9]+)?)", text)
        assert stated, f"docs/model.md states no value of {symbol}"
        assert float(stated.group(1)) == pytest.approx(code, rel=1e-12), symbol
