"""Stage II's contact targets against the ground-truth hands (a diagnostic on data with GT motion).

For each sample, Stage I runs as ``arthoi-bench run -m arthoi`` runs it (the runner's per-sample seed;
cached in ``--cache`` exactly as ``benchmarks/stage2_variants.py`` caches it, so one folder serves both),
then the contact targets are derived as Stage II derives them (``human_contact_targets`` with the
method's options) and compared with what the method never sees: the ground-truth joints of the same
frames. Per sample and joint kind (wrists, middle-finger bases) it prints how many targets there are, the
median distance from each target to the true joint, the median distance from the pose prior's joint to the
true joint on the same frames and joints (what L_k is meant to correct), and the share of targets nearer
the truth than the prior's joint. Then the contact % (the registered ``contact`` metric) of the pose prior
and of the ground-truth motion itself, both against this Stage I's reconstructed object (contact is
measured to the reconstructed object, so the truth's score there is the reference a refined human can be
read against) and against the true object posed with the GT part motion (what the metric gives the truth
on these data), with the share of the video that the GT contact frames take and the true wrist's median
distance to the true surface on them (the metric's threshold is 10 cm).

    python benchmarks/contact_targets.py --data-root DATA --dataset synth-hoi --cache /tmp/stage1-cache

Writes ``<cache>/contact_targets.json`` (per sample: the counts, medians and contact scores).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np


def _kind(joint_name: str) -> str:
    return "wrist" if joint_name.endswith("_wrist") else "middle1"


def main() -> None:
    """Run the diagnostic (see the module docstring)."""
    from arthoi_bench import registry
    from arthoi_bench.api.result import HumanMotion, ObjectMotion
    from arthoi_bench.body import CANONICAL_JOINTS
    from arthoi_bench.cli.main import _parse_options
    from arthoi_bench.methods.arthoi.human_stage import human_contact_targets, prepare_human
    from arthoi_bench.methods.arthoi.method import SPEC, stage2_config
    from arthoi_bench.metrics.contact import CONTACT
    from arthoi_bench.metrics.human_pose import ground_truth_motion, motion_joints

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from stage2_variants import cached_stage1  # the same Stage I and cache format

    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--data-root", required=True, help="data root holding the dataset's default set")
    parser.add_argument("--dataset", default="synth-hoi", help="a dataset with GT human motion (synth-hoi)")
    parser.add_argument("--samples", default=None, help="comma-separated sample ids (default: all)")
    parser.add_argument("--cache", required=True, help="folder for the cached Stage I results")
    parser.add_argument("--seed", type=int, default=0, help="the method's seed (`arthoi-bench run --seed`)")
    parser.add_argument("-o", dest="overrides", action="append", default=[], help="arthoi option KEY=VALUE")
    args = parser.parse_args()
    dataset = registry.get("datasets", args.dataset).open(Path(args.data_root), 0)
    ids = args.samples.split(",") if args.samples else list(dataset.ids())
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    config = SPEC.resolve_config(None, _parse_options(args.overrides))
    report: dict[str, dict] = {}
    pooled: dict[str, list[np.ndarray]] = {"wrist": [], "middle1": []}
    header = f"{'sample':24s} {'joints':8s} {'n':>4s} {'target':>7s} {'prior':>7s} {'nearer':>7s}"
    print(f"{header}   (cm to the GT joint)")
    for sample_id in ids:
        sample = dataset.get(sample_id)
        gt = sample.ground_truth
        if gt is None or gt.human_motion is None or gt.part_transforms is None or gt.contact_frames is None:
            raise SystemExit(
                f"sample '{sample_id}': the diagnostic needs ground-truth human motion, part transforms and "
                "contact frames (synth-hoi has them)"
            )
        stage1 = cached_stage1(cache, sample, args.seed, config)
        seen = sample.for_method(())
        s2 = stage2_config(config, stage1["stage2_seed"])
        setup = prepare_human(seen, stage1["part"], s2, np.random.default_rng(0), 0, 0, config.backend)
        targets = human_contact_targets(
            seen, setup, stage1["cloud"], stage1["part"], stage1["transforms"], config.backend,
            max_lift_m=s2.contact_max_lift_m, lift_from_hand=s2.kinematic_surface,
            hand_margin_m=s2.contact_hand_margin_m, hold=s2.contact_hold,
            hold_weight_m=s2.contact_hold_weight_m,
        )  # fmt: skip
        truth = ground_truth_motion(sample)
        true_joints = motion_joints(truth.body_model, truth.params, truth.constants)
        rows: dict[str, dict] = {}
        kinds = np.array([_kind(CANONICAL_JOINTS[j]) for j in targets.joints])
        for kind in ("wrist", "middle1"):
            chosen = kinds == kind
            if not chosen.any():
                continue
            frames, joints = targets.frames[chosen], targets.joints[chosen]
            true = true_joints[frames, joints]
            target_error = np.linalg.norm(targets.targets[chosen] - true, axis=1)
            prior_error = np.linalg.norm(setup.prior_joints[frames, joints] - true, axis=1)
            pooled[kind].append(np.stack([target_error, prior_error], axis=1))
            rows[kind] = {
                "n": int(chosen.sum()), "target_error_median_m": float(np.median(target_error)),
                "prior_error_median_m": float(np.median(prior_error)),
                "nearer_share": float(np.mean(target_error < prior_error)),
            }  # fmt: skip
            print(
                f"{sample_id:24s} {kind:8s} {chosen.sum():4d} {100 * np.median(target_error):7.1f} "
                f"{100 * np.median(prior_error):7.1f} {100 * np.mean(target_error < prior_error):6.0f}%"
            )
        contact = {}
        prior = sample.pose_prior
        reconstructed = stage1["result"]
        true_object = ObjectMotion(np.asarray(gt.part_transforms), np.asarray(gt.point_part_labels))
        for name, motion in (
            ("prior", HumanMotion(prior.body_model, dict(prior.params), dict(prior.constants))),
            ("ground_truth", truth),
        ):
            for where, object_motion in (("", reconstructed.object_motion), ("_true_object", true_object)):
                result = dataclasses.replace(reconstructed, human_motion=motion, object_motion=object_motion)
                record = CONTACT.evaluate(result, sample, dict(CONTACT.params))
                contact[name + where] = record.values["contact_ratio"]
                if name == "ground_truth" and where:  # the truth's own grasp distance on its contact frames
                    nearest_wrist = np.asarray(record.per_frame["distance"], dtype=np.float64)
                    on_contact = np.asarray(gt.contact_frames, dtype=bool)
                    contact["truth_wrist_distance_median_m"] = (
                        float(np.median(nearest_wrist[on_contact])) if on_contact.any() else float("nan")
                    )
                    contact["gt_contact_frame_share"] = float(on_contact.mean())
        print(
            f"{sample_id:24s} contact % on this object: prior {100 * contact['prior']:.1f}, "
            f"ground-truth motion {100 * contact['ground_truth']:.1f}; on the true object: prior "
            f"{100 * contact['prior_true_object']:.1f}, ground-truth motion "
            f"{100 * contact['ground_truth_true_object']:.1f} (GT contact frames "
            f"{100 * contact['gt_contact_frame_share']:.0f} % of the video, the true wrist a median "
            f"{100 * contact['truth_wrist_distance_median_m']:.1f} cm from the true surface on them)"
        )
        report[sample_id] = {"targets": rows, "contact": contact}
    print("\npooled over the samples (cm to the GT joint: median / mean):")
    for kind, parts in pooled.items():
        if not parts:
            continue
        errors = np.concatenate(parts)
        print(
            f"  {kind:8s} n {len(errors):4d}  targets {100 * np.median(errors[:, 0]):.1f} / "
            f"{100 * errors[:, 0].mean():.1f}  prior {100 * np.median(errors[:, 1]):.1f} / "
            f"{100 * errors[:, 1].mean():.1f}  nearer than the prior "
            f"{100 * np.mean(errors[:, 0] < errors[:, 1]):.0f}%"
        )
    for name in ("prior", "ground_truth"):
        for where, label in (("", "the reconstructed objects"), ("_true_object", "the true objects")):
            mean = np.mean([row["contact"][name + where] for row in report.values()])
            print(f"  contact % ({name.replace('_', '-')} on {label}): {100 * mean:.2f}")
    (cache / "contact_targets.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
