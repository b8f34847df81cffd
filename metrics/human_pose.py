"""Accuracy of the human against the ground-truth motion: joint position errors (MPJPE, hand, root).

Contact % scores a human against the *reconstructed* object, so it rewards a hand that is near that
object whether or not the true hand was there; on synth-hoi the ground-truth motion itself can score
below the pose prior (docs/arthoi.md, synth-hoi). Where a sample carries its ground-truth human motion,
this metric says how far the estimate's joints are from the true ones, as CHOIS reports MPJPE, a hand
joint error and a root error beside its contact scores.

Both motions go through their body models (:func:`arthoi_bench.body.get_body_model`) to the canonical
joints (:data:`arthoi_bench.body.CANONICAL_JOINTS`); errors are Euclidean distances in the world frame
(z-up metres), without any alignment: the pose prior's depth error and a hand's miss count in full.
The estimate and the ground truth may use different body models; their canonical joints are then
compared by name (each model's own definition of a joint, docs/body-models.md).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from arthoi_bench.api import HOIResult, HumanMotion, MetricRecord, MetricSpec, Sample, ValidationError
from arthoi_bench.body import CANONICAL_JOINTS, JOINT_INDEX, get_body_model

#: Joints of the hand error: the wrists (the joints contact % measures).
HAND_JOINTS: tuple[str, ...] = ("left_wrist", "right_wrist")
#: The root joint of the root error.
ROOT_JOINT = "pelvis"
_HAND_INDEX = [JOINT_INDEX[n] for n in HAND_JOINTS]

_VALUES = ("mpjpe", "hand_jpe", "hand_jpe_contact", "root_error")


def ground_truth_motion(sample: Sample) -> HumanMotion | None:
    """The sample's ground-truth human motion as a :class:`HumanMotion` (None where it has none).

    ``ground_truth.human_motion`` is stored as one mapping: the per-frame parameters, ``body_model`` and
    ``constants``; this splits it the way a method's result carries a motion.

    Raises:
        ValidationError: the mapping has no ``body_model`` name.
    """
    gt = sample.ground_truth
    if gt is None or gt.human_motion is None:
        return None
    params = dict(gt.human_motion)
    constants = params.pop("constants", {}) or {}
    body_model = params.pop("body_model", None)
    if not isinstance(body_model, str):
        raise ValidationError(
            f"sample '{sample.id}': field 'ground_truth.human_motion.body_model' is missing"
        )
    return HumanMotion(body_model, params, constants)


def motion_joints(body_model: str, params: Mapping[str, Any], constants: Mapping[str, Any]) -> np.ndarray:
    """(T, 28, 3) canonical joints of a body-model motion, world z-up metres (through the registry).

    Raises:
        ValidationError: an unknown body model or parameters it rejects.
    """
    _, joints = get_body_model(body_model).forward(params, constants)
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (len(CANONICAL_JOINTS), 3):
        raise ValidationError(
            f"body model '{body_model}' returned joints of shape {joints.shape}, "
            f"expected (T, {len(CANONICAL_JOINTS)}, 3)"
        )
    return joints


def joint_errors(
    joints: np.ndarray, gt_joints: np.ndarray, gt_contact: np.ndarray | None = None
) -> tuple[dict[str, float | None], np.ndarray]:
    """MPJPE, hand and root errors of (T, 28, 3) canonical joints against the ground truth's.

    Args:
        joints: (T, 28, 3) estimated joints, world metres.
        gt_joints: (T, 28, 3) ground-truth joints, same frames.
        gt_contact: (T,) bool ground-truth contact frames, or None.

    Returns:
        ``mpjpe`` (mean over frames and joints), ``hand_jpe`` (over frames and :data:`HAND_JOINTS`),
        ``hand_jpe_contact`` (the same over the ground-truth contact frames; None without any),
        ``root_error`` (the pelvis), all metres, and the (T, 28) per-joint errors.

    Raises:
        ValidationError: shapes differ.
    """
    joints, gt_joints = np.asarray(joints, np.float64), np.asarray(gt_joints, np.float64)
    if joints.shape != gt_joints.shape:
        raise ValidationError(
            f"human joint error: estimate has joints {joints.shape}, ground truth {gt_joints.shape}"
        )
    error = np.linalg.norm(joints - gt_joints, axis=-1)  # (T, J)
    hands = error[:, _HAND_INDEX]
    values: dict[str, float | None] = {
        "mpjpe": float(error.mean()),
        "hand_jpe": float(hands.mean()),
        "hand_jpe_contact": None,
        "root_error": float(error[:, JOINT_INDEX[ROOT_JOINT]].mean()),
    }
    if gt_contact is not None:
        contact = np.asarray(gt_contact, dtype=bool)
        if contact.shape != (len(error),):
            raise ValidationError(
                f"human joint error: gt.contact_frames has shape {contact.shape}, expected ({len(error)},)"
            )
        if contact.any():
            values["hand_jpe_contact"] = float(hands[contact].mean())
    return values, error


def evaluate_human_joint_error(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """Joint errors of the result's human against ``sample.ground_truth.human_motion``.

    Args:
        result: the method's output (needs ``human_motion``).
        sample: the sample (needs ground-truth human motion; contact frames optional).
        params: none.

    Returns:
        A record with the values of :func:`joint_errors` (metres) and the per-frame series ``mpjpe`` and
        ``hand_jpe`` (m); not applicable without either motion.

    Raises:
        ValidationError: frame counts differ, or a body model rejects its parameters.
    """
    spec = HUMAN_JOINT_ERROR
    params = {**spec.params, **params}

    def not_applicable(reason: str) -> MetricRecord:
        return MetricRecord(
            spec.name, spec.version, sample.id, params, status="not_applicable", reason=reason
        )

    if result.human_motion is None:
        return not_applicable("result has no human motion")
    truth = ground_truth_motion(sample)
    if truth is None:
        return not_applicable("sample has no ground-truth human motion")
    motion = result.human_motion
    estimate = motion_joints(motion.body_model, motion.params, motion.constants)
    reference = motion_joints(truth.body_model, truth.params, truth.constants)
    if len(estimate) != len(reference):
        raise ValidationError(
            f"result for sample '{sample.id}' has {len(estimate)} human frames, "
            f"ground truth {len(reference)}"
        )
    values, error = joint_errors(estimate, reference, sample.ground_truth.contact_frames)
    per_frame = {
        "mpjpe": error.mean(axis=1).tolist(), "hand_jpe": error[:, _HAND_INDEX].mean(axis=1).tolist()
    }
    return MetricRecord(spec.name, spec.version, sample.id, params, values, per_frame)


def aggregate_human_joint_error(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Each value as a mean over samples (each sample counts once; None where no sample has it)."""
    ok = [r for r in records if r.status == "ok"]
    out: dict[str, float | None] = {}
    for key in _VALUES:
        values = [r.values[key] for r in ok if r.values.get(key) is not None]
        out[key] = float(np.mean(values)) if values else None
    return out


HUMAN_JOINT_ERROR = MetricSpec(
    name="human_joint_error",
    version=1,
    description=(
        "Distance between the estimated and the ground-truth canonical joints, world frame, no alignment: "
        "mpjpe (all 28 joints), hand_jpe (wrists), hand_jpe_contact (wrists on GT contact frames), "
        "root_error (pelvis), in m; means over frames, then over samples (CHOIS reports MPJPE, a hand JPE "
        "and a root error)."
    ),
    unit="m",
    higher_is_better=False,
    requires=("result.human_motion", "gt.human_motion"),
    params={},
    evaluate=evaluate_human_joint_error,
    aggregate=aggregate_human_joint_error,
    headline=("hand_jpe", "mpjpe"),
)

__all__ = ["HAND_JOINTS", "HUMAN_JOINT_ERROR", "ground_truth_motion", "joint_errors", "motion_joints"]
