"""Time per stage of the ``arthoi`` method on one sample (synth-artic or synth-hoi) cut to N frames.

Budgets (DESIGN.md §9): segmentation + Stage I of a 60-frame sample at the default resolution under
2 minutes on the 2-core CPU machine (issue 4); the full run with Stage II (a synth-hoi sample) under
5 minutes (issue 5). The script prints each stage's seconds, the budgeted sums and their ratios to the
budgets, and the rotation error of the moving parts on those frames (for orientation).

    python benchmarks/arthoi_stages.py --sample 00-metaworld-door --frames 60 --data DATA
    python benchmarks/arthoi_stages.py --dataset synth-hoi --sample SAMPLE --frames 60 --data DATA
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

BUDGET_S = 120.0
FULL_BUDGET_S = 300.0


def main() -> int:
    from arthoi_bench.geometry.rotations import geodesic_angle
    from arthoi_bench.methods.arthoi.method import SPEC
    from arthoi_bench.paths import resolve_data_root
    from arthoi_bench.registry import get_dataset
    from arthoi_bench.runner import Context

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="synth-artic", help="synth-artic or synth-hoi")
    parser.add_argument("--sample", default=None, help="sample id of the set (default: its first)")
    parser.add_argument("--frames", type=int, default=60, help="cut the video to its first N frames")
    parser.add_argument("--data", default=None, help="data root (default: $ARTHOI_DATA or the user cache)")
    parser.add_argument("--seed", type=int, default=0, help="the dataset's set seed")
    parser.add_argument("-o", "--option", action="append", default=[], help="method option key=value")
    args = parser.parse_args()

    spec = get_dataset(args.dataset)
    dataset = spec.open(resolve_data_root(args.data), args.seed)
    sample_id = args.sample or dataset.ids()[0]
    full = dataset.get(sample_id)
    n = min(args.frames, full.n_frames)
    sample = cut_sample(full.for_method(()), n)
    overrides = dict(item.split("=", 1) for item in args.option)
    overrides.setdefault("write_outputs", "false")
    config = SPEC.resolve_config(None, overrides)
    start = time.perf_counter()
    result = SPEC.run(sample, config, Context(seed=0, show_progress=False))
    wall = time.perf_counter() - start
    timings = dict(result.timings)
    size = f"{sample.camera.width}x{sample.camera.height}"
    print(f"arthoi on {args.dataset} {sample_id} (seed {args.seed}), {n} frames at {size}")
    for stage in ("segmentation", "gaussians", "tracking", "stage1", "stage2", "outputs"):
        if stage in timings:
            print(f"  {stage:13s} {timings[stage]:8.2f} s")
    budgeted = sum(timings.get(k, 0.0) for k in ("segmentation", "gaussians", "tracking", "stage1"))
    print(f"  {'total':13s} {wall:8.2f} s")
    verdict = "met" if budgeted <= BUDGET_S else "MISSED"
    print(f"segmentation + Gaussians + tracking + Stage I: {budgeted:.1f} s = {budgeted / BUDGET_S:.2f} x")
    print(f"  the {BUDGET_S:.0f} s budget ({verdict})")
    if "stage2" in timings:
        full_run = budgeted + timings["stage2"]
        verdict = "met" if full_run <= FULL_BUDGET_S else "MISSED"
        ratio = full_run / FULL_BUDGET_S
        targets = result.diagnostics.get("n_contact_targets", 0)
        print(f"... + Stage II: {full_run:.1f} s = {ratio:.2f} x the {FULL_BUDGET_S:.0f} s ({verdict}),"
              f" {targets} contact targets")
    iterations = np.asarray(result.diagnostics.get("stage1_iterations", np.zeros(1)))
    print(f"Stage I iterations per frame: mean {iterations[1:].mean():.1f}, max {iterations.max()}")
    from arthoi_bench.metrics.articulation import match_parts

    truth = full.ground_truth
    motion = result.object_motion
    gt = truth.part_transforms[:, :n]
    moving = [k for k in range(1, truth.n_parts) if truth.joint_types[k] != "fixed"]
    matches = match_parts(
        truth.point_part_labels, motion.point_labels, moving, truth.n_parts, motion.part_transforms.shape[0]
    )  # type: ignore[union-attr]
    for match in matches:
        estimate = motion.part_transforms[match.est_part]  # type: ignore[union-attr]
        errors = np.degrees(geodesic_angle(estimate[1:, :3, :3], gt[match.gt_part, 1:, :3, :3]))
        print(
            f"rotation error of moving part {match.gt_part} here (estimated part {match.est_part}, IoU "
            f"{match.iou:.2f}): mean {errors.mean():.2f} deg, max {errors.max():.2f} deg"
        )
    return 0


def cut_sample(sample, n: int):  # noqa: ANN001, ANN201 - a Sample
    """The sample's first ``n`` frames (video, masks, and the pose prior's per-frame arrays)."""
    masks = dataclasses.replace(
        sample.masks, object=sample.masks.object[:n],
        human=None if sample.masks.human is None else sample.masks.human[:n],
    )  # fmt: skip
    prior = sample.pose_prior
    if prior is not None:
        prior = dataclasses.replace(
            prior, params={k: np.asarray(v)[:n] for k, v in prior.params.items()},
            foot_contacts=None if prior.foot_contacts is None else np.asarray(prior.foot_contacts)[:n],
        )  # fmt: skip
    return dataclasses.replace(sample, video=sample.video[:n], masks=masks, pose_prior=prior)


if __name__ == "__main__":
    raise SystemExit(main())
