"""Stage I (methods/arthoi/stage1.py): Rodrigues increment and recovery of a known door rotation."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from arthoi_bench.api import Camera
from arthoi_bench.geometry.rotations import axis_angle_to_matrix, geodesic_angle, revolute_transform
from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud
from arthoi_bench.methods.arthoi.stage1 import (
    Stage1Config,
    Stage1Result,
    pose_from_increment,
    run_stage1,
    warm_start,
)
from arthoi_bench.render.gaussians import rasterize, transform_gaussians
from arthoi_bench.render.raycast import look_at

HINGE_AXIS = np.array([0.0, 1.0, 0.0])  # vertical (OpenCV y is down)
HINGE_PIVOT = np.array([0.0, 0.0, 2.0])  # metres, on the door's left edge
WIDTH, HEIGHT = 64, 48


@pytest.mark.parametrize("omega", [[0.3, -0.2, 0.5], [1e-5, 2e-5, -1e-5], [0.0, 0.0, 0.0], [2.5, 0.1, -0.4]])
def test_pose_from_increment_matches_rodrigues(omega: list[float]) -> None:
    omega_t = torch.tensor(omega, dtype=torch.float64)
    pose = pose_from_increment(omega_t, torch.tensor([0.1, -0.2, 0.3], dtype=torch.float64)).numpy()
    angle = float(np.linalg.norm(omega))
    axis = np.asarray(omega) / angle if angle > 0 else np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(pose[:3, :3], axis_angle_to_matrix(axis, angle), atol=1e-12)
    np.testing.assert_allclose(pose[:3, 3], [0.1, -0.2, 0.3])
    np.testing.assert_allclose(pose[3], [0.0, 0.0, 0.0, 1.0])


def test_pose_from_increment_gradcheck() -> None:
    for omega in ([0.3, -0.2, 0.5], [1e-6, -2e-6, 1e-6], [0.0, 0.0, 0.0]):
        omega_t = torch.tensor(omega, dtype=torch.float64, requires_grad=True)
        v = torch.tensor([0.1, 0.0, -0.3], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(pose_from_increment, (omega_t, v), eps=1e-6, atol=1e-6)


def test_warm_start_extrapolates_constant_motion() -> None:
    step = revolute_transform(HINGE_AXIS, HINGE_PIVOT, np.radians(5.0))
    t1, t2 = torch.as_tensor(step), torch.as_tensor(step @ step)
    np.testing.assert_allclose(warm_start(t2, t1).numpy(), step @ step @ step, atol=1e-12)
    np.testing.assert_allclose(warm_start(t1, None).numpy(), step)


# ------------------------------------------------------------------------------------------ door scene
def _slab(x0: float, x1: float, spacing: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Grid of points on the plane z = 2 m, x ∈ [x0, x1], y ∈ [−0.3, 0.3], with blocky random colours."""
    xs = np.arange(x0 + spacing / 2, x1, spacing)
    ys = np.arange(-0.3 + spacing / 2, 0.3, spacing)
    gx, gy = np.meshgrid(xs, ys)
    points = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 2.0)])
    # Colours constant over 4×4 Gaussian blocks (~3 px): texture a photometric loss can lock onto.
    block = np.floor((gx.ravel() - x0) / (4 * spacing)) * 97 + np.floor((gy.ravel() + 0.3) / (4 * spacing))
    palette = rng.uniform(0.05, 0.95, size=(int(block.max()) + 1, 3))
    return points, palette[block.astype(int)]


def _door_scene(n_frames: int = 7, total_deg: float = 30.0, slide_m: float | None = None):  # noqa: ANN202
    """The two-slab scene; the right slab turns ``total_deg`` about the hinge, or with ``slide_m`` it
    slides that far along +x (a drawer) instead."""
    rng = np.random.default_rng(3)
    spacing = 0.025
    static_pts, static_col = _slab(-0.5, 0.0, spacing, rng)
    door_pts, door_col = _slab(0.0, 0.5, spacing, rng)
    means = np.concatenate([static_pts, door_pts])
    n = len(means)
    cloud = GaussianCloud(
        means=means,
        quats=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        scales=np.tile([0.6 * spacing, 0.6 * spacing, 0.002], (n, 1)),
        opacities=np.full(n, 0.95),
        colors=np.concatenate([static_col, door_col]),
        point_index=np.arange(n),
    )
    is_dynamic = np.arange(n) >= len(static_pts)
    fx = 60.0
    K = np.array([[fx, 0.0, (WIDTH - 1) / 2], [0.0, fx, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])
    # An oblique view: seen head-on, a door turning about a vertical hinge moves mostly along the
    # viewing rays (30° shifts its edge by < 1 px), which no monocular method can measure.
    world2cam = look_at(eye=(-1.0, -0.4, 0.6), target=(0.0, 0.0, 2.0), up=(0.0, -1.0, 0.0))
    camera = Camera(K=K, world2cam=world2cam, width=WIDTH, height=HEIGHT)
    angles = np.radians(np.linspace(0.0, total_deg, n_frames))
    gt = np.stack([revolute_transform(HINGE_AXIS, HINGE_PIVOT, a) for a in angles])
    if slide_m is not None:
        gt = np.tile(np.eye(4), (n_frames, 1, 1))
        gt[:, 0, 3] = np.linspace(0.0, slide_m, n_frames)

    tensors = {
        k: torch.as_tensor(getattr(cloud, k), dtype=torch.float32)
        for k in ("means", "quats", "scales", "opacities", "colors")
    }
    dyn = torch.as_tensor(is_dynamic)
    video, masks = [], []
    for pose in gt:
        m, q = transform_gaussians(
            tensors["means"], tensors["quats"], torch.as_tensor(pose, dtype=torch.float32), dyn
        )
        out = rasterize(
            m,
            q,
            tensors["scales"],
            tensors["opacities"],
            tensors["colors"],
            torch.as_tensor(world2cam),
            torch.as_tensor(K),
            WIDTH,
            HEIGHT,
            backend="auto",
        )
        video.append(np.clip(out.rgb.numpy() * 255 + 0.5, 0, 255).astype(np.uint8))
        masks.append(out.alpha.numpy() > 0.5)
    # Tracks: exact projections of every 7th door Gaussian.
    track_gaussians = np.flatnonzero(is_dynamic)[::7]
    tracks = []
    for pose in gt:
        world = means[track_gaussians] @ pose[:3, :3].T + pose[:3, 3]
        cam = world @ world2cam[:3, :3].T + world2cam[:3, 3]
        tracks.append(
            np.column_stack([fx * cam[:, 0] / cam[:, 2] + K[0, 2], fx * cam[:, 1] / cam[:, 2] + K[1, 2]])
        )
    # Binding pairs: door Gaussians next to the hinge with their static neighbours across it.
    hinge_door = np.flatnonzero(is_dynamic & (np.abs(means[:, 0]) < spacing))
    hinge_static = np.flatnonzero(~is_dynamic & (np.abs(means[:, 0]) < spacing))
    nearest = np.linalg.norm(means[hinge_door, None] - means[None, hinge_static], axis=-1).argmin(axis=1)
    pairs = np.column_stack([hinge_door, hinge_static[nearest]])
    sample = SimpleNamespace(
        video=np.stack(video), masks=SimpleNamespace(object=np.stack(masks)), camera=camera
    )
    return sample, cloud, is_dynamic, np.stack(tracks), track_gaussians, pairs, gt


def _turning_tracks(sample, cloud, track_gaussians, n_frames: int, pivot: np.ndarray) -> np.ndarray:  # noqa: ANN001
    """(T, M, 2) tracks of the Gaussians turning 5° a frame about a vertical line through ``pivot`` on
    frames 0–3, NaN (lost) from frame 4 on."""
    K, world2cam = sample.camera.K, sample.camera.world2cam
    tracks = np.full((n_frames, len(track_gaussians), 2), np.nan)
    for t in range(4):
        pose = revolute_transform(HINGE_AXIS, pivot, np.radians(5.0 * t))
        world = cloud.means[track_gaussians] @ pose[:3, :3].T + pose[:3, 3]
        cam = world @ world2cam[:3, :3].T + world2cam[:3, 3]
        tracks[t] = cam[:, :2] / cam[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
    return tracks


def _errors_deg(transforms: np.ndarray, gt: np.ndarray) -> np.ndarray:
    return np.degrees(geodesic_angle(transforms[:, :3, :3], gt[:, :3, :3]))


@pytest.fixture(scope="module")
def door_scene():  # noqa: ANN201 - fixture
    return _door_scene()


def test_stage1_recovers_door_rotation(door_scene) -> None:  # noqa: ANN001
    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    result = run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, pairs, Stage1Config())
    errors = _errors_deg(result.part_transforms, gt)
    assert errors.max() < 2.0, errors
    np.testing.assert_allclose(result.part_transforms[0], np.eye(4))
    assert result.loss_curves.shape == (len(gt), 200)
    assert np.isnan(result.loss_curves[0]).all()
    assert result.timings["per_frame_s"].shape == (len(gt),)
    # The door's free edge lands where it should (translation right too), within 1 cm.
    corner = np.array([0.5, 0.3, 2.0, 1.0])
    np.testing.assert_allclose(result.part_transforms @ corner, gt @ corner, atol=0.01)


def test_stage1_photometric_only_converges(door_scene) -> None:  # noqa: ANN001
    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    config = Stage1Config(use_Ltr=False, lambda_tr=0.0)
    result = run_stage1(sample, cloud, is_dynamic, None, None, pairs, config)
    errors = _errors_deg(result.part_transforms, gt)
    assert errors.max() < 2.0, errors
    for t in range(1, len(gt)):
        curve = result.loss_curves[t][np.isfinite(result.loss_curves[t])]
        assert curve.min() <= curve[0]
    # Frame 1 starts from the identity, 5° away: its loss must drop clearly.
    first = result.loss_curves[1][np.isfinite(result.loss_curves[1])]
    assert first.min() < 0.5 * first[0]


def test_stage1_crop_and_scale_options(door_scene) -> None:  # noqa: ANN001
    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    config = Stage1Config(crop=False, resolution_scale=0.75, iterations=120)
    result = run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, pairs, config)
    assert _errors_deg(result.part_transforms, gt).max() < 2.0


