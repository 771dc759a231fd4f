"""Shared fixtures.  Tests run serially and under mpirun (the part not marked serial)."""

from __future__ import annotations

import gc
import tempfile
from dataclasses import replace
from pathlib import Path

import pytest
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run slow tests")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow (make test-slow)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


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
