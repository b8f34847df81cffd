"""``oracle-3d`` baseline: tracked points lifted with ground-truth depth, per-part RANSAC Kabsch.

An upper reference that uses 3D supervision (GT depth and GT part masks; tables mark it so). Per part
k (label ``1 + k`` in ``part_masks``; part 0 is the static base):

1. frame 0: corners on the part's mask (``sample_track_points``), lifted with the depth map to world
   points — frame 0 *is* the canonical frame, so these are the points' canonical positions;
2. every following frame: Lucas–Kanade one step with a forward–backward check, lift the survivors
   with that frame's depth, and drop tracks that land on — or within ``occlusion_margin_px`` of —
   another label (occlusion, or drift onto another part);
3. the canonical → world transform of the frame by RANSAC over minimal 3-point Kabsch fits (plus the
   previous frame's transform as one more hypothesis), MSAC scoring with a metric inlier threshold and
   two refits on the inliers; with too few inliers the previous transform is kept (recorded);
4. when fewer than ``reseed_fraction`` of the part's initial tracks survive, new corners are detected
   on the part's current mask away from the surviving tracks, lifted, and given canonical positions
   through the inverse of the frame's estimate, so the chain of estimates keeps enough support. A part
   left with too few tracks to ever fit again is re-anchored the same way on its carried-over pose.

Canonical surface points are labelled by visibility: a point that faces the camera and projects onto
a pixel of part k at the depth the GT depth map shows (within ``label_depth_tolerance_m``) votes for
k — at frame 0, and by default at every frame after moving it with part k's estimate, so surfaces
hidden at frame 0 are labelled once they are seen. Points never seen take the label of the nearest
seen point in 3D (a guess: the cabinet front behind a closed door gets the door's label).
Joints come from :func:`fit_joint` on each moving part's transforms.

Only numpy and the toolkit's light modules are imported at module level; OpenCV and SciPy are
imported by the functions that use them, so listing methods stays cheap.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from arthoi_bench.api.errors import UserError
from arthoi_bench.api.method import Ablation, MethodSpec, RunContext
from arthoi_bench.api.result import HOIResult, JointEstimate, ObjectMotion
from arthoi_bench.api.sample import Camera, Sample
from arthoi_bench.geometry.camera import backproject_pixels, project_points, sample_depth_bilinear
from arthoi_bench.geometry.rotations import apply_transform, invert_transform, kabsch

if TYPE_CHECKING:
    from arthoi_bench.methods.common.point_tracking import LucasKanadeTracker


@dataclass(frozen=True)
class Oracle3DConfig:
    """Options of the ``oracle-3d`` baseline."""

    max_points_per_part: int = field(
        default=300, metadata={"help": "track points per part (initial and after re-seeding)"}
    )
    min_distance_px: float = field(
        default=2.0, metadata={"help": "smallest distance between detected track points, pixels"}
    )
    mask_erode_px: int = field(
        default=1, metadata={"help": "erode part masks by this many pixels before detecting points"}
    )
    lk_win_size: int = field(default=15, metadata={"help": "Lucas-Kanade window side, pixels"})
    lk_levels: int = field(
        default=3, metadata={"help": "Lucas-Kanade pyramid levels (full resolution included)"}
    )
    fb_threshold_px: float = field(
        default=1.0, metadata={"help": "largest forward-backward round-trip error per step, pixels"}
    )
    lk_max_error: float = field(
        default=30.0, metadata={"help": "largest LK photometric error (grey levels) per step"}
    )
    ransac_iters: int = field(
        default=200, metadata={"help": "RANSAC minimal-sample hypotheses per part and frame"}
    )
    inlier_threshold_m: float = field(default=0.01, metadata={"help": "RANSAC inlier distance, metres"})
    min_inliers: int = field(
        default=12, metadata={"help": "fewer inliers keep the previous frame's transform"}
    )
    occlusion_margin_px: int = field(
        default=2,
        metadata={
            "help": "drop a track when another label comes within this many pixels (its LK window is being "
            "covered); detection keeps this far from other labels too"
        },
    )
    reseed_fraction: float = field(
        default=0.5,
        metadata={"help": "re-detect points when fewer than this share of a part's initial tracks survive"},
    )
    drop_outlier_factor: float = field(
        default=3.0,
        metadata={
            "help": "drop tracks further than this many inlier thresholds from a good fit (0: keep them)"
        },
    )
    label_depth_tolerance_m: float = field(
        default=0.02, metadata={"help": "depth agreement that makes a canonical point visible, metres"}
    )
    label_all_frames: bool = field(
        default=True,
        metadata={"help": "label canonical points by visibility votes over all frames, not only frame 0"},
    )
    min_rotation_deg: float = field(
        default=5.0, metadata={"help": "joint fit: revolute above this largest rotation, degrees"}
    )


@dataclass
class _PartTracks:
    """The live tracks of one part."""

    canonical: np.ndarray  # (M, 3) canonical (frame-0 world) positions, metres
    pixels: np.ndarray  # (M, 2) current image positions (u, v)
    seed_frame: np.ndarray  # (M,) frame each track was detected in
    n_initial: int

    def keep(self, mask: np.ndarray) -> None:
        self.canonical, self.pixels, self.seed_frame = (
            self.canonical[mask],
            self.pixels[mask],
            self.seed_frame[mask],
        )


def _lift(
    pixels: np.ndarray, depth_map: np.ndarray, part_mask: np.ndarray, camera: Camera
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points of tracked pixels from a depth map.

    Args:
        pixels: (M, 2) pixel coordinates (u, v).
        depth_map: (H, W) GT depth, metres.
        part_mask: (H, W) bool, where the point's part may be (see :func:`_clear_of_others`).
        camera: the camera.

    Returns:
        ``world`` (M, 3) (undefined where not ``valid``), ``valid`` (M,) on the part with a finite
        depth, ``on_part`` (M,) the pixel nearest to the point is in ``part_mask``.
    """
    height, width = part_mask.shape
    cols = np.clip(np.rint(pixels[:, 0]).astype(int), 0, width - 1)
    rows = np.clip(np.rint(pixels[:, 1]).astype(int), 0, height - 1)
    on_part = part_mask[rows, cols]
    depth = sample_depth_bilinear(depth_map, pixels)
    valid = on_part & np.isfinite(depth)
    world = backproject_pixels(pixels, np.where(valid, depth, 1.0), camera.K, camera.world2cam)
    return world, valid, on_part


