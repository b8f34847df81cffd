"""Time the generation of a synth-artic set (target: the default set in under 2 minutes on 2 cores).

Also times the same set rendered without supersampling in the same run, as a reference for how much
of the cost is ray casting.

    python benchmarks/synth_generation.py --out /tmp/synth-bench [--seed 0] [--workers 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import time
from pathlib import Path

from arthoi_bench.datasets.synth_artic.generator import SynthConfig, generate_set


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="scratch folder (overwritten)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    out = Path(args.out)
    timings = {}
    for label, config in (
        ("default (2x2 supersampling)", SynthConfig()),
        ("reference (no supersampling)", dataclasses.replace(SynthConfig(), supersample=1)),
    ):
        shutil.rmtree(out, ignore_errors=True)
        start = time.perf_counter()
        generate_set(out, args.seed, config=config, show_progress=False, workers=args.workers)
        timings[label] = time.perf_counter() - start
        frames = sum(1 for _ in (out / "synth-artic" / f"seed-{args.seed}").glob("*/rgb/*.png"))
        print(
            f"{label:30s} {timings[label]:7.1f} s  ({frames} frames, "
            f"{1000 * timings[label] / frames:.0f} ms/frame)"
        )
    base, ref = timings.values()
    print(
        f"ratio default / reference: {base / ref:.2f}   "
        f"target: default set < 120 s -> {'OK' if base < 120 else 'MISS'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
