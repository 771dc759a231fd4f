"""docs/volume_anatomy.md's text: who ran each case, and the same cases' ends in stability.md."""

import copy
import json

from conftest import ROOT
from skin_fenicsx.evidence import volume_anatomy as V


def _cases():
    stored = json.loads((ROOT / "docs" / "volume_anatomy.json").read_text())
    case = stored["depth5-mixed"]
    a = dict(copy.deepcopy(case), title="case A", t_final=23.5, command="scripts/x.py --a",
             ranks=1, revision="abc1234")
    b = copy.deepcopy(case)
    b.pop("command", None)
    b.update(title="case B", t_final=20.0)
    return {"a": a, "b": b}


def test_run_by_is_the_case_s_own_command_or_not_recorded():
    text = V.render(dict(_cases(), _meta=dict(command="scripts/x.py --last", ranks=2)))
    rows = {line.split(" | ")[0][2:]: line for line in text.splitlines()
            if line.startswith("| case ")}
    assert "`scripts/x.py --a`, 1 rank(s), revision abc1234" in rows["case A"]
    assert "not recorded" in rows["case B"] and "--last" not in rows["case B"]


def test_same_cases_in_stability_are_set_side_by_side():
    stability = {"cases": {"a": dict(status="failed", t_final=23.86)},
                 "runs": [dict(command="stress --sections cases", sections=["cases"],
                               cases=[], revision="r0", ranks=1),
                          dict(command="stress --cases a", sections=["cases"], cases=["a"],
                               revision="r1", ranks=2),
                          dict(command="stress --cases z", sections=["cases"], cases=["z"],
                               revision="r2", ranks=1)]}
    text = V.render(_cases(), stability)
    section = text.split("## The same cases in docs/stability.md", 1)[1]
    lines = [s for s in section.splitlines() if s.startswith("- ")]
    assert len(lines) == 1 and lines[0].startswith("- case A: here failed at t = 23.5 s")
    assert "23.86 s" in lines[0] and "`stress --cases a`, revision r1, 2 rank(s)" in lines[0]
    assert "## The same cases" not in V.render(_cases())
