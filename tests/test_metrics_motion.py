"""Tests of metrics/motion.py: smoothness, foot sliding (paper) and foot sliding (CHOIS).

Three kinds: analytic cases with known answers, the vectorised functions against plain per-frame loops
written here, and the specs end to end through ``build_sequence`` (including the up-axis boundary).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh

from arthoi_bench.api import HOIResult, HumanMotion, MetricRecord, Scene, ValidationError
from arthoi_bench.body import CANONICAL_JOINTS, FOOT_JOINTS
from arthoi_bench.metrics.motion import (
    FOOT_SLIDING,
    FOOT_SLIDING_CHOIS,
    SMOOTHNESS,
    chois_contact_weight,
    estimate_floor_height,
    foot_sliding,
    foot_sliding_chois,
    resample_to_fps,
    sequence_foot_sliding,
    sequence_smoothness,
    smoothness,
)
from arthoi_bench.metrics.sequence import Y_UP_TO_Z_UP, y_up_to_z_up
from arthoi_bench.testing import STANDING_JOINTS, make_toy_sample, toy_sequence

HEIGHTS = (0.08, 0.04, 0.08, 0.04)  # FOOT_JOINTS order: ankle, toe, ankle, toe
STANDING = np.array([STANDING_JOINTS[name] for name in CANONICAL_JOINTS])
FOOT_INDEX = [CANONICAL_JOINTS.index(n) for n in FOOT_JOINTS]


def _feet(n_frames: int, height: float = 0.0) -> np.ndarray:
    """(T, 4, 3) foot joints standing still at ``height`` above z = 0."""
    base = np.array([[0.1, 0.0, height], [0.1, -0.1, height], [-0.1, 0.0, height], [-0.1, -0.1, height]])
    return np.broadcast_to(base, (n_frames, 4, 3)).copy()


def _standing(n_frames: int) -> np.ndarray:
    return np.broadcast_to(STANDING, (n_frames, *STANDING.shape)).copy()


def _walk(n_frames: int, velocity=(0.3, 0.0, 0.0), fps: float = 30.0) -> np.ndarray:
    """(T, 28, 3) the standing skeleton translated at a constant velocity (m/s)."""
    times = np.arange(n_frames) / fps
    return _standing(n_frames) + times[:, None, None] * np.asarray(velocity)


def _result_and_sample(joints: np.ndarray, fps: float = 30.0, **sample_changes):
    """A toy sample and an HOIResult whose ``"mesh"`` body carries ``joints`` and a box that follows them."""
    n_frames = len(joints)
    sample = make_toy_sample(n_frames=n_frames)
    if sample_changes:
        sample = dataclasses.replace(sample, **sample_changes)
    box = trimesh.creation.box(extents=(0.4, 0.3, 1.7))
    vertices = np.asarray(box.vertices)[None] + joints[:, :1] - np.array([0.0, 0.0, 0.1])
    motion = HumanMotion("mesh", {"vertices": vertices, "joints": joints}, {"faces": np.asarray(box.faces)})
    result = HOIResult(sample.id, "test", "default", n_frames, fps, human_motion=motion)
    return result, sample


# ------------------------------------------------------------------------------------------ resampling
def test_resampling_keeps_30fps_and_halves_60fps():
    positions = np.random.default_rng(0).normal(size=(9, 2, 3))
    np.testing.assert_array_equal(resample_to_fps(positions, 30.0, 30.0), positions)
    np.testing.assert_allclose(resample_to_fps(positions, 60.0, 30.0), positions[::2])
    np.testing.assert_array_equal(resample_to_fps(positions, 24.0, None), positions)


def test_resampling_interpolates_linearly_in_time():
    positions = np.arange(6, dtype=float)[:, None] * np.array([1.0, 2.0, 0.0])  # x = t at 25 fps
    out = resample_to_fps(positions, 25.0, 30.0)
    # 5 / 25 s span → frames at k / 30 s for k = 0 … 6; source frame index = k · 25 / 30.
    np.testing.assert_allclose(out[:, 0], np.arange(7) * 25.0 / 30.0)
    np.testing.assert_allclose(out[:, 1], 2 * out[:, 0])


# ------------------------------------------------------------------------------------------ smoothness
@pytest.mark.parametrize("fps", [30.0, 60.0, 25.0])
def test_constant_velocity_joints_have_zero_speed_std(fps):
    values = smoothness(_walk(40, (0.3, -0.4, 0.0), fps), fps)
    assert values["speed_std"] == pytest.approx(0.0, abs=1e-9)
    assert values["mean_speed"] == pytest.approx(0.5)
    assert values["mean_acceleration"] == pytest.approx(0.0, abs=1e-9)


def test_half_the_joints_moving_gives_half_the_speed_as_std():
    joints = _standing(11)
    joints[:, :14] += (np.arange(11) / 30.0)[:, None, None] * np.array([0.8, 0.0, 0.0])
    values = smoothness(joints, 30.0)
    # Speeds are 0.8 m/s for half the (frame, joint) pairs and 0 for the rest: population std 0.4.
    assert values["speed_std"] == pytest.approx(0.4)
    assert values["mean_speed"] == pytest.approx(0.4)


def test_constant_acceleration_is_the_mean_acceleration():
    times = np.arange(20) / 30.0
    joints = _standing(20) + (0.5 * 2.0 * times**2)[:, None, None] * np.array([0.0, 1.0, 0.0])
    assert smoothness(joints, 30.0)["mean_acceleration"] == pytest.approx(2.0)


def test_smoothness_uses_all_canonical_joints_of_a_sequence():
    joints = _standing(10)
    joints[:, CANONICAL_JOINTS.index("right_big_toe")] += (np.arange(10) / 30.0)[:, None] * [0.56, 0, 0]
    values = sequence_smoothness(toy_sequence(joints=joints))
    speeds = np.zeros(28)
    speeds[-1] = 0.56
    assert values["speed_std"] == pytest.approx(speeds.std())


def _reference_smoothness(joints, fps, target_fps):
    n_frames, n_joints, _ = joints.shape
    n_out = int(math.floor((n_frames - 1) / fps * target_fps + 1e-9)) + 1
    source_times = np.arange(n_frames) / fps
    resampled = np.zeros((n_out, n_joints, 3))
    for k in range(n_out):
        for j in range(n_joints):
            for axis in range(3):
                resampled[k, j, axis] = np.interp(k / target_fps, source_times, joints[:, j, axis])
    speeds, accelerations = [], []
    for t in range(n_out - 1):
        for j in range(n_joints):
            speeds.append(math.dist(resampled[t + 1, j], resampled[t, j]) * target_fps)
            if t >= 1:
                second = resampled[t + 1, j] - 2 * resampled[t, j] + resampled[t - 1, j]
                accelerations.append(math.hypot(*second) * target_fps**2)
    mean = sum(speeds) / len(speeds)
    std = math.sqrt(sum((s - mean) ** 2 for s in speeds) / len(speeds))
    return {
        "speed_std": std,
        "mean_speed": mean,
        "mean_acceleration": sum(accelerations) / len(accelerations),
    }


@pytest.mark.parametrize("fps", [30.0, 24.0, 50.0])
def test_smoothness_matches_a_per_frame_loop(fps):
    joints = np.random.default_rng(1).normal(scale=0.2, size=(23, 28, 3))
    fast = smoothness(joints, fps)
    for key, value in _reference_smoothness(joints, fps, 30.0).items():
        assert fast[key] == pytest.approx(value, abs=1e-6)


# -------------------------------------------------------------------------------- foot sliding (paper)
def test_still_feet_do_not_slide():
    values = foot_sliding(_feet(12), 30.0, 0.0, HEIGHTS)
    assert values["foot_sliding"] == 0.0 and values["sliding_ratio"] == 0.0
    assert values["n_contact_pairs"] == 44 and values["mean_sliding_distance"] is None


def test_feet_dragged_on_the_floor_slide_their_displacement():
    speed = 0.15  # m/s along x: 5 mm per frame at 30 fps, above the 1 mm threshold
    feet = _feet(16) + (np.arange(16) / 30.0)[:, None, None] * np.array([speed, 0.0, 0.0])
    values = foot_sliding(feet, 30.0, 0.0, HEIGHTS)
    assert values["foot_sliding"] == pytest.approx(speed / 30.0)
    assert values["sliding_ratio"] == 1.0 and values["contact_ratio"] == 1.0
    assert values["n_pairs"] == values["n_sliding_pairs"] == 4 * 15


def test_feet_lifted_above_the_thresholds_do_not_slide():
    feet = _feet(16, height=0.2) + (np.arange(16) / 30.0)[:, None, None] * np.array([0.5, 0.5, 0.0])
    values = foot_sliding(feet, 30.0, 0.0, HEIGHTS)
    assert values["foot_sliding"] == 0.0 and values["n_contact_pairs"] == 0
    assert values["sliding_ratio"] is None


def test_one_lifted_moving_foot_beside_a_planted_one_slides_zero():
    feet = _feet(10)
    feet[:, 2:, 2] = 0.3  # the right ankle and toe swing through the air
    feet[:, 2:, 0] += np.arange(10)[:, None] * 0.02
    values = foot_sliding(feet, 30.0, 0.0, HEIGHTS)
    assert values["foot_sliding"] == 0.0 and values["n_contact_pairs"] == 2 * 9


def test_half_the_frames_dragged_slide_half_the_distance():
    step = 0.004  # m per frame
    offsets = np.concatenate([np.arange(11) * step, np.full(10, 10 * step)])  # 10 moving then 10 still
    feet = _feet(21) + offsets[:, None, None] * np.array([1.0, 0.0, 0.0])
    values = foot_sliding(feet, 30.0, 0.0, HEIGHTS)
    assert values["sliding_ratio"] == pytest.approx(0.5)
    assert values["mean_sliding_distance"] == pytest.approx(step)
    assert values["foot_sliding"] == pytest.approx(step / 2)


def test_displacement_below_the_sliding_threshold_is_not_sliding():
    feet = _feet(10) + (np.arange(10) * 0.0009)[:, None, None] * np.array([0.0, 1.0, 0.0])
    assert foot_sliding(feet, 30.0, 0.0, HEIGHTS)["foot_sliding"] == 0.0


def test_contact_is_decided_per_joint_by_its_own_height():
    feet = _feet(5, height=0.06)  # ankles in contact (< 0.08), toes not (≥ 0.04)
    feet += (np.arange(5) * 0.01)[:, None, None] * np.array([1.0, 0.0, 0.0])
    values = foot_sliding(feet, 30.0, 0.0, HEIGHTS)
    assert values["n_contact_pairs"] == 2 * 4 and values["foot_sliding"] == pytest.approx(0.01)


def test_the_floor_height_shifts_contact():
    feet = _feet(6, height=1.0) + (np.arange(6) * 0.01)[:, None, None] * np.array([1.0, 0.0, 0.0])
    assert foot_sliding(feet, 30.0, 0.0, HEIGHTS)["foot_sliding"] == 0.0
    assert foot_sliding(feet, 30.0, 1.0, HEIGHTS)["foot_sliding"] == pytest.approx(0.01)


def _reference_foot_sliding(feet, fps, floor, heights, threshold=0.001):
    feet = resample_to_fps(feet, fps, 30.0)
    contact, sliding = 0, []
    for t in range(len(feet) - 1):
        for j in range(4):
            if feet[t, j, 2] - floor < heights[j]:
                contact += 1
                step = math.hypot(*(feet[t + 1, j, :2] - feet[t, j, :2]))
                if step > threshold:
                    sliding.append(step)
    if not sliding:
        return 0.0
    return len(sliding) / contact * (sum(sliding) / len(sliding))


def _reference_chois(feet, fps, floor, heights):
    feet = resample_to_fps(feet, fps, 30.0)
    per_joint = []
    for j in range(4):
        total = 0.0
        for t in range(len(feet) - 1):
            h = feet[t, j, 2] - floor
            if h < heights[j]:
                total += math.hypot(*(feet[t + 1, j, :2] - feet[t, j, :2])) * (2 - 2 ** (h / heights[j]))
        per_joint.append(total / len(feet))
    return sum(per_joint) / 4, per_joint


def _random_feet(seed: int, n_frames: int = 40) -> np.ndarray:
    rng = np.random.default_rng(seed)
    feet = np.cumsum(rng.normal(scale=0.003, size=(n_frames, 4, 3)), axis=0)
    feet[..., 2] = rng.uniform(-0.02, 0.12, size=(n_frames, 4)) + 0.3  # around each threshold
    return feet


@pytest.mark.parametrize(("seed", "fps"), [(0, 30.0), (1, 30.0), (2, 50.0), (3, 24.0)])
def test_foot_sliding_matches_a_per_frame_loop(seed, fps):
    feet = _random_feet(seed)
    fast = foot_sliding(feet, fps, 0.3, HEIGHTS)
    assert fast["n_sliding_pairs"] > 0  # the data exercises both branches
    assert fast["foot_sliding"] == pytest.approx(_reference_foot_sliding(feet, fps, 0.3, HEIGHTS), abs=1e-6)
    chois = foot_sliding_chois(feet, fps, 0.3, HEIGHTS)
    expected, per_joint = _reference_chois(feet, fps, 0.3, HEIGHTS)
    assert chois["foot_sliding"] == pytest.approx(expected, abs=1e-6)
    for name, value in zip(FOOT_JOINTS, per_joint, strict=True):
        assert chois[name] == pytest.approx(value, abs=1e-6)


# -------------------------------------------------------------------------------- foot sliding (CHOIS)
def test_chois_weight_is_one_on_the_floor_and_zero_at_the_threshold():
    assert chois_contact_weight(0.0, 0.08) == pytest.approx(1.0)
    assert chois_contact_weight(0.08, 0.08) == pytest.approx(0.0)
    assert chois_contact_weight(0.02, 0.04) == pytest.approx(2 - math.sqrt(2))


def test_chois_feet_dragged_on_the_floor():
    step = 0.005
    feet = _feet(16) + (np.arange(16) * step)[:, None, None] * np.array([0.0, 1.0, 0.0])
    values = foot_sliding_chois(feet, 30.0, 0.0, HEIGHTS)
    # Weight 1 at h = 0; CHOIS divides the 15 displacements' sum by the 16 frames.
    assert values["foot_sliding"] == pytest.approx(step * 15 / 16)
    assert values["left_ankle"] == pytest.approx(step * 15 / 16)


def test_chois_half_height_weight_and_still_feet():
    feet = _feet(11, height=0.02) + (np.arange(11) * 0.01)[:, None, None] * np.array([1.0, 0.0, 0.0])
    values = foot_sliding_chois(feet, 30.0, 0.0, HEIGHTS)
    toe = 0.01 * 10 / 11 * (2 - 2 ** (0.02 / 0.04))
    ankle = 0.01 * 10 / 11 * (2 - 2 ** (0.02 / 0.08))
    assert values["left_foot"] == pytest.approx(toe) and values["right_ankle"] == pytest.approx(ankle)
    assert values["foot_sliding"] == pytest.approx((toe + ankle) / 2)
    assert foot_sliding_chois(_feet(11), 30.0, 0.0, HEIGHTS)["foot_sliding"] == 0.0


def test_floor_estimate_is_the_fifth_percentile_of_toe_heights():
    toes = np.zeros((100, 2, 3))
    toes[..., 2] = np.linspace(0.0, 0.99, 100)[:, None]
    assert estimate_floor_height(toes) == pytest.approx(np.percentile(np.linspace(0.0, 0.99, 100), 5))


def test_estimated_floor_finds_feet_standing_on_a_raised_floor():
    joints = _standing(12) + np.array([0.0, 0.0, 0.5])  # the person stands on a 0.5 m platform
    joints[:, FOOT_INDEX] += (np.arange(12) * 0.01)[:, None, None] * np.array([1.0, 0.0, 0.0])
    sequence = toy_sequence(joints=joints)  # floor_height 0: the feet look lifted
    given = sequence_foot_sliding(sequence, FOOT_SLIDING.params)
    assert given["foot_sliding"] == 0.0 and given["floor_height"] == 0.0
    estimated = sequence_foot_sliding(sequence, {**FOOT_SLIDING.params, "floor": "estimate"})
    assert estimated["floor_height"] == pytest.approx(0.53)  # the toe bases' height
    assert estimated["foot_sliding"] == pytest.approx(0.01)  # all four joints now in contact


def test_unknown_floor_option_is_refused():
    with pytest.raises(ValidationError, match="given"):
        sequence_foot_sliding(toy_sequence(), {**FOOT_SLIDING.params, "floor": "lowest"})


# ----------------------------------------------------------------------------------- specs end to end
def test_specs_end_to_end_on_a_walking_result():
    joints = _walk(31, (0.3, 0.0, 0.0))
    joints[:, FOOT_INDEX, 2] = 0.01  # feet on the floor, dragged with the body: 1 cm per frame
    result, sample = _result_and_sample(joints)
    record = SMOOTHNESS.evaluate(result, sample, dict(SMOOTHNESS.params))
    assert record.status == "ok" and record.values["speed_std"] == pytest.approx(0.0, abs=1e-9)
    assert record.values["mean_speed"] == pytest.approx(0.3) and record.params["target_fps"] == 30.0
    sliding = FOOT_SLIDING.evaluate(result, sample, dict(FOOT_SLIDING.params))
    assert sliding.values["foot_sliding"] == pytest.approx(0.01)
    assert sliding.params["sliding_threshold_m"] == 0.001 and sliding.values["floor_height"] == 0.0
    chois = FOOT_SLIDING_CHOIS.evaluate(result, sample, {})  # defaults fill missing params
    weights = [chois_contact_weight(0.01, h) for h in HEIGHTS]
    assert chois.values["foot_sliding"] == pytest.approx(0.01 * 30 / 31 * np.mean(weights))
    assert chois.params == dict(FOOT_SLIDING_CHOIS.params)


def test_specs_use_the_sample_floor():
    joints = _walk(10, (0.3, 0.0, 0.0)) + np.array([0.0, 0.0, 1.0])
    joints[:, FOOT_INDEX, 2] = 1.0
    result, sample = _result_and_sample(joints, scene=Scene(floor_height=1.0))
    assert FOOT_SLIDING.evaluate(result, sample, {}).values["foot_sliding"] == pytest.approx(0.01)


def test_result_without_human_motion_is_not_applicable():
    sample = make_toy_sample(n_frames=6)
    result = HOIResult(sample.id, "test", "default", 6, 30.0)
    for spec in (SMOOTHNESS, FOOT_SLIDING, FOOT_SLIDING_CHOIS):
        record = spec.evaluate(result, sample, dict(spec.params))
        assert record.status == "not_applicable" and record.reason == "result has no human motion"


def test_too_short_for_smoothness_is_not_applicable():
    result, sample = _result_and_sample(_walk(2, fps=60.0), fps=60.0)  # 1/60 s: one frame at 30 fps
    record = SMOOTHNESS.evaluate(result, sample, {})
    assert record.status == "not_applicable" and "fewer than 2 frames" in record.reason


def test_y_up_skeleton_is_refused_and_its_conversion_scores_the_same():
    joints = _walk(20, (0.2, -0.1, 0.0))
    joints[:, FOOT_INDEX, 2] = 0.0
    joints_y_up = joints @ Y_UP_TO_Z_UP  # the inverse of y_up_to_z_up (an orthogonal matrix)
    result_y, sample = _result_and_sample(joints_y_up)
    for spec in (SMOOTHNESS, FOOT_SLIDING, FOOT_SLIDING_CHOIS):
        with pytest.raises(ValidationError, match="y_up_to_z_up"):
            spec.evaluate(result_y, sample, {})
    result_z, _ = _result_and_sample(joints)
    result_converted, _ = _result_and_sample(y_up_to_z_up(joints_y_up))
    for spec in (SMOOTHNESS, FOOT_SLIDING, FOOT_SLIDING_CHOIS):
        expected = spec.evaluate(result_z, sample, {}).values
        converted = spec.evaluate(result_converted, sample, {}).values
        assert converted.keys() == expected.keys()
        for key, value in expected.items():
            assert converted[key] == pytest.approx(value, abs=1e-12)


def test_aggregation_is_the_mean_over_ok_samples():
    def record(value, status="ok"):
        return MetricRecord(
            "foot_sliding", 1, "s", {}, {"foot_sliding": value, "sliding_ratio": None}, status=status
        )

    records = [record(0.01), record(0.03), record(None, "not_applicable")]
    scores = FOOT_SLIDING.aggregate(records)
    assert scores["foot_sliding"] == pytest.approx(0.02) and scores["sliding_ratio"] is None
    smooth = [
        MetricRecord("smoothness", 1, s, {}, {"speed_std": v, "mean_speed": 1.0, "mean_acceleration": 2 * v})
        for s, v in (("a", 1.0), ("b", 2.0))
    ]
    assert SMOOTHNESS.aggregate(smooth) == pytest.approx(
        {"speed_std": 1.5, "mean_speed": 1.0, "mean_acceleration": 3.0}
    )
    assert SMOOTHNESS.aggregate([])["speed_std"] is None


def test_spec_metadata():
    for spec in (SMOOTHNESS, FOOT_SLIDING, FOOT_SLIDING_CHOIS):
        assert spec.version == 1 and not spec.higher_is_better
        assert spec.requires == ("result.human_motion",)
    assert SMOOTHNESS.unit_of("speed_std") == "m/s" and SMOOTHNESS.unit_of("mean_acceleration") == "m/s^2"
    assert FOOT_SLIDING.unit_of("foot_sliding") == "m" and FOOT_SLIDING.unit_of("sliding_ratio") == "ratio"
    assert FOOT_SLIDING.params["ankle_height_m"] == 0.08 and FOOT_SLIDING.params["toe_height_m"] == 0.04