def test_crop_and_scale_grid_matches_full_render(door_scene) -> None:  # noqa: ANN001
    from arthoi_bench.methods.arthoi.stage1 import _render_grid

    sample, cloud, *_ = door_scene
    camera = sample.camera
    args = [
        torch.as_tensor(getattr(cloud, k), dtype=torch.float32)
        for k in ("means", "quats", "scales", "opacities", "colors")
    ]
    w2c = torch.as_tensor(camera.world2cam)
    full = rasterize(*args, w2c, torch.as_tensor(camera.K), WIDTH, HEIGHT).rgb
    mask = sample.masks.object[0]
    K, width, height, target, target_mask, n_pixels, _, _ = _render_grid(
        camera, sample.video[0], mask, np.zeros((0, 2)), Stage1Config(crop_margin_px=2)
    )
    assert n_pixels == width * height
    ys, xs = np.nonzero(mask)
    x0, y0 = xs.min() - 2, ys.min() - 2
    assert (width, height) == (xs.max() + 3 - x0, ys.max() + 3 - y0)
    cropped = rasterize(*args, w2c, K, width, height).rgb
    np.testing.assert_allclose(cropped.numpy(), full[y0 : y0 + height, x0 : x0 + width].numpy(), atol=1e-5)
    np.testing.assert_array_equal(target_mask.numpy(), mask[y0 : y0 + height, x0 : x0 + width])
    # Half resolution: the principal point maps pixel centres, (c + ½)/2 − ½.
    K_half, w_half, h_half, *_ = _render_grid(
        camera, sample.video[0], mask, np.zeros((0, 2)), Stage1Config(crop=False, resolution_scale=0.5)
    )
    assert (w_half, h_half) == (WIDTH // 2, HEIGHT // 2)
    np.testing.assert_allclose(K_half[0, 2].item(), (camera.K[0, 2] + 0.5) / 2 - 0.5)


# ------------------------------------------------------------------------------------------ robustness
def test_orthonormalise_projects_onto_rotations() -> None:
    from arthoi_bench.methods.arthoi.stage1 import orthonormalise

    exact = revolute_transform(HINGE_AXIS, HINGE_PIVOT, np.radians(40.0))
    np.testing.assert_allclose(orthonormalise(torch.as_tensor(exact)).numpy(), exact, atol=1e-12)
    noisy = exact.copy()
    noisy[:3, :3] += 1e-3 * np.random.default_rng(0).standard_normal((3, 3))
    fixed = orthonormalise(torch.as_tensor(noisy)).numpy()
    np.testing.assert_allclose(fixed[:3, :3] @ fixed[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(fixed[:3, :3]) == pytest.approx(1.0)
    np.testing.assert_allclose(fixed[:3, 3], exact[:3, 3])
    assert np.degrees(geodesic_angle(fixed[:3, :3], exact[:3, :3])) < 0.2


def test_non_finite_loss_ends_the_frame_at_the_warm_start(door_scene) -> None:  # noqa: ANN001
    from arthoi_bench.methods.arthoi.stage1 import CloudTensors, optimise_frame

    sample, cloud, is_dynamic, tracks, track_gaussians, _pairs, gt = door_scene
    overflow = np.full_like(tracks[2], 1e200)  # squared pixel errors overflow to inf
    pose, history = optimise_frame(
        2, CloudTensors.from_cloud(cloud), torch.as_tensor(is_dynamic), sample.video[2],
        sample.masks.object[2], overflow, track_gaussians, None, torch.as_tensor(gt[1]),
        torch.as_tensor(gt[0]), sample.camera, Stage1Config(track_robust_px=0.0),
    )  # fmt: skip
    assert history == []
    np.testing.assert_allclose(pose.numpy(), gt[1] @ np.linalg.inv(gt[0]) @ gt[1], atol=1e-9)


def test_robust_track_loss_resists_tracks_stuck_on_the_frame(door_scene) -> None:  # noqa: ANN001
    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    # A third of the door's tracks stay where they started (they followed the static frame instead).
    # This little scene moves its tracks by ~2 px in all, so the Cauchy scale is a fraction of that.
    stuck = tracks.copy()
    stuck[:, ::3] = tracks[:1, ::3]
    plain = run_stage1(
        sample, cloud, is_dynamic, stuck, track_gaussians, pairs,
        Stage1Config(track_robust_px=0.0, colour_gain=False, beta_silhouette=0.0),
    )  # fmt: skip
    robust = run_stage1(
        sample, cloud, is_dynamic, stuck, track_gaussians, pairs,
        Stage1Config(track_robust_px=0.3, colour_gain=False, beta_silhouette=0.0),
    )  # fmt: skip
    plain_err = _errors_deg(plain.part_transforms, gt).max()
    robust_err = _errors_deg(robust.part_transforms, gt).max()
    assert robust_err < 1.0, robust_err
    assert plain_err > 5.0, plain_err


def test_colour_gain_absorbs_shading_of_the_turning_part(door_scene) -> None:  # noqa: ANN001
    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    # The door darkens by 20 % after frame 0 (it turns away from the light); the frame stays as it was.
    video = sample.video.astype(np.float64)
    door_pixels = sample.masks.object.copy()
    door_pixels[:, :, : WIDTH // 2] = False  # crude, but the gain only has to explain the door
    from types import SimpleNamespace as NS

    darker = np.where(door_pixels[..., None] & (np.arange(len(video)) > 0)[:, None, None, None], 0.8, 1.0)
    shaded = NS(video=np.clip(video * darker + 0.5, 0, 255).astype(np.uint8), masks=sample.masks,
                camera=sample.camera)  # fmt: skip
    config = Stage1Config(use_Ltr=False, lambda_tr=0.0, beta_silhouette=0.0)
    result = run_stage1(shaded, cloud, is_dynamic, None, None, pairs, config)
    gain = result.timings["colour_gain"]
    np.testing.assert_allclose(gain[0], 1.0)
    assert np.all(np.abs(gain[-1] - 0.8) < 0.1), gain[-1]
    assert _errors_deg(result.part_transforms, gt).max() < 3.0


def test_stage1_parts_recovers_two_doors_turning_apart() -> None:
    from arthoi_bench.methods.arthoi.stage1 import run_stage1_parts

    rng = np.random.default_rng(5)
    spacing = 0.025
    slabs = [
        _slab(-0.75, -0.25, spacing, rng),
        _slab(-0.25, 0.25, spacing, rng),
        _slab(0.25, 0.75, spacing, rng),
    ]
    means = np.concatenate([pts for pts, _ in slabs])
    part = np.concatenate(
        [np.full(len(slabs[0][0]), 1), np.zeros(len(slabs[1][0]), int), np.full(len(slabs[2][0]), 2)]
    )
    n = len(means)
    cloud = GaussianCloud(
        means=means, quats=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        scales=np.tile([0.6 * spacing, 0.6 * spacing, 0.002], (n, 1)), opacities=np.full(n, 0.95),
        colors=np.concatenate([col for _, col in slabs]), point_index=np.arange(n),
    )  # fmt: skip
    fx = 45.0
    K = np.array([[fx, 0.0, (WIDTH - 1) / 2], [0.0, fx, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])
    world2cam = look_at(eye=(-0.3, -0.5, 0.5), target=(0.0, 0.0, 2.0), up=(0.0, -1.0, 0.0))
    camera = Camera(K=K, world2cam=world2cam, width=WIDTH, height=HEIGHT)
    n_frames = 6
    angles = np.radians(np.linspace(0.0, 25.0, n_frames))
    # The left door turns about its right edge, the right door the other way about its left edge.
    gt = np.stack([
        [revolute_transform(HINGE_AXIS, np.array([-0.25, 0.0, 2.0]), -a) for a in angles],
        [revolute_transform(HINGE_AXIS, np.array([0.25, 0.0, 2.0]), a) for a in angles],
    ])  # fmt: skip
    tensors = {k: torch.as_tensor(getattr(cloud, k), dtype=torch.float32) for k in ("means", "quats")}
    video, masks, tracks = [], [], []
    track_gaussians = np.flatnonzero(part > 0)[::7]
    for t in range(n_frames):
        m, q = tensors["means"], tensors["quats"]
        world = means[track_gaussians].copy()
        for k in (1, 2):
            pose = gt[k - 1, t]
            m, q = transform_gaussians(
                m, q, torch.as_tensor(pose, dtype=torch.float32), torch.as_tensor(part == k)
            )
            on_k = part[track_gaussians] == k
            world[on_k] = world[on_k] @ pose[:3, :3].T + pose[:3, 3]
        appearance = [
            torch.as_tensor(getattr(cloud, k), dtype=torch.float32) for k in ("scales", "opacities", "colors")
        ]
        out = rasterize(m, q, *appearance, torch.as_tensor(world2cam), torch.as_tensor(K), WIDTH, HEIGHT)
        video.append(np.clip(out.rgb.numpy() * 255 + 0.5, 0, 255).astype(np.uint8))
        masks.append(out.alpha.numpy() > 0.5)
        cam = world @ world2cam[:3, :3].T + world2cam[:3, 3]
        tracks.append(
            np.column_stack([fx * cam[:, 0] / cam[:, 2] + K[0, 2], fx * cam[:, 1] / cam[:, 2] + K[1, 2]])
        )
    sample = SimpleNamespace(
        video=np.stack(video), masks=SimpleNamespace(object=np.stack(masks)), camera=camera
    )
    results = run_stage1_parts(sample, cloud, part, np.stack(tracks), track_gaussians, None, Stage1Config())
    assert len(results) == 2
    for k, result in enumerate(results):
        errors = _errors_deg(result.part_transforms, gt[k])
        assert errors.max() < 2.0, (k, errors)
    # One part: the same as run_stage1.
    single = run_stage1(
        sample, cloud, part == 1, np.stack(tracks), track_gaussians, None, Stage1Config(iterations=5)
    )
    (again,) = run_stage1_parts(
        sample,
        cloud,
        (part == 1).astype(int),
        np.stack(tracks),
        track_gaussians,
        None,
        Stage1Config(iterations=5),
    )
    np.testing.assert_allclose(single.part_transforms, again.part_transforms)


def test_an_implausible_step_is_never_returned(door_scene) -> None:  # noqa: ANN001
    from arthoi_bench.methods.arthoi.stage1 import CloudTensors, optimise_frame

    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    # The last frame (30°) as the target of a frame whose warm start is the rest pose: the tracks pull
    # the door 30° in one step, beyond max_step_deg.
    tensors, dyn, rest = (
        CloudTensors.from_cloud(cloud),
        torch.as_tensor(is_dynamic),
        torch.eye(4, dtype=torch.float64),
    )
    turned = {}
    for limit in (10.0, 180.0):
        pose, _ = optimise_frame(
            1, tensors, dyn, sample.video[-1], sample.masks.object[-1], tracks[-1], track_gaussians, pairs,
            rest, None, sample.camera, Stage1Config(max_step_deg=limit),
        )  # fmt: skip
        turned[limit] = np.degrees(geodesic_angle(pose[:3, :3].numpy(), np.eye(3)))
    assert turned[10.0] <= 10.0 + 1e-6 and turned[180.0] > 15.0, turned


def test_track_refresher_reseeds_a_part_whose_tracks_died(door_scene) -> None:  # noqa: ANN001
    from arthoi_bench.geometry.camera import project_points
    from arthoi_bench.methods.arthoi.track_refresh import TrackRefresher
    from arthoi_bench.methods.common.point_tracking import LucasKanadeTracker

    sample, cloud, is_dynamic, tracks, track_gaussians, _, gt = door_scene
    part = is_dynamic.astype(np.int64)
    dead = tracks.copy()
    dead[2:] = np.nan  # every door track lost from frame 2 on
    camera = sample.camera
    refresher = TrackRefresher(
        sample.video, sample.masks.object, camera.K, camera.world2cam, cloud, part,
        LucasKanadeTracker(win_size=7, levels=2), dead, track_gaussians, n_points=60,
    )  # fmt: skip
    assert refresher(0, gt[:1, 0]) is None  # all alive at frame 1
    update = refresher(1, gt[None, 1])
    assert update is not None
    new_tracks, new_gaussians = update
    n_old = len(track_gaussians)
    added = new_tracks[:, n_old:]
    assert added.shape[1] == refresher.n_added[0] > 20
    assert np.isnan(added[0]).all() and np.isfinite(added[1]).all()
    assert is_dynamic[new_gaussians[n_old:]].all()
    np.testing.assert_array_equal(new_tracks[:, :n_old], dead, strict=True)
    # Bound through the true pose, the new tracks follow their Gaussians' true projections.
    for t in range(1, len(gt)):
        world = cloud.means[new_gaussians[n_old:]] @ gt[t, :3, :3].T + gt[t, :3, 3]
        uv, _ = project_points(world, camera.K, camera.world2cam)
        alive = np.isfinite(added[t]).all(axis=1)
        assert alive.mean() > 0.5, t
        error = np.linalg.norm(added[t, alive] - uv[alive], axis=1)
        assert np.median(error) < 1.0, (t, np.median(error))
    assert refresher(2, gt[None, 2]) is None  # enough live tracks again
    assert refresher.n_refreshed.tolist() == [1]


def test_track_refresher_culls_tracks_far_from_their_gaussian(door_scene) -> None:  # noqa: ANN001
    from arthoi_bench.geometry.camera import project_points
    from arthoi_bench.methods.arthoi.track_refresh import TrackRefresher
    from arthoi_bench.methods.common.point_tracking import LucasKanadeTracker

    sample, cloud, is_dynamic, tracks, track_gaussians, _, gt = door_scene
    camera = sample.camera
    on_door = np.flatnonzero((track_gaussians >= 0) & is_dynamic[np.maximum(track_gaussians, 0)])
    # Exact tracks of the door's Gaussians under the true poses, then a third of them pushed 5 px off at
    # frame 2 (and after), another third 1.5 px off.
    exact = tracks.copy()
    for t in range(len(gt)):
        world = cloud.means[track_gaussians[on_door]] @ gt[t, :3, :3].T + gt[t, :3, 3]
        exact[t, on_door], _ = project_points(world, camera.K, camera.world2cam)
    far, near = on_door[0::3], on_door[1::3]
    shifted = exact.copy()
    shifted[2:, far] += [5.0, 0.0]
    shifted[2:, near] += [0.0, 1.5]

    def refresher(cull_px: float) -> TrackRefresher:
        return TrackRefresher(
            sample.video, sample.masks.object, camera.K, camera.world2cam, cloud, is_dynamic.astype(np.int64),
            LucasKanadeTracker(win_size=7, levels=2), shifted, track_gaussians, n_points=60, fraction=0.0,
            cull_px=cull_px,
        )  # fmt: skip

    culling = refresher(3.0)
    assert culling(1, gt[None, 1]) is None and culling.n_culled.tolist() == [0]  # nothing off at frame 1
    update = culling(2, gt[None, 2])
    assert update is not None and update[0] is culling.tracks and culling.n_culled.tolist() == [len(far)]
    assert np.isnan(culling.tracks[3:, far]).all() and np.isfinite(culling.tracks[2, far]).all()
    assert np.isfinite(shifted[3:, far]).all()  # the caller's array is left as it was
    assert np.isfinite(culling.tracks[3:, near]).all()  # within 3 px: kept
    keeping = refresher(0.0)  # off: the tracks stay as they were
    keeping(2, gt[None, 2])
    np.testing.assert_array_equal(keeping.tracks, shifted)


def test_stage1_calls_refresh_after_every_frame_and_uses_its_tracks(door_scene) -> None:  # noqa: ANN001
    sample, cloud, is_dynamic, tracks, track_gaussians, _, gt = door_scene
    shifted = tracks + np.array([6.0, 0.0])  # tracks 6 px off: they must pull the estimate away
    calls: list[tuple[int, tuple[int, ...]]] = []

    def refresh(t: int, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        calls.append((t, poses.shape))
        return (shifted, track_gaussians) if t == 3 else None

    config = Stage1Config()
    plain = run_stage1_parts_one(sample, cloud, is_dynamic, tracks, track_gaussians, config, None)
    refreshed = run_stage1_parts_one(sample, cloud, is_dynamic, tracks, track_gaussians, config, refresh)
    assert calls == [(t, (1, 4, 4)) for t in range(1, len(gt))]
    np.testing.assert_allclose(refreshed.part_transforms[:4], plain.part_transforms[:4])
    assert _errors_deg(plain.part_transforms, gt).max() < 2.0
    moved = geodesic_angle(refreshed.part_transforms[4:, :3, :3], plain.part_transforms[4:, :3, :3])
    assert np.degrees(moved).min() > 1.0
    with pytest.raises(ValueError, match="track_weights"):
        weights = np.ones((len(track_gaussians), 1))
        run_stage1_parts_one(sample, cloud, is_dynamic, tracks, track_gaussians, config, refresh, weights)


def test_stage1_anchor_targets_join_one_frame_only(door_scene) -> None:  # noqa: ANN001
    from arthoi_bench.methods.arthoi.stage1 import run_stage1_parts

    sample, cloud, is_dynamic, tracks, track_gaussians, _, gt = door_scene
    calls: list[tuple[int, tuple[int, ...]]] = []

    def anchor(t: int, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        calls.append((t, poses.shape))
        if t != 3:
            return None
        # Many targets 6 px off at frame 3 only: they pull frame 3 away; later frames recover.
        many = np.repeat(np.arange(len(track_gaussians)), 4)
        return tracks[3][many] + np.array([6.0, 0.0]), np.asarray(track_gaussians)[many]

    config = Stage1Config()
    plain = run_stage1_parts_one(sample, cloud, is_dynamic, tracks, track_gaussians, config, None)
    (anchored,) = run_stage1_parts(sample, cloud, is_dynamic.astype(int), tracks, track_gaussians, None,
                                   config, anchor=anchor)
    assert calls == [(t, (1, 4, 4)) for t in range(1, len(gt))]
    np.testing.assert_allclose(anchored.part_transforms[:3], plain.part_transforms[:3])
    pulled = geodesic_angle(anchored.part_transforms[3, :3, :3], plain.part_transforms[3, :3, :3])
    assert np.degrees(pulled) > 1.0
    assert _errors_deg(anchored.part_transforms[5:], gt[5:]).max() < 3.0  # no lasting effect


def run_stage1_parts_one(sample, cloud, is_dynamic, tracks, gaussians, config, refresh, weights=None):  # noqa: ANN001, ANN201
    from arthoi_bench.methods.arthoi.stage1 import run_stage1_parts

    (result,) = run_stage1_parts(
        sample, cloud, is_dynamic.astype(int), tracks, gaussians, None, config, refresh=refresh,
        track_weights=weights,
    )  # fmt: skip
    return result


def test_crop_to_part_renders_less_but_optimises_the_same(door_scene) -> None:  # noqa: ANN001
    from arthoi_bench.methods.arthoi.stage1 import CloudTensors, _render_grid, optimise_frame

    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    camera = sample.camera
    uv, _ = project_points_np(cloud.means, camera)
    config = Stage1Config(crop_margin_px=2)
    frame, mask = sample.video[1], sample.masks.object[1]
    _, w_obj, h_obj, _, _, n_obj, _, _ = _render_grid(camera, frame, mask, uv, config)
    _, w_part, h_part, _, _, n_part, _, _ = _render_grid(
        camera, sample.video[1], sample.masks.object[1], uv, config, uv[is_dynamic]
    )
    assert w_part * h_part < 0.8 * w_obj * h_obj
    assert n_part == n_obj == w_obj * h_obj
    tensors = CloudTensors.from_cloud(cloud)
    eye = torch.eye(4, dtype=torch.float64)
    outcomes = []
    for crop_to_part in (False, True):
        cfg = Stage1Config(crop_to_part=crop_to_part, early_stop_rel=0.0, iterations=40)
        pose, history = optimise_frame(
            1, tensors, is_dynamic, sample.video[1], sample.masks.object[1], tracks[1], track_gaussians,
            pairs, eye, None, camera, cfg,
        )  # fmt: skip
        outcomes.append((pose.numpy(), np.asarray(history)))
    (pose_obj, hist_obj), (pose_part, hist_part) = outcomes
    assert len(hist_obj) == len(hist_part)
    offset = hist_obj - hist_part  # the static pixels outside the part's box: a constant
    np.testing.assert_allclose(offset, offset[0], atol=1e-6)
    np.testing.assert_allclose(pose_part, pose_obj, atol=1e-5)


def project_points_np(points: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    from arthoi_bench.geometry.camera import project_points

    return project_points(points, camera.K, camera.world2cam)


def test_silhouette_ignores_the_pixels_an_occluder_covers(door_scene) -> None:  # noqa: ANN001
    """A "hand" in front of the door's free edge: the object mask is 0 there, the door is behind it.

    Without the occluder the silhouette term pulls the door out from under the hand (it ends > 5° off);
    with the human mask those pixels say nothing and Stage I follows the door as without a hand.
    """
    from arthoi_bench.geometry.camera import project_points

    sample, cloud, is_dynamic, _, _, pairs, gt = door_scene
    n_frames, height, width = sample.masks.object.shape
    uv, _ = project_points(cloud.means[is_dynamic], sample.camera.K, sample.camera.world2cam)
    hand = np.zeros((n_frames, height, width), dtype=bool)
    u0, v0, v1 = np.percentile(uv[:, 0], 75), *np.percentile(uv[:, 1], [30, 70])
    hand[:, int(v0) : int(v1), int(u0) : int(uv[:, 0].max()) + 4] = True
    video = sample.video.copy()
    video[hand] = 30  # the hand's colour
    masks = SimpleNamespace(object=sample.masks.object & ~hand, human=hand)
    occluded = SimpleNamespace(video=video, masks=masks, camera=sample.camera)
    config = Stage1Config(use_Ltr=False)
    aware = run_stage1(occluded, cloud, is_dynamic, None, None, pairs, config)
    naive = run_stage1(
        occluded, cloud, is_dynamic, None, None, pairs, dataclasses.replace(config, occluder_aware=False)
    )
    assert _errors_deg(aware.part_transforms, gt).max() < 1.5
    assert _errors_deg(naive.part_transforms, gt).max() > 5.0


def test_render_grid_seen_weight_is_the_uncovered_part_of_the_crop(door_scene) -> None:  # noqa: ANN001
    from arthoi_bench.methods.arthoi.stage1 import _render_grid

    sample = door_scene[0]
    height, width = sample.masks.object.shape[1:]
    occluder = np.zeros((height, width), dtype=bool)
    occluder[10:20, 20:30] = True
    uv = np.array([[15.0, 8.0], [50.0, 40.0]])
    config = Stage1Config(crop_margin_px=2)
    K, w, h, _, _, _, seen, _ = _render_grid(
        sample.camera, sample.video[0], sample.masks.object[0], uv, config, None, occluder
    )
    x0, y0 = (
        int(round(sample.camera.K[0, 2] - float(K[0, 2]))),
        int(round(sample.camera.K[1, 2] - float(K[1, 2]))),
    )
    np.testing.assert_array_equal(seen.numpy(), 1.0 - occluder[y0 : y0 + h, x0 : x0 + w])
    half = dataclasses.replace(config, resolution_scale=0.5)
    *_, seen_half, _ = _render_grid(
        sample.camera, sample.video[0], sample.masks.object[0], uv, half, None, occluder
    )
    assert abs(float(seen_half.mean()) - float(seen.mean())) < 0.02  # area-resampled: the same share
    *_, no_occluder, _ = _render_grid(sample.camera, sample.video[0], sample.masks.object[0], uv, config)
    assert bool((no_occluder == 1).all())


# ------------------------------------------------------------------------------------------ joint_opt
def test_joint_stage_recovers_the_door_over_all_frames_at_once(door_scene) -> None:  # noqa: ANN001
    """The joint_opt ablation's one-stage optimisation (no human here): all frames from the identity."""
    from arthoi_bench.methods.arthoi.joint_stage import run_joint_stage
    from arthoi_bench.methods.arthoi.method import SPEC, TrackBinding
    from arthoi_bench.runner import Context

    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    scene = SimpleNamespace(
        id="door", video=sample.video, n_frames=len(gt), camera=sample.camera, pose_prior=None,
        masks=SimpleNamespace(object=sample.masks.object, human=None),
    )  # fmt: skip
    binding = TrackBinding(tracks, track_gaussians, len(track_gaussians), len(track_gaussians))
    config = SPEC.resolve_config("joint_opt", {"joint_iterations": "120", "human_batch_frames": "0"})
    assert config.joint_opt
    out = run_joint_stage(scene, cloud, is_dynamic.astype(np.int64), binding, pairs, config, Context(seed=0))
    assert out.part_transforms.shape == (2, len(gt), 4, 4) and out.motion is None and out.targets is None
    np.testing.assert_allclose(out.part_transforms[:, 0], np.broadcast_to(np.eye(4), (2, 4, 4)))
    np.testing.assert_allclose(out.part_transforms[0], np.broadcast_to(np.eye(4), (len(gt), 4, 4)))
    errors = _errors_deg(out.part_transforms[1], gt)
    print("joint stage errors (deg):", np.round(errors, 2))
    # From the identity (errors 0 … 30°, mean 15°) every frame moves most of the way in 120 steps; Stage I
    # (per frame, warm-started) does better on this scene (< 2°): the reason the paper decouples.
    assert errors.max() < 7.5 and errors.mean() < 4.0, errors
    assert len(out.loss_curve) == 120 and out.loss_curve[-1] < 0.2 * out.loss_curve[0]


def test_posed_points_and_part_poses_have_known_values() -> None:
    from arthoi_bench.methods.arthoi.joint_stage import _posed_points, part_poses

    omega = torch.tensor([[0.0, 0.0, np.pi / 2], [0.0, 0.0, 0.0]], dtype=torch.float64)
    v = torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], dtype=torch.float64)
    centroid = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    poses = part_poses(omega, v, centroid)  # a quarter turn about z through (1, 0, 0); a shift
    point = torch.tensor([2.0, 0.0, 0.0, 1.0], dtype=torch.float64)
    np.testing.assert_allclose((poses @ point)[:, :3].numpy(), [[1.0, 1.0, 0.0], [2.1, 0.0, 0.0]], atol=1e-12)
    points = torch.tensor([[2.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    two_parts = torch.stack([poses, poses.flip(0)])  # part 2 has the frames swapped
    out = _posed_points(points, np.array([1, 2]), two_parts).numpy()
    np.testing.assert_allclose(out[0], [[1.0, 1.0, 0.0], [0.1, 0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(out[1], [[2.1, 0.0, 0.0], [1.0, -1.0, 1.0]], atol=1e-12)


def _frame_tensors(cloud: GaussianCloud, is_dynamic: np.ndarray, camera: Camera):  # noqa: ANN202
    """Stage I's inputs for one frame's losses: tensors, dynamic mask, world2cam, K, the centres' pixels."""
    from arthoi_bench.methods.arthoi.stage1 import CloudTensors

    world2cam = torch.as_tensor(np.asarray(camera.world2cam), dtype=torch.float64)
    k_full = torch.as_tensor(np.asarray(camera.K), dtype=torch.float64)
    uv, _ = project_points_np(cloud.means, camera)
    return CloudTensors.from_cloud(cloud), torch.as_tensor(is_dynamic), world2cam, k_full, uv


def test_image_sums_count_video_pixels(door_scene) -> None:  # noqa: ANN001
    """``image_sums``: L_r^o is the box mean times the box's pixel count, and the same at half resolution."""
    from arthoi_bench.methods.arthoi.stage1 import frame_terms, object_frame_loss

    sample, cloud, is_dynamic, _, _, _, gt = door_scene
    camera = sample.camera
    tensors, dyn, world2cam, k_full, uv = _frame_tensors(cloud, is_dynamic, camera)
    t = len(gt) - 1
    pose = torch.eye(4, dtype=torch.float64)  # the rest pose against the last (turned) frame: a large loss

    def loss(**overrides: object) -> float:
        config = Stage1Config(use_Ltr=False, use_La=False, **overrides)  # type: ignore[arg-type]
        terms = frame_terms(
            tensors, dyn, sample.video[t], sample.masks.object[t], None, None, None, None, camera, config, uv,
        )  # fmt: skip
        value = object_frame_loss(pose, tensors, dyn, tensors.colors, terms, world2cam, k_full, config)
        return float(value), terms.n_pixels

    summed, n_pixels = loss(beta_silhouette=0.0, image_sums=True)
    mean, _ = loss(beta_silhouette=0.0, image_sums=False)
    assert summed > 0
    np.testing.assert_allclose(summed, 3 * n_pixels * mean, rtol=1e-5)
    silhouette_sum = loss(beta_silhouette=1.0, image_sums=True)[0] - summed
    silhouette_mean = loss(beta_silhouette=1.0, image_sums=False)[0] - mean
    np.testing.assert_allclose(silhouette_sum, n_pixels * silhouette_mean, rtol=1e-4)
    half = loss(resolution_scale=0.5, image_sums=True)[0]
    full = loss(image_sums=True)[0]
    # In video pixels: counted in render pixels the half-resolution sum would be a quarter. (Not equal:
    # the half-resolution target and render are smoother, their squared differences smaller.)
    assert 0.6 < half / full < 1.4


def test_presolve_reaches_the_tracks_pose_without_rendering(door_scene) -> None:  # noqa: ANN001
    """From a warm start 4° behind, the render-free presolve lands on the door (exact tracks)."""
    from arthoi_bench.methods.arthoi.stage1 import _presolve, frame_terms, render_free_loss

    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    camera = sample.camera
    tensors, dyn, world2cam, k_full, uv = _frame_tensors(cloud, is_dynamic, camera)
    t = 3
    start = torch.as_tensor(revolute_transform(HINGE_AXIS, HINGE_PIVOT, np.radians(15.0 - 4.0)))
    assert _errors_deg(start.numpy()[None], gt[t][None])[0] > 3.9
    config = Stage1Config()
    terms = frame_terms(
        tensors, dyn, sample.video[t], sample.masks.object[t], tracks[t], track_gaussians, None, pairs,
        camera, config, uv,
    )  # fmt: skip
    centroid = tensors.means.to(torch.float64)[dyn].mean(dim=0)
    pose = _presolve(start, centroid, tensors, terms, world2cam, k_full, config, lambda _: None)
    assert _errors_deg(pose.numpy()[None], gt[t][None])[0] < 0.5
    before = float(render_free_loss(start, tensors, terms, world2cam, k_full, config))
    after = float(render_free_loss(pose, tensors, terms, world2cam, k_full, config))
    assert after < 0.01 * before
    # No iterations: the start itself comes back.
    assert _presolve(start, centroid, tensors, terms, world2cam, k_full, Stage1Config(presolve_iterations=0),
                     lambda _: None) is start  # fmt: skip


def test_presolve_keeps_the_answer_with_fewer_rendered_iterations(door_scene) -> None:  # noqa: ANN001
    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    with_presolve = run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, pairs, Stage1Config())
    without = run_stage1(
        sample, cloud, is_dynamic, tracks, track_gaussians, pairs, Stage1Config(presolve_iterations=0)
    )
    assert _errors_deg(with_presolve.part_transforms, gt).max() < 2.0
    apart = geodesic_angle(with_presolve.part_transforms[:, :3, :3], without.part_transforms[:, :3, :3])
    assert np.degrees(apart).max() < 1.0
    rendered = with_presolve.timings["iterations"][1:].sum()
    assert rendered < 0.8 * without.timings["iterations"][1:].sum()


def test_twist_angle_hinge_residual_and_fit_have_known_values() -> None:
    from arthoi_bench.methods.arthoi.stage1 import HingePrior, fit_hinge_prior, hinge_residual, twist_angle

    axis = np.array([0.36, 0.48, 0.8])
    swing_axis = np.cross(axis, [1.0, 0.0, 0.0])
    swing_axis /= np.linalg.norm(swing_axis)
    for theta in (-0.9, 0.0, 0.4, 1.3):
        rotation = axis_angle_to_matrix(swing_axis, 0.3) @ axis_angle_to_matrix(axis, theta)  # swing · twist
        twist = twist_angle(torch.as_tensor(rotation), torch.as_tensor(axis))
        assert float(twist) == pytest.approx(theta, abs=1e-9)

    pivot = np.array([0.2, -0.1, 2.0])
    points = np.random.default_rng(0).normal(size=(50, 3)) * 0.2 + pivot
    prior = HingePrior(torch.as_tensor(axis), torch.as_tensor(pivot), torch.as_tensor(points))
    on_hinge = revolute_transform(axis, pivot, 0.7)
    assert float(hinge_residual(torch.as_tensor(on_hinge), prior)) == pytest.approx(0.0, abs=1e-20)
    shifted = on_hinge.copy()
    shifted[:3, 3] += [0.03, 0.0, -0.04]  # a translation leaves the twist, and every point 5 cm off
    assert float(hinge_residual(torch.as_tensor(shifted), prior)) == pytest.approx(0.05**2, rel=1e-9)
    # With a margin only what lies beyond it counts: 5 cm off with a 3 cm margin is (2 cm)², 6 cm nothing.
    assert float(hinge_residual(torch.as_tensor(shifted), prior, 0.03)) == pytest.approx(0.02**2, rel=1e-9)
    assert float(hinge_residual(torch.as_tensor(shifted), prior, 0.06)) == 0.0
    pose = torch.as_tensor(on_hinge).requires_grad_(True)
    hinge_residual(pose, prior, 0.03).backward()  # exactly on the hinge: a finite (zero) gradient
    assert torch.isfinite(pose.grad).all() and float(pose.grad.abs().max()) == 0.0

    config = Stage1Config(joint_prior=True, joint_prior_min_deg=15.0)
    part = torch.as_tensor(points)
    small = torch.as_tensor(np.stack([revolute_transform(axis, pivot, a) for a in np.radians([0, 5, 10])]))
    assert fit_hinge_prior(small, part, config) is None  # not yet turned 15°
    turned = torch.as_tensor(np.stack([revolute_transform(axis, pivot, a) for a in np.radians([0, 10, 20])]))
    fitted = fit_hinge_prior(turned, part, config)
    assert fitted is not None
    assert abs(float(fitted.axis.numpy() @ axis)) == pytest.approx(1.0, abs=1e-9)
    off_line = np.cross(fitted.pivot.numpy() - pivot, axis)
    assert np.linalg.norm(off_line) < 1e-9
    slide = np.tile(np.eye(4), (3, 1, 1))
    slide[:, :3, 3] = np.outer([0.0, 0.1, 0.2], axis)
    assert fit_hinge_prior(torch.as_tensor(slide), part, config) is None  # no rotation: no hinge


def test_joint_prior_holds_the_door_on_its_hinge_against_tilted_tracks() -> None:
    """From frame 4 on the tracks say the door also tilts about a horizontal axis (2° per frame); the
    joint prior, fitted to frames 0–3, keeps the estimate closer to the hinge."""
    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = _door_scene()
    from arthoi_bench.geometry.camera import project_points

    tilted = tracks.copy()
    for t in range(4, len(gt)):
        tilt = revolute_transform(np.array([1.0, 0.0, 0.0]), HINGE_PIVOT, np.radians(2.0 * (t - 3)))
        world = cloud.means[track_gaussians] @ (tilt @ gt[t])[:3, :3].T + (tilt @ gt[t])[:3, 3]
        tilted[t], _ = project_points(world, sample.camera.K, sample.camera.world2cam)
    errors = {}
    for on in (False, True):
        config = Stage1Config(joint_prior=on, lambda_j=10.0, joint_prior_min_deg=12.0)
        result = run_stage1(sample, cloud, is_dynamic, tilted, track_gaussians, pairs, config)
        errors[on] = _errors_deg(result.part_transforms, gt)[4:].mean()
        assert result.timings["joint_prior_from"] == (4 if on else -1)
    assert errors[True] < 0.6 * errors[False], errors
    # Without a static base (an object moving as a whole) there is nothing to be jointed to.
    everything = np.ones_like(is_dynamic)
    config = Stage1Config(joint_prior=True, iterations=5, presolve_iterations=5)
    result = run_stage1(sample, cloud, everything, tracks, track_gaussians, None, config)
    assert result.timings["joint_prior_from"] == -1


def test_track_refresher_ends_tracks_on_gaussians_turned_away(door_scene) -> None:  # noqa: ANN001
    from arthoi_bench.geometry.rotations import invert_transform
    from arthoi_bench.methods.arthoi.track_refresh import TrackRefresher
    from arthoi_bench.methods.common.point_tracking import LucasKanadeTracker

    sample, cloud, is_dynamic, tracks, track_gaussians, _, gt = door_scene
    camera = sample.camera
    centre = invert_transform(camera.world2cam)[:3, 3]
    to_camera = centre - cloud.means
    to_camera /= np.linalg.norm(to_camera, axis=1, keepdims=True)
    # Canonical normals such that, at frame 1's pose, the door's Gaussians face the camera, except those
    # of a third of the tracks (turned away) and another third (edge-on: 5° from grazing).
    normals = to_camera @ gt[1, :3, :3]  # rotated by the pose, each points at the camera
    on_door = np.flatnonzero(is_dynamic[track_gaussians])
    away, edge_on = on_door[0::3], on_door[1::3]
    normals[track_gaussians[away]] *= -1
    side = np.cross(normals[track_gaussians[edge_on]], [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    tilt = np.radians(5.0)
    normals[track_gaussians[edge_on]] = np.cos(tilt) * side + np.sin(tilt) * normals[track_gaussians[edge_on]]
    part = is_dynamic.astype(np.int64)

    def refresher(grazing_deg: float, start: np.ndarray) -> TrackRefresher:
        return TrackRefresher(
            sample.video, sample.masks.object, camera.K, camera.world2cam, cloud, part,
            LucasKanadeTracker(win_size=7, levels=2), start, track_gaussians, n_points=60, fraction=0.0,
            normals=normals, grazing_deg=grazing_deg,
        )  # fmt: skip

    facing = refresher(15.0, tracks)
    facing(1, gt[None, 1])
    ended = np.concatenate([away, edge_on])
    assert facing.n_culled.tolist() == [len(ended)]
    assert np.isnan(facing.tracks[2:, ended]).all() and np.isfinite(facing.tracks[1, ended]).all()
    kept = np.setdiff1d(on_door, ended)
    assert np.isfinite(facing.tracks[2:, kept]).all()
    off = refresher(0.0, tracks)  # off
    assert off(1, gt[None, 1]) is None and off.n_culled.tolist() == [0]
    # Re-seeding binds no track to a Gaussian turned away: with every door Gaussian turned away, none.
    dead = tracks.copy()
    dead[2:] = np.nan
    normals[is_dynamic] = -(to_camera @ gt[1, :3, :3])[is_dynamic]
    none_bound = TrackRefresher(
        sample.video, sample.masks.object, camera.K, camera.world2cam, cloud, part,
        LucasKanadeTracker(win_size=7, levels=2), dead, track_gaussians, n_points=60, normals=normals,
        grazing_deg=15.0,
    )  # fmt: skip
    none_bound(1, gt[None, 1])
    assert none_bound.n_added.tolist() == [0]


def test_a_part_with_too_few_tracks_keeps_its_last_pose(door_scene) -> None:  # noqa: ANN001
    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    few = tracks.copy()
    few[4:, 5:] = np.nan  # five tracks left from frame 4 on
    held = run_stage1(
        sample, cloud, is_dynamic, few, track_gaussians, pairs, Stage1Config(min_part_tracks=6)
    )
    assert held.timings["held"].tolist() == [False] * 4 + [True] * (len(gt) - 4)
    for t in range(4, len(gt)):
        np.testing.assert_array_equal(held.part_transforms[t], held.part_transforms[3])
    assert (held.timings["iterations"][4:] == 0).all()
    free = run_stage1(sample, cloud, is_dynamic, few, track_gaussians, pairs, Stage1Config(min_part_tracks=5))
    assert not free.timings["held"].any()
    assert _errors_deg(free.part_transforms, gt)[4:].max() < _errors_deg(held.part_transforms, gt)[4:].max()


def test_hinge_search_finds_the_angle_the_silhouette_shows(door_scene) -> None:  # noqa: ANN001
    from arthoi_bench.methods.arthoi.stage1 import CloudTensors, HingePrior, relocalise_on_hinge

    sample, cloud, is_dynamic, _, _, _, gt = door_scene
    t = len(gt) - 1  # the door at 30°
    means = torch.as_tensor(cloud.means)
    prior = HingePrior(torch.as_tensor(HINGE_AXIS), torch.as_tensor(HINGE_PIVOT), means)
    tensors, part = CloudTensors.from_cloud(cloud), torch.as_tensor(is_dynamic)
    config = Stage1Config(relocalise_range_deg=30.0, relocalise_step_deg=2.0, relocalise_min_gain=0.05)
    mask = sample.masks.object[t]

    def search(solved: np.ndarray, occluder: np.ndarray | None = None, **changes: float):  # noqa: ANN202
        return relocalise_on_hinge(
            tensors, part, torch.as_tensor(solved), prior, mask, occluder, sample.camera,
            dataclasses.replace(config, **changes),
        )  # fmt: skip

    lagging = revolute_transform(HINGE_AXIS, HINGE_PIVOT, np.radians(12.0))
    found = search(lagging)
    assert found.taken and found.iou_best > found.iou_solved + 0.05
    assert found.angle_deg == pytest.approx(30.0, abs=0.5)
    assert _errors_deg(found.pose.numpy()[None], gt[t][None])[0] < 0.5
    # At the true pose nothing better is found; a gain no search can reach keeps the solved pose.
    assert not search(gt[t]).taken
    kept = search(lagging, relocalise_min_gain=1.0)
    assert not kept.taken and np.array_equal(kept.pose.numpy(), lagging)
    # An occluder across the middle rows: its pixels say nothing, the rest still finds the angle.
    occluder = np.zeros_like(mask)
    occluder[HEIGHT // 2 - 4 : HEIGHT // 2 + 4] = True
    hidden = search(lagging, occluder)
    assert hidden.taken and hidden.angle_deg == pytest.approx(30.0, abs=1.0)


def test_a_held_part_is_relocalised_along_its_hinge(door_scene) -> None:  # noqa: ANN001
    """Tracks die at frame 4 (the door held where it was); with the hinge fitted to frames 0–3 the search
    follows the silhouette to 30°. In this 64 × 48 scene a 5° step (one frame) is an IoU gain of 0.03."""
    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    few = tracks.copy()
    few[4:] = np.nan
    config = Stage1Config(
        min_part_tracks=6, joint_prior=True, joint_prior_min_deg=12.0, relocalise_min_gain=0.02
    )
    held = run_stage1(sample, cloud, is_dynamic, few, track_gaussians, pairs, config)
    assert held.timings["held"][4:].all() and not held.timings["relocalised"].any()
    searching = dataclasses.replace(config, hinge_relocalise=True)
    moved = run_stage1(sample, cloud, is_dynamic, few, track_gaussians, pairs, searching)
    assert moved.timings["held"][4:].all()
    assert moved.timings["relocalised"][4:].all() and not moved.timings["relocalised"][:4].any()
    assert _errors_deg(moved.part_transforms, gt)[4:].max() < 1.0
    assert _errors_deg(held.part_transforms, gt)[-1] > 10.0


def test_frame0_tracks_veto_a_search_the_silhouette_misleads(door_scene) -> None:  # noqa: ANN001
    """From frame 4 the masks show the door still at 10° (as a model with holes would mislead the
    silhouette); the exact frame-0 tracks keep the estimate, unless they are too few to veto. In this
    64 × 48 scene 5° moves the middle of the door by under 1 px: the tracks are exact, the veto 0.3 px."""
    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    masks = sample.masks.object.copy()
    masks[4:] = masks[2]
    misleading = SimpleNamespace(
        video=sample.video, masks=SimpleNamespace(object=masks), camera=sample.camera
    )
    config = Stage1Config(
        joint_prior=True, joint_prior_min_deg=8.0, hinge_relocalise=True, relocalise_track_share=2.0,
        relocalise_min_gain=0.02, relocalise_track_px=0.3,
    )  # fmt: skip
    kept = run_stage1(misleading, cloud, is_dynamic, tracks, track_gaussians, pairs, config)
    assert kept.timings["relocalise_vetoed"].any() and not kept.timings["relocalised"].any()
    assert _errors_deg(kept.part_transforms, gt).max() < 1.0
    unchecked = dataclasses.replace(config, relocalise_check_tracks=10_000)
    misled = run_stage1(misleading, cloud, is_dynamic, tracks, track_gaussians, pairs, unchecked)
    assert misled.timings["relocalised"].any() and not misled.timings["relocalise_vetoed"].any()
    assert _errors_deg(misled.part_transforms, gt).max() > 5.0
    # With every frame-0 track alive (and the part not held) the default share searches no frame.
    untouched = run_stage1(
        misleading, cloud, is_dynamic, tracks, track_gaussians, pairs,
        dataclasses.replace(unchecked, relocalise_track_share=0.5),
    )  # fmt: skip
    assert np.isnan(untouched.timings["search_iou"]).all() and not untouched.timings["relocalised"].any()


def test_part_pixel_score_leaves_out_what_the_rest_of_the_object_covers(door_scene) -> None:  # noqa: ANN001
    """``relocalise_part_pixels``: the static slab's pixels score the same under every door pose, so
    leaving them out lowers a lagging pose's IoU (the true pose still scores 1) and the search still
    finds the angle."""
    from arthoi_bench.methods.arthoi.stage1 import (
        CloudTensors,
        HingePrior,
        relocalise_on_hinge,
        silhouette_scorer,
    )

    sample, cloud, is_dynamic, _, _, _, gt = door_scene
    t = len(gt) - 1  # the door at 30°
    tensors, part = CloudTensors.from_cloud(cloud), torch.as_tensor(is_dynamic)
    lagging = torch.as_tensor(revolute_transform(HINGE_AXIS, HINGE_PIVOT, np.radians(12.0)))
    truth = torch.as_tensor(gt[t])
    mask = sample.masks.object[t]
    scores = {}
    for part_pixels in (False, True):
        config = Stage1Config(relocalise_part_pixels=part_pixels)
        iou = silhouette_scorer(tensors, part, [lagging, truth], mask, None, sample.camera, config)
        scores[part_pixels] = (iou(lagging), iou(truth))
    assert scores[False][1] == pytest.approx(1.0) and scores[True][1] == pytest.approx(1.0)
    assert scores[True][0] < scores[False][0] - 0.05
    means = torch.as_tensor(cloud.means)
    prior = HingePrior(torch.as_tensor(HINGE_AXIS), torch.as_tensor(HINGE_PIVOT), means)
    config = Stage1Config(relocalise_part_pixels=True, relocalise_min_gain=0.05)
    found = relocalise_on_hinge(tensors, part, lagging, prior, mask, None, sample.camera, config)
    assert found.taken and found.angle_deg == pytest.approx(30.0, abs=0.5)


def test_translation_only_keeps_the_rotation_and_hinge_projection_puts_poses_on_the_hinge(
    door_scene,  # noqa: ANN001
) -> None:
    """``translation_only``: every pose keeps the identity rotation. ``hinge_project_deg``: from the
    threshold on, each pose is a rotation about the fitted hinge line (a screw of zero pitch, its
    translation a rotation's about a point on the axis), as no free 6-DoF solve gives exactly."""
    from arthoi_bench.methods.arthoi.stage1 import fit_hinge_prior, hinge_residual

    sample, cloud, is_dynamic, tracks, track_gaussians, pairs, gt = door_scene
    slid = run_stage1(
        sample, cloud, is_dynamic, tracks, track_gaussians, pairs, Stage1Config(translation_only=True)
    )
    identity = np.broadcast_to(np.eye(3), (len(gt), 3, 3))
    np.testing.assert_array_equal(slid.part_transforms[:, :3, :3], identity)
    assert np.abs(slid.part_transforms[1:, :3, 3]).max() > 1e-4  # the translation did move

    config = Stage1Config(joint_prior=True, joint_prior_min_deg=8.0)
    free = run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, pairs, config)
    projected_config = dataclasses.replace(config, hinge_project_deg=8.0)
    projected = run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, pairs, projected_config)
    on_hinge = projected.timings["hinge_projected"]
    assert on_hinge.any() and not free.timings["hinge_projected"].any()
    assert _errors_deg(projected.part_transforms, gt).max() < 1.0

    def off_hinge(poses: np.ndarray, t: int) -> float:
        """Mean distance (m) of the door's points from the rotation about the hinge fitted to frames < t."""
        prior = fit_hinge_prior(
            torch.as_tensor(poses[:t]), torch.as_tensor(cloud.means[is_dynamic]), config
        )
        return float(hinge_residual(torch.as_tensor(poses[t]), prior)) ** 0.5

    frames = np.flatnonzero(on_hinge)
    assert max(off_hinge(projected.part_transforms, t) for t in frames) < 1e-9
    assert max(off_hinge(free.part_transforms, t) for t in frames) > 1e-6


def test_box_axes_and_hinge_snapping_have_known_values() -> None:
    from arthoi_bench.methods.arthoi.stage1 import box_axes, fit_hinge_prior, snap_axis

    rng = np.random.default_rng(1)
    rotation = axis_angle_to_matrix(np.array([0.3, 0.9, 0.2]) / np.linalg.norm([0.3, 0.9, 0.2]), 0.7)
    slab = rng.uniform(-0.5, 0.5, size=(3000, 3)) * [0.6, 1.0, 0.04]  # a door: 60 × 100 × 4 cm
    strays = rng.uniform(-0.5, 0.5, size=(40, 3)) * [1.2, 1.6, 0.5]  # 1.3 % mislabelled points around it
    points = np.concatenate([slab, strays]) @ rotation.T + [0.1, -0.2, 2.0]
    edges = box_axes(points)
    np.testing.assert_allclose(edges @ edges.T, np.eye(3), atol=1e-9)

    def worst_edge_deg(found: np.ndarray) -> float:
        angles = np.degrees(np.arccos(np.clip(np.abs(found @ rotation), 0.0, 1.0)))  # (box edge, true edge)
        return float(angles.min(axis=0).max())

    assert worst_edge_deg(edges) < 2.5
    assert worst_edge_deg(box_axes(points, rounds=0)) > 4.0  # the untrimmed box turns to the strays
    # A hinge 6° off the door's vertical edge is turned onto it, with its pivot refitted on the true line.
    hinge = rotation[:, 1]
    pivot = points[:3000].mean(axis=0) + 0.3 * rotation[:, 0]  # the door's side
    tilted = axis_angle_to_matrix(rotation[:, 0], np.radians(6.0)) @ hinge
    assert snap_axis(tilted, edges, 10.0) @ hinge == pytest.approx(1.0, abs=1e-3)
    assert snap_axis(tilted, edges, 3.0) is None
    poses = torch.as_tensor(np.stack([revolute_transform(hinge, pivot, a) for a in np.radians([0, 10, 20])]))
    config = Stage1Config(joint_prior=True, joint_prior_min_deg=15.0, hinge_snap_deg=10.0)
    part = torch.as_tensor(points[:3000])
    wrong_edges = axis_angle_to_matrix(rotation[:, 0], np.radians(6.0)) @ rotation  # all tilted 6° ...
    snapped = fit_hinge_prior(poses, part, config, edge_directions=wrong_edges.T)
    assert snapped is not None  # ... so the exact fit is snapped onto the tilted edge
    assert abs(float(snapped.axis.numpy() @ tilted)) == pytest.approx(1.0, abs=1e-9)
    exact = fit_hinge_prior(poses, part, config, edge_directions=edges)
    assert exact is not None and abs(float(exact.axis.numpy() @ hinge)) == pytest.approx(1.0, abs=1e-3)
    assert np.linalg.norm(np.cross(exact.pivot.numpy() - pivot, hinge)) < 5e-3


def test_box_edge_lines_and_edge_hinge_have_known_values() -> None:
    from arthoi_bench.methods.arthoi.stage1 import (
        HingePrior,
        box_axes,
        box_edge_lines,
        edge_hinge,
        fit_hinge_prior,
        hinge_residual,
        line_residuals,
    )

    rng = np.random.default_rng(2)
    rotation = axis_angle_to_matrix(np.array([0.2, 1.0, 0.1]) / np.linalg.norm([0.2, 1.0, 0.1]), 0.5)
    centre = np.array([0.1, -0.2, 2.0])
    door = rng.uniform(-0.5, 0.5, size=(4000, 3)) * [0.6, 1.0, 0.04] @ rotation.T + centre  # 60 × 100 × 4 cm
    directions, through = box_edge_lines(door, box_axes(door))
    assert directions.shape == through.shape == (12, 3)
    local = (through - centre) @ rotation  # the edges' midpoints in the door's frame
    found = set()
    for group in range(3):  # four edges per box axis, at its corners (1 % trimmed: 1 % of the extent inside)
        rows = slice(4 * group, 4 * group + 4)
        along = int(np.argmax(np.abs(directions[4 * group] @ rotation)))  # box_axes' order is its own
        found.add(along)
        assert np.abs(np.abs(directions[rows] @ rotation[:, along]) - 1.0).max() < 1e-3
        others = [b for b in range(3) if b != along]
        half_extents = np.array([0.3, 0.5, 0.02])[others]
        np.testing.assert_allclose(np.abs(local[rows][:, others]), np.tile(half_extents, (4, 1)), atol=0.015)
        np.testing.assert_allclose(local[rows][:, along], 0.0, atol=0.01)
    assert found == {0, 1, 2}

    hinge = rotation[:, 1]  # the door's vertical edge on its +x side, at its front face
    side = centre + 0.3 * rotation[:, 0] + 0.02 * rotation[:, 2]
    points = torch.as_tensor(door[::16])
    angles = np.radians([0, 10, 20])
    about_edge = torch.as_tensor(np.stack([revolute_transform(hinge, side, a) for a in angles]))
    axis, pivot = edge_hinge(about_edge, points, (directions, through), -hinge)
    assert float(axis @ hinge) == pytest.approx(-1.0, abs=1e-3)  # signed like the fitted axis given
    # The batched residual is hinge_residual's mean over poses, line for line.
    wobbling = about_edge.clone()
    wobbling[1:, :3, :3] = torch.as_tensor(axis_angle_to_matrix(rotation[:, 0], 0.1)) @ wobbling[1:, :3, :3]
    batched = line_residuals(wobbling.numpy(), points.numpy(), directions, through)
    for index in range(12):
        line = HingePrior(torch.as_tensor(directions[index]), torch.as_tensor(through[index]), points)
        looped = float(torch.stack([hinge_residual(pose, line) for pose in wobbling]).mean())
        assert batched[index] == pytest.approx(looped, rel=1e-9, abs=1e-15)
    assert np.linalg.norm(np.cross(pivot - side, hinge)) < 0.01
    # Poses that turn about a line 12 cm inside the door (the least-squares pivot of drifting poses):
    # the plain fit keeps that line, the edge prior takes the nearest edge that explains the motion.
    inside = side - 0.12 * rotation[:, 0]
    drifting = torch.as_tensor(np.stack([revolute_transform(hinge, inside, a) for a in angles]))
    config = Stage1Config(joint_prior=True, joint_prior_min_deg=15.0, hinge_snap_deg=10.0)
    fitted = fit_hinge_prior(drifting, torch.as_tensor(door), config, edge_directions=box_axes(door))
    assert fitted is not None and np.linalg.norm(np.cross(fitted.pivot.numpy() - inside, hinge)) < 1e-3
    lines = (directions, through)
    on_edge = fit_hinge_prior(drifting, torch.as_tensor(door), config, edge_lines=lines)
    assert on_edge is not None and abs(float(on_edge.axis.numpy() @ hinge)) == pytest.approx(1.0, abs=1e-3)
    assert np.linalg.norm(np.cross(on_edge.pivot.numpy() - side, hinge)) < 0.03  # the +x side, either face
    # Not turned far enough: no prior either way.
    assert fit_hinge_prior(drifting[:2], torch.as_tensor(door), config, edge_lines=lines) is None


def test_edge_search_takes_the_door_edge_when_the_fitted_hinge_is_off(door_scene) -> None:  # noqa: ANN001
    """Frames 1–3 carry tracks of a door turning about a line 20 cm inside it (poses that drift put the
    least-squares pivot there), then the tracks die. The hinge fitted to those poses is off by 20 cm;
    the search along it cannot match the silhouette, the one along the door's box edge (2 cm off the
    true hinge, the box being trimmed) can, and with ``hinge_edge_search`` that edge becomes the hinge."""
    sample, cloud, is_dynamic, _, track_gaussians, _, gt = door_scene
    tracks = _turning_tracks(sample, cloud, track_gaussians, len(gt), HINGE_PIVOT + [0.2, 0.0, 0.0])
    config = Stage1Config(
        min_part_tracks=6, joint_prior=True, joint_prior_min_deg=8.0, hinge_relocalise=True,
        relocalise_min_gain=0.02,
    )  # fmt: skip
    fitted = run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, None, config)
    edge = run_stage1(
        sample, cloud, is_dynamic, tracks, track_gaussians, None,
        dataclasses.replace(config, hinge_edge_search=True),
    )  # fmt: skip
    assert fitted.timings["edge_hinge_from"] == -1
    assert 4 <= edge.timings["edge_hinge_from"] < len(gt)
    door = cloud.means[is_dynamic]

    def point_error_m(poses: np.ndarray, t: int) -> float:  # mean distance of the door's points from truth
        moved = door @ poses[t, :3, :3].T + poses[t, :3, 3]
        return float(np.linalg.norm(moved - (door @ gt[t, :3, :3].T + gt[t, :3, 3]), axis=1).mean())

    last = len(gt) - 1
    assert point_error_m(edge.part_transforms, last) < 0.02
    assert point_error_m(fitted.part_transforms, last) > 2 * point_error_m(edge.part_transforms, last)


@pytest.fixture(scope="module")
def drawer_scene():  # noqa: ANN201 - fixture
    return _door_scene(slide_m=0.12)


def test_distinct_axes_and_slide_search_find_the_slide_the_silhouette_shows(drawer_scene) -> None:  # noqa: ANN001
    from arthoi_bench.methods.arthoi.stage1 import CloudTensors, distinct_axes, search_slide, slide_distance

    tilted = np.array([[np.cos(0.05), np.sin(0.05), 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    # Rows of the first set, then the second's more than 5° (lines: signs do not count) from all of them.
    np.testing.assert_array_equal(distinct_axes(tilted, -np.eye(3)), tilted)  # x is 2.9° off the first
    kept = distinct_axes(tilted, -np.eye(3), min_deg=2.0)
    np.testing.assert_array_equal(kept, np.vstack([tilted, [[-1.0, 0.0, 0.0]]]))
    pose = torch.eye(4, dtype=torch.float64)
    pose[:3, 3] = torch.tensor([0.03, 0.04, 0.0])
    assert slide_distance(pose, torch.tensor([1.0, 0.0, 0.0]), torch.zeros(3)) == pytest.approx(0.03)

    sample, cloud, is_dynamic, _, _, _, gt = drawer_scene
    t = len(gt) - 1  # slid 12 cm
    tensors, part = CloudTensors.from_cloud(cloud), torch.as_tensor(is_dynamic)
    config = Stage1Config(slide_range_m=0.15, slide_step_m=0.01)

    def search(solved: np.ndarray, **changes: float):  # noqa: ANN202
        return search_slide(
            tensors, part, torch.as_tensor(solved), np.eye(3), sample.masks.object[t], None, sample.camera,
            dataclasses.replace(config, **changes),
        )  # fmt: skip

    lagging = np.eye(4)
    lagging[0, 3] = 0.04
    found = search(lagging)
    assert found.iou_best > found.iou_solved + 0.05
    np.testing.assert_allclose(found.axis.numpy(), [1.0, 0.0, 0.0])
    assert found.distance == pytest.approx(0.12, abs=0.005)
    np.testing.assert_allclose(found.pose.numpy()[:3, :3], np.eye(3))  # a pure translation
    # A turned solved pose slides from its centroid's place along each axis; the best is still the truth.
    turned = revolute_transform(HINGE_AXIS, HINGE_PIVOT, np.radians(10.0))
    assert search(turned).distance == pytest.approx(0.12, abs=0.005)
    # Out of range: the best is the coarse search's end (0.04 + 0.04) plus at most the fine ¾ step.
    assert 0.08 <= search(lagging, slide_range_m=0.04).distance <= 0.0875 + 1e-9


def test_a_sliding_part_whose_estimate_turns_is_put_onto_its_slide(drawer_scene) -> None:  # noqa: ANN001
    """Frames 1–3 carry tracks of the drawer turning 5° a frame about the hinge line (as poor tracks can
    turn a drawer's estimate), then the tracks die and the part is held. The hinge fitted to those poses
    is searched on frames 4–6 and cannot match the slid silhouette; with ``slide_search`` a slide along
    x does, and from then on every pose, the earlier ones too, is a pure translation along it; not for
    an estimate turned past ``slide_max_turn_deg``."""
    sample, cloud, is_dynamic, _, track_gaussians, _, gt = drawer_scene
    tracks = _turning_tracks(sample, cloud, track_gaussians, len(gt), HINGE_PIVOT)
    config = Stage1Config(
        min_part_tracks=6, joint_prior=True, joint_prior_min_deg=8.0, hinge_relocalise=True,
        relocalise_min_gain=0.02, slide_range_m=0.15,
    )  # fmt: skip
    turning = run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, None, config)
    sliding_config = dataclasses.replace(config, slide_search=True)
    sliding = run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, None, sliding_config)
    assert turning.timings["slide_from"] == -1
    assert _errors_deg(turning.part_transforms, gt).max() > 10.0
    # An estimate that has turned further (15° by frame 4) than slide_max_turn_deg is offered no slide.
    gated_config = dataclasses.replace(sliding_config, slide_max_turn_deg=5.0)
    gated = run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, None, gated_config)
    assert gated.timings["slide_from"] == -1
    assert 4 <= sliding.timings["slide_from"] < len(gt)
    poses = sliding.part_transforms
    np.testing.assert_array_equal(poses[:, :3, :3], np.broadcast_to(np.eye(3), (len(gt), 3, 3)))
    direction = poses[-1, :3, 3] / np.linalg.norm(poses[-1, :3, 3])
    np.testing.assert_allclose(np.cross(poses[1:, :3, 3], direction), 0.0, atol=1e-12)  # one line
    assert abs(direction[0]) > 0.999
    # Frames 4 and 5 are the searched slides; at frame 6 the held pose (frame 5's) is 2 cm short, which
    # in this 64 × 48 scene (0.6 px) gains an IoU of 0.018 only, under relocalise_min_gain.
    np.testing.assert_allclose(poses[4:6, 0, 3], gt[4:6, 0, 3], atol=0.005)
    assert np.linalg.norm(poses[-1, :3, 3] - gt[-1, :3, 3]) < 0.025


@pytest.mark.parametrize(
    ("prompt", "joint"),
    [
        ("The person is opening the drawer.", "prismatic"),
        ("A drawer slides open.", "prismatic"),
        ("A sliding cabinet door opens.", "prismatic"),  # the motion word decides, whatever slides
        ("A fridge door opens.", "revolute"),
        ("Both doors of a cabinet open.", "revolute"),
        ("A laptop lid opens.", "revolute"),
        ("The person is opening the cabinet.", "auto"),  # names no joint
        ("Open the drawer below the door.", "auto"),  # names both
        ("", "auto"),
    ],
)
def test_joint_type_of_prompt_reads_the_joint_the_words_name(prompt: str, joint: str) -> None:
    from arthoi_bench.methods.arthoi.stage1 import joint_type_of_prompt

    assert joint_type_of_prompt(prompt) == joint


def test_a_part_known_to_slide_is_solved_on_the_axis_the_slide_search_finds(drawer_scene) -> None:  # noqa: ANN001
    """``joint_type="prismatic"``: every pose a pure translation, no hinge even where the joint prior is
    on; once the solved pose has moved the part ``slide_commit_m`` and the search's best axis has been the
    same on ``slide_commit_frames`` frames in a row, the part is on that slide (its poses so far too)."""
    sample, cloud, is_dynamic, tracks, track_gaussians, _, gt = drawer_scene  # 2 cm a frame along +x
    config = Stage1Config(
        joint_prior=True, joint_prior_min_deg=8.0, hinge_relocalise=True, slide_range_m=0.15,
        joint_type="prismatic", slide_commit_m=0.03, slide_commit_frames=2,
    )  # fmt: skip
    unturned = np.broadcast_to(np.eye(3), (len(gt), 3, 3))

    def run(**changes: float) -> Stage1Result:
        return run_stage1(
            sample, cloud, is_dynamic, tracks, track_gaussians, None, dataclasses.replace(config, **changes)
        )

    result = run()
    poses = result.part_transforms
    np.testing.assert_array_equal(poses[:, :3, :3], unturned)
    assert result.timings["joint_prior_from"] == -1
    # Moved 4 cm at frame 2 (the first search), the same axis again at frame 3: the slide from there.
    assert result.timings["slide_from"] == 3
    direction = poses[-1, :3, 3] / np.linalg.norm(poses[-1, :3, 3])
    assert abs(direction[0]) > 0.999
    np.testing.assert_allclose(np.cross(poses[1:, :3, 3], direction), 0.0, atol=1e-12)  # one line
    np.testing.assert_allclose(poses[:, 0, 3], gt[:, 0, 3], atol=0.005)
    # One frame's best is not enough with three in a row asked for and five frames of motion above 3 cm
    # left: the slide comes later; a commit distance never reached leaves the part's free translations.
    assert run(slide_commit_frames=3).timings["slide_from"] == 4
    free = run(slide_commit_m=0.5)
    assert free.timings["slide_from"] == -1 and free.timings["joint_prior_from"] == -1
    np.testing.assert_array_equal(free.part_transforms[:, :3, :3], unturned)


def test_a_part_known_to_turn_is_offered_no_slide(drawer_scene) -> None:  # noqa: ANN001
    """``joint_type="revolute"`` switches ``slide_search`` off: the turned estimate stays turning."""
    sample, cloud, is_dynamic, _, track_gaussians, _, gt = drawer_scene
    tracks = _turning_tracks(sample, cloud, track_gaussians, len(gt), HINGE_PIVOT)
    config = Stage1Config(
        min_part_tracks=6, joint_prior=True, joint_prior_min_deg=8.0, hinge_relocalise=True,
        relocalise_min_gain=0.02, slide_range_m=0.15, slide_search=True, joint_type="revolute",
    )  # fmt: skip
    result = run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, None, config)
    assert result.timings["slide_from"] == -1 and result.timings["joint_prior_from"] >= 0
    unknown = dataclasses.replace(config, joint_type="hinged")
    with pytest.raises(ValueError, match="joint_type: 'hinged'"):
        run_stage1(sample, cloud, is_dynamic, tracks, track_gaussians, None, unknown)
