"""Analytic tests of metrics/articulation.py (rotation, translation and joint-axis errors)."""

from __future__ import annotations

import numpy as np
import pytest

from arthoi_bench.api import HOIResult, JointEstimate, MetricRecord, ObjectMotion, ValidationError
from arthoi_bench.metrics.articulation import (
    AXIS_ERROR,
    ROTATION_ERROR,
    TRANSLATION_ERROR,
    aggregate_axis_error,
    aggregate_rotation_error,
    axis_direction_angle,
    line_distance,
    match_parts,
    part_iou_matrix,
    summarize_errors,
)

Z = (0.0, 0.0, 1.0)
DEG = np.pi / 180.0


@pytest.fixture
def door(toy_part, make_articulated_sample):
    """A base and one door opening linearly to 90° about +z through (1, 0, 0), 5 frames."""
    angles = np.linspace(0.0, 90.0, 5) * DEG
    parts = [toy_part(), toy_part("revolute", angles, Z, (1.0, 0.0, 0.0), center=(1.3, 0.0, 0.5))]
    return make_articulated_sample(parts, 5), angles


def _door_result(sample, make_articulated_result, make_joint_transforms, angles, joints=()):
    est = np.stack([make_joint_transforms("fixed", Z, (0, 0, 0), (), len(angles)),
                    make_joint_transforms("revolute", Z, (1.0, 0.0, 0.0), angles, len(angles))])
    return make_articulated_result(sample, est, sample.ground_truth.point_part_labels, joints)


def test_constant_rotation_offset_is_the_error(toy_part, make_articulated_sample, make_articulated_result,
                                               make_joint_transforms):
    gt_angles = np.array([0.0, 10.0, 10.0, 10.0]) * DEG
    sample = make_articulated_sample([toy_part(), toy_part("revolute", gt_angles, Z)], 4)
    est_angles = np.array([0.0, 13, 13, 13]) * DEG
    result = _door_result(sample, make_articulated_result, make_joint_transforms, est_angles)
    record = ROTATION_ERROR.evaluate(result, sample, {})
    assert record.status == "ok"
    np.testing.assert_allclose(record.per_frame["rot_err"], [3 * DEG] * 3)  # frame 0 excluded
    assert record.per_frame["frame"] == [1, 2, 3] and record.per_frame["part"] == [1, 1, 1]
    for key in ("mean", "max", "min", "median"):
        assert record.values[key] == pytest.approx(3 * DEG)
    assert record.values["std"] == pytest.approx(0.0, abs=1e-12)
    assert record.values["match_iou"] == 1.0


def test_summary_of_a_known_set():
    summary = summarize_errors(np.array([1.0, 2.0, 3.0, 4.0, 10.0]))
    expected = {"mean": 4.0, "std": np.sqrt(10.0), "max": 10.0, "min": 1.0, "median": 3.0}
    assert summary == pytest.approx(expected)
    assert summarize_errors(np.array([])) == dict.fromkeys(("mean", "std", "max", "min", "median"))


def test_static_result_against_an_opening_door_errs_by_the_gt_angles(door, make_articulated_result):
    sample, angles = door
    identity = np.broadcast_to(np.eye(4), (1, 5, 4, 4))  # K = 1: the whole object static
    result = make_articulated_result(sample, identity, np.zeros(len(sample.canonical_object.points)))
    record = ROTATION_ERROR.evaluate(result, sample, {})
    np.testing.assert_allclose(record.per_frame["rot_err"], angles[1:])
    assert record.values["mean"] == pytest.approx(angles[1:].mean())
    assert record.values["max"] == pytest.approx(np.pi / 2)
    # The single estimated part holds every point: IoU = door points / all points.
    assert record.values["match_iou"] == pytest.approx(8 / 16)


def test_matching_picks_the_right_part_with_swapped_labels(toy_part, make_articulated_sample,
                                                           make_articulated_result, make_joint_transforms):
    a_angles, b_angles = np.linspace(0, 30, 4) * DEG, np.linspace(0, 80, 4) * DEG
    parts = [toy_part(), toy_part("revolute", a_angles, Z, (1, 0, 0), (1.2, 0, 0.5)),
             toy_part("revolute", b_angles, Z, (-1, 0, 0), (-1.2, 0, 0.5))]
    sample = make_articulated_sample(parts, 4)
    gt_labels = sample.ground_truth.point_part_labels
    est_labels = np.choose(gt_labels, [0, 2, 1])  # the method calls door A "2" and door B "1"
    est_labels[np.flatnonzero(gt_labels == 1)[0]] = 0  # and gets one point of door A wrong
    est = np.stack([make_joint_transforms("fixed", Z, (0, 0, 0), (), 4),
                    make_joint_transforms("revolute", Z, (-1, 0, 0), b_angles, 4),
                    make_joint_transforms("revolute", Z, (1, 0, 0), a_angles, 4)])
    matches = match_parts(gt_labels, est_labels, [2, 1], 3, 3)
    assert [(m.gt_part, m.est_part) for m in matches] == [(1, 2), (2, 1)]
    assert matches[0].iou == pytest.approx(7 / 8) and matches[1].iou == 1.0
    record = ROTATION_ERROR.evaluate(make_articulated_result(sample, est, est_labels), sample, {})
    assert record.values["max"] == pytest.approx(0.0, abs=1e-7)
    assert record.per_frame["part"] == [1, 1, 1, 2, 2, 2]


