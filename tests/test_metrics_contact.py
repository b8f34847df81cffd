"""Tests of metrics/contact.py: exact point–surface distance, contact share, precision/recall, specs.

Analytic cases (a point over the middle of a big face, the threshold flip, a known contact pattern),
the vectorised distance against a plain per-frame loop over triangles (Ericson's closest-point regions,
written here) and against trimesh, and the specs end to end through ``build_sequence``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh

from arthoi_bench.api import HOIResult, HumanMotion, MetricRecord, ValidationError
from arthoi_bench.body import CANONICAL_JOINTS
from arthoi_bench.metrics.contact import (
    CONTACT,
    CONTACT_FINGERS,
    contact_scores,
    point_mesh_distances,
    point_triangle_distance_sq,
    sequence_contact,
)
from arthoi_bench.metrics.sequence import Y_UP_TO_Z_UP, y_up_to_z_up
from arthoi_bench.testing import STANDING_JOINTS, make_toy_sample, toy_sequence

STANDING = np.array([STANDING_JOINTS[name] for name in CANONICAL_JOINTS])
# A 4 m × 4 m square at z = 0 made of two triangles: its vertices are ≥ 2√2 m from its centre.
BIG_SQUARE = (
    np.array([[-2.0, -2.0, 0.0], [2.0, -2.0, 0.0], [2.0, 2.0, 0.0], [-2.0, 2.0, 0.0]]),
    np.array([[0, 1, 2], [0, 2, 3]]),
)


def _frames(array: np.ndarray, n_frames: int) -> np.ndarray:
    return np.broadcast_to(array, (n_frames, *array.shape)).copy()


# ------------------------------------------------------------------------- reference (plain loops)
def _closest_point_on_triangle(p, a, b, c):
    """Ericson, Real-Time Collision Detection §5.1.5: the Voronoi region of p, then its closest point."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0 and d2 <= 0:
        return a
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return a + d1 / (d1 - d3) * ab
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return a + d2 / (d2 - d6) * ac
    va = d3 * d6 - d5 * d4
    if va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b)
    denom = va + vb + vc
    return a + ab * (vb / denom) + ac * (vc / denom)


def _reference_distances(points, vertices, faces):
    out = np.zeros(points.shape[:2])
    for t in range(points.shape[0]):
        for k in range(points.shape[1]):
            best = math.inf
            for face in faces:
                a, b, c = vertices[t, face]
                best = min(
                    best,
                    float(np.linalg.norm(points[t, k] - _closest_point_on_triangle(points[t, k], a, b, c))),
                )
            out[t, k] = best
    return out


def _reference_contact(distances, threshold, gt):
    predicted = [any(d < threshold for d in frame) for frame in distances]
    tp = sum(p and g for p, g in zip(predicted, gt, strict=True))
    fp = sum(p and not g for p, g in zip(predicted, gt, strict=True))
    fn = sum(g and not p for p, g in zip(predicted, gt, strict=True))
    return sum(predicted) / len(predicted), tp / (tp + fp), tp / (tp + fn)


# --------------------------------------------------------------------------------------- distances
def test_point_over_the_middle_of_a_big_face_is_measured_to_the_face():
    vertices, faces = BIG_SQUARE
    points = np.array([[[0.3, -0.2, 0.05], [0.0, 0.0, -0.07]]])
    distances = point_mesh_distances(points, vertices[None], faces)
    np.testing.assert_allclose(distances, [[0.05, 0.07]], atol=1e-12)
    nearest_vertex = np.linalg.norm(vertices[None] - points[0, :, None], axis=-1).min(axis=-1)
    assert nearest_vertex.min() > 2.0  # a vertex-only distance would miss this contact by far
    assert contact_scores(distances, 0.10)["contact_ratio"] == 1.0


def test_point_beyond_an_edge_and_a_corner():
    vertices, faces = BIG_SQUARE
    points = np.array([[[3.0, 0.0, 0.4], [3.0, 3.0, 0.0]]])  # past the x = 2 edge; past the corner
    np.testing.assert_allclose(
        point_mesh_distances(points, vertices[None], faces), [[math.hypot(1.0, 0.4), math.sqrt(2.0)]]
    )


