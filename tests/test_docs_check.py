"""scripts/docs_check.py: a generated doc is listed when an input changed since its stamp."""

import subprocess
import sys

import pytest

from conftest import ROOT
from skin_fenicsx.app.config_doc import reference_markdown
from skin_fenicsx.evidence.docs_check import check, format_findings
from skin_fenicsx.evidence.docs_registry import (DOCS, Entry, read_stamps, stamp, stamp_text,
                                                 strip_stamps)

GEN = '"""A report."""\nfrom .base import fmt\n\n\ndef render(x):\n    return fmt(x)\n'
OTHER = "def other():\n    return 1\n"


def _git(root, *args):
    subprocess.run(["git", *args], cwd=root, check=True, capture_output=True,
                   env={"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t",
                        "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t",
                        "HOME": str(root), "PATH": "/usr/bin:/bin"})


def _repo(tmp_path):
    """A repository with two generators, their docs stamped at the first commit."""
    root = tmp_path / "repo"
    (root / "pkg").mkdir(parents=True)
    (root / "docs").mkdir()
    (root / "pkg" / "gen.py").write_text(GEN)
    (root / "pkg" / "other.py").write_text(OTHER)
    (root / "docs" / "data.json").write_text('{"a": 1}\n')
    _git(root, "init", "-q")
    _git(root, "add", ".")
    _git(root, "commit", "-q", "-m", "first")
    entries = [Entry("a", "docs/a.md", "gen a", ("pkg/gen.py",), cost="redraw",
                     data=("docs/data.json",)),
               Entry("b", "docs/b.md", "gen b", ("pkg/other.py",), cost="runs")]
    for e in entries:
        (root / e.doc).write_text(f"# {e.key}\n\n" + stamp_text(e, root=root) + "\n")
    _git(root, "add", ".")
    _git(root, "commit", "-q", "-m", "docs")
    return root, entries


def _by_key(findings):
    return {f.entry.key: f for f in findings}


def test_changed_input_is_listed_and_unchanged_is_not(tmp_path):
    root, entries = _repo(tmp_path)
    assert not any(f.stale for f in check(root, entries))
    (root / "pkg" / "gen.py").write_text(GEN.replace("fmt(x)", "fmt(2 * x)"))
    _git(root, "commit", "-qam", "change the report")
    found = _by_key(check(root, entries))
    assert found["a"].stale and found["a"].fail, format_findings(found.values())
    assert "pkg/gen.py (modified)" in " ".join(found["a"].reasons)
    assert not found["b"].stale
    # an uncommitted change counts too, and a run-cost doc is listed without failing
    (root / "pkg" / "other.py").write_text(OTHER.replace("1", "2"))
    found = _by_key(check(root, entries))
    assert found["b"].stale and not found["b"].fail
    assert "pkg/other.py (modified)" in " ".join(found["b"].reasons)


def test_moved_input_and_import_only_change_are_not_changes(tmp_path):
    root, entries = _repo(tmp_path)
    (root / "pkg" / "sub").mkdir()
    _git(root, "mv", "pkg/other.py", "pkg/sub/other.py")
    moved = GEN.replace("from .base import fmt", "from ..util.base import fmt")
    (root / "pkg" / "gen.py").write_text(moved)
    _git(root, "commit", "-qam", "regroup")
    entries = [entries[0], Entry("b", "docs/b.md", "gen b", ("pkg/sub/other.py",))]
    assert not any(f.stale for f in check(root, entries)), format_findings(check(root, entries))


def test_data_change_unclean_stamp_and_missing_stamp_are_listed(tmp_path):
    root, entries = _repo(tmp_path)
    (root / "docs" / "data.json").write_text('{"a": 2}\n')
    assert _by_key(check(root, entries))["a"].fail
    (root / "pkg" / "other.py").write_text(OTHER + "\n# edited\n")
    (root / "docs" / "b.md").write_text("# b\n\n" + stamp_text(entries[1], root=root) + "\n")
    stamps = read_stamps((root / "docs" / "b.md").read_text())
    assert not stamps["b"]["clean"] and "pkg/other.py" in stamps["b"]["tree"]
    _git(root, "checkout", "-q", "--", "pkg/other.py")
    found = _by_key(check(root, entries))
    assert found["b"].stale and "unclean" in found["b"].reasons[0]
    (root / "docs" / "b.md").write_text("# b\n")
    assert "no stamp" in _by_key(check(root, entries))["b"].reasons[0]


def test_config_doc_drift_fails(tmp_path):
    root, _ = _repo(tmp_path)
    cfg = [Entry("config", "docs/config.md", "scripts/config_reference.py", ("pkg/gen.py",),
                 cost="check")]
    text = reference_markdown()
    (root / "docs" / "config.md").write_text(text + "\n" + stamp_text(cfg[0], root=root) + "\n")
    assert not check(root, cfg)[0].stale
    (root / "docs" / "config.md").write_text(text.replace("Config keys", "Config") + "\n"
                                             + stamp_text(cfg[0], root=root) + "\n")
    found = check(root, cfg)[0]
    assert found.fail and "differs" in found.reasons[0]


@pytest.mark.serial
def test_stamp_replaces_its_own_line_and_keeps_the_others(tmp_path):
    root, entries = _repo(tmp_path)
    doc = root / "docs" / "a.md"
    two = Entry("a2", "docs/a.md", "gen a2", ("pkg/other.py",))
    doc.write_text(doc.read_text() + stamp_text(two, root=root) + "\n")
    from skin_fenicsx.evidence import docs_registry

    registry = docs_registry.DOCS
    docs_registry.DOCS = tuple(entries) + (two,)
    try:
        stamp(doc, "a", "gen a --again", root=root)
        stamp(doc, "a", "gen a --third", root=root)
    finally:
        docs_registry.DOCS = registry
    stamps = read_stamps(doc.read_text())
    assert set(stamps) == {"a", "a2"} and stamps["a"]["command"] == "gen a --third"
    assert strip_stamps(doc.read_text()) == "# a\n"


def test_registry_paths_exist_and_docs_check_runs():
    for e in DOCS:
        assert (ROOT / e.doc).is_file(), e.doc
        for path in e.inputs():
            assert (ROOT / path).exists(), f"{e.key}: input {path} does not exist"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "docs_check.py")],
                          capture_output=True, text=True, cwd=ROOT)
    assert "generated docs:" in proc.stdout, proc.stderr
    assert proc.returncode in (0, 1)


def test_yaml_comment_is_not_a_change_and_a_value_is(tmp_path):
    root, entries = _repo(tmp_path)
    (root / "scene.yaml").write_text("# wall time: hours\ntime: {t_end: 50.0}\n")
    _git(root, "add", "scene.yaml")
    _git(root, "commit", "-qm", "config")
    e = Entry("c", "docs/c.md", "gen c", ("pkg/gen.py",), runs=("scene.yaml",))
    (root / "docs" / "c.md").write_text("# c\n\n" + stamp_text(e, root=root) + "\n")
    (root / "scene.yaml").write_text("# wall time: 354 s on 2 ranks\ntime: {t_end: 50.0}\n")
    assert not check(root, [e])[0].stale
    (root / "scene.yaml").write_text("time: {t_end: 25.0}\n")
    found = check(root, [e])[0]
    assert found.stale and not found.fail and "scene.yaml (modified)" in found.reasons[0]
