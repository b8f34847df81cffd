"""Articulation metrics: per-part rotation error, prismatic translation error and joint-axis errors.

Definitions follow the paper (§4.1, "Rotation errors") and, for the joint-axis errors, ArtGS. All values
inside records are SI (radians, metres, ratios in [0, 1]); reports convert to degrees, cm and %.

**Part matching.** A method labels the canonical surface points with its own K parts, in its own order.
Each ground-truth *moving* part g (``joint_types[g] != "fixed"``; without joint types, every part but the
base part 0) is matched to the estimated part k whose canonical point set has the largest IoU with g's
(:func:`match_parts`). The matching is per GT part and not one-to-one on purpose: a method that outputs
a single part (a static baseline: K = 1, identity transforms) is matched to part 0 for every GT part, so
its error equals the GT motion instead of being undefined.

**Frames.** Every transform maps canonical (frame-0) points to frame t, so frame 0 is the identity for
every method by definition and would only add zero errors; the per-frame errors cover t = 1 … T−1.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.metric import MetricRecord, MetricSpec
from arthoi_bench.api.result import HOIResult, JointEstimate
from arthoi_bench.api.sample import Sample
from arthoi_bench.geometry.rotations import apply_transform, geodesic_angle

#: Keys of :func:`summarize_errors` (per sample and pooled over a run).
SUMMARY_KEYS: tuple[str, ...] = ("mean", "std", "max", "min", "median")

# Below this norm of d_a × d_b (unit directions) two axis lines are treated as parallel: the skew-line
# formula divides by that norm and loses all precision as it goes to zero.
_PARALLEL_EPS = 1e-9
# An estimated axis shorter than this carries no direction (e.g. a "fixed" estimate with a zero axis).
_MIN_AXIS_NORM = 1e-9


# ---------------------------------------------------------------------------------------- part matching
@dataclass(frozen=True)
class PartMatch:
    """The estimated part assigned to one ground-truth moving part.

    Attributes:
        gt_part: ground-truth part index g.
        est_part: estimated part index k.
        iou: IoU of the two canonical point sets, in [0, 1].
    """

    gt_part: int
    est_part: int
    iou: float


def part_iou_matrix(gt_labels: np.ndarray, est_labels: np.ndarray, n_gt: int, n_est: int) -> np.ndarray:
    """IoU between every ground-truth and every estimated part, as sets of canonical point indices.

    Args:
        gt_labels: (P,) int ground-truth part of each canonical point, in [0, n_gt).
        est_labels: (P,) int estimated part of each canonical point, in [0, n_est).
        n_gt: number of ground-truth parts.
        n_est: number of estimated parts.

    Returns:
        (n_gt, n_est) IoU; 0 where both sets are empty.
    """
    gt_labels = np.asarray(gt_labels, dtype=np.int64)
    est_labels = np.asarray(est_labels, dtype=np.int64)
    if gt_labels.shape != est_labels.shape:
        raise ValidationError(
            f"part labels disagree in length: ground truth {gt_labels.shape}, estimate {est_labels.shape}"
        )
    for what, labels, count in (("ground-truth", gt_labels, n_gt), ("estimated", est_labels, n_est)):
        if labels.size and (labels.min() < 0 or labels.max() >= count):
            raise ValidationError(f"{what} part labels outside [0, {count})")
    intersection = np.bincount(gt_labels * n_est + est_labels, minlength=n_gt * n_est).reshape(n_gt, n_est)
    union = intersection.sum(axis=1, keepdims=True) + intersection.sum(axis=0, keepdims=True) - intersection
    return np.divide(intersection, union, out=np.zeros(intersection.shape), where=union > 0)


def match_parts(
    gt_labels: np.ndarray, est_labels: np.ndarray, gt_parts: Sequence[int], n_gt: int, n_est: int
) -> list[PartMatch]:
    """Match each ground-truth part to the estimated part of largest point-set IoU.

    Pure and deterministic: ties go to the lowest estimated index, and several GT parts may share one
    estimated part (see the module docstring for why the matching is not one-to-one).

    Args:
        gt_labels: (P,) int ground-truth part of each canonical point.
        est_labels: (P,) int estimated part of each canonical point.
        gt_parts: the ground-truth parts to match (usually the moving ones), any order.
        n_gt: number of ground-truth parts.
        n_est: number of estimated parts.

    Returns:
        One :class:`PartMatch` per entry of ``gt_parts``, in increasing ``gt_part`` order.
    """
    iou = part_iou_matrix(gt_labels, est_labels, n_gt, n_est)
    matches = []
    for gt_part in sorted(gt_parts):
        est_part = int(np.argmax(iou[gt_part]))  # argmax returns the first maximum: lowest index wins
        matches.append(PartMatch(int(gt_part), est_part, float(iou[gt_part, est_part])))
    return matches


# ---------------------------------------------------------------------------------- per-frame errors
def rotation_errors(est_part2world: np.ndarray, gt_part2world: np.ndarray) -> np.ndarray:
    """Geodesic angle between estimated and ground-truth part rotations, frames 1 … T−1.

    Args:
        est_part2world: (T, 4, 4) estimated canonical → world transforms of one part.
        gt_part2world: (T, 4, 4) ground-truth canonical → world transforms of the matched part.

    Returns:
        (T − 1,) angles in radians (frame 0 is excluded: identity for everyone by definition).
    """
    return geodesic_angle(est_part2world[1:, :3, :3], gt_part2world[1:, :3, :3])


def centroid_translation_errors(
    est_part2world: np.ndarray, gt_part2world: np.ndarray, centroid: np.ndarray
) -> np.ndarray:
    """Distance between where the estimate and the ground truth move a part's canonical centroid.

    Args:
        est_part2world: (T, 4, 4) estimated canonical → world transforms of one part.
        gt_part2world: (T, 4, 4) ground-truth transforms of the matched part.
        centroid: (3,) canonical centroid c of the ground-truth part, world at frame 0, metres.

    Returns:
        (T − 1,) ``‖T_est(t) c − T_gt(t) c‖`` in metres for t = 1 … T−1.
    """
    point = np.asarray(centroid, dtype=np.float64)[None, :]
    est = apply_transform(est_part2world[1:], point)[:, 0]
    gt = apply_transform(gt_part2world[1:], point)[:, 0]
    return np.linalg.norm(est - gt, axis=-1)


def summarize_errors(errors: np.ndarray) -> dict[str, float | None]:
    """Mean, std (population, ddof = 0), max, min and median of a set of errors.

    Args:
        errors: (N,) errors in any unit.

    Returns:
        ``{key: value}`` for :data:`SUMMARY_KEYS`, all None when ``errors`` is empty.
    """
    errors = np.asarray(errors, dtype=np.float64).ravel()
    if errors.size == 0:
        return {key: None for key in SUMMARY_KEYS}
    return {
        "mean": float(errors.mean()), "std": float(errors.std()), "max": float(errors.max()),
        "min": float(errors.min()), "median": float(np.median(errors)),
    }  # fmt: skip


# ---------------------------------------------------------------------------------------- joint axes
def axis_direction_angle(axis_est: np.ndarray, axis_gt: np.ndarray) -> float:
    """Angle between two axis directions, ignoring their sign: ``min(θ, π − θ)``.

    Args:
        axis_est: (3,) direction (any non-zero length).
        axis_gt: (3,) direction (any non-zero length).

    Returns:
        Angle in radians, in [0, π/2].
    """
    a = np.asarray(axis_est, dtype=np.float64)
    b = np.asarray(axis_gt, dtype=np.float64)
    cos = abs(float(a @ b)) / (np.linalg.norm(a) * np.linalg.norm(b))  # |cos| folds θ and π − θ together
    return float(np.arccos(min(cos, 1.0)))


def line_distance(point_a: np.ndarray, dir_a: np.ndarray, point_b: np.ndarray, dir_b: np.ndarray) -> float:
    """Shortest distance between two infinite 3D lines (parallel lines handled).

    Args:
        point_a: (3,) a point on line a, metres.
        dir_a: (3,) direction of line a (any non-zero length).
        point_b: (3,) a point on line b, metres.
        dir_b: (3,) direction of line b (any non-zero length).

    Returns:
        Distance in metres.
    """
    dir_a = np.asarray(dir_a, dtype=np.float64) / np.linalg.norm(dir_a)
    dir_b = np.asarray(dir_b, dtype=np.float64) / np.linalg.norm(dir_b)
    offset = np.asarray(point_b, dtype=np.float64) - np.asarray(point_a, dtype=np.float64)
    normal = np.cross(dir_a, dir_b)
    normal_norm = float(np.linalg.norm(normal))
    if normal_norm < _PARALLEL_EPS:
        # Parallel: distance of point_b from line a, i.e. the offset's component orthogonal to dir_a.
        return float(np.linalg.norm(np.cross(offset, dir_a)))
    return abs(float(offset @ normal)) / normal_norm


# ------------------------------------------------------------------------------------ sample handling
def _not_applicable(
    name: str, version: int, sample: Sample, params: Mapping[str, Any], reason: str
) -> MetricRecord:
    return MetricRecord(name, version, sample.id, dict(params), status="not_applicable", reason=reason)


def _moving_parts(sample: Sample) -> list[int]:
    gt = sample.ground_truth
    assert gt is not None and gt.part_transforms is not None
    if gt.joint_types is not None:
        return [g for g, joint_type in enumerate(gt.joint_types) if joint_type != "fixed"]
    return list(range(1, gt.n_parts))  # the GroundTruth contract: part 0 is the static base


def _prepare(
    name: str, version: int, result: HOIResult, sample: Sample, params: Mapping[str, Any]
) -> list[PartMatch] | MetricRecord:
    """Check inputs and match parts; return the matches, or a not-applicable record saying why."""
    gt = sample.ground_truth
    if result.object_motion is None:
        return _not_applicable(name, version, sample, params, "result has no object motion")
    if gt is None or gt.part_transforms is None or gt.point_part_labels is None:
        return _not_applicable(name, version, sample, params, "sample has no part transforms / part labels")
    motion = result.object_motion
    if motion.part_transforms.shape[1] != gt.part_transforms.shape[1]:
        raise ValidationError(
            f"result for sample '{sample.id}': {motion.part_transforms.shape[1]} frames of object motion, "
            f"the sample has {gt.part_transforms.shape[1]}"
        )
    if len(motion.point_labels) != len(gt.point_part_labels):
        raise ValidationError(
            f"result for sample '{sample.id}': field 'object_motion.point_labels' has "
            f"{len(motion.point_labels)} points, the canonical object has {len(gt.point_part_labels)}"
        )
    moving = [g for g in _moving_parts(sample) if np.any(gt.point_part_labels == g)]
    if not moving:
        reason = "sample has no moving part with canonical points"
        return _not_applicable(name, version, sample, params, reason)
    n_est = motion.part_transforms.shape[0]
    return match_parts(gt.point_part_labels, motion.point_labels, moving, gt.n_parts, n_est)


def _pooled(records: Sequence[MetricRecord], series: str) -> dict[str, float | None]:
    """Pool one per-frame series over the ``"ok"`` records; also the mean of per-sample means."""
    ok = [r for r in records if r.status == "ok"]
    pooled = np.concatenate([np.asarray(r.per_frame[series], dtype=np.float64) for r in ok]) if ok else []
    out = summarize_errors(np.asarray(pooled))
    means = [r.values["mean"] for r in ok if r.values.get("mean") is not None]
    out["sample_mean"] = float(np.mean(means)) if means else None
    return out


# ------------------------------------------------------------------------------------ rotation error
def evaluate_rotation_error(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """Per-frame rotation error of every matched GT moving part (frames 1 … T−1).

    Args:
        result: the method's output (needs ``object_motion``).
        sample: the sample with ground truth (part transforms and point part labels).
        params: unused (no parameters).

    Returns:
        A record with ``values`` {mean, std, max, min, median} in radians over this sample's part-frames,
        ``match_iou`` (mean over matched parts) and ``n_parts``; ``per_frame`` {``rot_err`` (rad),
        ``frame`` (t), ``part`` (GT part g)}: parallel series, part-major then frame (each part's
        frames 1 … T−1 in turn), so a plot can draw per-part, per-frame curves.
    """
    prepared = _prepare(ROTATION_ERROR.name, ROTATION_ERROR.version, result, sample, params)
    if isinstance(prepared, MetricRecord):
        return prepared
    assert result.object_motion is not None and sample.ground_truth is not None
    est, gt = result.object_motion.part_transforms, sample.ground_truth.part_transforms
    assert gt is not None
    errors, frames, parts = [], [], []
    for match in prepared:
        err = rotation_errors(est[match.est_part], gt[match.gt_part])
        errors.append(err)
        frames.append(np.arange(1, len(err) + 1))
        parts.append(np.full(len(err), match.gt_part))
    all_errors = np.concatenate(errors)
    values: dict[str, float | None] = summarize_errors(all_errors)
    values["match_iou"] = float(np.mean([m.iou for m in prepared]))
    values["n_parts"] = float(len(prepared))
    return MetricRecord(
        ROTATION_ERROR.name, ROTATION_ERROR.version, sample.id, dict(params), values,
        per_frame={"rot_err": all_errors.tolist(), "frame": np.concatenate(frames).tolist(),
                   "part": np.concatenate(parts).tolist()},
    )  # fmt: skip


def aggregate_rotation_error(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Pool the per-frame rotation errors of all ``"ok"`` samples of a run.

    Pooling (not averaging per-sample summaries) is what the paper's "over all joints and frames"
    means, and it makes max/min/median well defined; it weights long sequences and many-part objects
    more, so ``sample_mean`` (mean of per-sample means) is reported beside it.

    Args:
        records: the run's records (any status; only ``"ok"`` ones count).

    Returns:
        {mean, std, max, min, median, sample_mean} in radians (None when no record is ok).
    """
    return _pooled(records, "rot_err")


