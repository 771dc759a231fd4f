"""Shared fixtures.  Tests run serially and under mpirun (the part not marked serial)."""

from __future__ import annotations

import gc
from dataclasses import replace
from pathlib import Path

import pytest
import yaml
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run the tests marked slow (make test-all, make test-slow)")
    parser.addoption("--module-report", default=None, metavar="PATH",
                     help="record which package modules each test runs a function of; write "
                          "{module: [tests]} as JSON to PATH and fail if a module is never run")


def pytest_collection_modifyitems(config, items):
    """Without --runslow the tests marked slow are deselected (``make test`` leaves them
    to ``make test-all``)."""
    if config.getoption("--runslow"):
        return
    slow = [item for item in items if "slow" in item.keywords]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if "slow" not in item.keywords]


# ------------------------------------------- which modules the selected tests run
PACKAGE = ROOT / "skin_fenicsx"
_CO_OPTIMIZED = 0x1  # set on function code objects; module and class bodies lack it


def _module_name(path: str) -> str:
    rel = Path(path).resolve().relative_to(PACKAGE.parent).with_suffix("")
    return ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)


class _ModuleTracer:
    """The package files of which a function was called while a test ran (its set-up,
    call and teardown; imports at collection, module and class bodies do not count)."""

    def __init__(self):
        self.by_test: dict[str, set[str]] = {}
        self._seen: set[str] = set()
        self._prefix = str(PACKAGE) + "/"

    def _trace(self, frame, event, arg):
        code = frame.f_code
        if code.co_flags & _CO_OPTIMIZED and code.co_filename.startswith(self._prefix):
            self._seen.add(code.co_filename)
        return None  # no line events

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        import sys

        self._seen = set()
        sys.settrace(self._trace)
        try:
            yield
        finally:
            sys.settrace(None)
            self.by_test[item.nodeid] = {_module_name(f) for f in self._seen}

    def report(self) -> dict[str, list[str]]:
        """{module: the tests that ran one of its functions}, for every package module
        that defines a function."""
        import ast

        modules = {_module_name(str(f)) for f in PACKAGE.rglob("*.py")
                   if any(isinstance(n, ast.FunctionDef) for n in ast.walk(ast.parse(
                       f.read_text())))}
        out = {m: [] for m in sorted(modules)}
        for test, seen in self.by_test.items():
            for m in seen & modules:
                out[m].append(test)
        return out


def pytest_configure(config):
    if config.getoption("--module-report"):
        config._module_tracer = _ModuleTracer()
        config.pluginmanager.register(config._module_tracer, "module-tracer")


def pytest_sessionfinish(session, exitstatus):
    tracer = getattr(session.config, "_module_tracer", None)
    if tracer is None or MPI.COMM_WORLD.rank != 0:
        return
    import json

    table = tracer.report()
    Path(session.config.getoption("--module-report")).write_text(json.dumps(table, indent=1))
    missing = [m for m, tests in table.items() if not tests]
    line = f"module report: {len(table) - len(missing)} of {len(table)} modules run"
    print("\n" + line + (f"; never run: {', '.join(missing)}" if missing else ""))
    if missing and session.exitstatus == 0:
        session.exitstatus = 1


@pytest.fixture(autouse=True)
def _collective_cleanup():
    """PETSc destructors can be collective: collect garbage and sync after each test."""
    yield
    gc.collect()
    MPI.COMM_WORLD.barrier()


@pytest.fixture
def shared_tmp(tmp_path):
    """A temporary folder that is the same on every rank (rank 0's)."""
    comm = MPI.COMM_WORLD
    path = comm.bcast(str(tmp_path) if comm.rank == 0 else None, root=0)
    if comm.rank != 0:
        Path(path).mkdir(parents=True, exist_ok=True)
    return Path(path)


@pytest.fixture
def demo_config():
    from skin_fenicsx.config import load_config

    return load_config(CONFIGS / "demo.yaml")


def shortened(cfg, t_end, **time_changes):
    """``cfg`` run only to ``t_end`` (with its snapshots kept inside the window)."""
    time = replace(cfg.time, t_end=t_end, **time_changes)
    out = replace(cfg.output, fields_at=tuple(t for t in cfg.output.fields_at if t <= t_end)
                  or (t_end,))
    return replace(cfg, time=time, output=out)


#: The coarse test scene: 2 + 4 cells in-plane each way (graded 1.3), layer cells below;
#: 6 x 6 x 7 = 252 hexahedra, 1568 coupled dofs.
COARSE_MESH = dict(patch_cells=2, outer_cells=4, outer_progression=1.3)
COARSE_CELLS = {"stratum_corneum": 1, "viable_epidermis": 1, "dermis": 2, "subcutaneous_fat": 3}


def coarse(cfg, t_end=None, **mesh):
    """``cfg`` on the coarse test mesh (and, with ``t_end``, shortened, with one snapshot
    at t_end); ``mesh`` overrides mesh keys."""
    cfg = replace(cfg, layers=tuple(replace(l, cells=COARSE_CELLS.get(l.name, 1))
                                    for l in cfg.layers),
                  mesh=replace(cfg.mesh, **{**COARSE_MESH, **mesh}))
    if t_end is not None:
        cfg = shortened(cfg, t_end)
        cfg = replace(cfg, output=replace(cfg.output, fields_at=(t_end,)))
    return cfg


def coarse_scene_dict(name: str = "demo") -> dict:
    """The YAML tree of ``configs/<name>.yaml`` on the coarse test mesh."""
    data = yaml.safe_load((CONFIGS / f"{name}.yaml").read_text())
    data.setdefault("mesh", {}).update(COARSE_MESH)
    layers = data.get("layers") or [{"name": n} for n in COARSE_CELLS]
    data["layers"] = [dict(layer, cells=COARSE_CELLS.get(layer["name"], 1)) for layer in layers]
    return data


def run_with_problem(cfg, outdir, observers=(), holder=None, **kw):
    """``run_scene(cfg, outdir)`` that also returns the run's problem: (summary, problem).

    ``holder``: a dict that gets the problem under ``"problem"`` as soon as it is built,
    for ``observers`` that read it during the run.
    """
    import skin_fenicsx.app.scene as scene

    held = holder if holder is not None else {}
    original = scene.build_problem

    def capture(*a, **k):
        held["problem"] = original(*a, **k)
        return held["problem"]

    scene.build_problem = capture
    try:
        summary = scene.run_scene(cfg, outdir, comm=MPI.COMM_WORLD, quiet=True,
                                  observers=observers, **kw)
    finally:
        scene.build_problem = original
    return summary, held["problem"]
