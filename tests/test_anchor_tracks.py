"""Render-anchored L_tr targets (methods/arthoi/anchor_tracks.py).

Scene with a known answer: a textured panel (part 1, a plane at 2 m) in front of a textured wall (part 0).
The "video frame" is a render with the panel turned 8° about an axis through its left edge along the
line of sight (so the turn shows as image motion, up to 3.1 px at the right edge); the estimate given to
the code lags at 0° (the identity). Targets must sit where the *true* pose puts the
Gaussians they are bound to, not where the lagging estimate does.
"""

from __future__ import annotations

import numpy as np
import pytest

from arthoi_bench.geometry.camera import project_points
from arthoi_bench.geometry.rotations import revolute_transform
from arthoi_bench.methods.arthoi.anchor_tracks import RenderAnchor, render_composite
from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud, posed_means
from arthoi_bench.methods.common.point_tracking import LucasKanadeTracker

pytest.importorskip("numba")

FOCAL, WIDTH, HEIGHT = 90.0, 96, 72
K = np.array([[FOCAL, 0.0, (WIDTH - 1) / 2], [0.0, FOCAL, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])
HINGE_X = -0.25  # the panel's left edge, metres
TRUE_POSE = revolute_transform(np.array([0.0, 0.0, 1.0]), np.array([HINGE_X, 0.0, 2.0]), np.radians(8.0))


def _texture(points: np.ndarray, seed: int) -> np.ndarray:
    """Blotchy colours: a sum of random sinusoids of the plane coordinates (smooth at 1-px scale)."""
    rng = np.random.default_rng(seed)
    colours = np.full((len(points), 3), 0.5)
    for _ in range(6):
        freq = rng.uniform(8.0, 25.0, size=2) * rng.choice([-1, 1], size=2)
        phase = rng.uniform(0, 2 * np.pi, size=3)
        colours += 0.08 * np.sin(points[:, :1] * freq[0] + points[:, 1:2] * freq[1] + phase)
    return np.clip(colours, 0.0, 1.0)


def _scene() -> tuple[GaussianCloud, np.ndarray]:
    spacing = 0.008
    xs = np.arange(HINGE_X, 0.25 + 1e-9, spacing)
    ys = np.arange(-0.2, 0.2 + 1e-9, spacing)
    gx, gy = np.meshgrid(xs, ys)
    door = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 2.0)])
    wx, wy = np.meshgrid(np.arange(-0.7, 0.7 + 1e-9, 0.012), np.arange(-0.5, 0.5 + 1e-9, 0.012))
    wall = np.column_stack([wx.ravel(), wy.ravel(), np.full(wx.size, 2.4)])
    means = np.concatenate([door, wall])
    n = len(means)
    sigma = np.concatenate([np.full(len(door), spacing * 0.7), np.full(len(wall), 0.012 * 0.7)])
    cloud = GaussianCloud(
        means=means, quats=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        scales=np.column_stack([sigma, sigma, np.full(n, 1e-3)]), opacities=np.full(n, 0.98),
        colors=np.concatenate([_texture(door, 1), _texture(wall, 2)]), point_index=np.arange(n),
    )  # fmt: skip
    part = np.concatenate([np.ones(len(door), np.int64), np.zeros(len(wall), np.int64)])
    return cloud, part


def _video(cloud: GaussianCloud, part: np.ndarray) -> np.ndarray:
    grey = np.full((HEIGHT, WIDTH, 3), 90, dtype=np.uint8)
    rest = render_composite(cloud, part, np.eye(4)[None], grey, K, np.eye(4))
    moved = render_composite(cloud, part, TRUE_POSE[None], grey, K, np.eye(4))
    return np.stack([rest, moved])


def _true_uv(cloud: GaussianCloud, part: np.ndarray, gaussians: np.ndarray) -> np.ndarray:
    uv, _ = project_points(posed_means(cloud.means, part, TRUE_POSE[None]), K, np.eye(4))
    return uv[gaussians]


def test_render_anchor_targets_follow_the_true_pose_not_the_estimate() -> None:
    cloud, part = _scene()
    video = _video(cloud, part)
    masks = np.ones(video.shape[:3], dtype=bool)
    anchor = RenderAnchor(video, masks, K, np.eye(4), cloud, part, LucasKanadeTracker(win_size=9),
                          n_points=150)
    lagging = anchor(1, np.eye(4)[None])
    assert lagging is not None
    targets, gaussians = lagging
    assert len(gaussians) >= 30 and (part[gaussians] == 1).all()
    assert anchor.n_targets[1] == len(gaussians)
    at_estimate, _ = project_points(cloud.means[gaussians], K, np.eye(4))
    truth = _true_uv(cloud, part, gaussians)
    lag_px = np.linalg.norm(truth - at_estimate, axis=1)
    error_px = np.linalg.norm(targets - truth, axis=1)
    assert np.median(lag_px) > 1.2  # the estimate is visibly off ...
    assert np.median(error_px) < 0.35 * np.median(lag_px)  # ... and the targets are not
    # At the true pose the targets stay where the render already puts the Gaussians.
    exact = anchor(1, TRUE_POSE[None])
    assert exact is not None
    assert np.median(np.linalg.norm(exact[0] - _true_uv(cloud, part, exact[1]), axis=1)) < 0.3
