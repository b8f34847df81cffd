"""ArtHOI Stage II parts (methods/arthoi/stage2.py): contact frames, region, joints, lifting, losses."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest
import torch

from arthoi_bench.geometry.rotations import revolute_transform
from arthoi_bench.methods.arthoi.stage2 import (
    assign_contact_joints,
    collision_loss,
    collision_loss_dense,
    contact_frames,
    contact_intervals,
    contact_region,
    foot_sliding_loss,
    frame_windows,
    kinematic_loss,
    kinematic_surface_loss,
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
    raw = contact_frames(transforms, window=1, half_span=0)
    moving = np.abs(np.diff(angles, prepend=angles[0])) > 0
    np.testing.assert_array_equal(raw[1:], moving[1:])
    pooled = contact_frames(transforms[None], window=3, half_span=0)
    assert pooled[14] and not raw[14]  # the pause inside the push stays a contact frame
    assert pooled[9] and not pooled[7] and not pooled[-1]
    slide = np.tile(np.eye(4), (5, 1, 1))
    slide[:, 0, 3] = [0.0, 0.0, 0.001, 0.01, 0.01]  # 1 mm then 9 mm: only the second counts
    np.testing.assert_array_equal(
        contact_frames(slide, window=1, half_span=0), [False, False, False, True, False]
    )


def test_contact_frames_ignore_jitter_at_rest_but_not_slow_motion() -> None:
    """±0.3° of jitter per frame at rest is not motion; a steady 0.5° per frame is (centred difference)."""
    jitter = 0.15 * (-1.0) ** np.arange(20)  # the estimate alternates around the rest pose: 0.3° steps
    opening = np.arange(1, 21) * 0.5
    angles = np.concatenate([jitter, opening, 10.0 + jitter])
    transforms = np.stack(
        [revolute_transform(np.array([0, 0, 1.0]), np.zeros(3), np.radians(a)) for a in angles]
    )
    frame_to_frame = contact_frames(transforms, window=1, half_span=0)
    centred = contact_frames(transforms, window=1)  # half_span = 2
    assert frame_to_frame[1:20].all() and frame_to_frame[41:].all()  # every jitter step counted
    assert not centred[:17].any() and not centred[44:].any()
    assert centred[22:39].all()  # the opening (frames 20–39), away from its ends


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


def test_frame_windows_random_draws_a_uniform_start_per_iteration() -> None:
    windows = list(frame_windows(80, 16, 500, np.random.default_rng(3), "random"))
    reference = np.random.default_rng(3)
    starts = [int(reference.integers(0, 80 - 16 + 1)) for _ in range(500)]
    assert [int(w[0]) for w in windows] == starts
    assert all(np.array_equal(w, np.arange(w[0], w[0] + 16)) for w in windows)
    coverage = np.bincount(np.concatenate(windows), minlength=80)
    assert coverage[0] < coverage[40] / 5  # the ends of the video are in few windows


def test_frame_windows_sweep_puts_every_frame_in_one_window_per_pass() -> None:
    n_frames, window = 37, 8
    windows = list(frame_windows(n_frames, window, 400, np.random.default_rng(0), "sweep"))
    assert len(windows) == 400
    assert all(1 <= len(w) <= window and np.array_equal(w, np.arange(w[0], w[-1] + 1)) for w in windows)
    # Cut into passes: a pass ends when every frame has been covered once.
    seen, passes = np.zeros(n_frames, dtype=int), 0
    for frames in windows:
        assert (seen[frames] == 0).all()  # no frame twice within a pass
        seen[frames] += 1
        if seen.all():
            seen[:], passes = 0, passes + 1
    assert passes >= 400 // (n_frames // window + 2)
    phases = {int(w[0]) % window for w in windows if w[0] > 0}
    assert len(phases) > 1  # the cuts move between passes
    again = list(frame_windows(n_frames, window, 400, np.random.default_rng(0), "sweep"))
    assert all(np.array_equal(a, b) for a, b in zip(windows, again, strict=True))
    # A window as long as the video is the full batch, every time.
    whole = list(frame_windows(12, 12, 5, np.random.default_rng(0), "sweep"))
    assert all(np.array_equal(w, np.arange(12)) for w in whole) and len(whole) == 5


def test_frame_windows_refuse_unknown_schedules_and_windows() -> None:
    with pytest.raises(ValueError, match="random, sweep"):
        next(frame_windows(10, 4, 5, np.random.default_rng(0), "cyclic"))
    with pytest.raises(ValueError, match="frame count 10"):
        next(frame_windows(10, 11, 5, np.random.default_rng(0), "sweep"))


def test_render_term_enters_the_window_loss_with_its_weight() -> None:
    """λ_r multiplies L_r^h and nothing else (the method sets it; Stage2Config keeps the paper's 1)."""
    from arthoi_bench.methods.arthoi.stage2 import HumanLossTensors, Stage2Config, human_window_loss

    targets = _wrist_targets(np.arange(6, 14), 0.4)
    calls: list[list[int]] = []

    def render_loss(vertices: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
        calls.append(frames.tolist())
        return vertices[:, WRIST, 0].mean() * 0.0 + 0.25

    problem = dataclasses.replace(_problem(targets), render_loss=render_loss)
    prior = {k: torch.as_tensor(v) for k, v in _toy_prior(20).items()}
    frames = np.arange(4, 12)
    batch = {k: v[4:12].clone() for k, v in prior.items()}
    joints, vertices = _toy_body(batch)

    def value(config: Stage2Config) -> float:
        loss = human_window_loss(
            problem, batch, {k: v[4:12] for k, v in prior.items()}, frames, vertices, joints, config,
            HumanLossTensors.of(problem),
        )  # fmt: skip
        return float(loss)

    base = value(Stage2Config(use_Lr=False))
    assert value(Stage2Config()) == pytest.approx(base + 0.25)
    assert value(Stage2Config(lambda_r=1e5)) == pytest.approx(base + 0.25e5)
    assert calls[-1] == frames.tolist()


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


def test_kinematic_surface_loss_pulls_the_nearest_hand_vertex_only() -> None:
    # Frame 0: a hand of three vertices at x = 0.1, 0.2, 0.5 m; a target at the origin: the vertex at
    # 0.1 m is nearest, the loss is 0.1², its gradient 2 (v − K) on that vertex alone.
    vertices = torch.zeros((2, 5, 3), dtype=torch.float64)
    vertices[0, 1:4, 0] = torch.tensor([0.1, 0.2, 0.5], dtype=torch.float64)
    vertices[1, 1:4, 0] = torch.tensor([0.3, 0.05, 0.4], dtype=torch.float64)
    vertices.requires_grad_(True)
    hand = {7: torch.tensor([1, 2, 3])}
    loss = kinematic_surface_loss(
        vertices, torch.tensor([0, 1]), torch.tensor([7, 7]), torch.zeros((2, 3), dtype=torch.float64), hand
    )
    assert float(loss.detach()) == pytest.approx(0.1**2 + 0.05**2)
    loss.backward()
    expected = torch.zeros_like(vertices)
    expected[0, 1, 0], expected[1, 2, 0] = 0.2, 0.1
    torch.testing.assert_close(vertices.grad, expected)


def test_kinematic_surface_loss_equals_a_plain_minimum_over_each_hand() -> None:
    rng = np.random.default_rng(3)
    vertices = torch.as_tensor(rng.normal(size=(6, 40, 3)))
    frames, joints = torch.as_tensor(rng.integers(0, 6, 25)), torch.as_tensor(rng.choice([4, 9], 25))
    targets = torch.as_tensor(rng.normal(size=(25, 3)))
    hands = {4: torch.arange(0, 15), 9: torch.arange(20, 40)}
    reference = sum(
        float(((vertices[f, hands[int(j)]] - k) ** 2).sum(dim=1).min())
        for f, j, k in zip(frames, joints, targets, strict=True)
    )
    loss = kinematic_surface_loss(vertices, frames, joints, targets, hands)
    assert float(loss.detach()) == pytest.approx(reference, rel=1e-12)
    with pytest.raises(KeyError):
        kinematic_surface_loss(vertices, frames, joints, targets, {4: hands[4]})


def test_sparse_collision_loss_equals_the_dense_one() -> None:
    """Pairs found by the k-d tree: the same loss and gradient as all pairs by cdist."""
    rng = np.random.default_rng(1)
    hands = torch.tensor(rng.uniform(0, 0.1, (4, 300, 3)), dtype=torch.float64, requires_grad=True)
    points = torch.tensor(rng.uniform(0, 0.1, (4, 500, 3)), dtype=torch.float64)
    sparse = collision_loss(hands, points, delta_m=0.008)
    (grad_sparse,) = torch.autograd.grad(sparse, hands)
    dense = collision_loss_dense(hands, points, delta_m=0.008)
    (grad_dense,) = torch.autograd.grad(dense, hands)
    assert dense.item() > 1.0  # many close pairs: a real comparison
    assert sparse.item() == pytest.approx(dense.item(), rel=1e-12)
    np.testing.assert_allclose(grad_sparse.numpy(), grad_dense.numpy(), atol=1e-9)
    shared = points[0]  # (Q, 3) points, the same in every frame
    assert collision_loss(hands, shared).item() == pytest.approx(collision_loss_dense(hands, shared).item())
    far = collision_loss(hands, points + 1.0)
    assert far.item() == 0.0 and far.requires_grad  # no pair: zero, still part of the graph


def test_signed_collision_loss_pushes_penetrating_vertices_out() -> None:
    """A plane z = 0 (normal +z): outside within δ and inside are penalised, both pushed to +z; the
    paper's unsigned hinge pushes the vertex below the plane further down."""
    from arthoi_bench.methods.arthoi.stage2 import signed_collision_loss

    grid = np.stack(np.meshgrid(np.linspace(-0.1, 0.1, 41), np.linspace(-0.1, 0.1, 41)), -1).reshape(-1, 2)
    plane = torch.tensor(np.column_stack([grid, np.zeros(len(grid))])[None], dtype=torch.float64)
    normals = torch.zeros_like(plane)
    normals[..., 2] = 1.0
    verts = torch.tensor([[[0.0011, 0.0, 0.004], [0.0, 0.0011, -0.004], [0.0, 0.0, 0.02], [0.5, 0.5, 0.0]]],
                         dtype=torch.float64, requires_grad=True)  # fmt: skip
    loss = signed_collision_loss(verts, plane, normals, delta_m=0.01, reach_m=0.03)
    assert loss.item() == pytest.approx((0.01 - 0.004) + (0.01 + 0.004), abs=1e-12)
    (grad,) = torch.autograd.grad(loss, verts)
    np.testing.assert_allclose(grad[0, :2].numpy(), [[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]], atol=1e-12)
    np.testing.assert_allclose(grad[0, 2:].numpy(), 0.0)  # clear of δ; out of reach
    unsigned = collision_loss(verts, plane, delta_m=0.01)
    (grad_unsigned,) = torch.autograd.grad(unsigned, verts)
    assert grad_unsigned[0, 1, 2].item() > 0  # descent moves the inside vertex further in
    far = signed_collision_loss(verts.detach() + 1.0, plane, normals)
    assert far.item() == 0.0
    # Beside the plane's edge (x = 0.1) and below its level: outside the panel; its nearest point is on the
    # edge, 2 cm along the surface: counted without a footprint, not with a 1.5 cm one.
    beside = torch.tensor([[[0.12, 0.0, -0.004]]], dtype=torch.float64)
    assert signed_collision_loss(beside, plane, normals, 0.0, 0.03).item() == pytest.approx(0.004)
    assert signed_collision_loss(beside, plane, normals, 0.0, 0.03, footprint_m=0.015).item() == 0.0
    inside = torch.tensor([[[0.0011, 0.0, -0.004]]], dtype=torch.float64)
    kept = signed_collision_loss(inside, plane, normals, 0.0, 0.03, footprint_m=0.015)
    assert kept.item() == pytest.approx(0.004)


# ------------------------------------------------------------------------------------------ optimisation
def _rodrigues(omega: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle → (..., 3, 3)."""
    theta = omega.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    k = omega / theta
    kx, ky, kz = k.unbind(-1)
    zero = torch.zeros_like(kx)
    skew = torch.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], dim=-1).reshape(*k.shape[:-1], 3, 3)
    eye = torch.eye(3, dtype=omega.dtype).expand_as(skew)
    s, c = torch.sin(theta)[..., None], torch.cos(theta)[..., None]
    return eye + s * skew + (1 - c) * skew @ skew


REST = np.random.default_rng(0).normal(scale=0.3, size=(28, 3))
SHOULDER, WRIST, LEFT_FOOT = 17, 21, 10


def _toy_body(params: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """Joints = root pose applied to REST, the right wrist turned about the shoulder by pose[:, 0]."""
    rest = torch.as_tensor(REST)
    local = rest.expand(params["transl"].shape[0], -1, -1).clone()
    arm = _rodrigues(params["pose"][:, 0])
    wrist = (arm @ (rest[WRIST] - rest[SHOULDER])[:, None])[..., 0] + rest[SHOULDER]
    local = torch.cat([local[:, :WRIST], wrist[:, None], local[:, WRIST + 1 :]], dim=1)
    root = _rodrigues(params["global_orient"])
    joints = local @ root.transpose(1, 2) + params["transl"][:, None]
    return joints, joints  # vertices = joints


def _toy_prior(n_frames: int) -> dict:
    return {
        "transl": np.tile([0.0, 0.0, 1.0], (n_frames, 1)),
        "global_orient": np.zeros((n_frames, 3)),
        "pose": np.full((n_frames, 1, 3), 1e-3),
    }


def _problem(targets, foot_contacts=None, prior=None, n_frames: int = 20):
    from arthoi_bench.methods.arthoi.stage2 import Stage2Problem

    return Stage2Problem(
        body=_toy_body, prior=prior or _toy_prior(n_frames), root_names=("transl", "global_orient"),
        targets=targets, foot_vertices={"left_foot": np.array([LEFT_FOOT]), "right_foot": np.array([11])},
        foot_contacts=foot_contacts, hand_vertices=np.array([WRIST]),
    )  # fmt: skip


def _wrist_targets(frames: np.ndarray, angle: float):
    from arthoi_bench.methods.arthoi.stage2 import ContactTargets

    rot = _rodrigues(torch.tensor([0.0, 0.0, angle], dtype=torch.float64)).numpy()
    wrist = rot @ (REST[WRIST] - REST[SHOULDER]) + REST[SHOULDER] + [0.0, 0.0, 1.0]
    return ContactTargets(frames, np.full(len(frames), WRIST), np.tile(wrist, (len(frames), 1)),
                          np.isin(np.arange(20), frames))  # fmt: skip


def test_stage2_pulls_the_hand_to_its_contact_targets_and_keeps_the_rest() -> None:
    from arthoi_bench.methods.arthoi.stage2 import Stage2Config, run_stage2

    frames = np.arange(6, 14)
    targets = _wrist_targets(frames, 0.4)
    config = Stage2Config(iterations=400, batch_frames=8, lr_pose=2e-2, lr_root=1e-3, use_Lr=False)
    refined, history = run_stage2(_problem(targets), config)
    joints, _ = _toy_body({k: torch.as_tensor(v) for k, v in refined.items()})
    error = np.linalg.norm(joints[frames, WRIST].detach().numpy() - targets.targets, axis=1)
    # The targets switch on at frame 6: L_s (λ_s = λ_k) smooths that step over a few frames.
    assert error.mean() < 0.01 and error.max() < 0.02, error
    prior_joints, _ = _toy_body({k: torch.as_tensor(v) for k, v in _toy_prior(20).items()})
    others = [j for j in range(28) if j != WRIST]
    drift = np.linalg.norm((joints - prior_joints)[:, others].detach().numpy(), axis=-1)
    assert drift.mean() < 0.01 and drift.max() < 0.02  # the arm reaches (16 cm), the root barely moves
    assert np.isfinite(history).all() and history[-1] < history[0]
    # Without L_k the hand stays where the prior put it.
    free, _ = run_stage2(_problem(targets), Stage2Config(iterations=50, use_Lk=False, use_Lr=False))
    np.testing.assert_allclose(free["pose"], _toy_prior(20)["pose"], atol=1e-6)
    # No iteration (the prior_human ablation): the prior itself, bit for bit, and no loss recorded.
    unchanged, no_steps = run_stage2(_problem(targets), Stage2Config(iterations=0))
    for name, value in _toy_prior(20).items():
        np.testing.assert_array_equal(unchanged[name], value)
    assert len(no_steps) == 0


TIP_OFFSET = np.array([0.08, 0.0, 0.0])  # a "fingertip" vertex 8 cm from the wrist, in the arm's plane
BACK_OFFSET = np.array([0.0, 0.0, 0.3])  # a second hand vertex, never the nearest


def _toy_body_with_tip(params: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`_toy_body` plus a hand's skin: vertices 28 and 29 at the wrist + TIP_OFFSET / BACK_OFFSET."""
    joints, _ = _toy_body(params)
    skin = joints[:, WRIST, None] + torch.as_tensor(np.stack([TIP_OFFSET, BACK_OFFSET]))
    return torch.cat([joints, skin], dim=1), joints


def test_stage2_kinematic_surface_brings_the_hand_skin_to_the_target_not_the_joint() -> None:
    from arthoi_bench.methods.arthoi.stage2 import ContactTargets, Stage2Config, run_stage2

    frames = np.arange(6, 14)
    wrist = _wrist_targets(frames, 0.4)  # where the wrist is when the arm has turned 0.4 rad
    surface = ContactTargets(frames, wrist.joints, wrist.targets + TIP_OFFSET, wrist.contact_frames)
    problem = dataclasses.replace(
        _problem(surface), body=_toy_body_with_tip, joint_vertices={WRIST: np.array([28, 29])}
    )
    config = Stage2Config(iterations=400, batch_frames=8, lr_pose=2e-2, lr_root=1e-3, use_Lr=False)
    tips = {}
    for on in (True, False):
        refined, _ = run_stage2(problem, dataclasses.replace(config, kinematic_surface=on))
        vertices, _ = _toy_body_with_tip({k: torch.as_tensor(v) for k, v in refined.items()})
        tips[on] = np.linalg.norm(vertices[frames, 28].detach().numpy() - surface.targets, axis=1)
    # The skin reaches the target; pulling the joint there instead leaves the skin 8 cm past it.
    assert tips[True].max() < 0.02 and tips[False].min() > 0.04, tips
    with pytest.raises(ValueError, match="joint_vertices"):
        run_stage2(
            dataclasses.replace(problem, joint_vertices=None),
            dataclasses.replace(config, iterations=1, kinematic_surface=True),
        )


def test_stage2_holds_a_planted_foot_still() -> None:
    from arthoi_bench.methods.arthoi.stage2 import ContactTargets, Stage2Config, run_stage2

    prior = _toy_prior(20)
    rng = np.random.default_rng(1)
    prior["transl"][:, :2] += rng.normal(scale=0.01, size=(20, 2))  # the prior's body jitters sideways
    contacts = np.ones((20, 2), bool)
    none = ContactTargets(np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), np.zeros(20, bool))
    config = Stage2Config(iterations=300, batch_frames=0, lr_root=2e-3, use_Lr=False, use_Ls=False)
    refined, _ = run_stage2(_problem(none, contacts, prior), config)
    before = np.linalg.norm(np.diff(prior["transl"][:, :2], axis=0), axis=1).mean()
    after = np.linalg.norm(np.diff(refined["transl"][:, :2], axis=0), axis=1).mean()
    assert after < 0.5 * before, (before, after)


def test_collision_body_pushes_the_body_out_of_a_wall_and_leaves_the_hand_to_the_paper_term() -> None:
    """A wall x ≥ x_w (surface points on x = x_w, outward normal −x) through the toy body: with
    ``collision_body`` Stage II moves the body out of it; the hand (the wrist) is not one of its vertices;
    without the option nothing pushes the body."""
    from arthoi_bench.methods.arthoi.stage2 import ContactTargets, Stage2Config, run_stage2

    n_frames = 6
    wall_x = float(np.sort(REST[:, 0])[-4])  # three joints 0–0.2 m behind the wall (one may be the wrist)
    ys, zs = np.meshgrid(np.linspace(-1.0, 1.0, 41), np.linspace(0.0, 2.0, 41))
    wall = np.column_stack([np.full(ys.size, wall_x), ys.ravel(), zs.ravel()])
    normals = np.tile([-1.0, 0.0, 0.0], (len(wall), 1))
    none = ContactTargets(np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), np.zeros(n_frames, bool))
    body_joints = np.array([j for j in range(28) if j != WRIST])

    def depth_behind(params: dict) -> np.ndarray:
        joints, _ = _toy_body({k: torch.as_tensor(v) for k, v in params.items()})
        return joints[:, body_joints, 0].detach().numpy() - wall_x  # > 0: inside the wall

    prior = _toy_prior(n_frames)
    assert depth_behind(prior).max() > 0.02
    problem = dataclasses.replace(
        _problem(none, prior=prior, n_frames=n_frames), body_vertices=body_joints,
        surface_points=lambda t: wall, surface_normals=lambda t: normals,
    )  # fmt: skip
    config = Stage2Config(
        iterations=150, batch_frames=0, lr_root=5e-3, use_Lr=False, use_Lk=False, collision_body=True,
        collision_body_reach_m=0.5, collision_footprint_m=0.0,
    )  # fmt: skip
    refined, _ = run_stage2(problem, config)
    assert depth_behind(refined).max() < 2e-3
    untouched, _ = run_stage2(problem, dataclasses.replace(config, collision_body=False, iterations=50))
    np.testing.assert_allclose(untouched["transl"], prior["transl"], atol=1e-6)


def test_derive_contact_targets_lifts_the_hand_over_the_moving_part() -> None:
    from arthoi_bench.methods.arthoi.stage2 import derive_contact_targets

    n_frames, height, width = 6, 96, 128
    angles = np.radians([0.0, 0.0, 2.0, 4.0, 6.0, 6.0])
    transforms = np.stack([revolute_transform(np.array([0.0, 1.0, 0.0]), np.array([-0.2, 0.0, 1.0]), a)
                           for a in angles])[None]  # fmt: skip
    # A door sheet at z = 1 m in front of the camera; the hand joint (index 3) hovers over its centre.
    xs = np.linspace(-0.2, 0.2, 41)
    gx, gy = np.meshgrid(xs, xs)
    door = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 1.0)])
    joints = np.tile([0.5, 0.5, 2.0], (n_frames, 5, 1))  # joints away from the door...
    joints[:, 3] = [0.05, 0.0, 0.95]  # ...but the hand, over its centre
    silhouette = np.zeros((n_frames, height, width), bool)
    silhouette[:, 20:76, 40:88] = True
    human = np.zeros_like(silhouette)
    human[:, 40:60, 60:80] = True
    observed = silhouette & ~human

    def dynamic(t: int) -> np.ndarray:
        T = transforms[0, t]
        return door @ T[:3, :3].T + T[:3, 3]

    out = derive_contact_targets(joints, human, observed, silhouette, dynamic, transforms, K, np.eye(4),
                                 np.array([3, 4]))  # fmt: skip
    assert out.contact_frames.all()  # frames 2-4 move; the 5-frame max-pooling covers the rest
    assert set(out.frames.tolist()) == set(range(n_frames)) and set(out.joints.tolist()) == {3}
    for t, target in zip(out.frames, out.targets, strict=True):
        surface = dynamic(int(t))
        assert np.linalg.norm(surface - target, axis=1).min() < 0.011  # on the door, 1 cm toward the camera
    # Held: one grasp point of the door per contact interval, on every contact frame, still on the door.
    held = derive_contact_targets(joints, human, observed, silhouette, dynamic, transforms, K, np.eye(4),
                                  np.array([3, 4]), dynamic_parts=np.zeros(len(door), dtype=np.int64),
                                  hold=True)  # fmt: skip
    np.testing.assert_array_equal(held.frames, np.flatnonzero(out.contact_frames))
    for t, target in zip(held.frames, held.targets, strict=True):
        assert np.linalg.norm(dynamic(int(t)) - target, axis=1).min() < 0.011