def test_iou_matrix_handles_empty_parts():
    iou = part_iou_matrix(np.array([0, 0, 1]), np.array([0, 1, 1]), n_gt=3, n_est=2)
    np.testing.assert_allclose(iou, [[1 / 2, 1 / 3], [0.0, 0.5], [0.0, 0.0]])  # GT part 2 has no points


def test_not_applicable_without_motion_or_moving_part(door, toy_part, make_articulated_sample,
                                                      make_articulated_result):
    sample, _ = door
    no_motion = HOIResult(sample_id=sample.id, method="m", ablation="a", n_frames=5, fps=30.0)
    record = ROTATION_ERROR.evaluate(no_motion, sample, {})
    assert record.status == "not_applicable" and "no object motion" in record.reason
    static = make_articulated_sample([toy_part()], 3)
    result = make_articulated_result(static, np.broadcast_to(np.eye(4), (1, 3, 4, 4)), np.zeros(8))
    record = ROTATION_ERROR.evaluate(result, static, {})
    assert record.status == "not_applicable" and "no moving part" in record.reason


def test_frame_count_mismatch_is_refused(door, make_articulated_result):
    sample, _ = door
    motion = ObjectMotion(np.broadcast_to(np.eye(4), (1, 4, 4, 4)).copy(), np.zeros(16, np.int64))
    short = HOIResult(sample_id=sample.id, method="m", ablation="a", n_frames=4, fps=30.0,
                      object_motion=motion)
    with pytest.raises(ValidationError, match="4 frames of object motion"):
        ROTATION_ERROR.evaluate(short, sample, {})


def test_aggregation_pools_frames_and_reports_the_sample_mean():
    def rec(sample_id, errors):
        errors = np.asarray(errors)
        return MetricRecord("rotation_error", 1, sample_id, {}, {**summarize_errors(errors)},
                            {"rot_err": errors.tolist()})

    skipped = MetricRecord("rotation_error", 1, "c", {}, status="not_applicable", reason="x")
    agg = aggregate_rotation_error([rec("a", [1.0]), rec("b", [2.0, 3.0, 4.0]), skipped])
    assert agg == pytest.approx({"mean": 2.5, "std": np.sqrt(1.25), "max": 4.0, "min": 1.0, "median": 2.5,
                                 "sample_mean": 2.0})
    assert aggregate_rotation_error([skipped])["mean"] is None


def test_prismatic_drawer_translation_error(toy_part, make_articulated_sample, make_articulated_result,
                                            make_joint_transforms):
    x = (1.0, 0.0, 0.0)
    drawer = toy_part("prismatic", [0.0, 0.05, 0.1], x, center=(0.5, 0, 0.3))
    sample = make_articulated_sample([toy_part(), drawer], 3)
    est = np.stack([make_joint_transforms("fixed", x, (0, 0, 0), (), 3),
                    make_joint_transforms("prismatic", x, (0, 0, 0), [0.0, 0.06, 0.12], 3)])
    result = make_articulated_result(sample, est, sample.ground_truth.point_part_labels)
    record = TRANSLATION_ERROR.evaluate(result, sample, {})
    np.testing.assert_allclose(record.per_frame["trans_err"], [0.01, 0.02])
    assert record.values["max"] == pytest.approx(0.02)
    # A door-only sample has no prismatic part.
    door_sample = make_articulated_sample([toy_part(), toy_part("revolute", [0.0, 0.1, 0.2], Z)], 3)
    result = make_articulated_result(door_sample, est, np.zeros(16))
    record = TRANSLATION_ERROR.evaluate(result, door_sample, {})
    assert record.status == "not_applicable" and "prismatic" in record.reason


