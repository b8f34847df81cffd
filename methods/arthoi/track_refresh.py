"""Fresh L_tr tracks for a moving part whose tracks die out (beyond the paper).

The tracks of ``L_tr`` start on the frame-0 object mask and are bound to the Gaussians under them at
frame 0 (:func:`~arthoi_bench.methods.arthoi.method.track_object`). A part that turns far changes its look
(foreshortening, shading) and the tracker loses its tracks: on the two-door cabinet of the default set
one door's 192 tracks fell to 0 within 10 frames once it turned 2.8° per frame, and with nothing to
follow, Stage I's estimate ran away. Tracking that chains frame-to-frame steps keeps them alive but
drifts (median 6–13 px off at the end on both two-door cabinets).

:class:`TrackRefresher` instead re-seeds: after Stage I has solved frame t, a part whose live tracks at
frame t + 1 fall below ``fraction`` of what it had at its last seeding gets new points detected on it at
frame t, bound to the part's Gaussians *visible at frame t under the estimated pose*, and tracked on to
the last frame. The binding inherits the estimate's error at t (this is drift, like any re-seeded
tracker) but it never lets a part go without tracks. Visibility is a depth test against a render of all
Gaussians at their frame-t poses (:func:`render_depth`, :func:`visible_gaussians`).

Frames: canonical = world at frame 0; a part pose maps canonical to world at t; the camera is static
(``world2cam``), so a world point at frame t projects with the frame-0 camera.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from arthoi_bench.geometry.camera import project_points
from arthoi_bench.geometry.rotations import apply_transform
from arthoi_bench.methods.common.point_tracking import PointTracker, sample_track_points

if TYPE_CHECKING:
    from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud

__all__ = ["TrackRefresher", "posed_means", "render_depth", "visible_gaussians"]


def posed_means(means: np.ndarray, part_of_gaussian: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Gaussian centres at frame t: part k's centres moved by ``poses[k − 1]``, part 0 left as is.

    Args:
        means: (N, 3) canonical centres, metres.
        part_of_gaussian: (N,) int part, 0 static, 1 … K moving.
        poses: (K, 4, 4) canonical → world transforms of the moving parts at t.

    Returns:
        (N, 3) world centres at t, metres.
    """
    moved = np.array(means, dtype=np.float64, copy=True)
    for k, pose in enumerate(np.asarray(poses, dtype=np.float64), start=1):
        on_part = part_of_gaussian == k
        moved[on_part] = apply_transform(pose, moved[on_part])
    return moved


def visible_gaussians(
    means_world: np.ndarray, depth: np.ndarray, K: np.ndarray, world2cam: np.ndarray, tolerance_m: float
) -> np.ndarray:
    """Which Gaussian centres lie on the surface a depth map shows.

    A centre is visible when it is in front of the camera, projects inside the image onto a pixel with
    depth, and is at most ``tolerance_m`` behind that depth. With the alpha-normalised depth of a render
    of the same Gaussians (:func:`render_depth`) this is a z-buffer test that has no holes: the
    Gaussians' footprints cover the gaps between their centres, which a z-buffer of the centres would not.

    Args:
        means_world: (N, 3) centres, world metres.
        depth: (H, W) camera-z depth, metres, 0 (or non-finite) where nothing is seen.
        K: (3, 3) intrinsics, pixels.
        world2cam: (4, 4) extrinsics.
        tolerance_m: depth slack, metres (less than the thickness of the thinnest part).

    Returns:
        (N,) bool.
    """
    height, width = depth.shape
    uv, z = project_points(np.asarray(means_world, dtype=np.float64), K, world2cam)
    pixel = np.rint(np.nan_to_num(uv, nan=-1.0)).astype(np.int64)
    inside = (z > 0) & (pixel[:, 0] >= 0) & (pixel[:, 0] < width)
    inside &= (pixel[:, 1] >= 0) & (pixel[:, 1] < height)
    surface = np.zeros(len(z))
    surface[inside] = np.nan_to_num(depth[pixel[inside, 1], pixel[inside, 0]], nan=0.0)
    return inside & (surface > 0) & (z <= surface + tolerance_m)