def _turning_door(n_frames: int) -> tuple[np.ndarray, Callable[[int], np.ndarray], np.ndarray]:
    """A 0.4-m door sheet at z = 1 m turning 2° per frame about a vertical hinge at x = −0.2 m.

    Returns its (1, T, 4, 4) transforms, t ↦ its (1681, 3) points at frame t, and (T, 96, 128) bool
    silhouettes (a fixed box over it).
    """
    transforms = np.stack([revolute_transform(np.array([0.0, 1.0, 0.0]), np.array([-0.2, 0.0, 1.0]), a)
                           for a in np.radians(2.0 * np.arange(n_frames))])[None]  # fmt: skip
    xs = np.linspace(-0.2, 0.2, 41)
    gx, gy = np.meshgrid(xs, xs)
    door = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 1.0)])

    def dynamic(t: int) -> np.ndarray:
        T = transforms[0, t]
        return door @ T[:3, :3].T + T[:3, 3]

    silhouette = np.zeros((n_frames, 96, 128), bool)
    silhouette[:, 20:76, 40:88] = True
    return transforms, dynamic, silhouette


def test_derive_contact_targets_drops_a_hand_far_in_front_of_its_target() -> None:
    """Two hands on one viewing ray over the door: the one 0.65 m in front of it goes with ``max_lift_m``."""
    from arthoi_bench.methods.arthoi.stage2 import derive_contact_targets

    n_frames = 5
    transforms, dynamic, silhouette = _turning_door(n_frames)
    joints = np.tile([0.5, 0.5, 2.0], (n_frames, 5, 1))
    joints[:, 3] = [0.05, 0.0, 0.95]  # 5 cm in front of the door
    joints[:, 4] = joints[:, 3] * (0.3 / 0.95)  # the same pixel, 0.65 m nearer the camera
    human = np.zeros_like(silhouette)
    human[:, 40:60, 60:80] = True
    hands = np.array([3, 4])
    args = (joints, human, silhouette & ~human, silhouette, dynamic, transforms, K, np.eye(4), hands)
    every = derive_contact_targets(*args)
    assert set(every.joints.tolist()) == {3, 4} and len(every.frames) == 2 * n_frames
    gated = derive_contact_targets(*args, max_lift_m=0.3)
    assert gated.joints.tolist() == [3] * n_frames and gated.frames.tolist() == list(range(n_frames))
    np.testing.assert_allclose(gated.targets, every.targets[every.joints == 3])
    assert np.linalg.norm(gated.targets - joints[:, 3], axis=1).max() < 0.3
    # Measured from the hands' skin: hand 4's skin reaches to 4 cm in front of the door (its joint 0.65 m
    # away), hand 3's skin is 0.4 m off to the side: now hand 4 keeps its targets and hand 3 loses them.
    skin = np.stack([joints[:, 3] + [0.4, 0.0, 0.0], joints[:, 3] * (0.91 / 0.95)], axis=1)  # (T, 2, 3)
    from_skin = derive_contact_targets(*args, max_lift_m=0.3, lift_from=(skin, {3: [0], 4: [1]}))
    assert from_skin.joints.tolist() == [4] * n_frames
    np.testing.assert_allclose(from_skin.targets, every.targets[every.joints == 4])