def test_degenerate_triangle_is_a_segment():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([2.0, 0, 0])  # collinear
    p = np.array([0.5, 0.3, 0.4])
    assert point_triangle_distance_sq(p, a, b, c) == pytest.approx(0.25)


def test_distances_match_a_per_frame_loop_on_random_triangles():
    rng = np.random.default_rng(3)
    n_frames, n_faces = 5, 30
    vertices = rng.uniform(-1, 1, size=(n_frames, 3 * n_faces, 3)) * rng.uniform(
        0.05, 1.0, size=(1, 3 * n_faces, 1)
    )
    faces = np.arange(3 * n_faces).reshape(n_faces, 3)
    points = rng.uniform(-1.2, 1.2, size=(n_frames, 2, 3))
    fast = point_mesh_distances(points, vertices, faces)
    np.testing.assert_allclose(fast, _reference_distances(points, vertices, faces), atol=1e-9)


def test_distances_match_trimesh_on_a_posed_sphere():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.4)
    rng = np.random.default_rng(4)
    offsets = rng.normal(scale=0.3, size=(6, 1, 3))
    vertices = np.asarray(sphere.vertices)[None] + offsets
    directions = rng.normal(size=(6, 3, 3))
    points = offsets + 0.4 * directions / np.linalg.norm(directions, axis=-1, keepdims=True) * rng.uniform(
        0.5, 1.5, (6, 3, 1)
    )
    fast = point_mesh_distances(points, vertices, np.asarray(sphere.faces))
    for t in range(6):
        mesh = trimesh.Trimesh(vertices[t], sphere.faces, process=False)
        _, expected, _ = trimesh.proximity.closest_point(mesh, points[t])
        np.testing.assert_allclose(fast[t], expected, atol=1e-9)


def test_far_from_the_origin_the_distance_stays_exact():
    vertices, faces = BIG_SQUARE
    shift = np.array([1000.0, -2000.0, 50.0])
    points = np.array([[[0.1, 0.1, 1e-4]]]) + shift
    assert point_mesh_distances(points, (vertices + shift)[None], faces)[0, 0] == pytest.approx(
        1e-4, abs=1e-9
    )


def test_mesh_without_faces_is_refused():
    with pytest.raises(ValidationError, match="no faces"):
        point_mesh_distances(np.zeros((1, 1, 3)), np.zeros((1, 3, 3)), np.zeros((0, 3), np.int64))


# ----------------------------------------------------------------------------------------- contact
def test_contact_flips_exactly_at_the_threshold():
    vertices, faces = BIG_SQUARE
    heights = np.array([0.1 - 1e-7, 0.1 + 1e-7])
    points = np.column_stack([np.zeros((2, 2)), heights])[:, None]  # two frames, one joint
    scores = contact_scores(point_mesh_distances(points, _frames(vertices, 2), faces), 0.10)
    assert scores["contact_ratio"] == 0.5 and scores["n_contact_frames"] == 1


def test_precision_and_recall_on_a_known_pattern():
    # The second joint is far away: contact comes from the first alone. Predicted 1 1 0 0 1 0.
    distances = np.array([[0.05, 1.0], [0.02, 1.0], [0.3, 1.0], [0.2, 1.0], [0.0, 1.0], [0.5, 1.0]])
    gt = np.array([True, False, True, False, True, False])
    scores = contact_scores(distances, 0.10, gt)
    assert scores["contact_ratio"] == pytest.approx(0.5)
    assert (scores["tp"], scores["fp"], scores["fn"]) == (2.0, 1.0, 1.0)
    assert scores["precision"] == pytest.approx(2 / 3) and scores["recall"] == pytest.approx(2 / 3)
    assert scores["f1"] == pytest.approx(2 / 3)
    assert scores["mean_distance"] == pytest.approx(np.mean([0.05, 0.02, 0.3, 0.2, 0.0, 0.5]))


