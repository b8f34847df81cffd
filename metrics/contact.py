"""Hand–object contact: the share of frames where a hand joint is near the object surface (paper §4.1).

``contact`` uses the wrists at 0.10 m and ``contact_fingers`` the middle-finger bases at 0.05 m (CHOIS's
thresholds). Distances are exact point-to-triangle distances to the posed object mesh of each frame
(:func:`point_mesh_distances`), so a wrist above the middle of a large face is measured to the face, not
to its far vertices. With ground-truth contact frames the records also hold precision, recall and F1 of
the predicted contact frames. World z-up metres (docs/conventions.md); see
docs/metrics.md.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from arthoi_bench.api import HOIResult, MetricRecord, MetricSpec, Sample, ValidationError
from arthoi_bench.metrics.sequence import InteractionSequence, build_sequence

#: CHOIS's contact thresholds: wrists 0.10 m, middle-finger bases 0.05 m.
WRIST_THRESHOLD_M = 0.10
FINGER_THRESHOLD_M = 0.05
WRIST_JOINTS: tuple[str, ...] = ("left_wrist", "right_wrist")
FINGER_JOINTS: tuple[str, ...] = ("left_middle1", "right_middle1")
# Point–triangle pairs bounded per chunk: keeps the temporaries to a few tens of MB.
_PAIRS_PER_CHUNK = 1 << 20
# Below this squared norm (m², m⁴ for the face normal) an edge or face is degenerate.
_DEGENERATE = 1e-30
# Slack of the candidate-triangle bound, metres (covers rounding of the expanded squared distance).
_BOUND_SLACK_M = 1e-6


# ------------------------------------------------------------------------------ point–surface distance
def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", u, v)


def point_triangle_distance_sq(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Exact squared distance from points to triangles (broadcast over leading axes).

    The distance is the distance to the triangle's plane when the point projects inside it, else the
    distance to the nearest of its three edges (a degenerate triangle has only edges).

    Args:
        p: (..., 3) points, metres.
        a: (..., 3) first corners of the triangles, metres.
        b: (..., 3) second corners.
        c: (..., 3) third corners.

    Returns:
        (...) squared distances, m².
    """
    normal = np.cross(b - a, c - a)
    normal_sq = _dot(normal, normal)
    inside = normal_sq > _DEGENERATE
    best = np.full(np.broadcast_shapes(p.shape, a.shape)[:-1], np.inf)
    for start, stop in ((a, b), (b, c), (c, a)):
        edge, offset = stop - start, p - start
        # p projects inside iff it is on the inner side of every edge u→v: (p − u)·(n × (v − u)) ≥ 0
        # (the same for p and its projection, as n × (v − u) is orthogonal to n).
        inside = inside & (_dot(offset, np.cross(normal, edge)) >= 0.0)
        edge_sq = _dot(edge, edge)
        along = np.clip(_dot(offset, edge) / np.maximum(edge_sq, _DEGENERATE), 0.0, 1.0)
        rest = offset - along[..., None] * edge
        best = np.minimum(best, _dot(rest, rest))
    plane_sq = _dot(p - a, normal) ** 2 / np.maximum(normal_sq, _DEGENERATE)
    return np.where(inside, plane_sq, best)


