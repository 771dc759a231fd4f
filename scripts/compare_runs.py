#!/usr/bin/env python3
"""Compare two run directories: probe curves and snapshot figures (e.g. two releases).

Usage: compare_runs.py RUN_A RUN_B [--tol-K 1e-6] [--rel 1e-6]
Exits 1 if they differ by more than the tolerances.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a", type=Path)
    p.add_argument("b", type=Path)
    p.add_argument("--tol-K", type=float, default=1e-6,
                   help="max |Δ(ϑ − ϑ_core)| over all probes and times, K")
    p.add_argument("--rel", type=float, default=1e-6, help="relative tolerance of snapshot figures")
    args = p.parse_args(argv)
    pa = np.loadtxt(args.a / "probes.csv", delimiter=",", skiprows=1, ndmin=2)
    pb = np.loadtxt(args.b / "probes.csv", delimiter=",", skiprows=1, ndmin=2)
    sa = json.loads((args.a / "summary.json").read_text())
    sb = json.loads((args.b / "summary.json").read_text())
    ok = True
    print(f"A: {args.a} (dolfinx {sa['versions']['dolfinx']}, {sa['ranks']} ranks)")
    print(f"B: {args.b} (dolfinx {sb['versions']['dolfinx']}, {sb['ranks']} ranks)")
    if pa.shape != pb.shape or not np.allclose(pa[:, 0], pb[:, 0]):
        print(f"probe tables differ in shape/times: {pa.shape} vs {pb.shape}")
        return 1
    dmax = np.max(np.abs(pa[:, 1:] - pb[:, 1:]), axis=0)
    labels = sa.get("probe_labels", [f"probe{i}" for i in range(len(dmax))])
    for label, d in zip(labels, dmax):
        print(f"  max |Δ dT| {label:20s} {d:.3e} K")
        ok &= bool(d <= args.tol_K)
    for t, snap in sa["snapshots"].items():
        for key, va in snap.items():
            vb = sb["snapshots"].get(t, {}).get(key)
            rel = abs(va - vb) / max(abs(va), 1e-12) if vb is not None else np.inf
            print(f"  t={t:>5s} {key:28s} {va:.8g} vs {vb} (rel {rel:.1e})")
            ok &= bool(rel <= args.rel or abs(va - vb) < 1e-9)
    print("agree" if ok else "DIFFER")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