def test_translation_error_sees_rotation_about_a_wrong_pivot(toy_part, make_articulated_sample,
                                                             make_articulated_result, make_joint_transforms):
    x = (1.0, 0.0, 0.0)
    sample = make_articulated_sample([toy_part(), toy_part("prismatic", [0.0, 0.0], x, center=(0.0, 0.0, 0.0),
                                                           n_points=1)], 2)
    centroid = sample.canonical_object.points[8]
    est = np.stack([make_joint_transforms("fixed", x, (0, 0, 0), (), 2),
                    make_joint_transforms("revolute", Z, centroid + [0.1, 0.0, 0.0], [0.0, np.pi], 2)])
    result = make_articulated_result(sample, est, sample.ground_truth.point_part_labels)
    record = TRANSLATION_ERROR.evaluate(result, sample, {})
    assert record.values["mean"] == pytest.approx(0.2)  # half a turn about a pivot 0.1 m away


def test_axis_angle_ignores_the_sign_and_measures_tilt():
    assert axis_direction_angle(np.array([0.0, 0, -2]), np.array([0.0, 0, 1])) == pytest.approx(0.0)
    tilted = np.array([np.sin(20 * DEG), 0.0, np.cos(20 * DEG)])
    assert axis_direction_angle(-tilted, np.array([0.0, 0, 1])) == pytest.approx(20 * DEG)
    assert axis_direction_angle(np.array([1.0, 0, 0]), np.array([0.0, 1, 0])) == pytest.approx(np.pi / 2)


def test_line_distances():
    z = np.array([0.0, 0, 1])
    assert line_distance(np.zeros(3), z, np.array([0.3, 0, 5.0]), -z) == pytest.approx(0.3)  # parallel
    # Skew: the z axis and the line through (0, 0.5, 2) along x are 0.5 m apart.
    skew = line_distance(np.zeros(3), z, np.array([7.0, 0.5, 2.0]), np.array([2.0, 0, 0]))
    assert skew == pytest.approx(0.5)
    # Skew at 45°: z axis vs the line through (1, 0, 0) along (0, 1, 1): common normal is x, distance 1.
    assert line_distance(np.zeros(3), z, np.array([1.0, 0, 0]), np.array([0.0, 1, 1])) == pytest.approx(1.0)
    assert line_distance(np.zeros(3), z, np.array([0.0, 0, 3.0]), np.array([1.0, 1, 0])) == pytest.approx(0.0)


def test_axis_error_record_and_type_accuracy(door, make_articulated_result, make_joint_transforms):
    sample, angles = door
    states = np.asarray(angles)
    flipped = JointEstimate("revolute", np.array([0.0, 0, -1]), np.array([1.0, 0.3, 4.0]), states)
    result = _door_result(sample, make_articulated_result, make_joint_transforms, angles, (None, flipped))
    record = AXIS_ERROR.evaluate(result, sample, {})
    assert record.status == "ok"
    assert record.values["axis_angle"] == pytest.approx(0.0)
    assert record.values["axis_distance"] == pytest.approx(0.3)
    assert record.values["type_accuracy"] == 1.0
    wrong_type = JointEstimate("prismatic", np.array([0.0, 0, 1]), np.zeros(3), states)
    result = _door_result(sample, make_articulated_result, make_joint_transforms, angles, (None, wrong_type))
    assert AXIS_ERROR.evaluate(result, sample, {}).values["type_accuracy"] == 0.0
    no_joints = _door_result(sample, make_articulated_result, make_joint_transforms, angles)
    record = AXIS_ERROR.evaluate(no_joints, sample, {})
    assert record.status == "not_applicable" and record.reason == "method gives no joint estimate"


def test_axis_aggregation_weights_by_part_counts():
    def rec(angle, n_axis, acc, n_parts):
        values = {"axis_angle": angle, "axis_distance": None, "type_accuracy": acc, "n_parts": n_parts,
                  "n_axis_parts": n_axis, "n_revolute_parts": 0.0}
        return MetricRecord("axis_error", 1, "s", {}, values)

    agg = aggregate_axis_error([rec(0.1, 1.0, 1.0, 1.0), rec(0.4, 2.0, 0.5, 2.0)])
    assert agg == pytest.approx({"axis_angle": 0.3, "axis_distance": None, "type_accuracy": 2 / 3})


def test_specs_are_si_and_versioned():
    assert (ROTATION_ERROR.key, ROTATION_ERROR.unit) == ("rotation_error@v1", "rad")
    assert not ROTATION_ERROR.higher_is_better
    assert TRANSLATION_ERROR.key == "translation_error@v1" and TRANSLATION_ERROR.unit == "m"
    assert AXIS_ERROR.key == "axis_error@v1"
    assert ROTATION_ERROR.requires == ("result.object_motion", "gt.part_transforms", "gt.part_labels")
