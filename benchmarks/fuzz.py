"""Fuzzing the file loaders at length: the strategies of ``benchmarks/fuzz_strategies.py``
with many more examples than the test suite runs.

    PYTHONPATH=. .venv/bin/python benchmarks/fuzz.py [--examples 5000] [--seed 0]

For each loader (correspondences CSV, ray table NPZ and CSV, model JSON and YAML,
epipolar pair CSV) and each of its strategies (arbitrary bytes, a valid file damaged,
well-typed-but-wrong documents) it loads ``--examples`` generated files and prints a
markdown table: how many were accepted, how many refused with the loader's own error
type (one-line reason), and how many raised any other exception — which must be 0; the
first few of those are listed below the table. The exit code is 1 when any occurred.
"""
from __future__ import annotations

import argparse
import collections
import sys
import time

import hypothesis
from hypothesis import HealthCheck, Phase, given, settings

import fuzz_strategies as loader_fuzz


def run_strategy(loader, strategy, examples: int, seed: int) -> tuple[collections.Counter, list]:
    counts: collections.Counter = collections.Counter()
    others: list[str] = []

    @settings(max_examples=examples, deadline=None, database=None, derandomize=False,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(strategy)
    def one(data):
        try:
            counts[loader.check(data)] += 1
        except Exception as e:                          # noqa: BLE001 - counted, reported
            counts["other"] += 1
            if len(others) < 5:
                first = (str(e).splitlines() or [""])[0][:120]
                others.append(f"{type(e).__name__}: {first} on {bytes(data[:60])!r}")

    hypothesis.seed(seed)(one)()
    return counts, others


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=5000,
                    help="examples per loader, shared among its strategies (5000)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    base = loader_fuzz.base_outcomes()
    bad = {k: v for k, v in base.items() if v != "accepted"}
    if bad:
        print(f"the valid base documents are not all accepted: {bad}", file=sys.stderr)
        return 1
    print("| loader | strategy | examples | accepted | refused (error type) | other exceptions "
          "| time (s) |")
    print("|---|---|---|---|---|---|---|")
    all_others = []
    totals = collections.Counter()
    for loader in loader_fuzz.LOADERS:
        per = max(1, args.examples // len(loader.strategies))
        for label, strategy in loader.strategies:
            t0 = time.perf_counter()
            counts, others = run_strategy(loader, strategy, per, args.seed)
            n = sum(counts.values())
            totals.update(counts)
            all_others += [f"{loader.name} / {label}: {o}" for o in others]
            print(f"| {loader.name} | {label} | {n} | {counts['accepted']} | "
                  f"{counts['refused']} ({loader.error.__name__}) | {counts['other']} | "
                  f"{time.perf_counter() - t0:.1f} |", flush=True)
    print(f"\ntotal: {sum(totals.values())} examples, {totals['accepted']} accepted, "
          f"{totals['refused']} refused, {totals['other']} other exceptions")
    for line in all_others:
        print(f"- {line}")
    return 1 if totals["other"] else 0


if __name__ == "__main__":
    sys.exit(main())
