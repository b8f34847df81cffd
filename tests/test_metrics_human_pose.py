"""Tests of metrics/human_pose.py: joint errors against the ground-truth human motion (analytic cases)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from arthoi_bench.api import HOIResult, HumanMotion, ValidationError
from arthoi_bench.body import JOINT_INDEX
from arthoi_bench.metrics.human_pose import HUMAN_JOINT_ERROR, joint_errors
from arthoi_bench.registry import get_metric
from arthoi_bench.testing import make_toy_hoi_sample


def _result(sample, joints: np.ndarray) -> HOIResult:
    truth = sample.ground_truth.human_motion
    motion = HumanMotion("mesh", {"vertices": truth["vertices"], "joints": joints}, dict(truth["constants"]))
    return HOIResult(sample.id, "test", "default", len(joints), 30.0, human_motion=motion)


def test_joint_errors_of_a_shifted_motion_are_the_shift() -> None:
    rng = np.random.default_rng(0)
    truth = rng.normal(size=(5, 28, 3))
    values, error = joint_errors(truth + [0.03, -0.04, 0.0], truth)
    for key in ("mpjpe", "hand_jpe", "root_error"):
        assert values[key] == pytest.approx(0.05)
    assert values["hand_jpe_contact"] is None and error.shape == (5, 28)


def test_hand_errors_count_the_wrists_and_the_contact_frames_only() -> None:
    truth = np.zeros((4, 28, 3))
    estimate = truth.copy()
    estimate[:, JOINT_INDEX["right_wrist"], 0] = [0.0, 0.0, 0.2, 0.4]  # the right wrist drifts away
    estimate[:, JOINT_INDEX["left_knee"], 2] = 0.28  # not a hand joint
    contact = np.array([False, False, True, True])
    values, _ = joint_errors(estimate, truth, contact)
    assert values["hand_jpe"] == pytest.approx((0.2 + 0.4) / 8)  # two wrists over four frames
    assert values["hand_jpe_contact"] == pytest.approx((0.2 + 0.4) / 4)
    assert values["mpjpe"] == pytest.approx((0.6 + 4 * 0.28) / (4 * 28))
    assert values["root_error"] == 0.0
    with pytest.raises(ValidationError, match="contact_frames"):
        joint_errors(estimate, truth, contact[:3])
    with pytest.raises(ValidationError, match="ground truth"):
        joint_errors(estimate[:3], truth)


def test_spec_end_to_end_on_the_toy_hoi_sample() -> None:
    sample = make_toy_hoi_sample(n_frames=8)
    truth = sample.ground_truth.human_motion["joints"]
    exact = HUMAN_JOINT_ERROR.evaluate(_result(sample, truth), sample, {})
    assert exact.status == "ok" and exact.values["mpjpe"] == 0.0
    late = truth.copy()
    late[4:] += [0.0, 0.1, 0.0]  # 10 cm off over the four GT contact frames (the second half)
    record = HUMAN_JOINT_ERROR.evaluate(_result(sample, late), sample, {})
    assert record.values["hand_jpe"] == pytest.approx(0.05)
    assert record.values["hand_jpe_contact"] == pytest.approx(0.1)
    np.testing.assert_allclose(record.per_frame["mpjpe"], [0.0] * 4 + [0.1] * 4)
    pooled = HUMAN_JOINT_ERROR.aggregate([exact, record])
    assert pooled["mpjpe"] == pytest.approx(0.025) and pooled["hand_jpe_contact"] == pytest.approx(0.05)
    assert get_metric("human_joint_error") is HUMAN_JOINT_ERROR


def test_spec_is_not_applicable_without_either_motion_and_rejects_a_frame_mismatch() -> None:
    sample = make_toy_hoi_sample(n_frames=8)
    truth = sample.ground_truth.human_motion["joints"]
    no_human = HOIResult(sample.id, "test", "default", 8, 30.0)
    assert HUMAN_JOINT_ERROR.evaluate(no_human, sample, {}).status == "not_applicable"
    no_truth = dataclasses.replace(
        sample, ground_truth=dataclasses.replace(sample.ground_truth, human_motion=None)
    )
    record = HUMAN_JOINT_ERROR.evaluate(_result(sample, truth), no_truth, {})
    assert record.status == "not_applicable" and "ground-truth human motion" in record.reason
    vertices = sample.ground_truth.human_motion["vertices"]
    constants = dict(sample.ground_truth.human_motion["constants"])
    motion = HumanMotion("mesh", {"vertices": vertices[:6], "joints": truth[:6]}, constants)
    short = HOIResult(sample.id, "test", "default", 6, 30.0, human_motion=motion)
    with pytest.raises(ValidationError, match="6 human frames"):
        HUMAN_JOINT_ERROR.evaluate(short, sample, {})
