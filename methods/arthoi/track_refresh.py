"""Fresh L_tr tracks for a moving part whose tracks die out (beyond the paper).

The tracks of ``L_tr`` start on the frame-0 object mask and are bound to the Gaussians under them at
frame 0 (:func:`~arthoi_bench.methods.arthoi.method.track_object`). A part that turns far changes its
look (foreshortening, shading) and the tracker loses its tracks: on the two-door cabinet of the default
set one door's 192 tracks fell to 0 within 10 frames once it turned 2.8° per frame, and with nothing to
follow, Stage I's estimate ran away. Tracking that chains frame-to-frame
steps keeps them alive but drifts (median 6–13 px off at the end on both two-door cabinets).

:class:`TrackRefresher` instead re-seeds: after Stage I has solved frame t, a part whose live tracks at
frame t + 1 fall below ``fraction`` of what it had at its last seeding gets new points detected on it at
frame t, bound to the part's Gaussians *visible at frame t under the estimated pose*, and tracked on to
the last frame. The binding inherits the estimate's error at t (this is drift, like any re-seeded
tracker) but it never lets a part go without tracks. Where each part is seen, and which of its Gaussians
are, comes from a render of all Gaussians at their frame-t poses (:func:`part_coverage`): points are
detected where the part's blending weight is at least ½ (inside the observed object mask) and bound to
Gaussians that show in the render.

The re-seeded tracks step frame to frame (``StageOptions.track_refresh_stride`` = 1), unlike the frame-0
tracks (stride 10): they only have to last until the next re-seeding, and long steps lose them where a part
turns fast (re-seeded at frame 49 on the two-door cabinet, 189 of 195 were lost by frame 54 with
stride 10). Measured on the two two-door cabinets (mean / max rotation error per door, °): without
re-seeding 11.7 / 177.3 pooled over the sample's doors on the two-door cabinet (one door lost) and 10.9 /
79.3 on the hinge cabinet; with it 1.05 / 3.96 and 2.14 / 8.73 (two-door cabinet), 6.97 / 21.7 and 5.31 /
15.9 (hinge cabinet). The hinge cabinet's doors still lag: small in the image, a further 5° about the
hinge moves their points by 1.4–3 px (median), so a track error of 2 px is several degrees, and each
re-seeding binds at the lagging estimate (the error is about the hinge axis, an under-rotation, not off
it). A depth-threshold visibility test was tried first and failed on the doors seen at a grazing angle.

With ``cull_px`` > 0 the refresher also *ends* tracks (from t + 1 on) that lie further than ``cull_px``
from their Gaussian's projection at the solved pose of frame t: frame-to-frame steps on a face that
turns away drift without failing the forward–backward check (hinge cabinet, ground-truth part labels,
frame 80: door 2's 238 re-seeded tracks lay a median 5.1 px from where the true pose puts their
Gaussians), and under the robust L_tr such tracks still outvote the few good ones. Ended tracks thin the
part out, so re-seeding replaces them with fresh ones.

With ``normals`` and ``grazing_deg`` > 0 it also ends tracks whose Gaussian at the solved pose faces
away from the camera or is seen within ``grazing_deg`` of edge-on, and binds no new track to such a
Gaussian: a door that swings past edge-on turns the face its tracks were on away, and their windows
slide onto the face turning in (on the synth-hoi fridge the estimate then sat at the mirror image of the
true pose, 54° off about the hinge; docs/arthoi.md).

Frames: canonical = world at frame 0; a part pose maps canonical to world at t; the camera is static
(``world2cam``), so a world point at frame t projects with the frame-0 camera.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from arthoi_bench.geometry.camera import project_points
from arthoi_bench.methods.arthoi.object_gaussians import posed_means
from arthoi_bench.methods.common.point_tracking import PointTracker, sample_track_points

if TYPE_CHECKING:
    import torch

    from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud

__all__ = ["PartCoverage", "TrackRefresher", "part_coverage", "posed_gaussians", "seed_tracks"]


@dataclass(frozen=True)
class PartCoverage:
    """What a render of the Gaussians shows of each part.

    Attributes:
        part_weight: (K + 1, H, W) blending weight of each part's Gaussians per pixel (part 0 static);
            summed over the parts it is the render's alpha.
        gaussian_weight: (N,) each Gaussian's total blending weight over the image, in pixels: about the
            number of pixels it shows its colour in; 0 for a Gaussian hidden behind others.
    """

    part_weight: np.ndarray
    gaussian_weight: np.ndarray


def f32(array: np.ndarray) -> torch.Tensor:
    """A float32 torch copy of ``array`` (a copy: inputs may be read-only views)."""
    import torch

    return torch.as_tensor(np.array(array, dtype=np.float32))


def posed_gaussians(
    cloud: GaussianCloud, part_of_gaussian: np.ndarray, poses: np.ndarray
) -> tuple[torch.Tensor, torch.Tensor]:
    """float32 centres (N, 3) and wxyz orientations (N, 4) with part k moved by ``poses[k − 1]``."""
    import torch

    from arthoi_bench.render.gaussians import transform_gaussians

    part = np.asarray(part_of_gaussian, dtype=np.int64)
    means, quats = f32(cloud.means), f32(cloud.quats)
    for k, pose in enumerate(np.asarray(poses), start=1):
        means, quats = transform_gaussians(means, quats, f32(pose), torch.as_tensor(part == k))
    return means, quats


def part_coverage(
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    poses: np.ndarray,
    K: np.ndarray,
    world2cam: np.ndarray,
    width: int,
    height: int,
    backend: str = "auto",
) -> PartCoverage:
    """Render the Gaussians, moving parts at ``poses``, with one-hot part colours; read what is seen.

    The rendered colour of a pixel is then its blending weight per part, and the gradient of the summed
    image with respect to a Gaussian's colour is that Gaussian's blending weight summed over the pixels
    (front-to-back compositing gives a hidden Gaussian none). This is an occlusion test without a depth
    threshold: a z-buffer test against the rendered depth fails on surfaces seen at a grazing angle,
    where a centre's neighbours along the surface are nearer than it at its own pixel (on the hinge
    cabinet's doors at 60–70°, half of the visible Gaussians failed a 1 cm threshold).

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
        The per-part weights per pixel and the per-Gaussian weights.
    """
    import torch

    from arthoi_bench.render.gaussians import rasterize

    part = np.asarray(part_of_gaussian, dtype=np.int64)
    n_labels = int(part.max()) + 1 if len(part) else 1
    means, quats = posed_gaussians(cloud, part, poses)
    part_weight = np.zeros((n_labels, height, width))
    gaussian_weight = np.zeros(len(part))
    for first in range(0, n_labels, 3):  # three labels per render (RGB)
        labels = np.arange(first, min(first + 3, n_labels))
        colours = torch.zeros(len(part), 3)
        for channel, label in enumerate(labels):
            colours[torch.as_tensor(part == label), channel] = 1.0
        colours.requires_grad_(True)
        out = rasterize(
            means, quats, f32(cloud.scales), f32(cloud.opacities), colours, f32(world2cam), f32(K),
            width, height, backend=backend,
        )  # fmt: skip
        (grad,) = torch.autograd.grad(out.rgb.sum(), colours)
        part_weight[labels] = out.rgb.detach().numpy()[..., : len(labels)].transpose(2, 0, 1)
        in_batch = np.isin(part, labels)
        gaussian_weight[in_batch] = grad.numpy()[in_batch, 0]  # every channel carries the same weight
    return PartCoverage(part_weight, gaussian_weight)


def seed_tracks(
    video: np.ndarray,
    t: int,
    region: np.ndarray,
    uv: np.ndarray,
    candidates: np.ndarray,
    tracker: PointTracker,
    n_points: int,
    match_px: float,
    min_distance_px: float = 2.0,
) -> tuple[np.ndarray, np.ndarray]:
    """New tracks: points detected in ``region`` at frame t, bound to Gaussians, tracked to the last frame.

    Args:
        video: (T, H, W, 3) uint8 frames.
        t: the frame the points are detected in.
        region: (H, W) bool where to detect them.
        uv: (N, 2) every Gaussian's projection at frame t, pixels.
        candidates: indices of the Gaussians a point may bind to (the nearest within ``match_px``).
        tracker: tracks them from t on; points it does not see at t itself (e.g. next to the human,
            :class:`~arthoi_bench.methods.common.point_tracking.OccluderAwareTracker`) are dropped.
        n_points: at most this many points.
        match_px: binding distance, pixels.
        min_distance_px: smallest distance between detected points, pixels.

    Returns:
        ``tracks`` (T, M, 2), NaN before t and where lost, and ``gaussians`` (M,) the Gaussian of each.
    """
    from arthoi_bench.methods.arthoi.flow_segmentation import map_tracks_to_gaussians

    n_frames = len(video)
    none = np.zeros((n_frames, 0, 2)), np.zeros(0, dtype=np.int64)
    if len(candidates) == 0 or not np.asarray(region).any():
        return none
    points = sample_track_points(region, video[t], n_points, min_distance=min_distance_px)
    if len(points) == 0:
        return none
    gaussians = map_tracks_to_gaussians(points, uv, np.asarray(candidates, dtype=np.int64), match_px)
    keep = gaussians >= 0
    points, gaussians = points[keep], gaussians[keep]
    if len(points) == 0:
        return none
    tracked, seen = tracker.track(video, points, t, n_frames - 1)
    start = seen[0]
    tracked, seen, gaussians = tracked[:, start], seen[:, start], gaussians[start]
    block = np.full((n_frames, len(gaussians), 2), np.nan)
    block[t:] = np.where(seen[..., None], tracked, np.nan)
    return block, gaussians


@dataclass
class TrackRefresher:
    """Re-seeds the L_tr tracks of a part when they thin out (see the module docstring).

    Call it after Stage I has solved frame t with the parts' poses at t; it returns the new track arrays
    when it added tracks (the old ones first) or ended some, else None. It works on its own copy of the
    tracks it was given.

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
        min_weight_px: a Gaussian counts as seen when its blending weight over the image
            (:func:`part_coverage`) is at least this, pixels. Behind an opaque surface a Gaussian gets
            under 0.015; on a surface seen with up to about nine centres per pixel, more than 0.02.
        backend: rasterizer backend of :func:`part_coverage`.
        min_distance_px: smallest distance between detected points, pixels.
        cull_px: after frame t, end the moving parts' tracks further than this from their Gaussian's
            projection at the solved pose, pixels (0: never).
        normals: (N, 3) canonical outward normals of the Gaussians, or None. With ``grazing_deg`` > 0,
            a moving part's track ends (from t + 1 on) once its Gaussian at the solved pose faces away
            from the camera or is seen within ``grazing_deg`` of edge-on, and no new track is bound
            to such a Gaussian.
        grazing_deg: see ``normals``, degrees (0: off).
        n_refreshed: (K,) re-seedings so far per part; ``n_added``: (K,) tracks added per part;
            ``n_culled``: (K,) tracks ended by ``cull_px`` per part.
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
    min_weight_px: float = 0.02
    min_distance_px: float = 2.0
    backend: str = "auto"
    cull_px: float = 0.0
    normals: np.ndarray | None = None
    grazing_deg: float = 0.0

    def __post_init__(self) -> None:
        self.part_of_gaussian = np.asarray(self.part_of_gaussian, dtype=np.int64)
        self.track_gaussians = np.asarray(self.track_gaussians, dtype=np.int64)
        self.tracks = np.array(self.tracks, dtype=np.float64)  # a copy: culling writes into it
        n_parts = int(self.part_of_gaussian.max()) if len(self.part_of_gaussian) else 0
        part = self._track_parts()
        self._baseline = np.array([int((part == k).sum()) for k in range(1, n_parts + 1)])
        self._last_seed = np.full(n_parts, -self.min_gap, dtype=np.int64)  # may re-seed at once
        self.n_refreshed = np.zeros(n_parts, dtype=np.int64)
        self.n_added = np.zeros(n_parts, dtype=np.int64)
        self.n_culled = np.zeros(n_parts, dtype=np.int64)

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
        posed = self._posed(poses) if self.cull_px > 0 or self._facing_on else None
        culled = self._cull(t, *posed) if posed is not None else 0
        live = self.live_tracks(t + 1)
        thinned = live < self.fraction * self._baseline
        rested = t - self._last_seed >= self.min_gap
        due = [int(k) for k in np.flatnonzero(thinned & rested) + 1]
        if not due:
            return (self.tracks, self.track_gaussians) if culled else None
        height, width = self.object_masks.shape[1:3]
        coverage = part_coverage(
            self.cloud, self.part_of_gaussian, poses, self.K, self.world2cam, width, height, self.backend
        )
        uv, turned = posed if posed is not None else self._posed(poses)
        seen = (coverage.gaussian_weight >= self.min_weight_px) & ~turned
        added = False
        for k in due:
            self._last_seed[k - 1] = t
            region = (coverage.part_weight[k] >= 0.5) & np.asarray(self.object_masks[t], dtype=bool)
            candidates = np.flatnonzero(seen & (self.part_of_gaussian == k))
            new = self._seed(t, region, uv, candidates)
            self._baseline[k - 1] = live[k - 1] + new
            if new:
                self.n_refreshed[k - 1] += 1
                self.n_added[k - 1] += new
                added = True
        return (self.tracks, self.track_gaussians) if added or culled else None

    @property
    def _facing_on(self) -> bool:
        return self.normals is not None and self.grazing_deg > 0

    def _posed(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) projected centres of the Gaussians at ``poses`` and (N,) bool which are turned away.

        Turned away: facing away from the camera or seen within ``grazing_deg`` of edge-on (none
        without ``normals``).
        """
        means = posed_means(self.cloud.means, self.part_of_gaussian, poses)
        uv, _ = project_points(means, self.K, self.world2cam)
        turned = np.zeros(len(means), dtype=bool)
        if self._facing_on:
            from arthoi_bench.geometry.rotations import invert_transform

            normals = np.array(self.normals, dtype=np.float64, copy=True)
            for k, pose in enumerate(np.asarray(poses, dtype=np.float64), start=1):
                on_part = self.part_of_gaussian == k
                normals[on_part] = normals[on_part] @ pose[:3, :3].T
            to_camera = invert_transform(np.asarray(self.world2cam, dtype=np.float64))[:3, 3] - means
            to_camera /= np.linalg.norm(to_camera, axis=1, keepdims=True)
            turned = np.einsum("ij,ij->i", normals, to_camera) < np.sin(np.radians(self.grazing_deg))
        return uv, turned

    def _cull(self, t: int, uv: np.ndarray, turned: np.ndarray) -> int:
        """End, from t + 1 on, moving-part tracks far from their Gaussian or turned away; how many.

        Far: over ``cull_px`` from the Gaussian's projection ``uv`` (N, 2) at t; turned away: ``turned``
        (N,) (:meth:`_posed`).
        """
        part = self._track_parts()
        alive = np.isfinite(self.tracks[t]).all(axis=1) & (part > 0)
        if not alive.any():
            return 0
        rows = np.flatnonzero(alive)
        gaussians = self.track_gaussians[rows]
        far = turned[gaussians]
        if self.cull_px > 0:
            far = far | (np.linalg.norm(uv[gaussians] - self.tracks[t, rows], axis=1) > self.cull_px)
        self.tracks[t + 1 :, rows[far]] = np.nan
        np.add.at(self.n_culled, part[rows[far]] - 1, 1)
        return int(far.sum())

    def _seed(self, t: int, region: np.ndarray, uv: np.ndarray, candidates: np.ndarray) -> int:
        """Detect points in ``region`` at frame t, bind them to ``candidates``, track them on; how many."""
        tracks, gaussians = seed_tracks(
            self.video, t, region, uv, candidates, self.tracker, self.n_points, self.match_px,
            self.min_distance_px,
        )  # fmt: skip
        if len(gaussians):
            self.tracks = np.concatenate([self.tracks, tracks], axis=1)
            self.track_gaussians = np.concatenate([self.track_gaussians, gaussians])
        return len(gaussians)
