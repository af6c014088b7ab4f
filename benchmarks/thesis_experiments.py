"""The calibration experiments of the generic-imaging thesis (docs/algorithms.md §12), rerun
on the simulator: prints one markdown section per experiment, then the noise-free
exactness check. The experiments are the modules of ``benchmarks/thesis/``.

Run: .venv/bin/python benchmarks/thesis_experiments.py [--quick] [--only E1 E11 ...]
(full: about 80 s of CPU; --quick: about 25 s.)
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from linear_calibration import nullity_table
from thesis import (chain, e01_rig, e02_central, e03_axial_disparity, e04_stereo_axial,
                    e05_spherical_axial, e06_many_cameras, e07_turntable, e11_rank,
                    e12_interpolation)
from thesis.common import render

SKIPPED = ("E8 (generic SfM), E9 (self-calibration from rotations and a translation) and E10 "
           "(radially symmetric self-calibration) are skipped: generic structure from motion and "
           "self-calibration are not built yet.")
CHAIN_KEYS = ("E5", "E6", "E7")          # the experiments sharing the many-grid scenes


def run_all(quick=False, only=None):
    """Run the experiments (``only``: a set of keys such as {"E1", "E11"}), printing each
    section as it is done; returns the sections."""
    cache = {}
    sections = []
    plan = [("E1", lambda: e01_rig.e1(quick)), ("E2", lambda: e02_central.e2(quick)),
            ("E3", lambda: e03_axial_disparity.e3(quick)),
            ("E4", lambda: e04_stereo_axial.e4(quick)),
            ("E6", lambda: e06_many_cameras.e6(quick, cache=cache)),
            ("E5", lambda: e05_spherical_axial.e5(quick, cache=cache)),
            ("E7", lambda: e07_turntable.e7(quick, cache=cache)),
            ("E11", lambda: e11_rank.e11(quick)), ("E12", lambda: e12_interpolation.e12(quick))]
    for key, fn in plan:
        if only and key not in only:
            continue
        if key in CHAIN_KEYS and "scenes" not in cache:
            chain.fill_cache(cache, quick, exact=key != "E5")
        t0 = time.perf_counter()
        sec = fn()
        sec.seconds = time.perf_counter() - t0
        if key == "E6":
            sec.exact += cache.get("exact_rows", [])
        sections.append(sec)
        print(render(sec), flush=True)
        if key == "E11":
            nullity_table()
    print("## E8–E10\n\n" + SKIPPED + "\n")
    print("## Noise-free exactness check (should be ~1e-9)\n")
    print("| check | value | exact (≤ 1e-6) |")
    print("|---|---|---|")
    for sec in sections:
        for label, val in sec.exact:
            ok = "yes" if np.isfinite(val) and abs(val) <= 1e-6 else "**no**"
            print(f"| {label} | {val:.1e} | {ok} |")
    print()
    return sections


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a fast smoke run)")
    ap.add_argument("--only", nargs="*", help="experiments to run, e.g. E1 E11")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    print(f"# Thesis experiments on the simulator{' (quick)' if a.quick else ''}\n")
    run_all(a.quick, set(a.only) if a.only else None)
    print(f"Total time: {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