def test_touching_hands_drops_the_hand_far_behind_the_nearest_per_contact_interval() -> None:
    """Two contact intervals: in the first the left hand's targets lie 0.6 m beyond the right's, in the
    second both hands lift alike (a box held in both): only the first interval's left targets go."""
    from arthoi_bench.methods.arthoi.stage2 import touching_hands

    active = np.zeros(12, bool)
    active[1:5] = True
    active[7:11] = True
    frames = np.array([1, 1, 2, 2, 3, 4, 7, 7, 8, 8, 10])
    hands = np.array([0, 1, 0, 1, 1, 0, 0, 1, 0, 1, 1])
    lifts = np.array([0.70, 0.10, 0.72, 0.12, 0.11, 0.05, 0.20, 0.25, 0.22, 0.30, 0.28])
    keep = touching_hands(frames, hands, lifts, active, margin_m=0.2)
    # Interval 1: left median 0.70 (0.70, 0.72, 0.05), right 0.11: the left goes, its close target too.
    np.testing.assert_array_equal(keep, [False, True, False, True, True, False] + [True] * 5)
    # A shared offset along the ray (both hands 0.5 m farther) changes nothing.
    np.testing.assert_array_equal(touching_hands(frames, hands, lifts + 0.5, active, 0.2), keep)
    # A margin above the 0.59-m gap, or none, keeps everything; one hand alone is always kept.
    assert touching_hands(frames, hands, lifts, active, 0.6).all()
    assert touching_hands(frames, hands, lifts, active, 0.0).all()
    alone = hands == 1
    assert touching_hands(frames[alone], hands[alone], lifts[alone] + 3.0, active, 0.2).all()
    assert touching_hands(frames[:0], hands[:0], lifts[:0], active, 0.2).shape == (0,)


