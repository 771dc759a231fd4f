"""The burn threshold sweep: threshold interpolation, and its point integrals against the
scene's own damage field."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from skin_fenicsx.evidence import burns
from test_damage import K, PUBLISHED, _ramp_reference


def test_crossing_interpolates_log_omega_in_log_time():
    times = [1.0, 2.0, 4.0, 8.0]
    # Ω = t²: the level 10 is reached at √10 s, exactly, in log-log
    th = burns.crossing(times, [t * t for t in times], 10.0)
    assert th.bound == "" and th.value == pytest.approx(math.sqrt(10.0), rel=1e-12)
    assert burns.crossing(times, [5, 6, 7, 8], 1.0).bound == "<"
    assert burns.crossing(times, [0, 0, 0.1, 0.2], 1.0).bound == ">"
    # no damage before the bracketing contact: the later contact time is the answer
    assert burns.crossing(times, [0, 0, 3, 9], 1.0).value == 4.0
    assert burns.crossing(times, [0, 0, 3, 9], 1.0).text() == "4 s"


def test_point_integrals_are_the_published_rates_over_the_point_history(monkeypatch):
    """The sweep's Ω at the judged points (0.1 mm, the basal layer under the 0.02 mm
    stratum corneum and 0.08 mm viable epidermis; 1.6 mm, the dermis base), for every
    model, equals the published rate (test_damage.PUBLISHED) integrated by Gauss
    quadrature over ϑ linear between the accepted states at that point."""
    seen = {}

    class Recorded(burns._InterfaceDamage):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            seen["points"], seen["history"] = self.evaluate.points, []

        def start(self, t, step):
            super().start(t, step)
            seen["history"].append((0.0, self.theta.copy()))

        def on_step(self, rec):
            super().on_step(rec)
            seen["history"].append((rec.dt, self.theta.copy()))

    monkeypatch.setattr(burns, "_InterfaceDamage", Recorded)
    plan = burns.Plan(temperatures=(70.0,), contact_times=(2.0,), cooldown=6.0)
    res = burns.run_contact(70.0, 2.0, plan, comm=MPI.COMM_WORLD)
    assert np.allclose(seen["points"], [[0, 0, 6.0 - 0.1], [0, 0, 6.0 - 1.6]], atol=1e-12)
    assert sorted(res["omega"]) == sorted(PUBLISHED)
    hist = seen["history"]
    assert len(hist) == res["steps"] + 1
    for name, where in res["omega"].items():
        for j, key in enumerate(("basal", "dermis_base")):
            ref = sum(_ramp_reference(name, a[j] - K, b[j] - K, dt,
                                      n=max(4, int(8 * abs(b[j] - a[j]))))
                      for (_, a), (dt, b) in zip(hist[:-1], hist[1:]))
            assert where[key] == pytest.approx(ref, rel=1e-10, abs=1e-300), (name, key)
    assert res["omega"]["henriques"]["basal"] > 0.1  # the contact burns the basal layer


@pytest.mark.serial
@pytest.mark.slow
def test_burn_thresholds_script_quick(tmp_path):
    import subprocess
    import sys

    from conftest import ROOT

    out = tmp_path / "damage.md"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "burn_thresholds.py"),
                           "--quick", "--out", str(out)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    text = out.read_text()
    assert "### Contact time to each burn degree" in text and "| 60 |" in text
    assert (tmp_path / "damage_thresholds.png").is_file()
    assert (tmp_path / "burn_thresholds.json").is_file()


def test_cost_table_of_the_damage_variants():
    from skin_fenicsx.evidence.burns_report import _cost_text

    costs = [dict(label="no damage", wall=10.0, newton=50, dofs=6000, damage=None,
                  damage_wall=None),
             dict(label="henriques", wall=12.0, newton=50, dofs=6000, damage_wall=0.5,
                  damage={"depth_omega1_mm@t_press": 1.1, "depth_omega1_mm@end": 1.2,
                          "omega_dermis_base@t_press": 0.05, "omega_dermis_base@end": 0.07})]
    text = "\n".join(_cost_text(costs))
    assert "| henriques | 12 | 1.2 | 50 | 0.5 | 1.1 | 1.2 | 0.05 | 0.07 |" in text