def render_depth(
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    poses: np.ndarray,
    K: np.ndarray,
    world2cam: np.ndarray,
    width: int,
    height: int,
    backend: str = "auto",
) -> np.ndarray:
    """Alpha-normalised depth of the Gaussians with the moving parts at ``poses``, 0 where alpha < ½.

    Args:
        cloud: canonical Gaussians.
        part_of_gaussian: (N,) int part, 0 static, 1 … K moving.
        poses: (K, 4, 4) canonical → world transforms of the moving parts.
        K: (3, 3) intrinsics.
        world2cam: (4, 4) extrinsics.
        width: image width, pixels.
        height: image height, pixels.
        backend: rasterizer backend.

    Returns:
        (H, W) camera-z depth, metres.
    """
    import torch

    from arthoi_bench.render.gaussians import rasterize, transform_gaussians

    means = torch.as_tensor(cloud.means, dtype=torch.float32)
    quats = torch.as_tensor(cloud.quats, dtype=torch.float32)
    for k, pose in enumerate(np.asarray(poses), start=1):
        on_part = torch.as_tensor(np.asarray(part_of_gaussian) == k)
        means, quats = transform_gaussians(means, quats, torch.as_tensor(pose, dtype=torch.float32), on_part)

    def f32(array: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(array), dtype=torch.float32)

    with torch.no_grad():
        out = rasterize(
            means, quats, f32(cloud.scales), f32(cloud.opacities), f32(cloud.colors), f32(world2cam), f32(K),
            width, height, backend=backend,
        )  # fmt: skip
    depth = out.depth.numpy().astype(np.float64)
    return np.where(out.alpha.numpy() >= 0.5, depth, 0.0)


