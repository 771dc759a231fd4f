"""Progress and diagnostics through stdlib :mod:`logging`, printed by rank 0 only.

Every module logs to a child of the ``skin_fenicsx`` logger.  :func:`configure` puts one
stdout handler on that logger whose filter drops records on ranks other than 0, unless
a record is marked ``extra={"all_ranks": True}``.  ``quiet`` raises the level of the
run's progress logger (``skin_fenicsx.run``) to WARNING, so progress lines go and
warnings stay; the other loggers (studies, evidence reports) keep theirs.
"""

from __future__ import annotations

import logging
import sys

__all__ = ["get_logger", "configure", "RankFilter"]

ROOT_NAME = "skin_fenicsx"


class RankFilter(logging.Filter):
    """Pass records on rank 0, and records marked ``all_ranks`` on every rank."""

    def __init__(self, rank: int):
        super().__init__()
        self.rank = rank

    def filter(self, record: logging.LogRecord) -> bool:
        return self.rank == 0 or bool(getattr(record, "all_ranks", False))


class _StdoutHandler(logging.StreamHandler):
    """A stream handler that looks up ``sys.stdout`` at each record (pytest swaps it)."""

    @property
    def stream(self):
        return sys.stdout

    @stream.setter
    def stream(self, value):
        pass


def get_logger(name: str = "") -> logging.Logger:
    """The package logger, or its child ``skin_fenicsx.<name>``."""
    return logging.getLogger(f"{ROOT_NAME}.{name}" if name else ROOT_NAME)


def configure(quiet: bool = False, comm=None) -> logging.Logger:
    """Route the package's records to stdout on rank 0 (idempotent).

    Parameters
    ----------
    quiet
        Only warnings and errors from the run's progress logger.
    comm
        The communicator whose rank decides (default ``MPI.COMM_WORLD``).

    Returns
    -------
    logging.Logger
        The package logger.
    """
    if comm is None:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
    logger = get_logger()
    for h in [h for h in logger.handlers if isinstance(h, _StdoutHandler)]:
        logger.removeHandler(h)
    handler = _StdoutHandler()
    handler.setFormatter(logging.Formatter("%(message)s"))
    handler.addFilter(RankFilter(comm.rank))
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    get_logger("run").setLevel(logging.WARNING if quiet else logging.NOTSET)
    return logger