def test_derive_contact_targets_drops_the_free_hand_by_comparison() -> None:
    """The free hand (joint 4) 0.6 m in front of the door, the touching hand (3) 5 cm: with
    ``hand_margin_m`` the free hand loses its targets, measured from the joints or from the skin."""
    from arthoi_bench.methods.arthoi.stage2 import derive_contact_targets

    n_frames = 5
    transforms, dynamic, silhouette = _turning_door(n_frames)
    joints = np.tile([0.5, 0.5, 2.0], (n_frames, 5, 1))
    joints[:, 3] = [0.05, 0.0, 0.95]
    joints[:, 4] = [-0.04, 0.02, 0.4]  # another pixel over the door, 0.6 m in front of it
    human = np.zeros_like(silhouette)
    human[:, 30:70, 40:88] = True
    hands = np.array([3, 4])
    args = (joints, human, silhouette & ~human, silhouette, dynamic, transforms, K, np.eye(4), hands)
    every = derive_contact_targets(*args)
    assert set(every.joints.tolist()) == {3, 4}
    one_hand = {3: 1, 4: 0}
    kept = derive_contact_targets(*args, hand_of=one_hand, hand_margin_m=0.2)
    assert kept.joints.tolist() == [3] * n_frames
    np.testing.assert_allclose(kept.targets, every.targets[every.joints == 3])
    # Joints 3 and 4 on the same hand: nothing to compare, nothing dropped.
    same = derive_contact_targets(*args, hand_of={3: 1, 4: 1}, hand_margin_m=0.2)
    np.testing.assert_array_equal(same.joints, every.joints)
    skin = np.stack([joints[:, 3] + [0.0, 0.0, -0.7], joints[:, 4] + [0.0, 0.0, 0.58]], axis=1)  # (T, 2, 3)
    flipped = derive_contact_targets(*args, lift_from=(skin, {3: [0], 4: [1]}), hand_of=one_hand,
                                     hand_margin_m=0.2)  # fmt: skip
    assert flipped.joints.tolist() == [4] * n_frames
    with pytest.raises(ValueError, match="hand_of"):
        derive_contact_targets(*args, hand_margin_m=0.2)


