"""Track re-seeding helpers (methods/arthoi/track_refresh.py): poses of parts and point visibility."""

from __future__ import annotations

import numpy as np

from arthoi_bench.geometry.rotations import revolute_transform
from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud
from arthoi_bench.methods.arthoi.track_refresh import posed_means, render_depth, visible_gaussians

K = np.array([[50.0, 0.0, 31.5], [0.0, 50.0, 23.5], [0.0, 0.0, 1.0]])
WIDTH, HEIGHT = 64, 48


def _plane(z: float, half_width: float, spacing: float) -> np.ndarray:
    xs = np.arange(-half_width, half_width + 1e-9, spacing)
    gx, gy = np.meshgrid(xs, xs * 0.75)
    return np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)])


def _cloud(points: np.ndarray, sigma: float) -> GaussianCloud:
    n = len(points)
    return GaussianCloud(
        means=points, quats=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        scales=np.tile([sigma, sigma, 1e-3], (n, 1)), opacities=np.full(n, 0.95),
        colors=np.full((n, 3), 0.5), point_index=np.arange(n),
    )  # fmt: skip


def test_visible_gaussians_against_a_known_depth_map() -> None:
    depth = np.zeros((HEIGHT, WIDTH))
    depth[:, :32] = 2.0  # a wall at 2 m on the left half, nothing on the right
    points = np.array([
        [-0.5, 0.0, 2.0],    # on the wall
        [-0.5, 0.0, 2.005],  # 5 mm behind it: within the slack
        [-0.5, 0.0, 2.5],    # behind it
        [-0.5, 0.0, 1.5],    # in front of it
        [0.5, 0.0, 2.0],     # where nothing is seen
        [0.0, 0.0, -2.0],    # behind the camera
        [5.0, 0.0, 1.0],     # outside the image
    ])  # fmt: skip
    visible = visible_gaussians(points, depth, K, np.eye(4), 0.01)
    np.testing.assert_array_equal(visible, [True, True, False, True, False, False, False])


def test_render_depth_hides_a_sparse_plane_behind_another() -> None:
    # Front plane at 2 m with centres 1.5 px apart (a centre z-buffer would have holes), back at 3 m.
    front = _plane(2.0, 0.3, 0.06)
    back = _plane(3.0, 0.9, 0.02)
    cloud = _cloud(np.concatenate([front, back]), 0.03)
    static = np.zeros(len(cloud), dtype=int)
    depth = render_depth(cloud, static, np.zeros((0, 4, 4)), K, np.eye(4), WIDTH, HEIGHT)
    visible = visible_gaussians(cloud.means, depth, K, np.eye(4), 0.05)
    assert visible[: len(front)].mean() > 0.95  # (the outermost centres straddle the silhouette)
    back_visible = visible[len(front) :]
    # The front covers |x| < 0.45, |y| < 0.34 at 3 m (plus its Gaussians' footprint).
    behind_front = (np.abs(back[:, 0]) < 0.4) & (np.abs(back[:, 1]) < 0.3)
    beside_front = ((np.abs(back[:, 0]) > 0.6) | (np.abs(back[:, 1]) > 0.5)) & _inside(back)
    assert not back_visible[behind_front].any()
    assert back_visible[beside_front].mean() > 0.95


def test_render_depth_moves_the_parts() -> None:
    front = _plane(2.0, 0.3, 0.03)
    cloud = _cloud(front, 0.02)
    part = np.ones(len(front), dtype=int)
    away = np.eye(4)
    away[2, 3] = 1.0  # one metre further
    depth = render_depth(cloud, part, away[None], K, np.eye(4), WIDTH, HEIGHT)
    seen = depth > 0
    assert seen.sum() > 100
    np.testing.assert_allclose(depth[seen], 3.0, atol=1e-3)


def test_posed_means_moves_each_part_by_its_pose() -> None:
    rng = np.random.default_rng(0)
    means = rng.normal(size=(9, 3))
    part = np.array([0, 1, 2, 0, 1, 2, 0, 1, 2])
    shift = np.eye(4)
    shift[:3, 3] = 0.3
    poses = np.stack([revolute_transform(np.array([0.0, 1.0, 0.0]), np.zeros(3), 0.5), shift])
    moved = posed_means(means, part, poses)
    np.testing.assert_allclose(moved[part == 0], means[part == 0])
    np.testing.assert_allclose(moved[part == 1], means[part == 1] @ poses[0][:3, :3].T)
    np.testing.assert_allclose(moved[part == 2], means[part == 2] + 0.3)


def _inside(points: np.ndarray) -> np.ndarray:
    uv = points[:, :2] / points[:, 2:3] * 50.0 + np.array([31.5, 23.5])
    pixel = np.rint(uv)
    return (pixel[:, 0] >= 1) & (pixel[:, 0] < WIDTH - 1) & (pixel[:, 1] >= 1) & (pixel[:, 1] < HEIGHT - 1)