@dataclass
class TrackRefresher:
    """Re-seeds the L_tr tracks of a part when they thin out (see the module docstring).

    Call it after Stage I has solved frame t with the parts' poses at t; it returns the new track arrays
    when it added tracks (the old ones first, unchanged), else None.

    Attributes:
        video: (T, H, W, 3) uint8 frames.
        object_masks: (T, H, W) bool observed object masks.
        K: (3, 3) intrinsics; ``world2cam``: (4, 4) extrinsics.
        cloud: canonical Gaussians.
        part_of_gaussian: (N,) int part per Gaussian (0 static, 1 … K moving).
        tracker: tracks the new points from t to the last frame.
        tracks: (T, M, 2) current tracks, NaN where lost or not yet seeded.
        track_gaussians: (M,) Gaussian per track, −1 for none.
        n_points: new points detected per re-seeding (at most).
        match_px: a new point binds to the nearest visible Gaussian of the part within this, pixels.
        fraction: re-seed when a part's live tracks at t + 1 fall below this fraction of the count at its
            last seeding.
        min_gap: frames between two re-seedings of one part, at least.
        tolerance_m: depth slack of :func:`visible_gaussians`, metres.
        backend: rasterizer backend of :func:`render_depth`.
        min_distance_px: smallest distance between detected points, pixels.
        n_refreshed: (K,) re-seedings so far per part; ``n_added``: (K,) tracks added per part.
    """

    video: np.ndarray
    object_masks: np.ndarray
    K: np.ndarray
    world2cam: np.ndarray
    cloud: GaussianCloud
    part_of_gaussian: np.ndarray
    tracker: PointTracker
    tracks: np.ndarray
    track_gaussians: np.ndarray
    n_points: int = 200
    match_px: float = 1.5
    fraction: float = 0.5
    min_gap: int = 5
    tolerance_m: float = 0.01
    min_distance_px: float = 2.0
    backend: str = "auto"

    def __post_init__(self) -> None:
        self.part_of_gaussian = np.asarray(self.part_of_gaussian, dtype=np.int64)
        self.track_gaussians = np.asarray(self.track_gaussians, dtype=np.int64)
        self.tracks = np.asarray(self.tracks, dtype=np.float64)
        n_parts = int(self.part_of_gaussian.max()) if len(self.part_of_gaussian) else 0
        part = self._track_parts()
        self._baseline = np.array([int((part == k).sum()) for k in range(1, n_parts + 1)])
        self._last_seed = np.full(n_parts, -self.min_gap, dtype=np.int64)  # may re-seed at once
        self.n_refreshed = np.zeros(n_parts, dtype=np.int64)
        self.n_added = np.zeros(n_parts, dtype=np.int64)

    def _track_parts(self) -> np.ndarray:
        bound = self.track_gaussians >= 0
        part = np.full(len(self.track_gaussians), -1, dtype=np.int64)
        part[bound] = self.part_of_gaussian[self.track_gaussians[bound]]
        return part

    def live_tracks(self, t: int) -> np.ndarray:
        """(K,) tracks alive at frame t bound to each moving part."""
        part = self._track_parts()
        alive = np.isfinite(self.tracks[t]).all(axis=1)
        return np.array([int((alive & (part == k)).sum()) for k in range(1, len(self._baseline) + 1)])

    def __call__(self, t: int, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Re-seed the parts that need it after frame t.

        Args:
            t: the frame just solved.
            poses: (K, 4, 4) canonical → world transforms of the moving parts at t.

        Returns:
            ``(tracks, track_gaussians)`` of shapes (T, M', 2) and (M',) when tracks were added, else None.
        """
        n_frames = len(self.video)
        if t + 1 >= n_frames:
            return None
        live = self.live_tracks(t + 1)
        thinned = live < self.fraction * self._baseline
        rested = t - self._last_seed >= self.min_gap
        due = [int(k) for k in np.flatnonzero(thinned & rested) + 1]
        if not due:
            return None
        height, width = self.object_masks.shape[1:3]
        world = posed_means(self.cloud.means, self.part_of_gaussian, poses)
        depth = render_depth(
            self.cloud, self.part_of_gaussian, poses, self.K, self.world2cam, width, height, self.backend
        )
        visible = visible_gaussians(world, depth, self.K, self.world2cam, self.tolerance_m)
        uv, _ = project_points(world, self.K, self.world2cam)
        added = False
        for k in due:
            self._last_seed[k - 1] = t
            candidates = np.flatnonzero(visible & (self.part_of_gaussian == k))
            new = self._seed(t, k, uv, candidates)
            self._baseline[k - 1] = live[k - 1] + new
            if new:
                self.n_refreshed[k - 1] += 1
                self.n_added[k - 1] += new
                added = True
        return (self.tracks, self.track_gaussians) if added else None

    def _seed(self, t: int, k: int, uv: np.ndarray, candidates: np.ndarray) -> int:
        """Detect, bind and track new points on part k from frame t; returns how many were added."""
        import cv2

        from arthoi_bench.methods.arthoi.flow_segmentation import map_tracks_to_gaussians

        if len(candidates) == 0:
            return 0
        height, width = self.object_masks.shape[1:3]
        pixel = np.rint(uv[candidates]).astype(np.int64)
        inside = (pixel[:, 0] >= 0) & (pixel[:, 0] < width) & (pixel[:, 1] >= 0) & (pixel[:, 1] < height)
        region = np.zeros((height, width), dtype=np.uint8)
        region[pixel[inside, 1], pixel[inside, 0]] = 1
        region = cv2.morphologyEx(region, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)).astype(bool)
        region &= np.asarray(self.object_masks[t], dtype=bool)
        points = sample_track_points(region, self.video[t], self.n_points, min_distance=self.min_distance_px)
        if len(points) == 0:
            return 0
        gaussians = map_tracks_to_gaussians(points, uv, candidates, self.match_px)
        keep = gaussians >= 0
        if not keep.any():
            return 0
        points, gaussians = points[keep], gaussians[keep]
        tracked, seen = self.tracker.track(self.video, points, t, len(self.video) - 1)
        block = np.full((len(self.video), len(points), 2), np.nan)
        block[t:] = np.where(seen[..., None], tracked, np.nan)
        self.tracks = np.concatenate([self.tracks, block], axis=1)
        self.track_gaussians = np.concatenate([self.track_gaussians, gaussians])
        return len(points)
