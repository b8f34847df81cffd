"""``ground-truth`` reference: the sample's own ground truth, replayed as a result (not a method).

What the metrics give the truth itself on a dataset: the ceiling a method's row is read against, and a
check of the data (on synth-hoi the true wrists lie a median 4–10 cm from the surface they hold, so the
truth's contact % is about half the paper's 75.64 %; docs/arthoi.md). The result holds

* the object: the ground-truth part transforms (K, T, 4, 4) with the ground-truth labels of the canonical
  points, and per moving part its true joint (type, axis, pivot, opening per frame);
* the human, where the sample has a ground-truth motion: its body-model parameters, unchanged.

It declares every ground-truth field it reads (``uses_ground_truth``), so the runner gives it those fields
and every table marks its rows with † as it marks ``oracle-3d``'s. A sample without the ground truth it
replays (a user's own video) is an error that names the field.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.method import Ablation, MethodSpec, RunContext
from arthoi_bench.api.result import HOIResult, JointEstimate, ObjectMotion
from arthoi_bench.api.sample import Sample


@dataclass(frozen=True)
class GroundTruthConfig:
    """The reference has one option.

    Attributes:
        human: replay the ground-truth human motion too (False: the object alone, no human rows).
    """

    human: bool = True


def _joints(sample: Sample) -> tuple[JointEstimate | None, ...]:
    """Each part's true joint, or None for the base and where the sample holds no joint ground truth."""
    gt = sample.ground_truth
    if gt is None or gt.joint_types is None or gt.joint_axes is None or gt.joint_states is None:
        return ()
    pivots = gt.joint_pivots if gt.joint_pivots is not None else np.zeros_like(gt.joint_axes)
    joints: list[JointEstimate | None] = []
    for k, joint_type in enumerate(gt.joint_types):
        if joint_type == "fixed":
            joints.append(None)
            continue
        joints.append(JointEstimate(
            joint_type, np.asarray(gt.joint_axes[k], dtype=np.float64),
            np.asarray(pivots[k], dtype=np.float64), np.asarray(gt.joint_states[k], dtype=np.float64),
        ))  # fmt: skip
    return tuple(joints)


def run(sample: Sample, config: GroundTruthConfig, ctx: RunContext) -> HOIResult:
    """Return the sample's ground truth as an :class:`HOIResult`.

    Args:
        sample: a sample with ground-truth part transforms and point labels (and, for the human, motion).
        config: whether to replay the human.
        ctx: run context (logged to).

    Raises:
        ValidationError: the sample lacks ``ground_truth.part_transforms`` or
            ``ground_truth.point_part_labels``.
    """
    from arthoi_bench.metrics.human_pose import ground_truth_motion  # the one conversion of a stored motion

    start = time.perf_counter()
    gt = sample.ground_truth
    for name in ("part_transforms", "point_part_labels"):
        if gt is None or getattr(gt, name) is None:
            raise ValidationError(
                f"sample '{sample.id}': field 'ground_truth.{name}' is missing; the ground-truth reference "
                "replays a dataset's ground truth (a synthetic or annotated dataset), not a bare video"
            )
    human = ground_truth_motion(sample) if config.human else None
    ctx.log(
        f"ground-truth: sample '{sample.id}', {gt.part_transforms.shape[0]} parts"
        + ("" if human is None else f", human motion ({human.body_model})")
    )
    return HOIResult(
        sample_id=sample.id,
        method=SPEC.name,
        ablation="default",
        n_frames=sample.n_frames,
        fps=sample.fps,
        object_motion=ObjectMotion(
            part_transforms=np.asarray(gt.part_transforms, dtype=np.float64),
            point_labels=np.asarray(gt.point_part_labels, dtype=np.int64),
            joints=_joints(sample),
        ),
        human_motion=human,
        timings={"total": time.perf_counter() - start},
    )


SPEC = MethodSpec(
    name="ground-truth",
    description=(
        "Reference, not a method: the sample's ground-truth object motion and human motion replayed, "
        "what the metrics give the truth itself"
    ),
    config_cls=GroundTruthConfig,
    run=run,
    ablations={"default": Ablation("the ground truth as stored")},
    uses_ground_truth=("part_transforms", "joints", "part_labels", "human_motion"),
    capabilities=frozenset(),
    kind="reference",
)
