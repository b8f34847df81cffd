"""Render-anchored L_tr targets: one Lucas–Kanade step from a render of the model into the frame.

Beyond the paper. Stage I's tracks start on the frame-0 mask, are chained through the video and
re-seeded as parts turn away (:mod:`~arthoi_bench.methods.arthoi.track_refresh`); every chained step and
every re-seeding (bound through the estimated pose) adds its error to the next, and nothing in L_tr
says where the part *is* in the image as opposed to how far it moved since the tracks began.

:class:`RenderAnchor` gives every frame t a second set of targets that carry no history: it renders the
object (appearance-fitted colours, composited over frame t) at the warm-start poses of frame t, detects
corners on each moving part's visible surface in that render, binds each to the Gaussian the render
shows there (exact by construction: the render *is* that pose) and tracks it one step from the render
into frame t. Where the warm start is right the step is zero; where it is off, the step is the error
in pixels, with the model's own texture as the template. The targets join frame t's L_tr tracks for
that frame only. Alone they would constrain a planar part's 6-DoF pose poorly (one small step: with the
true pose as warm start such targets alone moved the metaworld door 0.4° and 7 mm when this was first
tried as the *only* targets); beside the chained tracks they pull the estimate back to the image.

Frames: canonical = world at frame 0; the camera is static, so world points at t project with the one
``world2cam``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from arthoi_bench.geometry.camera import project_points
from arthoi_bench.methods.arthoi.object_gaussians import posed_means

if TYPE_CHECKING:
    from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud
    from arthoi_bench.methods.common.point_tracking import LucasKanadeTracker

__all__ = ["RenderAnchor", "render_composite"]


def render_composite(
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    poses: np.ndarray,
    frame: np.ndarray,
    K: np.ndarray,
    world2cam: np.ndarray,
    backend: str = "auto",
) -> np.ndarray:
    """The Gaussians at ``poses`` rendered over ``frame``: (H, W, 3) uint8.

    Args:
        cloud: canonical Gaussians (colours in [0, 1]).
        part_of_gaussian: (N,) int part, 0 static, 1 … K moving.
        poses: (K, 4, 4) canonical → world transforms of the moving parts.
        frame: (H, W, 3) uint8 video frame; shows where the render is transparent (so a corner at the
            object's outline sees the same background in both images).
        K: (3, 3) intrinsics.
        world2cam: (4, 4) extrinsics.
        backend: rasterizer backend.
    """
    import torch

    from arthoi_bench.methods.arthoi.track_refresh import f32, posed_gaussians
    from arthoi_bench.render.gaussians import rasterize

    height, width = frame.shape[:2]
    means, quats = posed_gaussians(cloud, part_of_gaussian, poses)
    with torch.no_grad():
        out = rasterize(
            means, quats, f32(cloud.scales), f32(cloud.opacities), f32(cloud.colors), f32(world2cam),
            f32(K), width, height, backend=backend,
        )  # fmt: skip
    rgb = out.rgb.numpy().astype(np.float64)
    alpha = out.alpha.numpy().astype(np.float64)[..., None]
    composite = 255.0 * rgb + (1.0 - alpha) * np.asarray(frame, dtype=np.float64)
    return np.clip(np.rint(composite), 0, 255).astype(np.uint8)


@dataclass
class RenderAnchor:
    """Per-frame render-to-frame L_tr targets of the moving parts (see the module docstring).

    Call it with frame t and the parts' warm-start poses at t; it returns ``(targets (M, 2), gaussians
    (M,))`` for frame t alone, or None when no part gave a target.

    Attributes:
        video: (T, H, W, 3) uint8 frames.
        object_masks: (T, H, W) bool observed object masks (targets must land inside).
        K: (3, 3) intrinsics; ``world2cam``: (4, 4) extrinsics.
        cloud: canonical Gaussians.
        part_of_gaussian: (N,) int part per Gaussian (0 static, 1 … K moving).
        tracker: its ``prepare`` and ``step`` make the one Lucas–Kanade step (with its forward–backward
            check).
        occluders: (T, H, W) bool pixels to keep targets away from (the human, grown), or None.
        n_points: corners detected per part and frame, at most.
        match_px: a corner binds to the nearest visible Gaussian of its part within this, pixels.
        min_weight_px: a Gaussian counts as seen when its blending weight is at least this
            (:func:`~arthoi_bench.methods.arthoi.track_refresh.part_coverage`).
        min_distance_px: smallest distance between corners, pixels.
        backend: rasterizer backend.
        n_targets: targets given per frame, all parts together (filled as frames are answered).
    """

    video: np.ndarray
    object_masks: np.ndarray
    K: np.ndarray
    world2cam: np.ndarray
    cloud: GaussianCloud
    part_of_gaussian: np.ndarray
    tracker: LucasKanadeTracker
    occluders: np.ndarray | None = None
    n_points: int = 200
    match_px: float = 1.5
    min_weight_px: float = 0.02
    min_distance_px: float = 2.0
    backend: str = "auto"

    def __post_init__(self) -> None:
        self.part_of_gaussian = np.asarray(self.part_of_gaussian, dtype=np.int64)
        self.n_targets = np.zeros(len(self.video), dtype=np.int64)

    def __call__(self, t: int, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Targets at frame t from a render at ``poses`` (K, 4, 4); see the class docstring."""
        from arthoi_bench.methods.arthoi.flow_segmentation import map_tracks_to_gaussians
        from arthoi_bench.methods.arthoi.track_refresh import part_coverage
        from arthoi_bench.methods.common.point_tracking import sample_track_points

        frame = np.asarray(self.video[t])
        height, width = frame.shape[:2]
        coverage = part_coverage(
            self.cloud, self.part_of_gaussian, poses, self.K, self.world2cam, width, height, self.backend
        )
        render = render_composite(
            self.cloud, self.part_of_gaussian, poses, frame, self.K, self.world2cam, self.backend
        )
        uv, _ = project_points(posed_means(self.cloud.means, self.part_of_gaussian, poses), self.K,
                               self.world2cam)
        seen = coverage.gaussian_weight >= self.min_weight_px
        observed = np.asarray(self.object_masks[t], dtype=bool)
        free = np.ones_like(observed) if self.occluders is None else ~np.asarray(self.occluders[t], bool)
        gray_render, gray_frame = self.tracker.prepare(render), self.tracker.prepare(frame)
        targets, gaussians = [], []
        for k in range(1, int(self.part_of_gaussian.max(initial=0)) + 1):
            region = (coverage.part_weight[k] >= 0.5) & observed & free
            if not region.any():
                continue
            points = sample_track_points(region, render, self.n_points, min_distance=self.min_distance_px)
            if len(points) == 0:
                continue
            candidates = np.flatnonzero(seen & (self.part_of_gaussian == k))
            bound = map_tracks_to_gaussians(points, uv, candidates, self.match_px)
            moved, ok = self.tracker.step(gray_render, gray_frame, points)
            rows = np.clip(np.rint(moved[:, 1]).astype(np.int64), 0, height - 1)
            cols = np.clip(np.rint(moved[:, 0]).astype(np.int64), 0, width - 1)
            ok &= (bound >= 0) & observed[rows, cols] & free[rows, cols]
            targets.append(moved[ok])
            gaussians.append(bound[ok])
        n_targets = sum(len(g) for g in gaussians)
        if n_targets == 0:
            return None
        self.n_targets[t] = n_targets
        return np.concatenate(targets), np.concatenate(gaussians)
