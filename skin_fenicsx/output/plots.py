"""Figures of a run, drawn from the files in its run directory only (matplotlib, Agg).

* ``probes.png``: ϑ − ϑ_core at the probe points of line A-B (by default the four layer
  centres) over time, the paper's Fig. 4d/5d (McBride et al. 2016);
* ``damage.png`` (scenes with ``damage.model``): burn depth over time and log10 Ω on the
  section y = 0 at the last snapshot;
* ``sensitivity_tornado.png``, ``sensitivity_curves.png`` (scenes with
  ``sensitivity.parameters``): the largest sensitivities at t_press, and over time;
* ``section_t<t>.png``: ϑ, ‖σ‖ (logarithmic colour scale) and ‖E‖ on the symmetry plane
  y = 0 in the deformed configuration, the paper's Fig. 4a-c, from ``section_t<t>.npz``.

Nothing here imports dolfinx or MPI: ``skin-fenicsx plot RUN_DIR`` redraws the figures of
a finished run, and the scene calls :func:`plot_run` on rank 0 at the end of a run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from .rundir import RunDirectory, load_section, read_table

__all__ = ["plot_probes", "plot_section", "plot_damage", "plot_sensitivity", "plot_run",
           "plot_probe_comparison", "plot_study"]

_LABELS = {"stratum_corneum": "stratum corneum", "viable_epidermis": "viable epidermis",
           "dermis": "dermis", "subcutaneous_fat": "subcutaneous fat"}
_DPI = 110


def _save(fig: Figure, out: Path) -> Path:
    out = Path(out)
    FigureCanvasAgg(fig)
    tmp = out.with_name(f".{out.stem}.tmp.png")
    fig.savefig(tmp, dpi=_DPI)
    tmp.replace(out)
    return out


def _probe_caption(summary: dict, labels) -> dict[str, str]:
    depths = summary.get("probe_depths_mm") or []
    out = {}
    for i, lab in enumerate(labels):
        text = _LABELS.get(lab, lab)
        if i < len(depths):
            text += f" ({depths[i]:g} mm)"
        out[lab] = text
    return out


def plot_probes(run_dir: Path, out: Path | None = None) -> Path | None:
    """ϑ − ϑ_core at the probes over time; None when the run solved no temperature."""
    run = RunDirectory(run_dir)
    run_dir = run.path
    if not run.has_probes():
        return None
    probes = run.probes()
    t, curves = probes.t, probes.as_dict()
    summary = run.summary()
    names = _probe_caption(summary, curves)
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.add_subplot()
    for lab, y in curves.items():
        ax.plot(t, y, label=names[lab])
    ind = (summary.get("resolved_config") or {}).get("indenter") or {}
    if "t_press" in ind:
        ax.axvline(ind["t_press"], color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\vartheta - \vartheta_{core}$ [K]")
    ax.set_title(f"{summary.get('scene', run_dir.name)}: line A-B, x = y = 0")
    ax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, out or run_dir / "probes.png")


def _interfaces(summary: dict) -> list[float]:
    """Reference heights z (mm) of the layer interfaces and the top, from the summary."""
    layers = (summary.get("resolved_config") or {}).get("layers") or []
    th = [float(layer["thickness"]) for layer in layers]
    if not th:
        return []
    H = sum(th)
    return [H - d for d in np.cumsum([0.0] + th[:-1])]


def _draw_interfaces(ax, sec: dict, heights) -> None:
    z = sec["z"][:, 0]
    for h in heights:
        i = int(np.argmin(np.abs(z - h)))
        if abs(z[i] - h) < 1e-6 * max(1.0, abs(h)):
            ax.plot(sec["x_def"][i], sec["z_def"][i], color="w", lw=0.5, alpha=0.8)


def _cell_mesh(sec: dict, name: str):
    """Corners (vertex lines, deformed) and cell values (midline samples) of a DG0 field."""
    vx, vz = sec["vertex_x"].astype(bool), sec["vertex_z"].astype(bool)
    X = sec["x_def"][np.ix_(vz, vx)]
    Z = sec["z_def"][np.ix_(vz, vx)]
    C = sec[name][np.ix_(~vz, ~vx)]
    return X, Z, C


def plot_section(path: Path, out: Path | None = None, summary: dict | None = None) -> Path:
    """ϑ, ‖σ‖ and ‖E‖ on the section of one ``section_t<t>.npz`` file (deformed)."""
    path = Path(path)
    sec = load_section(path)
    summary = summary if summary is not None else RunDirectory(path.parent).summary()
    panels = []
    if "temperature_C" in sec:
        panels.append(("temperature_C", r"$\vartheta$ [°C]", "inferno", False))
    if "cauchy_stress_norm" in sec:
        panels.append(("cauchy_stress_norm", r"$\|\sigma\|$ [N/mm²]", "viridis", True))
    if "green_strain_norm" in sec:
        panels.append(("green_strain_norm", r"$\|E\|$ [-]", "magma", False))
    if not panels:
        raise ValueError(f"{path}: no field to plot")
    heights = _interfaces(summary)
    xmax, zmax = float(sec["x"].max()), float(sec["z"].max())
    fig = Figure(figsize=(6.4, 0.4 + 2.5 * len(panels)))
    axes = [fig.add_subplot(len(panels), 1, k + 1) for k in range(len(panels))]
    for ax, (name, label, cmap, log) in zip(axes, panels):
        if name == "temperature_C":
            m = ax.pcolormesh(sec["x_def"], sec["z_def"], sec[name], shading="gouraud", cmap=cmap)
        else:
            X, Z, C = _cell_mesh(sec, name)
            norm = None
            if log:
                vmax = float(np.nanmax(C))
                pos = C[C > 0]
                vmin = max(float(pos.min()) if pos.size else vmax * 1e-6, vmax * 1e-6)
                vmin = min(vmin, vmax / 10)  # a uniform field still gets a colour scale
                norm = LogNorm(vmin=vmin, vmax=vmax) if vmax > 0 else None
                C = np.where(C > 0, C, vmin)
            m = ax.pcolormesh(X, Z, C, shading="flat", cmap=cmap, norm=norm)
        _draw_interfaces(ax, sec, heights)
        fig.colorbar(m, ax=ax, label=label, fraction=0.04, pad=0.02)
        ax.set_xlim(0.0, xmax)
        ax.set_ylim(0.0, zmax)
        ax.set_aspect("equal")
        ax.set_ylabel("z [mm]")
    where = "deformed" if "u" in sec else "reference"
    axes[-1].set_xlabel(f"x [mm] ({where} configuration, section y = {float(sec['y']):g})")
    t = float(sec["t"])
    axes[0].set_title(f"{summary.get('scene', path.parent.name)}: t = {t:g} s")
    fig.tight_layout()
    return _save(fig, out or path.with_suffix(".png"))


def plot_damage(run_dir: Path, out: Path | None = None) -> Path | None:
    """``damage.png``: the burn depth of each degree's Ω level on line A-B over time, and
    log10 Ω on the section y = 0 of the last snapshot with the contours of the levels;
    None for a run without ``damage.csv``."""
    run = RunDirectory(run_dir)
    path = run.path / "damage.csv"
    if not path.is_file():
        return None
    head, data = read_table(path)
    summary = run.summary()
    levels = ((summary.get("damage") or {}).get("levels") or {})
    sections = run.section_files()
    last = load_section(sections[max(sections)]) if sections else None
    with_map = last is not None and "omega" in last
    fig = Figure(figsize=(6.4, 7.0 if with_map else 4.0))
    ax = fig.add_subplot(2 if with_map else 1, 1, 1)
    names = dict(zip(levels.values(), levels))
    for j, col in enumerate(head):
        if col.startswith("depth_omega"):
            lv = float(col[len("depth_omega"):-len("_mm")])
            degree = names.get(lv)
            ax.plot(data[:, 0], data[:, j], label=rf"$\Omega$ = {lv:g}"
                    + (f" ({degree} degree)" if degree else ""))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("depth below the surface [mm]")
    ax.set_title(f"{summary.get('scene', run.path.name)}: burn depth on line A-B")
    ax.invert_yaxis()
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if with_map:
        _damage_map(fig.add_subplot(2, 1, 2), fig, last, sorted(levels.values()), summary)
    fig.tight_layout()
    return _save(fig, out or run.path / "damage.png")


def _damage_map(ax, fig, sec: dict, levels, summary: dict) -> None:
    """log10 Ω on a section, banded at the burn levels (white contours)."""
    logo = np.log10(np.maximum(sec["omega"], 1e-8))
    bounds = sorted({-8.0, *(np.log10(lv) for lv in levels), max(float(logo.max()), 4.5)})
    m = ax.contourf(sec["x_def"], sec["z_def"], logo, levels=np.linspace(-8, bounds[-1], 25),
                    cmap="YlOrRd", extend="both")
    if levels:
        ax.contour(sec["x_def"], sec["z_def"], logo, levels=[np.log10(lv) for lv in levels],
                   colors="k", linewidths=0.8)
    _draw_interfaces(ax, sec, _interfaces(summary))
    fig.colorbar(m, ax=ax, label=r"$\log_{10}\Omega$ (black: burn levels)", fraction=0.04,
                 pad=0.02)
    ax.set_xlim(0.0, float(sec["x"].max()))
    ax.set_ylim(0.0, float(sec["z"].max()))
    ax.set_xlabel(f"x [mm] (section y = {float(sec['y']):g}, t = {float(sec['t']):g} s)")
    ax.set_ylabel("z [mm]")


def _sensitivity_table(run_dir: Path):
    """(times, {output: {parameter: column}}) of ``sensitivity.csv``."""
    head, data = read_table(Path(run_dir) / "sensitivity.csv")
    out: dict = {}
    for j, col in enumerate(head[1:], start=1):
        what, name = col.split(":", 1)
        out.setdefault(what, {})[name] = data[:, j]
    return data[:, 0], out


def _unit(what: str) -> str:
    return "N" if what == "punch_force" else "K"


def plot_sensitivity(run_dir: Path, top: int = 10) -> list[Path]:
    """``sensitivity_tornado.png``: the largest p ∂y/∂p at t_press for each probe (and the
    punch force); ``sensitivity_curves.png``: the five largest of each over time.
    Nothing for a run without ``sensitivity.csv``."""
    run = RunDirectory(run_dir)
    if not (run.path / "sensitivity.csv").is_file():
        return []
    t, table = _sensitivity_table(run.path)
    summary = run.summary()
    t_press = ((summary.get("resolved_config") or {}).get("indenter") or {}).get("t_press",
                                                                                 t[-1])
    i = int(np.argmin(np.abs(t - t_press)))
    outs = list(table)
    fig = Figure(figsize=(6.4 * min(len(outs), 2), 3.2 * ((len(outs) + 1) // 2)))
    curves = Figure(figsize=fig.get_size_inches())
    for k, what in enumerate(outs):
        ranked = sorted(table[what].items(), key=lambda kv: -abs(kv[1][i]))[:top]
        ax = fig.add_subplot((len(outs) + 1) // 2, min(len(outs), 2), k + 1)
        names = [n + (" per K" if n.split(".")[1].startswith("T_") else "")
                 for n, _ in ranked][::-1]
        vals = [v[i] for _, v in ranked][::-1]
        ax.barh(names, vals, color=["C3" if v > 0 else "C0" for v in vals])
        ax.axvline(0.0, color="k", lw=0.6)
        ax.set_title(f"{_LABELS.get(what, what)} at t = {t[i]:g} s", fontsize=9)
        ax.set_xlabel(f"p ∂/∂p [{_unit(what)}]", fontsize=8)
        ax.tick_params(labelsize=7)
        cx = curves.add_subplot((len(outs) + 1) // 2, min(len(outs), 2), k + 1)
        for n, v in ranked[:5]:
            cx.plot(t, v, label=n)
        cx.set_title(_LABELS.get(what, what), fontsize=9)
        cx.set_xlabel("t [s]", fontsize=8)
        cx.set_ylabel(f"p ∂/∂p [{_unit(what)}]", fontsize=8)
        cx.grid(alpha=0.3)
        cx.legend(fontsize=6)
    for f in (fig, curves):
        f.suptitle(f"{summary.get('scene', run.path.name)}: sensitivities (temperature "
                   "parameters per K)", fontsize=9)
        f.tight_layout()
    return [_save(fig, run.path / "sensitivity_tornado.png"),
            _save(curves, run.path / "sensitivity_curves.png")]


def plot_run(run_dir: Path) -> list[Path]:
    """All figures of a run directory; returns the files written."""
    run = RunDirectory(run_dir)
    summary = run.summary()
    written = []
    for p in (plot_probes(run.path), plot_damage(run.path)):
        if p is not None:
            written.append(p)
    written += plot_sensitivity(run.path)
    for path in run.section_files().values():
        written.append(plot_section(path, summary=summary))
    return written


def plot_probe_comparison(runs: dict[str, Path], out: Path, reference: str | None = None) -> Path:
    """Probe curves of several runs, one panel per probe (runs without ϑ are skipped)."""
    dirs = {name: RunDirectory(d) for name, d in runs.items()}
    data = {name: (r.probes().t, r.probes().as_dict()) for name, r in dirs.items()
            if r.has_probes()}
    if not data:
        raise ValueError("none of the runs has probe curves")
    labels = list(next(iter(data.values()))[1])
    captions = _probe_caption(next(iter(dirs.values())).summary(), labels)
    fig = Figure(figsize=(9.0, 6.0))
    axes = [fig.add_subplot(2, 2, k + 1) for k in range(len(labels))] if len(labels) <= 4 \
        else [fig.add_subplot(len(labels), 1, k + 1) for k in range(len(labels))]
    dashes = ["--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 2))]
    for ax, lab in zip(axes, labels):
        k = 0
        for name, (t, curves) in data.items():
            if lab not in curves:
                continue
            if name == reference:
                style = dict(color="k", lw=2.5, alpha=0.4, ls="-")
            else:  # dashed, so that curves lying on top of each other stay visible
                style = dict(lw=1.3, ls=dashes[k % len(dashes)])
                k += 1
            ax.plot(t, curves[lab], label=name, **style)
        ax.set_title(captions[lab], fontsize=9)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(r"$\vartheta - \vartheta_{core}$ [K]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, out)


def _numeric(values) -> np.ndarray | None:
    try:
        arr = np.array([float(v) if v != "" else np.nan for v in values])
    except (TypeError, ValueError):
        return None
    return arr if np.isfinite(arr).any() else None


def plot_study(header, rows, varied, out: Path, max_outputs: int = 16,
               outputs=None) -> Path | None:
    """Each numeric output of a study against each varied key, completed points only.

    Parameters
    ----------
    header, rows
        The table of :func:`skin_fenicsx.app.study.study_rows`.
    varied
        The varied keys (columns of the table).
    out
        The PNG file.
    max_outputs
        At most this many outputs (rows of panels), in table order ...
    outputs
        ... unless these columns are named.

    Returns
    -------
    Path or None
        ``out``, or None when no point completed or no key is numeric.
    """
    done = [r for r in rows if r[header.index("status")] == "completed"]
    first = header.index("message") + 1
    outputs = list(outputs) if outputs else \
        [h for h in header[first:] if h != "directory"][:max_outputs]
    xs = {k: _numeric([r[header.index(k)] for r in done]) for k in varied}
    xs = {k: v for k, v in xs.items() if v is not None}
    ys = {h: _numeric([r[header.index(h)] for r in done]) for h in outputs if h in header}
    ys = {h: v for h, v in ys.items() if v is not None}
    if not done or not xs or not ys:
        return None
    pairs = [(name, key) for name in ys for key in xs]
    ncols = min(4, len(ys)) if len(xs) == 1 else len(xs)
    nrows = -(-len(pairs) // ncols)
    fig = Figure(figsize=(3.0 * ncols + 0.4, 2.4 * nrows + 0.6))
    for k, (name, key) in enumerate(pairs):
        ax = fig.add_subplot(nrows, ncols, k + 1)
        order = np.argsort(xs[key])
        ax.plot(xs[key][order], ys[name][order], "o-" if len(xs) == 1 else "o", ms=4, lw=1)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        ax.set_title(name, fontsize=7)
        ax.set_xlabel(key, fontsize=7)
    fig.suptitle(f"study: {len(done)} completed point(s)", fontsize=9)
    fig.tight_layout()
    return _save(fig, out)