def test_precision_is_none_without_predicted_contact_and_all_none_without_gt():
    distances = np.full((4, 2), 1.0)
    scores = contact_scores(distances, 0.10, np.array([True, False, False, False]))
    assert scores["precision"] is None and scores["recall"] == 0.0 and scores["f1"] is None
    assert all(contact_scores(distances, 0.10)[k] is None for k in ("precision", "recall", "f1", "tp"))


def test_contact_matches_a_per_frame_loop_on_random_data():
    rng = np.random.default_rng(5)
    distances = rng.uniform(0.0, 0.3, size=(50, 2))
    gt = rng.uniform(size=50) < 0.5
    fast = contact_scores(distances, 0.10, gt)
    ratio, precision, recall = _reference_contact(distances.tolist(), 0.10, gt.tolist())
    assert fast["contact_ratio"] == pytest.approx(ratio, abs=1e-6)
    assert fast["precision"] == pytest.approx(precision, abs=1e-6)
    assert fast["recall"] == pytest.approx(recall, abs=1e-6)


def test_sequence_contact_per_joint_shares():
    n_frames = 4
    joints = _frames(STANDING, n_frames)
    # The default toy object is a 0.5 m cube centred 1 m in front (−y): near face at y = −0.75.
    joints[:, CANONICAL_JOINTS.index("right_wrist")] = [0.0, -0.75 + 0.05, 0.3]
    joints[:2, CANONICAL_JOINTS.index("left_wrist")] = [0.0, -0.75 + 0.08, 0.25]
    scores, distances = sequence_contact(toy_sequence(joints=joints), ("left_wrist", "right_wrist"), 0.10)
    assert scores["right_wrist_ratio"] == 1.0 and scores["left_wrist_ratio"] == 0.5
    np.testing.assert_allclose(distances[:, 1], 0.05, atol=1e-12)


# ----------------------------------------------------------------------------------- specs end to end
WRIST_GAPS = np.array([0.06, 0.08, 0.15, 0.3, 0.02, 0.5])  # right wrist to the box's near face, per frame
GT_CONTACT = np.array([True, False, True, False, True, False])


def _box_sample(n_frames: int, gt_contact: np.ndarray | None = None):
    """The toy sample with a 0.5 m box (faces) centred at (−0.25, −0.5, 0.9): its +y face is at y = −0.25."""
    sample = make_toy_sample(n_frames=n_frames)
    box = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    vertices = (np.asarray(box.vertices) + np.array([-0.25, -0.5, 0.9])).astype(np.float32)
    canonical = dataclasses.replace(
        sample.canonical_object, vertices=vertices, faces=np.asarray(box.faces, np.int32),
        vertex_colors=np.full((len(vertices), 3), 128, np.uint8),
    )  # fmt: skip
    gt = dataclasses.replace(sample.ground_truth, contact_frames=gt_contact)
    return dataclasses.replace(sample, canonical_object=canonical, ground_truth=gt)


def _result(sample, joints: np.ndarray) -> HOIResult:
    box = trimesh.creation.box(extents=(0.4, 0.3, 1.7))
    vertices = np.asarray(box.vertices)[None] + joints[:, :1]
    motion = HumanMotion("mesh", {"vertices": vertices, "joints": joints}, {"faces": np.asarray(box.faces)})
    return HOIResult(sample.id, "test", "default", len(joints), 30.0, human_motion=motion)


def _approaching_joints() -> np.ndarray:
    """The standing skeleton moved along y so the right wrist is WRIST_GAPS in front of the box face."""
    joints = _frames(STANDING, len(WRIST_GAPS))
    # The right wrist (−0.25, 0, 0.9) and middle-finger base (−0.26, 0, 0.82) lie over the +y face;
    # the left hand is ≥ 0.25 m to the side of the box.
    joints[..., 1] += (WRIST_GAPS - 0.25)[:, None]
    return joints


