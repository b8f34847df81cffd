"""fit_joint on analytic transforms: revolute, noisy revolute, prismatic, fixed."""

from __future__ import annotations

import numpy as np
import pytest

from arthoi_bench.geometry.rotations import (
    axis_angle_to_matrix,
    make_transform,
    prismatic_transform,
    revolute_transform,
)
from arthoi_bench.methods.common.joint_fit import fit_joint


def _line_distance(point: np.ndarray, line_point: np.ndarray, line_axis: np.ndarray) -> float:
    offset = point - line_point
    return float(np.linalg.norm(offset - line_axis * (offset @ line_axis)))


AXIS = np.array([0.2, -0.1, 1.0]) / np.linalg.norm([0.2, -0.1, 1.0])
PIVOT = np.array([0.4, -0.3, 0.2])


def _door(angles: np.ndarray) -> np.ndarray:
    return np.stack([revolute_transform(AXIS, PIVOT, a) for a in angles])


def test_revolute_exact():
    angles = np.deg2rad(np.linspace(0.0, 60.0, 25))
    reference = np.array([0.9, 0.1, 0.5])
    joint = fit_joint(_door(angles), reference_point=reference)
    assert joint.joint_type == "revolute"
    np.testing.assert_allclose(joint.axis, AXIS, atol=1e-6)
    assert _line_distance(joint.pivot, PIVOT, AXIS) < 1e-6
    # The pivot is the point of the axis line closest to the reference point.
    assert abs((joint.pivot - reference) @ AXIS) < 1e-9
    np.testing.assert_allclose(joint.states, angles, atol=1e-9)


def test_revolute_closing_door_gets_positive_largest_state():
    # Negative rotations about AXIS: the fit flips the axis so the largest opening is positive.
    angles = -np.deg2rad(np.concatenate([np.linspace(0, 50, 15), np.linspace(50, 30, 5)]))
    joint = fit_joint(_door(angles))
    np.testing.assert_allclose(joint.axis, -AXIS, atol=1e-6)
    np.testing.assert_allclose(joint.states, -angles, atol=1e-9)
    assert _line_distance(joint.pivot, PIVOT, AXIS) < 1e-6
    assert abs(joint.pivot @ AXIS) < 1e-9  # closest to the origin by default


def test_revolute_with_noise():
    rng = np.random.default_rng(3)
    angles = np.deg2rad(np.linspace(0.0, 40.0, 30))
    transforms = _door(angles)
    for t in range(1, len(transforms)):
        wobble = axis_angle_to_matrix(rng.standard_normal(3), np.deg2rad(0.5))
        transforms[t] = make_transform(wobble, rng.normal(0, 0.002, 3)) @ transforms[t]
    joint = fit_joint(transforms, reference_point=PIVOT + np.array([0.3, 0.0, 0.0]))
    assert joint.joint_type == "revolute"
    assert np.rad2deg(np.arccos(abs(joint.axis @ AXIS))) < 1.0
    assert _line_distance(joint.pivot, PIVOT, AXIS) < 0.01
    assert np.abs(joint.states - angles).max() < np.deg2rad(1.0)


def test_prismatic():
    direction = np.array([0.0, -1.0, 0.1]) / np.linalg.norm([0.0, -1.0, 0.1])
    openings = np.linspace(0.0, 0.25, 20)
    transforms = np.stack([prismatic_transform(direction, d) for d in openings])
    joint = fit_joint(transforms, reference_point=np.array([0.1, 0.2, 0.3]))
    assert joint.joint_type == "prismatic"
    np.testing.assert_allclose(joint.axis, direction, atol=1e-9)
    np.testing.assert_allclose(joint.states, openings, atol=1e-9)
    joint_neg = fit_joint(np.stack([prismatic_transform(direction, -d) for d in openings]))
    np.testing.assert_allclose(joint_neg.axis, -direction, atol=1e-9)
    assert joint_neg.states[-1] > 0


def test_prismatic_with_small_rotation_noise():
    rng = np.random.default_rng(0)
    direction = np.array([1.0, 0.0, 0.0])
    openings = np.linspace(0.0, 0.3, 20)
    transforms = np.stack([prismatic_transform(direction, d) for d in openings])
    for t in range(1, len(transforms)):
        transforms[t] = (
            make_transform(
                axis_angle_to_matrix(rng.standard_normal(3), np.deg2rad(0.3)), rng.normal(0, 0.001, 3)
            )
            @ transforms[t]
        )
    joint = fit_joint(transforms)
    assert joint.joint_type == "prismatic"
    assert np.rad2deg(np.arccos(abs(joint.axis @ direction))) < 1.0
    assert np.abs(joint.states - openings).max() < 0.005


@pytest.mark.parametrize("shift", [0.0, 0.0004])
def test_fixed(shift):
    transforms = np.stack([prismatic_transform([0, 0, 1], shift * (t % 2)) for t in range(10)])
    joint = fit_joint(transforms)
    assert joint.joint_type == "fixed"
    np.testing.assert_array_equal(joint.states, np.zeros(10))


def test_rejects_bad_shape():
    with pytest.raises(ValueError, match="T, 4, 4"):
        fit_joint(np.eye(4))