# --------------------------------------------------------------------------------- translation error
def evaluate_translation_error(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """Per-frame centroid displacement error of every matched prismatic GT part (frames 1 … T−1).

    The centroid c is the mean of the GT part's canonical points; the error at t is
    ``‖T_est(t) c − T_gt(t) c‖``, so a rotation error of the estimate also shows up here.

    Args:
        result: the method's output (needs ``object_motion``).
        sample: the sample with ground truth (part transforms, point labels, joint types).
        params: unused (no parameters).

    Returns:
        A record shaped like :func:`evaluate_rotation_error`'s, in metres, series ``trans_err``.
    """
    name, version = TRANSLATION_ERROR.name, TRANSLATION_ERROR.version
    gt = sample.ground_truth
    if gt is None or gt.joint_types is None:
        return _not_applicable(name, version, sample, params, "sample has no joint types")
    if "prismatic" not in gt.joint_types:
        return _not_applicable(name, version, sample, params, "sample has no prismatic part")
    prepared = _prepare(name, version, result, sample, params)
    if isinstance(prepared, MetricRecord):
        return prepared
    prismatic = [m for m in prepared if gt.joint_types[m.gt_part] == "prismatic"]
    if not prismatic:
        reason = "sample has no prismatic part with canonical points"
        return _not_applicable(name, version, sample, params, reason)
    assert result.object_motion is not None
    assert gt.part_transforms is not None and gt.point_part_labels is not None
    points = sample.canonical_object.points
    errors, frames, parts = [], [], []
    for match in prismatic:
        centroid = points[gt.point_part_labels == match.gt_part].mean(axis=0)
        err = centroid_translation_errors(
            result.object_motion.part_transforms[match.est_part], gt.part_transforms[match.gt_part], centroid
        )
        errors.append(err)
        frames.append(np.arange(1, len(err) + 1))
        parts.append(np.full(len(err), match.gt_part))
    all_errors = np.concatenate(errors)
    values: dict[str, float | None] = summarize_errors(all_errors)
    values["match_iou"] = float(np.mean([m.iou for m in prismatic]))
    values["n_parts"] = float(len(prismatic))
    return MetricRecord(
        name, version, sample.id, dict(params), values,
        per_frame={"trans_err": all_errors.tolist(), "frame": np.concatenate(frames).tolist(),
                   "part": np.concatenate(parts).tolist()},
    )  # fmt: skip


def aggregate_translation_error(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Pool the per-frame translation errors of all ``"ok"`` samples (as :func:`aggregate_rotation_error`).

    Args:
        records: the run's records (any status).

    Returns:
        {mean, std, max, min, median, sample_mean} in metres (None when no record is ok).
    """
    return _pooled(records, "trans_err")


# ----------------------------------------------------------------------------------------- axis error
def evaluate_axis_error(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """ArtGS-style joint errors of every matched GT moving part.

    For each matched part with a :class:`JointEstimate`: the axis-direction angle ``min(θ, π − θ)``, the
    axis-line distance (GT revolute parts only; the line through the pivot along the axis) and whether
    the joint type is right. A matched part whose estimated part has no joint estimate scores type
    accuracy 0; an estimate without a usable axis (zero length, e.g. "fixed") is left out of the axis
    means, which are therefore over ``n_axis_parts`` / ``n_revolute_parts`` parts.

    Args:
        result: the method's output (needs ``object_motion`` with ``joints``).
        sample: the sample with ground truth (joint types, axes, pivots, point labels).
        params: unused (no parameters).

    Returns:
        A record with ``values`` {axis_angle (rad), axis_distance (m), type_accuracy (ratio), n_parts,
        n_axis_parts, n_revolute_parts, match_iou}; a value is None when no part defines it.
    """
    name, version = AXIS_ERROR.name, AXIS_ERROR.version
    gt = sample.ground_truth
    if gt is None or gt.joint_types is None or gt.joint_axes is None or gt.joint_pivots is None:
        return _not_applicable(name, version, sample, params, "sample has no joint axes")
    prepared = _prepare(name, version, result, sample, params)
    if isinstance(prepared, MetricRecord):
        return prepared
    assert result.object_motion is not None
    joints = result.object_motion.joints
    estimates: list[JointEstimate | None] = [joints[m.est_part] if joints else None for m in prepared]
    if all(e is None for e in estimates):
        return _not_applicable(name, version, sample, params, "method gives no joint estimate")
    angles, distances, correct = [], [], []
    for match, estimate in zip(prepared, estimates, strict=True):
        gt_type = gt.joint_types[match.gt_part]
        correct.append(estimate is not None and estimate.joint_type == gt_type)
        if estimate is None or np.linalg.norm(estimate.axis) < _MIN_AXIS_NORM:
            continue
        angles.append(axis_direction_angle(estimate.axis, gt.joint_axes[match.gt_part]))
        if gt_type == "revolute":
            gt_pivot, gt_axis = gt.joint_pivots[match.gt_part], gt.joint_axes[match.gt_part]
            distances.append(line_distance(estimate.pivot, estimate.axis, gt_pivot, gt_axis))
    values: dict[str, float | None] = {
        "axis_angle": float(np.mean(angles)) if angles else None,
        "axis_distance": float(np.mean(distances)) if distances else None,
        "type_accuracy": float(np.mean(correct)),
        "n_parts": float(len(prepared)),
        "n_axis_parts": float(len(angles)),
        "n_revolute_parts": float(len(distances)),
        "match_iou": float(np.mean([m.iou for m in prepared])),
    }
    return MetricRecord(name, version, sample.id, dict(params), values)


def aggregate_axis_error(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Means over all evaluated parts of all ``"ok"`` samples (per-sample means weighted by part counts).

    Args:
        records: the run's records (any status).

    Returns:
        {axis_angle (rad), axis_distance (m), type_accuracy (ratio)}, None where no part defines them.
    """
    ok = [r for r in records if r.status == "ok"]

    def weighted(key: str, count: str) -> float | None:
        pairs = [(r.values[key], r.values[count]) for r in ok if r.values.get(key) is not None]
        total = sum(n for _, n in pairs)
        return float(sum(v * n for v, n in pairs) / total) if total else None

    return {
        "axis_angle": weighted("axis_angle", "n_axis_parts"),
        "axis_distance": weighted("axis_distance", "n_revolute_parts"),
        "type_accuracy": weighted("type_accuracy", "n_parts"),
    }


# ---------------------------------------------------------------------------------------- metric specs
ROTATION_ERROR = MetricSpec(
    name="rotation_error",
    version=1,
    description=(
        "Geodesic angle between estimated and GT rotation of each GT moving part (matched to the estimated "
        "part of largest point IoU) at frames 1..T-1; mean/std/max/min/median pooled over parts, frames and "
        "samples."
    ),
    unit="rad",
    higher_is_better=False,
    requires=("result.object_motion", "gt.part_transforms", "gt.part_labels"),
    params={},
    evaluate=evaluate_rotation_error,
    aggregate=aggregate_rotation_error,
    headline=("mean", "max", "min"),
)

TRANSLATION_ERROR = MetricSpec(
    name="translation_error",
    version=1,
    description=(
        "Distance between where the estimated and GT motion take the canonical centroid of each prismatic "
        "GT part at frames 1..T-1; pooled like rotation_error."
    ),
    unit="m",
    higher_is_better=False,
    requires=("result.object_motion", "gt.part_transforms", "gt.part_labels", "gt.joints"),
    params={},
    evaluate=evaluate_translation_error,
    aggregate=aggregate_translation_error,
    headline=("mean", "max", "min"),
)

AXIS_ERROR = MetricSpec(
    name="axis_error",
    version=1,
    description=(
        "ArtGS-style joint errors of each matched GT moving part: axis-direction angle min(θ, π−θ) in rad, "
        "axis-line distance (revolute) in m, joint-type accuracy as a ratio; means over parts and samples."
    ),
    unit="rad",
    higher_is_better=False,
    requires=("result.object_motion", "gt.part_transforms", "gt.part_labels", "gt.joints"),
    params={},
    evaluate=evaluate_axis_error,
    aggregate=aggregate_axis_error,
    headline=("axis_angle", "axis_distance", "type_accuracy"),
    # type_accuracy is a ratio where higher is better; the angle and distance are errors.
    value_units={"axis_distance": "m", "type_accuracy": "ratio", "match_iou": "ratio"},
)