def point_mesh_distances(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Exact distance of each point to a triangle mesh surface, frame by frame.

    Exact point–triangle distances are computed only for candidate triangles: a triangle inside the
    ball of radius r around its centroid c is at least ``‖p − c‖ − r`` from p, and the nearest centroid
    (a surface point) is at most ``min ‖p − c‖`` away, so triangles whose bound exceeds that cannot be
    the nearest. The result is the same as testing every triangle (unsigned; inside a closed mesh it is
    the depth).

    Args:
        points: (T, N, 3) float query points per frame, metres.
        vertices: (T, V, 3) float mesh vertices per frame, metres.
        faces: (F, 3) int triangles, F ≥ 1.

    Returns:
        (T, N) float64 distances, metres.
    """
    points = np.asarray(points, dtype=np.float64)
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        raise ValidationError("point-mesh distance: the mesh has no faces")
    n_frames, n_points = points.shape[:2]
    out = np.empty((n_frames, n_points))
    if out.size == 0:
        return out
    # Coordinate-major (3, T, V) layout: the per-face bounds below run on contiguous component arrays.
    coords = np.ascontiguousarray(np.moveaxis(vertices, -1, 0))
    frames_per_chunk = max(1, _PAIRS_PER_CHUNK // max(1, n_points * len(faces)))
    for first in range(0, n_frames, frames_per_chunk):
        last = min(n_frames, first + frames_per_chunk)
        a, b, c = (np.take(coords[:, first:last], faces[:, k], axis=2) for k in range(3))  # each (3, t, F)
        centroid = (a + b + c) / 3.0
        radius = np.sqrt(np.maximum.reduce([((q - centroid) ** 2).sum(axis=0) for q in (a, b, c)]))  # (t, F)
        p = points[first:last]
        # ‖p − c‖² expanded into a matrix product (the (t, N, F) bound is the costly part here), about the
        # points' mean so that the expansion's rounding does not grow with the distance to the origin.
        origin = p.mean(axis=1)  # (t, 3)
        p_local, centroid_local = p - origin[:, None], centroid - origin.T[:, :, None]
        cross_term = p_local @ centroid_local.transpose(1, 0, 2)
        to_centroid_sq = (
            _dot(p_local, p_local)[:, :, None] - 2.0 * cross_term + (centroid_local**2).sum(axis=0)[:, None]
        )
        to_centroid = np.sqrt(np.maximum(to_centroid_sq, 0.0))
        upper = to_centroid.min(axis=-1, keepdims=True)
        # The slack absorbs the expansion's rounding (its error in ‖p − c‖ stays far below a micrometre);
        # every (frame, point) keeps at least its nearest-centroid triangle.
        frame, point, face = np.nonzero(to_centroid - radius[:, None] <= upper + _BOUND_SLACK_M)
        dist_sq = point_triangle_distance_sq(
            p[frame, point], a[:, frame, face].T, b[:, frame, face].T, c[:, frame, face].T
        )
        # np.nonzero lists candidates grouped by (frame, point) in order: reduce each group to its min.
        key = frame * n_points + point
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        out[first:last] = np.sqrt(np.minimum.reduceat(dist_sq, starts)).reshape(last - first, n_points)
    return out


# -------------------------------------------------------------------------------------------- contact
def contact_frames(distances: np.ndarray, threshold: float) -> np.ndarray:
    """(T,) bool: frames where any of the joints is strictly closer than ``threshold`` to the surface.

    Args:
        distances: (T, N) joint–surface distances, metres.
        threshold: metres.
    """
    return (np.asarray(distances) < threshold).any(axis=1)


def contact_scores(
    distances: np.ndarray, threshold: float, gt_contact: np.ndarray | None = None
) -> dict[str, float | None]:
    """Contact share and, against ground-truth frames, precision, recall and F1.

    Args:
        distances: (T, N) joint–surface distances per frame, metres (N hand joints).
        threshold: contact distance, metres (strict: ``d < threshold``).
        gt_contact: optional (T,) bool ground-truth contact frames.

    Returns:
        ``contact_ratio`` (contact frames / T), ``mean_distance`` (m, mean over frames of the nearest
        joint's distance), ``n_frames``, ``n_contact_frames``; and ``precision`` (TP / predicted),
        ``recall`` (TP / GT), ``f1``, ``tp``, ``fp``, ``fn``: None without ``gt_contact``, and
        precision (recall) is None when no frame is predicted (GT) in contact.
    """
    distances = np.asarray(distances, dtype=np.float64)
    predicted = contact_frames(distances, threshold)
    n_frames = len(predicted)
    out: dict[str, float | None] = {
        "contact_ratio": float(predicted.mean()) if n_frames else None,
        "mean_distance": float(distances.min(axis=1).mean()) if n_frames else None,
        "n_frames": float(n_frames),
        "n_contact_frames": float(predicted.sum()),
    }
    out.update(dict.fromkeys(("precision", "recall", "f1", "tp", "fp", "fn")))
    if gt_contact is None:
        return out
    gt = np.asarray(gt_contact, dtype=bool)
    if gt.shape != predicted.shape:
        raise ValidationError(f"contact: {gt.shape} ground-truth contact frames for {n_frames} frames")
    tp, fp, fn = int((predicted & gt).sum()), int((predicted & ~gt).sum()), int((~predicted & gt).sum())
    out.update(tp=float(tp), fp=float(fp), fn=float(fn))
    out.update(_precision_recall_f1(tp, fp, fn))
    return out


def _precision_recall_f1(tp: float, fp: float, fn: float) -> dict[str, float | None]:
    precision = tp / (tp + fp) if tp + fp else None
    recall = tp / (tp + fn) if tp + fn else None
    f1 = None
    if precision is not None and recall is not None:
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"precision": precision, "recall": recall, "f1": f1}


def sequence_contact(
    sequence: InteractionSequence, joints: Sequence[str], threshold: float
) -> tuple[dict[str, float | None], np.ndarray]:
    """:func:`contact_scores` of named joints against the sequence's posed object surface.

    Args:
        sequence: the interaction sequence (needs object faces).
        joints: canonical names of the hand joints.
        threshold: contact distance, metres.

    Returns:
        The scores (plus ``<joint>_ratio``: the contact share of each joint alone) and the (T, N)
        joint–surface distances in metres.
    """
    missing = [n for n in joints if n not in sequence.joint_names]
    if missing:
        raise ValidationError(f"interaction sequence has no joints {missing}")
    points = sequence.joints[:, [sequence.joint_names.index(n) for n in joints]]
    distances = point_mesh_distances(points, sequence.object_vertices, sequence.object_faces)
    scores = contact_scores(distances, threshold, sequence.gt_contact)
    for k, name in enumerate(joints):
        scores[f"{name}_ratio"] = float((distances[:, k] < threshold).mean())
    return scores, distances


# ------------------------------------------------------------------------------------- metric specs
def _evaluate(
    spec: MetricSpec, joints: Sequence[str], result: HOIResult, sample: Sample, params: Mapping[str, Any]
) -> MetricRecord:
    params = {**spec.params, **params}

    def not_applicable(reason: str) -> MetricRecord:
        return MetricRecord(
            spec.name, spec.version, sample.id, params, status="not_applicable", reason=reason
        )

    if result.human_motion is None:
        return not_applicable("result has no human motion")
    sequence = build_sequence(result, sample)
    if len(sequence.object_faces) == 0:
        return not_applicable("object mesh has no faces (contact is measured to the surface)")
    values, distances = sequence_contact(sequence, joints, float(params["threshold_m"]))
    per_frame = {
        "distance": distances.min(axis=1).tolist(),
        "contact": contact_frames(distances, float(params["threshold_m"])).astype(float).tolist(),
    }
    return MetricRecord(spec.name, spec.version, sample.id, params, values, per_frame)


def evaluate_contact(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """Wrist contact share of the result (:func:`contact_scores` on ``left_wrist``/``right_wrist``).

    Args:
        result: the method's output (needs ``human_motion``).
        sample: the sample (canonical object mesh with faces; GT contact frames optional).
        params: ``threshold_m`` (default 0.10).

    Returns:
        A record with the values of :func:`contact_scores` and per-frame series ``distance`` (m, nearest
        wrist) and ``contact`` (0/1); not applicable without human motion or object faces.
    """
    return _evaluate(CONTACT, WRIST_JOINTS, result, sample, params)


def evaluate_contact_fingers(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """Middle-finger-base contact share of the result (as :func:`evaluate_contact`, default 0.05 m).

    Args:
        result: the method's output (needs ``human_motion``).
        sample: the sample.
        params: ``threshold_m`` (default 0.05).

    Returns:
        A record shaped like :func:`evaluate_contact`'s.
    """
    return _evaluate(CONTACT_FINGERS, FINGER_JOINTS, result, sample, params)


def aggregate_contact(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Contact share and distance as means over samples; precision/recall/F1 pooled over frames.

    The contact share is a per-sequence percentage averaged over sequences (each sequence counts once,
    as the paper's table does). Precision and recall pool TP/FP/FN over the samples that have GT
    contact frames (micro averages): per-sample precision is undefined or noisy on sequences with few
    predicted contact frames.

    Args:
        records: the run's records (only ``"ok"`` ones count).

    Returns:
        {contact_ratio (ratio), mean_distance (m), precision, recall, f1 (ratios)}; None where undefined.
    """
    ok = [r for r in records if r.status == "ok"]
    out: dict[str, float | None] = {}
    for key in ("contact_ratio", "mean_distance"):
        values = [r.values[key] for r in ok if r.values.get(key) is not None]
        out[key] = float(np.mean(values)) if values else None
    with_gt = [r for r in ok if r.values.get("tp") is not None]
    totals = [sum(float(r.values[k] or 0.0) for r in with_gt) for k in ("tp", "fp", "fn")]
    out.update(_precision_recall_f1(*totals) if with_gt else dict.fromkeys(("precision", "recall", "f1")))
    return out


_VALUE_UNITS = {
    "mean_distance": "m", "n_frames": "count", "n_contact_frames": "count", "tp": "count", "fp": "count",
    "fn": "count",
}  # fmt: skip

CONTACT = MetricSpec(
    name="contact",
    version=1,
    description=(
        "Share of frames where the left or right wrist is closer than threshold_m (0.10 m, CHOIS) to the "
        "posed object surface (exact point-to-triangle distance); mean over samples. With GT contact "
        "frames (gt.contact_frames, optional): precision, recall and F1 of the contact frames, pooled."
    ),
    unit="ratio",
    higher_is_better=True,
    requires=("result.human_motion",),
    params={"threshold_m": WRIST_THRESHOLD_M},
    evaluate=evaluate_contact,
    aggregate=aggregate_contact,
    headline=("contact_ratio",),
    value_units=_VALUE_UNITS,
)

CONTACT_FINGERS = MetricSpec(
    name="contact_fingers",
    version=1,
    description=(
        "As contact, on the middle-finger bases (left_middle1, right_middle1) at threshold_m = 0.05 m "
        "(CHOIS)."
    ),
    unit="ratio",
    higher_is_better=True,
    requires=("result.human_motion",),
    params={"threshold_m": FINGER_THRESHOLD_M},
    evaluate=evaluate_contact_fingers,
    aggregate=aggregate_contact,
    headline=("contact_ratio",),
    value_units=_VALUE_UNITS,
)

__all__ = [
    "CONTACT",
    "CONTACT_FINGERS",
    "contact_frames",
    "contact_scores",
    "point_mesh_distances",
    "sequence_contact",
]
