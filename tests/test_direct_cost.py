"""The direct-solver cost study: MUMPS's estimates, out-of-core factors, the report."""

import pytest
from mpi4py import MPI

from conftest import CONFIGS
from skin_fenicsx.evidence import direct_cost as D

COMM = MPI.COMM_WORLD


@pytest.fixture(scope="module")
def demo_matrix():
    A, problem = D.assemble_jacobian(str(CONFIGS / "demo.yaml"), (), COMM)
    yield A, problem.num_dofs(), problem.cfg.solver
    A.destroy()


def test_the_analysis_estimates_without_factorising(demo_matrix):
    """The 1 MB cap stops MUMPS after the analysis (INFOG(1) = -19), and the estimates
    are those a real factorisation then uses: in core at least what it needs, out of
    core less."""
    A, dofs, spec = demo_matrix
    est = D.analyse(A, spec)
    assert est["refused"] == -19
    assert est["entries"] > dofs and est["flops"] > est["entries"]
    assert 0 < est["ooc_mb"] < est["in_core_mb"] <= est["in_core_total_mb"]
    got = D.factorise(A, spec, ooc=False)
    got["x"].destroy()
    assert got["ok"] and 0 < got["used_mb"] <= est["in_core_mb"]


def test_out_of_core_factors_give_the_same_solution_in_less_memory(demo_matrix, tmp_path,
                                                                   monkeypatch):
    A, _, spec = demo_matrix
    where = COMM.bcast(str(tmp_path), root=0)
    monkeypatch.setenv("MUMPS_OOC_TMPDIR", where)
    core = D.factorise(A, spec, ooc=False)
    disk = D.factorise(A, spec, ooc=True)
    assert core["ok"] and disk["ok"]
    assert disk["mode"] == "out of core" and disk["used_mb"] < core["used_mb"]
    x, y = core.pop("x"), disk.pop("x")
    diff = (x - y).norm() / x.norm()
    x.destroy(), y.destroy()
    assert diff < 1e-10


def _row(key, dofs, in_core_total, ooc_total, factor=None):
    est = dict(entries=1e9, flops=1e13, in_core_mb=in_core_total / 2,
               in_core_total_mb=in_core_total, ooc_mb=ooc_total / 2,
               ooc_total_mb=ooc_total, ordering="PORD", refused=-19)
    case = next(c for c in D.CASES if c.key == key)
    row = dict(key=key, title=case.title, dofs=dofs, estimate=est)
    if factor:
        row["factor"] = dict(mode="out of core", factor_s=500.0, solve_s=12.0,
                             used_mb=8000, used_total_mb=14000, ok=True)
    return row


def test_the_report_says_what_does_not_fit_and_what_a_scene_costs():
    results = {"demo": _row("demo", 6000, 100, 70),
               "paper-mixed": _row("paper-mixed", 595194, 56000, 19000, factor=True),
               "scene": dict(command="skin-fenicsx run configs/full.yaml", dofs=595194,
                             status="completed", t_final=1.0, wall_s=1800.0, ranks=2,
                             peak_rss_mb=9000.0,
                             stats=dict(steps=2, newton=6, linear=30, cutbacks=0,
                                        min_J=0.98, assemble=60, setup=1000, solve=700)),
               "_meta": dict(memory_mb=24000, ranks=2)}
    text = D.render(results)
    found = D.findings(results, 24000)
    assert len(found) == 2, found
    assert "needs 54.7 GB, 2.3 times this machine's memory" in found[0]
    assert "18.6 GB, which fits" in found[0]
    assert "900 s per step" in found[1] and "at least 25 hours" in found[1]
    assert "demo mesh, standard" in text and "needs" not in text.split("## Findings")[0]
    assert "peak memory 8.8 GB in the larger process" in text
    assert "| paper's mesh, mixed | out of core | 500.0 | 12.00 | 7.8 GB / 13.7 GB | 20 |" \
        in text