def _clear_of_others(label_map: np.ndarray, label: int, margin_px: int) -> np.ndarray:
    """(H, W) bool: pixels of ``label`` at least ``margin_px`` from every pixel of another label.

    Labels cannot tell a still silhouette edge from an occluder sliding over the LK window, so every
    other label (other parts, background, a human) counts: the margin trades border points for tracks
    that were not dragged along by an occluder's edge.
    """
    mask = label_map == label
    if margin_px <= 0:
        return mask
    import cv2

    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1, 2 * margin_px + 1))
    return cv2.erode(mask.astype(np.uint8), kernel, borderType=cv2.BORDER_REPLICATE).astype(bool)


def _residuals(transforms: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(H, N) distances ‖T_h src_n − dst_n‖ for (H, 4, 4) hypotheses."""
    predicted = src[None] @ np.swapaxes(transforms[:, :3, :3], 1, 2) + transforms[:, None, :3, 3]
    return np.linalg.norm(predicted - dst[None], axis=2)


def ransac_kabsch(
    src: np.ndarray,
    dst: np.ndarray,
    rng: np.random.Generator,
    n_iters: int,
    threshold_m: float,
    prior: np.ndarray | None = None,
) -> tuple[np.ndarray | None, np.ndarray]:
    """Robust rigid transform ``src → dst`` from 3-point Kabsch hypotheses.

    Hypotheses are scored with the MSAC cost Σ min(r², τ²) (ties between inlier counts are broken by
    how well the inliers fit); the best one is refitted twice on its inliers.

    Args:
        src: (N, 3) source points (canonical), metres.
        dst: (N, 3) corresponding points (world at frame t), metres.
        rng: random generator drawing the minimal samples.
        n_iters: number of minimal samples.
        threshold_m: inlier distance τ, metres.
        prior: optional (4, 4) extra hypothesis (e.g. the previous frame's transform).

    Returns:
        (4, 4) ``src2dst`` or None when N < 3, and the (N,) bool inlier mask.
    """
    n_points = len(src)
    if n_points < 3:
        return None, np.zeros(n_points, dtype=bool)
    hypotheses = [] if prior is None else [np.asarray(prior, dtype=np.float64)]
    # The three smallest of N uniform draws per row: three distinct indices, vectorised.
    samples = np.argpartition(rng.random((n_iters, n_points)), 2, axis=1)[:, :3]
    triples = src[samples]  # (n_iters, 3, 3)
    # (Near-)collinear triples (twice the triangle area under 1e-6 m²) fix no rotation: skip them.
    area2 = np.linalg.norm(np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0]), axis=1)
    hypotheses += [kabsch(src[idx], dst[idx]) for idx in samples[area2 >= 1e-6]]
    if not hypotheses:
        return None, np.zeros(n_points, dtype=bool)
    residuals = _residuals(np.stack(hypotheses), src, dst)
    cost = np.minimum(residuals, threshold_m) ** 2
    winner = int(np.argmin(cost.sum(axis=1)))
    best, inliers = hypotheses[winner], residuals[winner] < threshold_m
    for _ in range(2):
        if inliers.sum() < 3:
            break
        best = kabsch(src[inliers], dst[inliers])
        inliers = _residuals(best[None], src, dst)[0] < threshold_m
    return best, inliers


def _detect(
    part_mask: np.ndarray, gray: np.ndarray, existing: np.ndarray, n_max: int, config: Oracle3DConfig
) -> np.ndarray:
    """Up to ``n_max`` new corners on ``part_mask``, at least ``min_distance_px`` from ``existing``."""
    import cv2

    from arthoi_bench.methods.common.point_tracking import sample_track_points

    region = part_mask.astype(np.uint8)
    radius = max(1, int(np.ceil(config.min_distance_px)))
    for u, v in np.rint(existing).astype(int):
        cv2.circle(region, (int(u), int(v)), radius, 0, thickness=-1)
    return sample_track_points(
        region.astype(bool),
        gray,
        n_max,
        min_distance=config.min_distance_px,
        erode_px=max(config.mask_erode_px, config.occlusion_margin_px),
    )


def _label_points(
    points: np.ndarray,
    normals: np.ndarray,
    transforms: np.ndarray,
    camera: Camera,
    depth: np.ndarray,
    part_masks: np.ndarray,
    tolerance_m: float,
    frames: np.ndarray,
) -> tuple[np.ndarray, int]:
    """Part of each canonical point by visibility votes, nearest voted neighbour for the rest.

    Moved by part k's estimate at frame t, a point votes for k when it faces the camera, projects onto
    a pixel labelled k and lies within ``tolerance_m`` of the depth seen there. The vote is weighted by
    ``1 − |z − depth| / tolerance``: across a thin gap (a closed door 2 cm in front of the cabinet) both
    parts can pass the test, but only the true one agrees to within millimetres.

    Args:
        points: (P, 3) canonical points (world, frame 0).
        normals: (P, 3) their unit outward normals.
        transforms: (K, T, 4, 4) estimated canonical → world transforms.
        camera: the camera.
        depth: (T, H, W) GT depth.
        part_masks: (T, H, W) GT labels (``1 + k`` for part k).
        tolerance_m: largest |z − depth| of a visible point.
        frames: the frames that vote.

    Returns:
        (P,) int64 labels in [0, K) and the number of points that got at least one vote.
    """
    from scipy.spatial import cKDTree

    n_parts = transforms.shape[0]
    height, width = depth.shape[1:]
    centre = invert_transform(camera.world2cam)[:3, 3]
    votes = np.zeros((len(points), n_parts))
    for t in frames:
        for k in range(n_parts):
            moved = apply_transform(transforms[k, t], points)
            facing = np.einsum("ij,nj,ni->n", transforms[k, t, :3, :3], normals, centre - moved) > 0
            uv, z = project_points(moved, camera.K, camera.world2cam)
            cols, rows = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
            inside = np.flatnonzero(
                facing & (z > 0) & (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
            )
            r, c = rows[inside], cols[inside]
            surface = depth[t, r, c]
            weight = 1.0 - np.abs(z[inside] - surface) / tolerance_m
            weight[(part_masks[t, r, c] != k + 1) | (surface <= 0)] = 0.0
            votes[inside, k] += np.maximum(weight, 0.0)
    voted = votes.max(axis=1) > 0
    labels = np.argmax(votes, axis=1).astype(np.int64)
    if voted.any() and not voted.all():
        _, nearest = cKDTree(points[voted]).query(points[~voted])
        labels[~voted] = labels[voted][nearest]
    return labels, int(voted.sum())


@dataclass(frozen=True)
class _Observations:
    """What the oracle reads per frame: grey images, GT depth and GT part labels."""

    gray: np.ndarray  # (T, H, W) uint8
    depth: np.ndarray  # (T, H, W) float metres, 0 = no surface
    part_masks: np.ndarray  # (T, H, W) uint8, 1 + k for part k
    camera: Camera


def _init_part(obs: _Observations, label: int, config: Oracle3DConfig) -> _PartTracks:
    """Detect and lift the frame-0 tracks of one part (frame 0 world = canonical frame)."""
    from arthoi_bench.methods.common.point_tracking import sample_track_points

    pixels = sample_track_points(
        obs.part_masks[0] == label, obs.gray[0], config.max_points_per_part,
        min_distance=config.min_distance_px, erode_px=max(config.mask_erode_px, config.occlusion_margin_px),
    )  # fmt: skip
    world, valid, _ = _lift(pixels, obs.depth[0], obs.part_masks[0] == label, obs.camera)
    n_valid = int(valid.sum())
    return _PartTracks(world[valid], pixels[valid], np.zeros(n_valid, dtype=np.int64), n_valid)


def _advance_part(
    part: _PartTracks,
    obs: _Observations,
    t: int,
    label: int,
    prior: np.ndarray,
    tracker: LucasKanadeTracker,
    rng: np.random.Generator,
    config: Oracle3DConfig,
) -> tuple[np.ndarray | None, int, int]:
    """Track one part from t − 1 to t and fit its canonical → world transform at t.

    Returns:
        The accepted (4, 4) estimate or None (too few inliers), the number of lifted points and the
        number of inliers.
    """
    moved, ok = tracker.step(obs.gray[t - 1], obs.gray[t], part.pixels)
    part.pixels = moved
    part.keep(ok)
    clear = _clear_of_others(obs.part_masks[t], label, config.occlusion_margin_px)
    world, valid, on_part = _lift(part.pixels, obs.depth[t], clear, obs.camera)
    # A track that lands on another part (or the background) was occluded or drifted: drop it.
    part.keep(on_part)
    world, valid = world[on_part], valid[on_part]
    n_valid = int(valid.sum())
    if n_valid < max(3, config.min_inliers):
        return None, n_valid, 0
    estimate, inliers = ransac_kabsch(
        part.canonical[valid], world[valid], rng, config.ransac_iters, config.inlier_threshold_m, prior=prior
    )
    n_inliers = int(inliers.sum())
    if estimate is None or n_inliers < config.min_inliers:
        return None, n_valid, n_inliers
    if config.drop_outlier_factor > 0:
        # Far from a well-supported fit means the track slid along the surface: replace it later.
        residual = np.zeros(len(valid))
        residual[valid] = np.linalg.norm(
            apply_transform(estimate, part.canonical[valid]) - world[valid], axis=1
        )
        part.keep(residual <= config.drop_outlier_factor * config.inlier_threshold_m)
    return estimate, n_valid, n_inliers


def _reseed(
    part: _PartTracks,
    obs: _Observations,
    t: int,
    label: int,
    canonical2world: np.ndarray,
    config: Oracle3DConfig,
) -> int:
    """Add tracks detected at frame t; their canonical positions come from the frame's estimate.

    Returns:
        The number of tracks added.
    """
    n_max = config.max_points_per_part - len(part.pixels)
    pixels = _detect(obs.part_masks[t] == label, obs.gray[t], part.pixels, n_max, config)
    if len(pixels) == 0:
        return 0
    world, valid, _ = _lift(pixels, obs.depth[t], obs.part_masks[t] == label, obs.camera)
    canonical = apply_transform(invert_transform(canonical2world), world[valid])
    part.canonical = np.concatenate([part.canonical, canonical])
    part.pixels = np.concatenate([part.pixels, pixels[valid]])
    part.seed_frame = np.concatenate([part.seed_frame, np.full(int(valid.sum()), t)])
    return int(valid.sum())


def run(sample: Sample, config: Oracle3DConfig, ctx: RunContext) -> HOIResult:
    """Track, lift with GT depth and fit per-part rigid transforms (see the module docstring).

    Args:
        sample: a sample whose ``ground_truth`` holds at least ``depth`` (T, H, W) metres and
            ``part_masks`` (T, H, W) uint8 (0 background, ``1 + k`` part k).
        config: options.
        ctx: run context: ``rng`` draws the RANSAC samples, ``log`` and ``track`` report progress.

    Returns:
        An :class:`HOIResult` with K = the largest part label present in frame 0, ``part_transforms``
        (K, T, 4, 4) canonical → world, per-point labels, joints (None for the base) and diagnostics:
        ``inliers``/``valid_points``/``alive_tracks``/``reseeded`` (K, T) int, ``fallback_frames``
        (K, T) bool, ``track_survival`` (share of each part's frame-0 tracks alive at the end).

    Raises:
        UserError: the sample lacks GT depth or part masks, or frame 0 shows no part.
    """
    from arthoi_bench.methods.common.joint_fit import fit_joint
    from arthoi_bench.methods.common.point_tracking import LucasKanadeTracker, to_gray

    start = time.perf_counter()
    gt = sample.ground_truth
    if gt is None or gt.depth is None or gt.part_masks is None:
        raise UserError(f"oracle-3d: sample '{sample.id}' has no ground-truth depth and part masks to use")
    obs = _Observations(to_gray(sample.video), gt.depth, gt.part_masks, sample.camera)
    n_frames = sample.n_frames
    present = np.unique(obs.part_masks[0])
    present = present[present > 0]
    if len(present) == 0:
        raise UserError(f"oracle-3d: sample '{sample.id}': no part is visible in frame 0 of 'part_masks'")
    n_parts = int(present.max())
    if len(present) != n_parts:
        missing = sorted(set(range(n_parts)) - {int(label) - 1 for label in present})
        ctx.log(f"oracle-3d: parts {missing} are not visible in frame 0; they keep identity transforms")

    tracker = LucasKanadeTracker(
        win_size=config.lk_win_size, levels=config.lk_levels, fb_threshold_px=config.fb_threshold_px,
        max_error=config.lk_max_error,
    )  # fmt: skip
    transforms = np.broadcast_to(np.eye(4), (n_parts, n_frames, 4, 4)).copy()
    stats = {
        name: np.zeros((n_parts, n_frames), dtype=np.int64)
        for name in ("inliers", "valid", "alive", "reseeded")
    }
    fallback = np.zeros((n_parts, n_frames), dtype=bool)
    parts: list[_PartTracks] = []
    for t in ctx.track(range(n_frames), "oracle-3d frames"):
        for k in range(n_parts):
            if t == 0:
                parts.append(_init_part(obs, k + 1, config))
                stats["inliers"][k, 0] = stats["valid"][k, 0] = stats["alive"][k, 0] = parts[k].n_initial
                continue
            part = parts[k]
            estimate, stats["valid"][k, t], stats["inliers"][k, t] = _advance_part(
                part, obs, t, k + 1, transforms[k, t - 1], tracker, ctx.rng, config
            )
            if estimate is None:
                # Warm start: without support the part is assumed not to have moved since t − 1.
                transforms[k, t] = transforms[k, t - 1]
                fallback[k, t] = True
                if len(part.pixels) < config.min_inliers:
                    # Too few tracks to ever fit again: re-anchor on the carried-over pose (biased by
                    # any motion during the gap, but a part that stays lost is worse).
                    stats["reseeded"][k, t] = _reseed(part, obs, t, k + 1, transforms[k, t], config)
            else:
                transforms[k, t] = estimate
                # Only a supported estimate may place new points in the canonical frame.
                if len(part.pixels) < config.reseed_fraction * part.n_initial:
                    stats["reseeded"][k, t] = _reseed(part, obs, t, k + 1, estimate, config)
            stats["alive"][k, t] = len(part.pixels)
    n_fallback = int(fallback[:, 1:].sum())
    if n_fallback:
        ctx.log(f"oracle-3d: {n_fallback} part-frames kept the previous transform (too few inliers)")
    fit_seconds = time.perf_counter() - start

    label_start = time.perf_counter()
    points = sample.canonical_object.points
    label_frames = np.arange(n_frames) if config.label_all_frames else np.array([0])
    point_labels, n_seen = _label_points(
        points,
        sample.canonical_object.point_normals,
        transforms,
        obs.camera,
        obs.depth,
        obs.part_masks,
        config.label_depth_tolerance_m,
        label_frames,
    )
    label_seconds = time.perf_counter() - label_start

    joints: list[JointEstimate | None] = [None]  # part 0 is the base
    for k in range(1, n_parts):
        support = points[point_labels == k] if (point_labels == k).any() else parts[k].canonical
        reference = support.mean(axis=0) if len(support) else None
        joints.append(
            fit_joint(transforms[k], np.deg2rad(config.min_rotation_deg), reference_point=reference)
        )

    survival = [float((p.seed_frame == 0).sum() / p.n_initial) if p.n_initial else 0.0 for p in parts]
    ctx.log(f"oracle-3d: frame-0 track survival per part {[round(s, 3) for s in survival]}")
    return HOIResult(
        sample_id=sample.id,
        method=SPEC.name,
        ablation="default",
        n_frames=n_frames,
        fps=sample.fps,
        object_motion=ObjectMotion(
            part_transforms=transforms, point_labels=point_labels, joints=tuple(joints)
        ),
        timings={
            "track_and_fit": fit_seconds,
            "label_points": label_seconds,
            "total": time.perf_counter() - start,
        },
        diagnostics={
            "inliers": stats["inliers"],
            "valid_points": stats["valid"],
            "alive_tracks": stats["alive"],
            "reseeded": stats["reseeded"],
            "fallback_frames": fallback,
            "track_survival": survival,
            "n_fallback": n_fallback,
            "points_seen": n_seen,
        },
    )


SPEC = MethodSpec(
    name="oracle-3d",
    description=(
        "Upper reference with 3D supervision: LK tracks lifted with GT depth, per-part Kabsch + RANSAC"
    ),
    config_cls=Oracle3DConfig,
    run=run,
    ablations={"default": Ablation("LK tracks + GT depth + per-part RANSAC Kabsch")},
    uses_ground_truth=("depth", "part_masks"),
    capabilities=frozenset({"Art"}),
    kind="baseline",
)
