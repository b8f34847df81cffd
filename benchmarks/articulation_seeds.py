"""Accuracy on several synth-artic sets: does a method's rotation error hold beyond the default set?

Generates (or reuses) the sets of the given seeds, runs each method on each set and prints the
articulation table over all runs (one row per method and seed).

    python benchmarks/articulation_seeds.py --seeds 0 1 2 --methods static oracle-3d --data DATA --out RUNS
"""

from __future__ import annotations

import argparse
import sys
import time

from arthoi_bench.cli.main import main as cli


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--methods", nargs="+", default=["static", "oracle-3d"])
    parser.add_argument("--dataset", default="synth-artic")
    parser.add_argument("--data", default=None, help="data root (default: $ARTHOI_DATA or the user cache)")
    parser.add_argument("--out", default="runs-seeds", help="runs root")
    args = parser.parse_args()
    data = ["--data-root", args.data] if args.data else []
    for seed in args.seeds:
        for method in args.methods:
            start = time.perf_counter()
            code = cli(
                [
                    "-q",
                    "run",
                    "-m",
                    method,
                    "-d",
                    args.dataset,
                    "--data-seed",
                    str(seed),
                    "--out",
                    args.out,
                    *data,
                ]
            )
            print(f"# {method} seed {seed}: {time.perf_counter() - start:.1f} s", file=sys.stderr)
            if code:
                return code
    return cli(["report", args.out, "--out", f"{args.out}/report"])


if __name__ == "__main__":
    sys.exit(main())