def test_contact_end_to_end_with_gt_frames():
    sample = _box_sample(len(WRIST_GAPS), GT_CONTACT)
    record = CONTACT.evaluate(_result(sample, _approaching_joints()), sample, dict(CONTACT.params))
    assert record.status == "ok" and record.params == {"threshold_m": 0.10}
    assert record.values["contact_ratio"] == pytest.approx(3 / 6)
    assert record.values["precision"] == pytest.approx(2 / 3) and record.values["recall"] == pytest.approx(
        2 / 3
    )
    np.testing.assert_allclose(record.per_frame["distance"], WRIST_GAPS, atol=1e-6)
    assert record.per_frame["contact"] == [1.0, 1.0, 0.0, 0.0, 1.0, 0.0]


def test_contact_fingers_end_to_end():
    sample = _box_sample(len(WRIST_GAPS))
    record = CONTACT_FINGERS.evaluate(_result(sample, _approaching_joints()), sample, {})
    # The middle-finger base's gaps equal the wrist's: only frame 4 (0.02 m) is under 0.05 m.
    assert record.params == {"threshold_m": 0.05}
    assert record.values["contact_ratio"] == pytest.approx(1 / 6)
    assert record.values["precision"] is None  # the sample has no GT contact frames
    wider = CONTACT_FINGERS.evaluate(_result(sample, _approaching_joints()), sample, {"threshold_m": 0.061})
    assert wider.values["contact_ratio"] == pytest.approx(2 / 6)


def test_contact_not_applicable_cases():
    sample = _box_sample(6)
    no_human = CONTACT.evaluate(HOIResult(sample.id, "test", "default", 6, 30.0), sample, {})
    assert no_human.status == "not_applicable" and no_human.reason == "result has no human motion"
    faceless_object = dataclasses.replace(sample.canonical_object, faces=np.zeros((0, 3), np.int32))
    faceless = dataclasses.replace(sample, canonical_object=faceless_object)  # surface points only
    record = CONTACT.evaluate(_result(faceless, _approaching_joints()), faceless, {})
    assert record.status == "not_applicable" and "no faces" in record.reason


def test_y_up_skeleton_is_refused_and_its_conversion_scores_the_same():
    sample = _box_sample(len(WRIST_GAPS), GT_CONTACT)
    joints = _approaching_joints()
    joints_y_up = joints @ Y_UP_TO_Z_UP  # the inverse of y_up_to_z_up (an orthogonal matrix)
    with pytest.raises(ValidationError, match="y_up_to_z_up"):
        CONTACT.evaluate(_result(sample, joints_y_up), sample, {})
    expected = CONTACT.evaluate(_result(sample, joints), sample, {})
    converted = CONTACT.evaluate(_result(sample, y_up_to_z_up(joints_y_up)), sample, {})
    assert converted.values == pytest.approx(expected.values)


def test_aggregation_means_the_share_and_pools_precision():
    def record(ratio, tp=None, fp=None, fn=None, status="ok"):
        values = {"contact_ratio": ratio, "mean_distance": 0.1, "tp": tp, "fp": fp, "fn": fn}
        return MetricRecord("contact", 1, "s", {}, values, status=status)

    records = [
        record(0.2, 1.0, 0.0, 3.0),
        record(0.6, 3.0, 2.0, 1.0),
        record(0.9),
        record(None, status="not_applicable"),
    ]
    scores = CONTACT.aggregate(records)
    assert scores["contact_ratio"] == pytest.approx((0.2 + 0.6 + 0.9) / 3)
    assert scores["precision"] == pytest.approx(4 / 6) and scores["recall"] == pytest.approx(4 / 8)
    assert scores["f1"] == pytest.approx(2 * (4 / 6) * 0.5 / (4 / 6 + 0.5))
    assert CONTACT.aggregate([record(0.5)])["precision"] is None


def test_spec_metadata():
    assert CONTACT.higher_is_better and CONTACT.unit == "ratio" and CONTACT.unit_of("mean_distance") == "m"
    assert CONTACT.requires == ("result.human_motion",) and "gt.contact_frames" in CONTACT.description
    assert CONTACT_FINGERS.params["threshold_m"] == 0.05 and CONTACT.params["threshold_m"] == 0.10