def test_posed_surface_moves_points_and_normals_with_their_part() -> None:
    """Part 1 turned 90° about z through the origin in frame 1: its point and normal turn, the base's stay."""
    from types import SimpleNamespace

    from arthoi_bench.methods.arthoi.human_stage import posed_surface

    normals = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    sample = SimpleNamespace(canonical_object=SimpleNamespace(point_normals=normals))
    cloud = SimpleNamespace(means=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [2.0, 0.0, 0.0]]),
                            point_index=np.array([0, 1, 2]))  # fmt: skip
    part = np.array([1, 0, 1])
    transforms = np.tile(np.eye(4), (2, 2, 1, 1))
    transforms[1, 1] = revolute_transform(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.pi / 2)
    points, turned = posed_surface(sample, cloud, part, transforms, np.array([0, 1]))
    assert points.shape == turned.shape == (2, 2, 3)
    np.testing.assert_allclose(points[0], cloud.means[:2], atol=1e-12)
    np.testing.assert_allclose(points[1], [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(turned[1], [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], atol=1e-12)


def test_collision_mesh_keeps_the_hand_out_of_the_object_it_is_pulled_to() -> None:
    """The toy wrist is pulled to targets 1 cm inside a box: with ``collision_mesh`` it stops outside the
    surface on every target frame; without it (the paper's L_c, here on no Gaussians) it goes in."""
    import trimesh

    from arthoi_bench.methods.arthoi.mesh_collision import MeshCollider
    from arthoi_bench.methods.arthoi.stage2 import Stage2Config, run_stage2
    from arthoi_bench.metrics.penetration import prepare_surface, signed_distance

    frames = np.arange(6, 14)
    targets = _wrist_targets(frames, 0.4)
    goal = targets.targets[0]
    start = _toy_body({k: torch.as_tensor(v) for k, v in _toy_prior(20).items()})[0][0, WRIST].numpy()
    approach = (goal - start) / np.linalg.norm(goal - start)
    centre = goal + 0.09 * approach  # a 20 cm box whose near face is 1 cm before the target
    box = trimesh.creation.box((0.2, 0.2, 0.2), trimesh.transformations.translation_matrix(centre))
    rotation = trimesh.geometry.align_vectors([1.0, 0.0, 0.0], approach)  # the near face across the approach
    box.apply_transform(trimesh.transformations.translation_matrix(centre) @ rotation
                        @ trimesh.transformations.translation_matrix(-centre))  # fmt: skip
    collider = MeshCollider(box.vertices, box.faces, np.zeros(len(box.vertices), np.int64),
                            np.tile(np.eye(4), (1, 20, 1, 1)))  # fmt: skip
    surface = prepare_surface(np.asarray(box.vertices), np.asarray(box.faces))
    assert signed_distance(goal[None], surface)[0] == pytest.approx(-0.01, abs=1e-9)
    config = Stage2Config(iterations=400, batch_frames=8, lr_pose=2e-2, lr_root=1e-3, use_Lr=False)
    problem = dataclasses.replace(_problem(targets), collider=collider)

    def wrist_depth(params: dict) -> np.ndarray:
        joints, _ = _toy_body({k: torch.as_tensor(v) for k, v in params.items()})
        return -signed_distance(joints[frames, WRIST].detach().numpy(), surface)

    kept_out, _ = run_stage2(problem, config)
    assert wrist_depth(kept_out).max() < 0.0
    pulled_in, _ = run_stage2(problem, dataclasses.replace(config, collision_mesh=False))
    assert wrist_depth(pulled_in).max() > 0.005


def test_hold_grasps_holds_one_point_of_the_part_over_each_contact_interval() -> None:
    from arthoi_bench.geometry.rotations import apply_transform
    from arthoi_bench.methods.arthoi.stage2 import ContactTargets, hold_grasps

    n_frames = 12
    door = np.stack([revolute_transform(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.0]), a)
                     for a in np.radians(4.0 * np.arange(n_frames))])  # fmt: skip
    slide = np.stack([np.eye(4)] * n_frames)
    slide[:, 0, 3] = 0.01 * np.arange(n_frames)
    transforms = np.stack([door, slide])  # (2, T, 4, 4): the joint's targets lie on part 0, the door
    handle = np.array([0.8, -0.05, 0.9])  # canonical
    active = np.zeros(n_frames, bool)
    active[2:6] = active[8:12] = True
    frames = np.array([2, 3, 5, 9, 10, 11])  # no target on frames 4 and 8 (the hand was not seen)
    posed = apply_transform(door[frames], np.broadcast_to(handle, (len(frames), 1, 3)))[:, 0]
    posed[4] += [0.0, 0.0, 0.3]  # frame 10: a stray lift 30 cm off
    wrist = 7
    targets = ContactTargets(frames, np.full(len(frames), wrist), posed, active)
    parts = np.zeros(len(frames), dtype=np.int64)
    held = hold_grasps(targets, transforms, parts)
    np.testing.assert_array_equal(held.frames, np.flatnonzero(active))  # every contact frame has its target
    assert (held.joints == wrist).all() and held.contact_frames is active
    expected = apply_transform(door[held.frames], np.broadcast_to(handle, (len(held.frames), 1, 3)))[:, 0]
    np.testing.assert_allclose(held.targets, expected, atol=1e-12)  # the median outvotes the stray lift
    # Lifts on the other part (the slide) are outvoted as a whole: the door's points decide.
    on_slide = hold_grasps(targets, transforms, np.array([0, 0, 1, 0, 0, 0]))
    np.testing.assert_allclose(on_slide.targets, expected, atol=1e-12)
    empty = hold_grasps(ContactTargets(frames[:0], frames[:0], posed[:0], active), transforms, parts[:0])
    assert len(empty.frames) == 0 and empty.targets.shape == (0, 3)


def test_weighted_median_is_the_median_with_equal_weights_and_follows_heavy_ones() -> None:
    from arthoi_bench.methods.arthoi.stage2 import weighted_median

    rng = np.random.default_rng(0)
    values = rng.normal(size=(7, 3))
    np.testing.assert_array_equal(weighted_median(values, np.ones(7)), np.median(values, axis=0))
    column = np.array([[0.0], [1.0], [10.0]])
    assert weighted_median(column, np.array([1.0, 1.0, 1.0]))[0] == 1.0
    assert weighted_median(column, np.array([1.0, 1.0, 10.0]))[0] == 10.0  # one target trusted most
    assert weighted_median(column, np.array([5.0, 1.0, 1.0]))[0] == 0.0
