"""The one reader of a run directory: probe curves, summary, sections.

A run directory is what :func:`skin_fenicsx.app.scene.run_scene` writes (see README.md):
``probes.csv`` (t in s, then ϑ − ϑ_core in K per probe, header ``t_s,dT_<label>_K,...``),
``summary.json`` and ``section_t<t>.npz``.  Plots, evidence reports, scripts and tests
read results through :class:`RunDirectory` only; nothing here imports dolfinx or MPI.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["RunDirectory", "ProbeCurves", "read_probe_file"]


@dataclass(frozen=True)
class ProbeCurves:
    """Probe curves of one run: times (s), labels, values[time, probe] (K)."""
    t: np.ndarray
    labels: tuple[str, ...]
    values: np.ndarray

    def __getitem__(self, label: str) -> np.ndarray:
        """The curve of one probe label."""
        return self.values[:, self.labels.index(label)]

    def as_dict(self) -> dict[str, np.ndarray]:
        """{label: curve}."""
        return {k: self.values[:, j] for j, k in enumerate(self.labels)}

    def at(self, t: float, atol: float = 1e-9) -> np.ndarray:
        """The probe values at output time ``t``; KeyError if no row is there."""
        rows = np.where(np.abs(self.t - t) <= atol)[0]
        if not rows.size:
            raise KeyError(f"no probe row at t = {t:g} s")
        return self.values[rows[-1]]

    def interp(self, t: np.ndarray) -> np.ndarray:
        """values[time, probe] linearly interpolated to the times ``t``."""
        return np.column_stack([np.interp(t, self.t, self.values[:, j])
                                for j in range(self.values.shape[1])])

    def max_difference(self, other: "ProbeCurves") -> float:
        """max |Δ| over probes and this run's times within both time ranges (K)."""
        t_end = min(self.t[-1], other.t[-1])
        sel = self.t <= t_end + 1e-9
        if not sel.any():
            return float("nan")
        return float(np.max(np.abs(self.values[sel] - other.interp(self.t[sel]))))


def _label(column: str) -> str:
    label = column[3:] if column.startswith("dT_") else column
    return label[:-2] if label.endswith("_K") else label


def read_table(path: Path) -> tuple[list[str], np.ndarray]:
    """(header, rows) of one of a run's CSV files (``probes.csv``, ``damage.csv``,
    ``sensitivity.csv``, ...): every row a number per column."""
    lines = [ln for ln in Path(path).read_text().splitlines() if ln.strip()]
    head = lines[0].split(",")
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]]).reshape(
        len(lines) - 1, len(head))
    return head, data


def read_probe_file(path: Path) -> ProbeCurves:
    """Parse one ``probes.csv``.

    Parameters
    ----------
    path
        The CSV file.

    Returns
    -------
    ProbeCurves
        With no rows if the file holds a header only.
    """
    head, data = read_table(path)
    # the temperature columns; further ones (omega_<label> of the damage model) are not
    cols = [j for j, c in enumerate(head) if j > 0 and not c.startswith("omega_")]
    return ProbeCurves(t=data[:, 0].copy(), labels=tuple(_label(head[j]) for j in cols),
                       values=data[:, cols].copy())


class RunDirectory:
    """Read access to the results of one run.

    Parameters
    ----------
    path
        The run directory.
    """

    def __init__(self, path: Path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunDirectory({str(self.path)!r})"

    def is_run(self) -> bool:
        """Whether the folder holds a summary or probe curves."""
        return (self.path / "summary.json").is_file() or (self.path / "probes.csv").is_file()

    def has_probes(self) -> bool:
        """Whether ``probes.csv`` exists and holds at least one row."""
        p = self.path / "probes.csv"
        return p.is_file() and len(p.read_text().splitlines()) > 1

    def probes(self) -> ProbeCurves:
        """The probe curves (FileNotFoundError if the run wrote none)."""
        return read_probe_file(self.path / "probes.csv")

    def summary(self) -> dict:
        """``summary.json`` as a dict ({} if absent)."""
        p = self.path / "summary.json"
        return json.loads(p.read_text()) if p.is_file() else {}

    def snapshot(self, t: float) -> dict:
        """The peaks recorded at snapshot time ``t`` ({} if none)."""
        return self.summary().get("snapshots", {}).get(f"{t:g}", {})

    def section_files(self) -> dict[float, Path]:
        """{snapshot time: path} of the ``section_t<t>.npz`` files, sorted by time."""
        found = {}
        for p in self.path.glob("section_t*.npz"):
            try:
                found[float(p.stem[len("section_t"):])] = p
            except ValueError:
                continue
        return dict(sorted(found.items()))

    def section(self, t: float) -> dict:
        """The arrays of the section at snapshot time ``t`` as a plain dict."""
        return load_section(self.section_files()[t])


def load_section(path: Path) -> dict:
    """The arrays of one section file as a plain dict."""
    with np.load(path) as data:
        return {k: data[k] for k in data.files}
