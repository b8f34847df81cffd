"""ArtHOI Stage II parts (methods/arthoi/stage2.py): contact frames, region, joints, lifting, losses."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from arthoi_bench.geometry.rotations import revolute_transform
from arthoi_bench.methods.arthoi.stage2 import (
    assign_contact_joints,
    collision_loss,
    contact_frames,
    contact_intervals,
    contact_region,
    foot_sliding_loss,
    kinematic_loss,
    lift_contacts,
    prior_loss,
    smoothness_loss,
)

K = np.array([[100.0, 0.0, 63.5], [0.0, 100.0, 47.5], [0.0, 0.0, 1.0]])


def test_contact_frames_follow_the_motion_and_are_pooled() -> None:
    # Closed for 10 frames, opening 1°/frame for 10, a 1-frame pause at 14, still for 10.
    angles = np.concatenate([np.zeros(10), np.arange(1, 5), [4.0], np.arange(5, 10), np.full(10, 9.0)])
    transforms = np.stack(
        [revolute_transform(np.array([0, 0, 1.0]), np.zeros(3), np.radians(a)) for a in angles]
    )
    raw = contact_frames(transforms, window=1)
    moving = np.abs(np.diff(angles, prepend=angles[0])) > 0
    np.testing.assert_array_equal(raw[1:], moving[1:])
    pooled = contact_frames(transforms[None], window=3)
    assert pooled[14] and not raw[14]  # the pause inside the push stays a contact frame
    assert pooled[9] and not pooled[7] and not pooled[-1]
    slide = np.tile(np.eye(4), (5, 1, 1))
    slide[:, 0, 3] = [0.0, 0.0, 0.001, 0.01, 0.01]  # 1 mm then 9 mm: only the second counts
    np.testing.assert_array_equal(contact_frames(slide, window=1), [False, False, False, True, False])


def test_contact_region_is_the_human_over_the_model_where_the_object_is_hidden() -> None:
    human = np.zeros((4, 6), bool)
    human[:, 3:] = True
    silhouette = np.zeros((4, 6), bool)
    silhouette[1:3, 1:5] = True
    seen = silhouette & ~human
    region = contact_region(human, silhouette, seen)
    expected = np.zeros((4, 6), bool)
    expected[1:3, 3:5] = True
    np.testing.assert_array_equal(region, expected)
    with pytest.raises(ValueError, match="differ in size"):
        contact_region(human, silhouette[:3], seen)


def test_assign_contact_joints_keeps_confident_candidates_in_the_region() -> None:
    region = np.zeros((20, 20), bool)
    region[5:10, 5:10] = True
    uv = np.array([[7.0, 7.0], [7.0, 7.0], [15.0, 15.0], [11.0, 7.0], [np.nan, 7.0], [7.2, 6.6]])
    confidence = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.2])
    kept = assign_contact_joints(uv, region, np.array([0, 2, 3, 4, 5]), confidence, dilate_px=0)
    np.testing.assert_array_equal(kept, [0])  # 1 is no candidate, 2 outside, 3 outside, 4 NaN, 5 unsure
    kept = assign_contact_joints(uv, region, np.array([0, 2, 3, 4, 5]), confidence, dilate_px=2)
    np.testing.assert_array_equal(kept, [0, 3])  # 3 is 2 px off the region's edge


def test_lift_contacts_picks_the_nearest_surface_and_steps_toward_the_camera() -> None:
    # Camera at the origin looking down +z; two parallel sheets of Gaussians at 1.0 m and 1.2 m.
    xs = np.linspace(-0.1, 0.1, 21)
    gx, gy = np.meshgrid(xs, xs)
    front = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 1.0)])
    back = front.copy()
    back[:, 2] = 1.2
    gaussians = np.concatenate([back, front])
    targets, found = lift_contacts(
        np.array([[63.5, 47.5], [500.0, 500.0]]), gaussians, K, np.eye(4), offset_m=0.01
    )
    assert found.tolist() == [True, False]
    np.testing.assert_allclose(targets[0], [0.0, 0.0, 0.99], atol=1e-9)  # the front sheet, 1 cm nearer
    assert np.isnan(targets[1]).all()


def test_contact_intervals() -> None:
    contacts = np.array([1, 1, 0, 1, 0, 0, 1, 1, 1], bool)
    assert contact_intervals(contacts) == [(0, 2), (6, 9)]
    assert contact_intervals(contacts, min_length=1) == [(0, 2), (3, 4), (6, 9)]
    assert contact_intervals(np.zeros(4, bool)) == []


def test_losses_have_known_values_and_gradients() -> None:
    joints = torch.zeros(3, 2, 3, dtype=torch.float64, requires_grad=True)
    targets = torch.tensor([[0.0, 0.0, 1.0], [0.0, 2.0, 0.0]], dtype=torch.float64)
    loss = kinematic_loss(joints, torch.tensor([0, 2]), torch.tensor([1, 0]), targets)
    assert loss.item() == pytest.approx(5.0)
    loss.backward()
    np.testing.assert_allclose(joints.grad[0, 1].numpy(), [0.0, 0.0, -2.0])
    assert kinematic_loss(joints, torch.zeros(0, dtype=torch.long), torch.zeros(0, dtype=torch.long),
                          torch.zeros(0, 3, dtype=torch.float64)).item() == 0.0  # fmt: skip

    params = {"pose": torch.ones(2, 3, dtype=torch.float64), "transl": torch.zeros(2, 3, dtype=torch.float64)}
    prior = {"pose": torch.zeros(2, 3, dtype=torch.float64), "transl": torch.ones(2, 3, dtype=torch.float64)}
    assert prior_loss(params, prior).item() == pytest.approx(12.0)
    assert prior_loss(params, prior, {"transl": 0.5}).item() == pytest.approx(9.0)

    feet = torch.zeros(4, 2, 3, dtype=torch.float64)
    feet[1, :, 0] = 0.2  # frame 1 slid 0.2 m in x
    # Interval [0, 3): mean x = 0.2/3 per vertex; squared deviations 2·(0.2/3)² + (0.4/3)², two vertices.
    expected = 2 * (2 * (0.2 / 3) ** 2 + (0.4 / 3) ** 2)
    assert foot_sliding_loss(feet, [(0, 3)]).item() == pytest.approx(expected)
    assert foot_sliding_loss(feet, [(2, 4)]).item() == 0.0

    line = torch.arange(5, dtype=torch.float64)[:, None, None].repeat(1, 1, 3)  # constant velocity
    assert smoothness_loss(line).item() == 0.0
    line[2] += 1.0
    assert smoothness_loss(line).item() == pytest.approx(3 * (1 + 4 + 1))

    hand = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]], dtype=torch.float64, requires_grad=True)
    cloud = torch.tensor([[0.004, 0.0, 0.0], [0.5, 0.0, 0.0]], dtype=torch.float64)
    loss = collision_loss(hand, cloud, delta_m=0.01)
    assert loss.item() == pytest.approx(0.006)
    loss.backward()
    np.testing.assert_allclose(hand.grad[0, 0].numpy(), [1.0, 0.0, 0.0])  # pushed away from the point
