"""Checks of finished run directories: completeness (CI) and agreement of two runs.

``scripts/check_run.py RUN`` and ``scripts/compare_runs.py A B`` are the command lines;
both read the runs through :class:`~skin_fenicsx.output.rundir.RunDirectory` only.
"""

from __future__ import annotations

import math

import numpy as np

from ..output.rundir import ProbeCurves, RunDirectory

__all__ = ["REQUIRED", "check_run", "probe_problems", "compare_runs", "compare_probes",
           "compare_snapshots", "same_grid"]

#: The files a completed run writes.
REQUIRED = ("summary.json", "probes.csv", "fields.xdmf", "fields.h5")


def probe_problems(curves: ProbeCurves, t_end: float | None) -> list[str]:
    """What is wrong with a run's probe curves.

    Parameters
    ----------
    curves
        The probe curves.
    t_end
        The run's end time (s); None: not checked.

    Returns
    -------
    list of str
        Empty if there are rows, every value and time is finite and the last row is at
        ``t_end``.
    """
    if not curves.t.size:
        return ["probes.csv has no rows"]
    problems = []
    if not np.all(np.isfinite(curves.t)):
        problems.append("probes.csv: non-finite times")
    bad = ~np.isfinite(curves.values)
    if bad.any():
        rows, cols = np.nonzero(bad)
        labels = sorted({curves.labels[j] for j in cols})
        problems.append(f"probes.csv: {int(bad.sum())} non-finite values, first at "
                        f"t = {curves.t[rows[0]]:g} s, in {', '.join(labels)}")
    if t_end is not None and abs(curves.t[-1] - t_end) > 1e-9:
        problems.append(f"probes end at t = {curves.t[-1]:g}, not t_end = {t_end:g}")
    return problems


def check_run(path) -> list[str]:
    """Whether a finished run directory holds complete, finite results.

    Parameters
    ----------
    path
        The run directory.

    Returns
    -------
    list of str
        The problems found (empty: complete): missing files, a status other than
        ``completed``, probe curves that are empty, non-finite or end before t_end.
    """
    run = RunDirectory(path)
    missing = [f"missing {name}" for name in REQUIRED if not (run.path / name).is_file()]
    if missing:
        return missing
    summary = run.summary()
    problems = []
    if summary.get("status") != "completed":
        problems.append(f"status {summary.get('status')!r}: {summary.get('message')}")
    try:
        curves = run.probes()
    except (ValueError, IndexError) as exc:
        return problems + [f"probes.csv cannot be read: {exc}"]
    t_end = (summary.get("resolved_config") or {}).get("time", {}).get("t_end")
    return problems + probe_problems(curves, t_end)


def same_grid(pa: ProbeCurves, pb: ProbeCurves) -> bool:
    """Whether two probe tables have the same labels, shape and times (to 1e-9 s).

    Parameters
    ----------
    pa, pb
        The probe curves of two runs.

    Returns
    -------
    bool
    """
    return pa.labels == pb.labels and pa.values.shape == pb.values.shape \
        and bool(np.allclose(pa.t, pb.t, rtol=0, atol=1e-9))


def compare_probes(pa: ProbeCurves, pb: ProbeCurves, tol_K: float) -> tuple[bool, list[str]]:
    """Probe curves of two runs at the same times, per probe.

    Parameters
    ----------
    pa, pb
        The curves of runs A and B.
    tol_K
        The largest |Δ(ϑ − ϑ_core)| allowed over all times, K.

    Returns
    -------
    tuple
        (agree, report lines); tables of other labels, shapes or times never agree,
        nor do non-finite values.
    """
    if not same_grid(pa, pb):
        return False, [f"probe tables differ in labels/shape/times: {pa.labels} "
                       f"{pa.values.shape} vs {pb.labels} {pb.values.shape}"]
    ok, lines = True, []
    dmax = np.max(np.abs(pa.values - pb.values), axis=0) if pa.t.size else \
        np.zeros(len(pa.labels))
    for label, d in zip(pa.labels, dmax):
        lines.append(f"  max |Δ dT| {label:20s} {d:.3e} K")
        ok &= bool(d <= tol_K)  # False for NaN
    return ok, lines


def _g(v) -> str:
    return f"{v:.8g}" if isinstance(v, (int, float)) else str(v)


def _agree(va, vb, rel: float) -> tuple[bool, float]:
    if va is None or vb is None:
        return va is None and vb is None, math.inf if (va is None) != (vb is None) else 0.0
    d = abs(va - vb)
    r = d / max(abs(va), 1e-12)
    return bool(r <= rel or d < 1e-9), r


def compare_snapshots(sa: dict, sb: dict, rel: float) -> tuple[bool, list[str]]:
    """The snapshot figures of two summaries (peaks at the snapshot times).

    Parameters
    ----------
    sa, sb
        The summaries of runs A and B.
    rel
        Relative tolerance (absolute differences below 1e-9 always agree).

    Returns
    -------
    tuple
        (agree, report lines); a figure missing in one run does not agree.
    """
    ok, lines = True, []
    snaps_b = sb.get("snapshots", {})
    for t, snap in sa.get("snapshots", {}).items():
        for key, va in snap.items():
            vb = snaps_b.get(t, {}).get(key)
            same, r = _agree(va, vb, rel)
            lines.append(f"  t={t:>5s} {key:28s} {_g(va)} vs {_g(vb)} (rel {r:.1e})")
            ok &= same
    for t in sorted(set(snaps_b) - set(sa.get("snapshots", {}))):
        lines.append(f"  t={t:>5s} only in B")
        ok = False
    return ok, lines


def _describe(name: str, run: RunDirectory, s: dict) -> str:
    return (f"{name}: {run.path} (dolfinx {s.get('versions', {}).get('dolfinx', '?')}, "
            f"{s.get('ranks', '?')} ranks)")


def compare_runs(a, b, tol_K: float = 1e-6, rel: float = 1e-6) -> tuple[bool, list[str]]:
    """Whether two run directories agree: probe curves and snapshot figures.

    Parameters
    ----------
    a, b
        The run directories.
    tol_K
        Largest |Δ(ϑ − ϑ_core)| over all probes and times, K.
    rel
        Relative tolerance of the snapshot figures.

    Returns
    -------
    tuple
        (agree, report lines, the last ``agree`` or ``DIFFER``).
    """
    ra, rb = RunDirectory(a), RunDirectory(b)
    sa, sb = ra.summary(), rb.summary()
    lines = [_describe("A", ra, sa), _describe("B", rb, sb)]
    missing = [str(r.path) for r in (ra, rb) if not r.has_probes()]
    if missing:
        return False, lines + [f"no probe rows in {', '.join(missing)}", "DIFFER"]
    pa, pb = ra.probes(), rb.probes()
    ok, more = compare_probes(pa, pb, tol_K)
    if not same_grid(pa, pb):
        return False, lines + more + ["DIFFER"]
    ok_s, more_s = compare_snapshots(sa, sb, rel)
    ok = ok and ok_s
    return ok, lines + more + more_s + ["agree" if ok else "DIFFER"]
