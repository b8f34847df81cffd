"""Stage I with the method's own part labels against Stage I with the ground-truth labels (a diagnostic).

Runs the ``arthoi`` method on each chosen sample twice — once as it is, once with the segmentation's
part labels replaced by the ground-truth part labels of the canonical points — and prints the rotation
error (the registered ``rotation_error`` metric) of both. It answers "is it the labels or Stage I?" for
a sample that goes wrong. The second run reads ground truth the method never sees (``point_part_labels``):
its numbers are a diagnostic, not a result, and are printed as such. Stage II is off unless ``-o
human_stage=true``; each sample gets the runner's seed (``sample_seed``), so the first run repeats what
``arthoi-bench run -o human_stage=false`` gives.

    python benchmarks/stage1_labels.py --dataset synth-hoi --samples 06-metaworld-drawer --data DATA
    python benchmarks/stage1_labels.py --dataset synth-artic --data DATA -o hinge_relocalise=false
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from typing import Any
from unittest import mock

import numpy as np


def main() -> int:
    from arthoi_bench.methods.arthoi import flow_segmentation
    from arthoi_bench.methods.arthoi.method import SPEC
    from arthoi_bench.paths import resolve_data_root
    from arthoi_bench.registry import get_dataset, get_metric
    from arthoi_bench.runner import Context, sample_seed

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="synth-hoi", help="a dataset with ground-truth part labels")
    parser.add_argument("--samples", default=None, help="comma-separated sample ids (default: all)")
    parser.add_argument("--data", default=None, help="data root (default: $ARTHOI_DATA or the user cache)")
    parser.add_argument("--data-seed", type=int, default=0, help="the dataset's set seed")
    parser.add_argument("--seed", type=int, default=0, help="the method's seed (`arthoi-bench run --seed`)")
    parser.add_argument("-o", "--option", action="append", default=[], help="method option key=value")
    args = parser.parse_args()

    dataset = get_dataset(args.dataset).open(resolve_data_root(args.data), args.data_seed)
    sample_ids = args.samples.split(",") if args.samples else dataset.ids()
    overrides = dict(item.split("=", 1) for item in args.option)
    overrides.setdefault("write_outputs", "false")
    overrides.setdefault("human_stage", "false")
    config = SPEC.resolve_config(None, overrides)
    metric = get_metric("rotation_error")
    real_segment_parts = flow_segmentation.segment_parts

    print(f"arthoi Stage I on {args.dataset} (set seed {args.data_seed}), rotation error mean / max (deg)")
    print("  'ground-truth labels' reads point_part_labels: a diagnostic, not a method's result")
    pooled: dict[str, list[np.ndarray]] = {"own labels": [], "ground-truth labels": []}
    for sample_id in sample_ids:
        full = dataset.get(sample_id)
        labels = np.asarray(full.ground_truth.point_part_labels, dtype=np.int64)
        with_true_labels = labelled_segmenter(real_segment_parts, labels)
        row = []
        for name in pooled:
            ctx = Context(seed=sample_seed(args.seed, sample_id), show_progress=False)
            if name == "own labels":
                result = SPEC.run(full.for_method(()), config, ctx)
            else:
                with mock.patch.object(flow_segmentation, "segment_parts", with_true_labels):
                    result = SPEC.run(full.for_method(()), config, ctx)
            record = metric.evaluate(result, full, dict(metric.params))
            if record.status != "ok":
                row.append(f"{name} {record.status} ({record.reason})")
                continue
            errors = np.asarray(record.per_frame["rot_err"], dtype=np.float64)
            pooled[name].append(errors)
            row.append(f"{name} {np.degrees(errors.mean()):6.2f} / {np.degrees(errors.max()):6.2f}")
        print(f"  {sample_id:28s} " + " | ".join(row), flush=True)
    for name, errors in pooled.items():
        if errors:
            degrees = np.degrees(np.concatenate(errors))
            print(f"pooled, {name}: {degrees.mean():.2f} / {degrees.max():.2f}")
    return 0


def labelled_segmenter(segment_parts: Callable[..., Any], labels: np.ndarray) -> Callable[..., Any]:
    """``segment_parts`` whose result carries ``labels`` (P,) as the part of each canonical point.

    Everything else the segmentation returns (its render, binding pairs, prompts) is kept, so the
    method runs as it does, only with the true parts.
    """

    def segment(*args: Any, **kwargs: Any) -> Any:
        found = segment_parts(*args, **kwargs)
        return dataclasses.replace(found, point_part=labels, point_is_dynamic=labels > 0, part_masks=None)

    return segment


if __name__ == "__main__":
    raise SystemExit(main())
