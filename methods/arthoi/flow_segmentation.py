"""Flow-based part segmentation (paper §3.2, DESIGN.md §5): which canonical Gaussians move.

The chain, one function per stage, each usable on its own:

1. :func:`select_frames` — a source and a target frame with enough motion between them.
2. :func:`classify_motion` — track displacement > τ_d → dynamic, ≤ τ_s → static, else ambiguous.
3. :func:`kmeans_prompts` — k-means centres of the dynamic / static points → positive / negative prompts.
4. a :class:`~arthoi_bench.methods.arthoi.prompt_segmenter.PromptSegmenter` run on
5. :func:`render_canonical` — the canonical object rendered alone (no human occluding it).
   Then the *region veto* (beyond the paper): :func:`surface_regions` cuts the render into smooth
   faces, :func:`rigid_track_votes` asks each track which part its motion fits, and
   :func:`region_veto` takes from a part's mask the faces whose tracks do not move with it (and, with
   ``region_pixel_k``, each pixel no face decides when its nearest still tracks say static).
6. :func:`backproject_mask` — splatting-style influence of mask pixels on Gaussians → scores s_d, s_s.
7. :func:`refine_connectivity` — largest kNN-connected component of each set, the rest reassigned.
8. :func:`binding_pairs` — quasi-static dynamic Gaussians bound to their nearest static Gaussian.
9. :func:`segment_parts` — the whole chain on a Sample's inputs.

Image coordinates are ``(u, v)`` = (column, row) with pixel centres at integers; 3D points are world
coordinates of the canonical (frame-0) object, metres (docs/conventions.md). Here the Gaussians are the
canonical surface points (the Gaussian model proper is built elsewhere), but stages 6–8 take any
centres, sizes and opacities.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.sample import Sample
from arthoi_bench.geometry.camera import backproject_pixels, project_points
from arthoi_bench.methods.arthoi.prompt_segmenter import GrabCutSegmenter, PromptSegmenter
from arthoi_bench.methods.common.point_tracking import (
    LucasKanadeTracker,
    OccluderAwareTracker,
    PointTracker,
    dilate_masks,
    sample_track_points,
)

__all__ = [
    "AMBIGUOUS",
    "DYNAMIC",
    "STATIC",
    "CanonicalRender",
    "FlowSegmentationConfig",
    "SegmentationResult",
    "backproject_mask",
    "binding_pairs",
    "classify_motion",
    "kmeans_prompts",
    "local_spacing",
    "refine_connectivity",
    "region_veto",
    "render_canonical",
    "rigid_track_votes",
    "segment_parts",
    "select_frames",
    "surface_regions",
    "through_thickness_labels",
    "visible_from_depth",
]

#: Motion labels of :func:`classify_motion`.
STATIC, DYNAMIC, AMBIGUOUS = 0, 1, -1


# ------------------------------------------------------------------------------------ 1. frames
def select_frames(
    video: np.ndarray,
    object_masks: np.ndarray,
    tracker: PointTracker,
    t_src: int = 0,
    tau_d: float = 5.0,
    motion_factor: float = 3.0,
    percentile: float = 90.0,
    n_points: int = 200,
    rng: np.random.Generator | None = None,
) -> tuple[int, int]:
    """Pick a target frame far enough from ``t_src`` for the articulated motion to be measurable.

    Object points sampled at ``t_src`` are tracked to the far end of the video (the last frame, or
    frame 0 when ``t_src`` is the last). For every frame the ``percentile``-th percentile of the tracked
    points' displacement from ``t_src`` measures how far the moving part has gone (a high percentile,
    because the moving part may cover a minority of the object). The target is the **first** frame where
    it exceeds ``motion_factor · tau_d`` — the moving part is then well past the dynamic threshold while
    tracks have drifted as little as possible; if no frame reaches it, the frame where it is largest.

    Args:
        video: (T, H, W, 3) uint8 RGB.
        object_masks: (T, H, W) bool object masks.
        tracker: the point tracker.
        t_src: source frame.
        tau_d: dynamic threshold τ_d, pixels.
        motion_factor: the target needs ``motion_factor · tau_d`` pixels of motion.
        percentile: percentile of the displacement that measures motion, in [0, 100].
        n_points: points sampled on the object at ``t_src``.
        rng: passed to :func:`sample_track_points` (None: the strongest corners, deterministic).

    Returns:
        ``(t_src, t_tgt)`` with ``t_tgt != t_src``.
    """
    n_frames = int(video.shape[0])
    if n_frames < 2:
        raise ValidationError(f"select_frames: need at least 2 frames, got {n_frames}")
    if not 0 <= t_src < n_frames:
        raise ValidationError(f"select_frames: t_src={t_src} outside the video's {n_frames} frames")
    far_end = n_frames - 1 if t_src < n_frames - 1 else 0
    points = sample_track_points(object_masks[t_src], video[t_src], n_points, rng=rng)
    if len(points) == 0:
        return int(t_src), int(far_end)
    tracks, visible = tracker.track(video, points, t_src, far_end)
    displacement = np.linalg.norm(tracks - tracks[:1], axis=-1)  # (T', N)
    motion = np.array(
        [
            np.percentile(d[v], percentile) if v.any() else 0.0
            for d, v in zip(displacement, visible, strict=True)
        ]
    )
    motion[0] = -np.inf  # the source itself is never a target
    step = 1 if far_end > t_src else -1
    reached = np.flatnonzero(motion > motion_factor * tau_d)
    offset = int(reached[0]) if len(reached) else int(np.argmax(motion))
    return int(t_src), int(t_src + step * offset)


# ------------------------------------------------------------------------------------ 2. motion
def classify_motion(displacements: np.ndarray, tau_d: float = 5.0, tau_s: float = 2.0) -> np.ndarray:
    """Label points by their track displacement (paper §3.2, DESIGN.md §5).

    Args:
        displacements: (N,) displacement magnitudes ‖p_tgt − p_src‖, pixels; NaN where unknown.
        tau_d: above this a point is :data:`DYNAMIC`, pixels.
        tau_s: at or below this a point is :data:`STATIC`, pixels (τ_s ≤ τ_d).

    Returns:
        (N,) int8 labels: :data:`DYNAMIC` (1), :data:`STATIC` (0), :data:`AMBIGUOUS` (−1) for
        displacements in (τ_s, τ_d] and for NaN.
    """
    if tau_s > tau_d:
        raise ValidationError(f"classify_motion: tau_s={tau_s} must not exceed tau_d={tau_d}")
    displacements = np.asarray(displacements, dtype=np.float64).reshape(-1)
    labels = np.full(displacements.shape, AMBIGUOUS, dtype=np.int8)
    with np.errstate(invalid="ignore"):
        labels[displacements > tau_d] = DYNAMIC
        labels[displacements <= tau_s] = STATIC
    return labels


# ------------------------------------------------------------------------------------ 3. prompts
def _cluster_centres(points: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k-means centres of ``points`` snapped to their nearest member, duplicates removed (≤ k, 2)."""
    import warnings

    from scipy.cluster.vq import kmeans2
    from scipy.spatial import cKDTree

    if k <= 0 or len(points) == 0:
        return np.zeros((0, 2))
    if len(points) <= k:
        return points.copy()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an empty cluster keeps its centre; the snap below handles it
        centres, _ = kmeans2(points, k, minit="++", seed=rng)
    # A centre of a non-convex set can fall off the object; snapping puts every prompt on a point.
    _, nearest = cKDTree(points).query(centres)
    return points[np.unique(nearest)]


def kmeans_prompts(
    points: np.ndarray, labels: np.ndarray, n_pos: int, n_neg: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Cluster the dynamic and static points; their centres are the segmenter's prompts.

    Clustering reduces the noise of single tracks and spreads the prompts over each set (paper §3.2).

    Args:
        points: (N, 2) float (u, v) pixel coordinates.
        labels: (N,) labels of :func:`classify_motion`; ambiguous points are ignored.
        n_pos: clusters of the dynamic points (at most this many positive prompts).
        n_neg: clusters of the static points (at most this many negative prompts).
        rng: seeds k-means++ (reproducible for a seeded generator).

    Returns:
        ``pos`` (P, 2) and ``neg`` (Q, 2) float pixel coordinates, P ≤ n_pos, Q ≤ n_neg; every prompt is
        one of the input points.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    labels = np.asarray(labels).reshape(-1)
    if len(labels) != len(points):
        raise ValidationError(f"kmeans_prompts: {len(points)} points but {len(labels)} labels")
    pos = _cluster_centres(points[labels == DYNAMIC], int(n_pos), rng)
    neg = _cluster_centres(points[labels == STATIC], int(n_neg), rng)
    return pos, neg


# ------------------------------------------------------------------------------------ 5. render
@dataclass(frozen=True)
class CanonicalRender:
    """The canonical object rendered alone with the sample's camera.

    Attributes:
        image: (H, W, 3) uint8 RGB (Lambert-shaded colours, grey background).
        depth: (H, W) float32 camera z of the surface, metres; 0 where no surface.
        mask: (H, W) bool object silhouette (depth > 0).
        point_visible: (P,) bool canonical points seen by the camera (not occluded, in the image).
        vertex_visible: (V,) bool canonical mesh vertices seen by the camera.
    """

    image: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    point_visible: np.ndarray
    vertex_visible: np.ndarray


@dataclass(frozen=True)
class _NearestColour:
    """Texture callable: the colour of the nearest coloured sample (mesh vertex or surface point)."""

    tree: Any  # scipy.spatial.cKDTree over the samples
    colours: np.ndarray  # (S, 3) float RGB in [0, 1]

    def __call__(self, points: np.ndarray) -> np.ndarray:
        _, nearest = self.tree.query(np.asarray(points, dtype=np.float64))
        return self.colours[nearest]


def visible_from_depth(
    points: np.ndarray, depth_map: np.ndarray, K: np.ndarray, world2cam: np.ndarray, tolerance: float = 0.01
) -> np.ndarray:
    """(N,) bool: a point lies inside the image and not behind the rendered surface.

    A point is seen when its camera z is at most ``tolerance`` metres behind the depth at its pixel,
    plus the largest depth step from that pixel to its 8 neighbours: at 1–2 cm per pixel of footprint,
    a slanted surface's depth changes that much across one pixel, and rounding to a pixel would
    otherwise hide half of it.
    """
    uv, z = project_points(np.asarray(points, dtype=np.float64), K, world2cam)
    height, width = depth_map.shape
    col, row = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
    inside = (z > 0) & (col >= 0) & (col < width) & (row >= 0) & (row < height)
    surface = np.where(depth_map > 0, depth_map, np.nan).astype(np.float64)
    padded = np.pad(surface, 1, constant_values=np.nan)
    steps = np.stack(
        [np.abs(padded[1 + dr : 1 + dr + height, 1 + dc : 1 + dc + width] - surface)
         for dr in (-1, 0, 1) for dc in (-1, 0, 1)]
    )  # fmt: skip
    with np.errstate(invalid="ignore"):
        slack = np.nan_to_num(np.nanmax(np.where(np.isnan(steps), -np.inf, steps), axis=0), posinf=0.0)
    visible = np.zeros(len(points), dtype=bool)
    r, c = row[inside], col[inside]
    visible[inside] = np.isfinite(surface[r, c]) & (z[inside] <= surface[r, c] + tolerance + slack[r, c])
    return visible


def render_canonical(sample: Sample, supersample: int = 2, tolerance: float = 0.01) -> CanonicalRender:
    """Render the canonical (frame-0) object alone with the sample's camera; the segmenter's input.

    Colour: the ray caster asks a texture for the colour at each hit point; ours answers with the colour
    of the nearest coloured sample among the canonical mesh vertices and surface points (nearest-sample
    lookup, not barycentric: the renderer's texture callable receives points, not faces, and the dense
    surface points carry the texture far more finely than a coarse mesh's vertices). Shading is the
    renderer's Lambert term, close to what the video shows.

    Args:
        sample: the sample (only ``camera`` and ``canonical_object`` are read).
        supersample: colour samples per pixel along each axis (anti-aliasing).
        tolerance: visibility depth tolerance, metres (see :func:`visible_from_depth`).

    Returns:
        The render and the visibility of the canonical points and vertices.
    """
    import trimesh
    from scipy.spatial import cKDTree

    from arthoi_bench.render.raycast import PinholeCamera, RenderPart, SceneRenderer

    canonical, camera = sample.canonical_object, sample.camera
    samples = np.concatenate([canonical.vertices, canonical.points]).astype(np.float64)
    colours = np.concatenate([canonical.vertex_colors, canonical.point_colors]).astype(np.float64) / 255.0
    texture = _NearestColour(cKDTree(samples), colours)
    mesh = trimesh.Trimesh(canonical.vertices, canonical.faces, process=False)
    pinhole = PinholeCamera(camera.K, camera.world2cam, camera.width, camera.height)
    renderer = SceneRenderer([RenderPart(mesh, texture, 1)], pinhole, supersample=supersample)
    out = renderer.render([np.eye(4)])  # the canonical object is already in world coordinates
    return CanonicalRender(
        image=out.rgb,
        depth=out.depth,
        mask=out.depth > 0,
        point_visible=visible_from_depth(canonical.points, out.depth, camera.K, camera.world2cam, tolerance),
        vertex_visible=visible_from_depth(
            canonical.vertices, out.depth, camera.K, camera.world2cam, tolerance
        ),
    )


# ------------------------------------------------------------------------------------ 6. back-projection
def local_spacing(points: np.ndarray, k: int = 4) -> np.ndarray:
    """(N,) mean distance of each point to its ``k`` nearest neighbours, metres (a Gaussian's size)."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64)
    k = min(k, len(points) - 1)
    if k < 1:
        return np.zeros(len(points))
    distance, _ = cKDTree(points).query(points, k=k + 1)
    return distance[:, 1:].mean(axis=1)


def backproject_mask(
    mask: np.ndarray,
    means: np.ndarray,
    radii: np.ndarray,
    opacities: np.ndarray,
    camera: Any,
    region: np.ndarray | None = None,
    k: int = 8,
    min_sigma_px: float = 0.5,
    cutoff_sigma: float = 3.0,
    max_alpha: float = 0.99,
) -> tuple[np.ndarray, np.ndarray]:
    """Splatting-style influence of mask pixels on Gaussians (paper §3.2, "Back Projection").

    Each Gaussian i is an isotropic 2D splat at its projected centre with σ_i = f · r_i / z_i pixels
    (at least ``min_sigma_px``). For every pixel, its ``k`` nearest projected centres are composited
    front to back as in 3DGS: α_i = min(o_i · exp(−d_i² / 2σ_i²), ``max_alpha``) (zero beyond
    ``cutoff_sigma`` σ_i), weight w_i = α_i · Π_{j nearer than i} (1 − α_j). So a Gaussian gets weight
    from the pixels near its centre, in proportion to its opacity, unless Gaussians in front of it hide
    it. A pixel's weights add to s_d if the pixel is in ``mask``, else to s_s; the assignment is s_d > s_s.

    Args:
        mask: (H, W) bool dynamic-part mask.
        means: (N, 3) Gaussian centres, world, metres.
        radii: (N,) isotropic Gaussian scales (standard deviations), metres.
        opacities: (N,) opacities in [0, 1].
        camera: anything with ``K`` (3, 3) and ``world2cam`` (4, 4) (a Sample's camera).
        region: (H, W) bool pixels that vote (e.g. the object silhouette, so that background pixels next
            to the silhouette do not vote "static"); None → every pixel.
        k: Gaussians composited per pixel.
        min_sigma_px: smallest splat σ, pixels (a splat must reach at least its pixel).
        cutoff_sigma: splats end at this many σ.
        max_alpha: clamp of α (3DGS's 0.99), so a single splat never hides everything behind it.

    Returns:
        ``s_dynamic`` (N,) and ``s_static`` (N,) float64 accumulated weights (pixels × weight).
    """
    from scipy.spatial import cKDTree

    mask = np.asarray(mask, dtype=bool)
    means = np.asarray(means, dtype=np.float64).reshape(-1, 3)
    n = len(means)
    radii = np.broadcast_to(np.asarray(radii, dtype=np.float64), (n,))
    opacities = np.broadcast_to(np.asarray(opacities, dtype=np.float64), (n,))
    s_dynamic, s_static = np.zeros(n), np.zeros(n)
    uv, z = project_points(means, np.asarray(camera.K, float), np.asarray(camera.world2cam, float))
    in_front = np.flatnonzero(z > 1e-6)
    if len(in_front) == 0 or k < 1:
        return s_dynamic, s_static
    focal = float(np.sqrt(camera.K[0, 0] * camera.K[1, 1]))
    sigma = np.maximum(focal * radii[in_front] / z[in_front], min_sigma_px)
    height, width = mask.shape
    voting = np.ones_like(mask) if region is None else np.asarray(region, dtype=bool)
    rows, cols = np.nonzero(voting)
    pixels = np.stack([cols, rows], axis=1).astype(np.float64)
    k = min(k, len(in_front))
    distance, nearest = cKDTree(uv[in_front]).query(
        pixels, k=k, distance_upper_bound=cutoff_sigma * float(sigma.max())
    )
    distance, nearest = distance.reshape(len(pixels), k), nearest.reshape(len(pixels), k)
    found = nearest < len(in_front)  # cKDTree marks missing neighbours with index == n
    nearest = np.where(found, nearest, 0)
    sig = sigma[nearest]
    alpha = opacities[in_front][nearest] * np.exp(-0.5 * (np.where(found, distance, 0.0) / sig) ** 2)
    alpha = np.where(found & (distance <= cutoff_sigma * sig), np.minimum(alpha, max_alpha), 0.0)
    # Front-to-back order among each pixel's k splats, then exclusive transmittance.
    order = np.argsort(np.where(found, z[in_front][nearest], np.inf), axis=1, kind="stable")
    alpha = np.take_along_axis(alpha, order, axis=1)
    nearest = np.take_along_axis(nearest, order, axis=1)
    transmittance = np.cumprod(
        np.concatenate([np.ones((len(pixels), 1)), 1.0 - alpha[:, :-1]], axis=1), axis=1
    )
    weight = alpha * transmittance
    in_mask = mask[rows, cols]
    gaussian = in_front[nearest]
    s_dynamic += np.bincount(gaussian[in_mask].ravel(), weight[in_mask].ravel(), minlength=n)
    s_static += np.bincount(gaussian[~in_mask].ravel(), weight[~in_mask].ravel(), minlength=n)
    return s_dynamic, s_static


# ------------------------------------------------------------------------------------ 7. connectivity
def through_thickness_labels(
    points: np.ndarray,
    normals: np.ndarray,
    vertices: np.ndarray,
    faces: np.ndarray,
    seen: np.ndarray,
    point_part: np.ndarray,
    max_thickness_m: float,
    match_radius_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Labels for hidden points from the seen surface on the other side of a thin panel.

    The back of a closed door faces away from the camera, and the door's front, which the camera
    sees, lies right behind it. A ray from each unseen point along its inward normal (−n) runs through
    the panel; where it first leaves the solid again within ``max_thickness_m`` and a seen point lies
    within ``match_radius_m`` of that exit, the unseen point takes that seen point's label. Rays that run
    further (through a box's inside, a solid body) or exit at unseen surface decide nothing.

    Args:
        points: (P, 3) canonical surface points, world, metres.
        normals: (P, 3) unit outward normals of the points.
        vertices: (V, 3) the canonical mesh, metres.
        faces: (F, 3) int its triangles.
        seen: (P,) bool points the camera sees at frame 0.
        point_part: (P,) int label of each point (read at seen points only).
        max_thickness_m: longest ray (panel thickness) that still counts, metres.
        match_radius_m: largest distance from the ray's exit to the seen point it takes the label of.

    Returns:
        ``labels`` (P,) int: ``point_part`` with the filled unseen points changed, and ``filled`` (P,) bool
        the points that were filled.
    """
    import trimesh
    from scipy.spatial import cKDTree

    labels = np.asarray(point_part, dtype=np.int64).copy()
    filled = np.zeros(len(labels), dtype=bool)
    unseen = np.flatnonzero(~np.asarray(seen, dtype=bool))
    if len(unseen) == 0 or not np.any(seen) or len(faces) == 0:
        return labels, filled
    mesh = trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64), process=False)
    inward = -np.asarray(normals, dtype=np.float64)[unseen]
    # Start a hair inside so the ray does not hit the face the point lies on.
    origins = np.asarray(points, dtype=np.float64)[unseen] + 1e-4 * inward
    exits, ray_index, _ = mesh.ray.intersects_location(origins, inward, multiple_hits=False)
    if len(ray_index) == 0:
        return labels, filled
    ray_index = np.asarray(ray_index, dtype=np.int64)
    length = np.linalg.norm(exits - origins[ray_index], axis=1)
    short = length <= max_thickness_m
    seen_index = np.flatnonzero(seen)
    distance, nearest = cKDTree(np.asarray(points, dtype=np.float64)[seen_index]).query(
        exits[short], distance_upper_bound=match_radius_m
    )
    found = np.isfinite(distance)
    targets = unseen[ray_index[short][found]]
    labels[targets] = labels[seen_index[nearest[found]]]
    filled[targets] = True
    return labels, filled


def refine_connectivity(means: np.ndarray, is_dynamic: np.ndarray, k: int = 8) -> np.ndarray:
    """Keep the largest kNN-connected component of each set; reassign the rest (paper §3.2).

    The graph links each centre to its ``k`` nearest centres (symmetrised) when both are in the same
    set. Members outside their set's largest component go to the set whose largest component's centroid
    is nearer in 3D (which may be their own set: an island nearer its own set's centroid stays).

    Args:
        means: (N, 3) Gaussian centres, metres.
        is_dynamic: (N,) bool current assignment.
        k: neighbours per centre.

    Returns:
        (N,) bool refined assignment.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    means = np.asarray(means, dtype=np.float64).reshape(-1, 3)
    is_dynamic = np.asarray(is_dynamic, dtype=bool).reshape(-1)
    n = len(means)
    if n < 2 or is_dynamic.all() or not is_dynamic.any():
        return is_dynamic.copy()
    k = min(k, n - 1)
    _, neighbours = cKDTree(means).query(means, k=k + 1)
    source = np.repeat(np.arange(n), k)
    target = neighbours[:, 1:].reshape(-1)
    same = is_dynamic[source] == is_dynamic[target]
    graph = coo_matrix((np.ones(int(same.sum())), (source[same], target[same])), shape=(n, n))
    _, component = connected_components(graph, directed=False)
    core = np.zeros(n, dtype=bool)
    centroids = {}
    for label in (True, False):
        members = np.flatnonzero(is_dynamic == label)
        largest = np.argmax(np.bincount(component[members]))
        kept = members[component[members] == largest]
        core[kept] = True
        centroids[label] = means[kept].mean(axis=0)
    refined = is_dynamic.copy()
    rest = np.flatnonzero(~core)
    to_dynamic = np.linalg.norm(means[rest] - centroids[True], axis=1)
    to_static = np.linalg.norm(means[rest] - centroids[False], axis=1)
    refined[rest] = to_dynamic < to_static
    return refined


# ------------------------------------------------------------------------------------ 8. binding
def binding_pairs(
    tracks: np.ndarray,
    visible: np.ndarray,
    point_to_gaussian: np.ndarray,
    means: np.ndarray,
    is_dynamic: np.ndarray,
    percentile: float = 10.0,
    min_px: float = 1.0,
    radius: float = 0.05,
) -> np.ndarray:
    """Quasi-static binding pairs E (paper §3.2, eq. for 𝓔; DESIGN.md §5).

    A dynamic point's motion is its displacement from the first to the last frame of ``tracks``
    (points not visible at both ends are skipped: a lost track understates its motion). Points moving
    less than the ``percentile``-th percentile of the dynamic points' motion — with the threshold at
    least ``min_px`` pixels, so that a percentile inside the tracking noise still selects the hinge-side
    points ("min 1 px") — are quasi-static; their dynamic Gaussians are each bound to the nearest static
    Gaussian within ``radius``.

    Args:
        tracks: (T, N, 2) pixel tracks of the dynamic points (row 0 the source frame).
        visible: (T, N) bool.
        point_to_gaussian: (N,) int Gaussian index of each point, −1 for none.
        means: (G, 3) Gaussian centres, metres.
        is_dynamic: (G,) bool part assignment.
        percentile: motion percentile below which a point is quasi-static, in [0, 100].
        min_px: smallest motion threshold, pixels.
        radius: largest distance of a bound static Gaussian, metres.

    Returns:
        (E, 2) int64 pairs (dynamic Gaussian, static Gaussian), sorted, without duplicates.
    """
    from scipy.spatial import cKDTree

    tracks = np.asarray(tracks, dtype=np.float64)
    visible = np.asarray(visible, dtype=bool)
    point_to_gaussian = np.asarray(point_to_gaussian, dtype=np.int64).reshape(-1)
    means = np.asarray(means, dtype=np.float64).reshape(-1, 3)
    is_dynamic = np.asarray(is_dynamic, dtype=bool).reshape(-1)
    empty = np.zeros((0, 2), dtype=np.int64)
    if tracks.ndim != 3 or tracks.shape[1] != len(point_to_gaussian) or visible.shape != tracks.shape[:2]:
        raise ValidationError(
            f"binding_pairs: tracks {tracks.shape}, visible {visible.shape} and "
            f"point_to_gaussian {point_to_gaussian.shape} disagree"
        )
    usable = visible[0] & visible[-1]
    if not usable.any() or is_dynamic.all() or not is_dynamic.any():
        return empty
    motion = np.linalg.norm(tracks[-1] - tracks[0], axis=-1)
    threshold = max(float(np.percentile(motion[usable], percentile)), float(min_px))
    quasi_static = usable & (motion <= threshold) & (point_to_gaussian >= 0)
    gaussians = np.unique(point_to_gaussian[quasi_static])
    gaussians = gaussians[is_dynamic[gaussians]]
    if len(gaussians) == 0:
        return empty
    static = np.flatnonzero(~is_dynamic)
    distance, nearest = cKDTree(means[static]).query(means[gaussians], distance_upper_bound=radius)
    bound = np.isfinite(distance)
    return np.stack([gaussians[bound], static[nearest[bound]]], axis=1).astype(np.int64)


# ------------------------------------------------------------------------------ 5b. region veto
def surface_regions(
    vertices: np.ndarray, faces: np.ndarray, camera: Any, crease_deg: float = 30.0
) -> np.ndarray:
    """Smooth surface regions of a mesh as the camera sees it: its faces, cut at creases.

    One ray per pixel centre; each pixel gets the normal of the face it hits. Two 4-neighbouring
    pixels whose normals differ by more than ``crease_deg`` lie on a crease (a box's edge, a door's
    rim); the connected components of the object's pixels that are on no crease are the regions.

    Args:
        vertices: (V, 3) mesh vertices, world, metres.
        faces: (F, 3) int triangles.
        camera: the sample's camera (``K``, ``world2cam``, ``width``, ``height``).
        crease_deg: smallest normal change of a crease, degrees.

    Returns:
        (H, W) int32 region per pixel, 1 … R; 0 where no surface is hit or on a crease.
    """
    import trimesh
    from scipy import ndimage

    from arthoi_bench.render.raycast import PinholeCamera, camera_rays

    width, height = int(camera.width), int(camera.height)
    mesh = trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64), process=False)
    origins, directions = camera_rays(PinholeCamera(camera.K, camera.world2cam, width, height), 1)
    face = mesh.ray.intersects_first(origins, directions).reshape(height, width)
    hit = face >= 0
    hit_normals = np.array(mesh.face_normals[face[hit]])
    away = np.einsum("ij,ij->i", hit_normals, directions.reshape(height, width, 3)[hit]) > 0
    hit_normals[away] *= -1  # two-sided: every normal faces the camera
    normals = np.zeros((height, width, 3))
    normals[hit] = hit_normals
    crease = np.zeros((height, width), dtype=bool)
    limit = np.cos(np.radians(crease_deg))
    for dr, dc in ((0, 1), (1, 0)):
        a, b = normals[: height - dr, : width - dc], normals[dr:, dc:]
        both = hit[: height - dr, : width - dc] & hit[dr:, dc:]
        edge = both & (np.einsum("ijk,ijk->ij", a, b) < limit)
        crease[: height - dr, : width - dc] |= edge
        crease[dr:, dc:] |= edge
    regions, _ = ndimage.label(hit & ~crease)
    return regions.astype(np.int32)


def rigid_track_votes(
    starts_cam: np.ndarray,
    ends: np.ndarray,
    labels: np.ndarray,
    groups: np.ndarray,
    K: np.ndarray,
    inlier_px: float = 3.0,
    seed: int = 0,
) -> np.ndarray:
    """Which part each tracked point's motion says it is on: a moving part, the static body, or neither.

    Each motion group's pose is fitted (PnP RANSAC, then refined on its inliers) to its own tracks.
    A *dynamic* track that some group's pose predicts within ``inlier_px`` votes for the group whose
    pose predicts it best; a dynamic one that no pose predicts (a static surface the part sweeps over
    drags its tracks along without moving rigidly with it) votes for the static body, and so does a
    *static* track (``labels == STATIC``) unless some part's pose predicts it too (a point near a
    hinge stays still under either); ambiguous tracks do not vote.

    Args:
        starts_cam: (N, 3) frame-0 points in the camera frame, metres (NaN: not liftable, no vote).
        ends: (N, 2) their pixels in the target frame.
        labels: (N,) motion labels of :func:`classify_motion`.
        groups: (N,) motion group 1 … K of the dynamic tracks (:func:`motion_groups`), 0 elsewhere.
        K: (3, 3) intrinsics.
        inlier_px: reprojection distance of a rigid inlier, pixels.
        seed: RANSAC seed.

    Returns:
        (N,) int vote: k ≥ 1 for moving part k, 0 for the static body, −1 for none.
    """
    import cv2

    starts_cam = np.asarray(starts_cam, dtype=np.float64).reshape(-1, 3)
    ends = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    labels = np.asarray(labels).reshape(-1)
    groups = np.asarray(groups, dtype=np.int64).reshape(-1)
    known = np.isfinite(starts_cam).all(axis=1) & np.isfinite(ends).all(axis=1)
    votes = np.full(len(labels), -1, dtype=np.int64)
    errors = []
    for group in range(1, int(groups.max(initial=0)) + 1):
        members = np.flatnonzero(known & (groups == group) & (labels == DYNAMIC))
        pose, inliers = pnp_ransac(starts_cam[members], ends[members], K, inlier_px, seed)
        error = np.full(len(labels), np.inf)
        if pose is not None:
            pose = pnp_refit(starts_cam[members[inliers]], ends[members[inliers]], K, pose)
            projected, _ = cv2.projectPoints(starts_cam[known], pose[0], pose[1], K, None)
            error[known] = np.linalg.norm(projected.reshape(-1, 2) - ends[known], axis=1)
        errors.append(error)
    # (N, K) reprojection errors; with no group, an (N, 1) column no track is rigid under.
    errors_k = np.stack(errors, axis=1) if errors else np.full((len(labels), 1), np.inf)
    best = np.argmin(errors_k, axis=1)
    rigid = errors_k[np.arange(len(labels)), best] <= inlier_px
    dynamic, static = known & (labels == DYNAMIC), known & (labels == STATIC)
    votes[dynamic & rigid] = best[dynamic & rigid] + 1
    # Not rigid under any part: the static body's. A still track a part's pose predicts too (by a
    # hinge) stays without a vote.
    votes[(dynamic | static) & ~rigid] = 0
    return votes


def region_veto(
    part_masks: list[np.ndarray],
    regions: np.ndarray,
    track_pixels: np.ndarray,
    votes: np.ndarray,
    min_votes: int = 5,
    min_share: float = 1.0 / 3.0,
    pixel_k: int = 0,
    pixel_px: float = 8.0,
    still: np.ndarray | None = None,
) -> tuple[list[np.ndarray], int]:
    """Take from each part's mask the surface regions whose tracks say they do not move with it.

    For part k and region R the votes are those of the tracks whose frame-0 pixel lies in R: for part
    k, and against it (the static body's votes; other parts' votes count for neither). With at least
    ``min_votes`` votes and part k's share below ``min_share``, R leaves part k's mask. Regions are only
    taken away, never added: a region can hold a part and a coplanar strip of the body (a door in its
    frame), and the segmenter's outline is kept inside it.

    With ``pixel_k`` > 0 the pixels no region decides — on a crease (region 0) or in a region with
    fewer than ``min_votes`` votes — are decided one by one (beyond the paper): of the ``pixel_k`` voting
    tracks nearest the pixel within ``pixel_px``, more against part k than for it take the pixel from
    its mask. Against a pixel count only the static votes of tracks that stayed ``still``: a moving
    track that no part's pose predicts can lie on the part itself (one that drifts over a microwave's
    door), which a region's many votes outvote and a pixel's few nearest do not (synth-hoi kitchen
    microwave: all 14 static votes on its door's creases came from such tracks, none from still ones).
    A small part's mask is mostly undecided pixels (the synth-hoi metaworld drawer: 149 of its 575 mask
    pixels on creases, the drawer's rims and the cabinet's edges around it).

    Args:
        part_masks: K (H, W) bool masks, one per moving part (part k + 1 is ``part_masks[k]``).
        regions: (H, W) int regions of :func:`surface_regions` (0: none).
        track_pixels: (N, 2) frame-0 pixels (u, v) of the tracks; NaN for none.
        votes: (N,) votes of :func:`rigid_track_votes`.
        min_votes: smallest vote count that decides a region.
        min_share: a region stays in part k's mask when part k has at least this share of its votes.
        pixel_k: voting tracks that decide an undecided pixel (0: such pixels stay).
        pixel_px: how far from a pixel its deciding tracks may lie, pixels.
        still: (N,) bool tracks that did not move (static motion label); None: every static vote counts
            against a pixel.

    Returns:
        The new masks and the number of pixels taken away.
    """
    height, width = regions.shape
    pixels = np.asarray(track_pixels, dtype=np.float64).reshape(-1, 2)
    votes = np.asarray(votes).reshape(-1)
    known = np.isfinite(pixels).all(axis=1)
    cols = np.clip(np.rint(np.nan_to_num(pixels[:, 0])).astype(np.int64), 0, width - 1)
    rows = np.clip(np.rint(np.nan_to_num(pixels[:, 1])).astype(np.int64), 0, height - 1)
    track_region = np.where(known, regions[rows, cols], 0)
    still_tracks = np.ones(len(votes), dtype=bool) if still is None else np.asarray(still, dtype=bool)
    result, removed = [], 0
    for k, mask in enumerate(part_masks, start=1):
        mask = mask.copy()
        thin = [0]  # regions no face vote decides: creases, and faces with under min_votes votes
        for region in np.unique(regions[mask]):
            if region == 0:
                continue
            here = track_region == region
            for_part, against = int((here & (votes == k)).sum()), int((here & (votes == 0)).sum())
            if for_part + against < min_votes:
                thin.append(int(region))
            elif for_part < min_share * (for_part + against):
                taken = mask & (regions == region)
                removed += int(taken.sum())
                mask &= ~taken
        if pixel_k <= 0:
            result.append(mask)
            continue
        voters = np.flatnonzero(known & ((votes == k) | ((votes == 0) & still_tracks)))
        undecided = mask & np.isin(regions, thin)
        if len(voters) and undecided.any():
            from scipy.spatial import cKDTree

            at_rows, at_cols = np.nonzero(undecided)
            at = np.column_stack([at_cols, at_rows]).astype(np.float64)
            distance, nearest = cKDTree(pixels[voters]).query(at, k=pixel_k, distance_upper_bound=pixel_px)
            distance, nearest = distance.reshape(len(at_rows), -1), nearest.reshape(len(at_rows), -1)
            # (n, pixel_k) votes of the nearest tracks; −1 where fewer lie within pixel_px.
            near = np.where(np.isfinite(distance), votes[voters][np.minimum(nearest, len(voters) - 1)], -1)
            taken = (near == 0).sum(axis=1) > (near == k).sum(axis=1)
            mask[at_rows[taken], at_cols[taken]] = False
            removed += int(taken.sum())
        result.append(mask)
    return result, removed


# ------------------------------------------------------------------------------ 8b. change veto
def unchanged_pixels(
    video: np.ndarray,
    object_masks: np.ndarray,
    t_ref: int = 0,
    blur_sigma_px: float = 1.0,
    threshold: float = 8.0,
    min_frames: int = 3,
    detectable_motion_px: float = 3.0,
    occluders: np.ndarray | None = None,
    min_observed: float = 0.5,
) -> np.ndarray:
    """Pixels of the object at ``t_ref`` whose appearance never changes: evidence of the static part.

    With the camera fixed (DESIGN.md §4), a pixel that shows the same colour in every frame shows a
    surface that did not move. A pixel *changes* in frame t when its blurred colour differs from frame
    ``t_ref`` by more than ``threshold`` in some channel, or when it leaves the object mask; it is
    *unchanged* when that happens in fewer than ``min_frames`` frames (a few noisy frames do not count).
    The converse does not hold — a static surface occluded by the moving part changes too — so only
    "unchanged" is used, as a veto on the dynamic mask (:func:`segment_parts`, ``change_veto``).

    An untextured surface does not change colour when it moves either (the aperture problem: on the
    tests' flat-coloured cabinet 84 % of the pixels an ungated veto removed lay on the moving door), so
    only *textured* pixels can be unchanged: those where a motion of ``detectable_motion_px`` along the
    local gradient would exceed ``threshold`` (blurred grey gradient ≥ threshold / detectable_motion_px).
    A moved texture can also match the old one by chance along thin curves of equal colour; an opening
    with a 3 × 3 square keeps only unchanged regions at least 3 pixels wide.

    With ``occluders`` (the human's masks), a frame where an occluder covers the pixel says nothing
    about the surface behind it and is not counted either way; a pixel must then be seen (not
    occluded) in at least ``min_observed`` of the other frames to be unchanged.

    Args:
        video: (T, H, W, 3) uint8.
        object_masks: (T, H, W) bool object masks.
        t_ref: the frame the mask is in (the canonical frame 0).
        blur_sigma_px: Gaussian blur of the grey images before differencing, pixels (sub-pixel
            interpolation noise and texture aliasing).
        threshold: difference (0–255) in any RGB channel that counts as a change.
        min_frames: a pixel must change in at least this many frames.
        detectable_motion_px: the texture gate (see above), pixels.
        occluders: (T, H, W) bool masks of what may cover the object (the human), or None.
        min_observed: with ``occluders``, the smallest fraction of the other frames a pixel is seen in.

    Returns:
        (H, W) bool, True where the textured object pixel at ``t_ref`` stays unchanged through the video.
    """
    import cv2

    from arthoi_bench.methods.common.point_tracking import to_gray

    video = np.asarray(video)
    masks = np.asarray(object_masks, dtype=bool)
    if video.ndim != 4 or masks.shape != video.shape[:3]:
        raise ValidationError(
            f"unchanged_pixels: video {video.shape} and object masks {masks.shape} do not match"
        )

    def blurred(frame: np.ndarray) -> np.ndarray:
        colour = np.asarray(frame, dtype=np.float32)
        return cv2.GaussianBlur(colour, (0, 0), blur_sigma_px) if blur_sigma_px > 0 else colour

    covered = None
    if occluders is not None:
        covered = np.asarray(occluders, dtype=bool)
        if covered.shape != masks.shape:
            raise ValidationError(
                f"unchanged_pixels: occluder masks {covered.shape} and object masks {masks.shape} differ"
            )
    reference = blurred(video[t_ref])
    changes = np.zeros(masks.shape[1:], dtype=np.int32)
    observed = np.zeros(masks.shape[1:], dtype=np.int32)
    for t in range(len(video)):
        if t == t_ref:
            continue
        difference = np.abs(blurred(video[t]) - reference).max(axis=-1)  # the most-changed channel
        changed = (difference > threshold) | ~masks[t]
        seen = np.ones_like(changed) if covered is None else ~covered[t]
        changes += changed & seen
        observed += seen
    grey = to_gray(video[t_ref]).astype(np.float32)
    grey = cv2.GaussianBlur(grey, (0, 0), blur_sigma_px) if blur_sigma_px > 0 else grey
    gradient = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1)) / 8.0
    textured = gradient >= threshold / detectable_motion_px  # Sobel / 8: grey levels per pixel
    unchanged = masks[t_ref] & textured & (changes < min_frames)
    if covered is not None:
        unchanged &= observed >= min_observed * max(len(video) - 1, 1)
    unchanged = unchanged.astype(np.uint8)
    # A moved texture can match the old one by chance along thin iso-colour curves: keep only regions
    # at least 3 × 3 pixels wide (morphological opening).
    unchanged = cv2.morphologyEx(unchanged, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    return unchanged.astype(bool)


# ------------------------------------------------------------------------------ 8c. motion groups
def pnp_ransac(
    points_cam: np.ndarray, dst: np.ndarray, K: np.ndarray, inlier_px: float, seed: int
) -> tuple[tuple[np.ndarray, np.ndarray] | None, np.ndarray]:
    """One rigid pose of 3D points seen at 2D positions: OpenCV's EPnP in RANSAC (1000 iterations, seeded).

    Args:
        points_cam: (N, 3) points in the camera frame at frame 0, metres.
        dst: (N, 2) their pixels in the target frame.
        K: (3, 3) intrinsics.
        inlier_px: inlier reprojection distance, pixels.
        seed: OpenCV's RNG seed.

    Returns:
        ``((rvec, tvec), inliers (N,) bool)``, or ``(None, all False)`` with fewer than 6 points or no pose.
    """
    import cv2

    none = np.zeros(len(points_cam), dtype=bool)
    if len(points_cam) < 6:
        return None, none
    cv2.setRNGSeed(int(seed))
    ok, rvec, tvec, inliers = cv2.solvePnPRansac(
        points_cam, dst, K, None, iterationsCount=1000, reprojectionError=inlier_px, confidence=0.999,
        flags=cv2.SOLVEPNP_EPNP,
    )  # fmt: skip
    if not ok or inliers is None:
        return None, none
    mask = none.copy()
    mask[inliers.reshape(-1)] = True
    return (rvec, tvec), mask


def pnp_refit(
    points_cam: np.ndarray, dst: np.ndarray, K: np.ndarray, pose: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """``pose`` refined on the given points by iterative PnP from it (unchanged with fewer than 6 points)."""
    import cv2

    if len(points_cam) < 6:
        return pose
    ok, rvec, tvec = cv2.solvePnP(
        points_cam, dst, K, None, pose[0].copy(), pose[1].copy(), useExtrinsicGuess=True,
        flags=cv2.SOLVEPNP_ITERATIVE,
    )  # fmt: skip
    return (rvec, tvec) if ok else pose


def motion_groups(
    points_cam: np.ndarray,
    dst: np.ndarray,
    K: np.ndarray,
    max_groups: int = 3,
    inlier_px: float = 3.0,
    min_fraction: float = 0.15,
    min_tracks: int = 12,
    distinct_factor: float = 2.0,
    separation_px: float = 12.0,
    seed: int = 0,
) -> np.ndarray:
    """Split moving tracks into rigid motion groups, one per moving part (beyond the paper).

    Each track has a 3D start (its pixel at frame 0 lifted with the canonical object's depth, in the
    camera frame) and a 2D end (its pixel in the target frame). A rigid part moves all its points by one
    SE(3), so the groups are found by sequential RANSAC on perspective-n-point poses: the pose with the
    most inliers (reprojection within ``inlier_px``) takes its inliers; the rest is searched again; a
    further group needs at least ``min_fraction`` of the moving tracks and ``min_tracks`` tracks. The
    groups are then refined (each track to the pose that predicts it best, each pose refitted to its
    tracks, five times); k groups are kept only if their mean residual (truncated at 4 · inlier_px) is
    ``distinct_factor`` times below that of k − 1 (k = 1: one pose for all tracks) *and* every group's
    tracks are predicted badly by the other groups' poses (median residual ≥ ``separation_px``). The
    second test is what tells parts from noise: on the default set and seed 1 the true splits (the
    two-door cabinets) had separations of 18.6–20.4 px, the false candidate splits of single parts (noisy
    tracks near edges and handles) at most 9.6 px, though their residual score also halved. A 3D rigid motion
    rather than an image homography: a handle standing off a door's plane moves with the door but not
    by the door's homography, and homography groups split single doors on other seeds (seed 1: the
    metaworld door, the slide cabinet and a microwave). Tracks no group predicts within
    ``3 · inlier_px`` join the largest group.

    Args:
        points_cam: (N, 3) track starts in the camera frame at frame 0, metres (z > 0).
        dst: (N, 2) positions in the target frame, pixels.
        K: (3, 3) intrinsics.
        max_groups: at most this many groups.
        inlier_px: RANSAC inlier reprojection distance, pixels.
        min_fraction: smallest share of the tracks a second or later group needs.
        min_tracks: smallest track count of a second or later group.
        distinct_factor: how many times smaller the residual score of k groups must be than of k − 1.
        separation_px: smallest median residual of a group's tracks under the other groups' poses, px.
        seed: OpenCV's RNG seed for RANSAC (deterministic).

    Returns:
        (N,) int group per track, 1 … K (1: the largest), K ≥ 1; all ones when N < 8.
    """
    import cv2

    points_cam = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    dst = np.asarray(dst, dtype=np.float64).reshape(-1, 2)
    if len(points_cam) != len(dst):
        raise ValidationError(f"motion_groups: {len(points_cam)} 3D starts but {len(dst)} 2D ends")
    K = np.asarray(K, dtype=np.float64)
    n = len(dst)
    groups = np.ones(n, dtype=np.int64)
    if n < 8 or max_groups <= 1:
        return groups
    Pose = tuple[np.ndarray, np.ndarray]

    def fit(indices: np.ndarray) -> tuple[Pose | None, np.ndarray]:
        return pnp_ransac(points_cam[indices], dst[indices], K, inlier_px, seed)

    def refit(pose: Pose, members: np.ndarray) -> Pose:
        return pnp_refit(points_cam[members], dst[members], K, pose)

    def residuals(pose: Pose) -> np.ndarray:
        projected, _ = cv2.projectPoints(points_cam, pose[0], pose[1], K, None)
        return np.linalg.norm(projected.reshape(-1, 2) - dst, axis=1)

    poses: list[Pose] = []
    remaining = np.arange(n)
    while len(poses) < max_groups and len(remaining) >= 6:
        pose, inliers = fit(remaining)
        count = int(inliers.sum())
        if pose is None or (poses and (count < min_tracks or count < min_fraction * n)):
            break
        poses.append(refit(pose, remaining[inliers]))
        remaining = remaining[~inliers]
    if len(poses) <= 1:
        return groups

    def refine(candidates: list[Pose]) -> np.ndarray:
        """(N, k) residuals after alternating assignment and refitting, five times."""
        for _ in range(5):
            owner = np.argmin(np.stack([residuals(c) for c in candidates], axis=1), axis=1)
            candidates = [refit(c, np.flatnonzero(owner == k)) for k, c in enumerate(candidates)]
        return np.stack([residuals(c) for c in candidates], axis=1)

    def score(errors: np.ndarray) -> float:
        """Mean residual truncated at 4 · inlier_px: a median would ignore a minority group's misfit."""
        return float(np.minimum(errors.min(axis=1), 4 * inlier_px).mean())

    single, inliers = fit(np.arange(n))
    best = residuals(refit(single, np.flatnonzero(inliers)))[:, None] if single is not None else None
    if best is None:
        return groups

    def separation(errors: np.ndarray) -> float:
        """Smallest over groups of the median residual of its tracks under the best *other* pose."""
        owner = np.argmin(errors, axis=1)
        medians = []
        for j in range(errors.shape[1]):
            others = np.delete(errors[owner == j], j, axis=1)
            medians.append(float(np.median(others.min(axis=1))) if len(others) else 0.0)
        return min(medians)

    for k in range(2, len(poses) + 1):
        errors = refine(poses[:k])
        if score(errors) * distinct_factor > score(best) or separation(errors) < separation_px:
            break
        best = errors
    if best.shape[1] == 1:
        return groups
    errors = best
    groups = np.argmin(errors, axis=1) + 1
    groups[errors.min(axis=1) > 3 * inlier_px] = 1
    # Renumber by size (1: the largest) and drop groups that ended up too small.
    n_candidates = errors.shape[1]
    sizes = np.bincount(groups, minlength=n_candidates + 1)[1:]
    order = np.argsort(-sizes, kind="stable")
    renumber = np.zeros(n_candidates + 1, dtype=np.int64)
    for rank, group in enumerate(order):
        keep = sizes[group] >= min_tracks and (rank == 0 or sizes[group] >= min_fraction * n)
        renumber[group + 1] = rank + 1 if keep else 1
    groups = renumber[groups]
    # Close the numbering gaps left by dropped groups.
    _, groups = np.unique(groups, return_inverse=True)
    return groups.astype(np.int64) + 1


def moves_as_one_body(
    points_cam: np.ndarray,
    dst: np.ndarray,
    is_dynamic: np.ndarray,
    K: np.ndarray,
    inlier_px: float = 3.0,
    min_fraction: float = 0.8,
    min_tracks: int = 12,
    min_motion_ratio: float = 0.5,
    seed: int = 0,
) -> bool:
    """Whether the whole object moves as one rigid body (a pushed box), not a part on a still base.

    A rigid object moved towards or away from the camera hardly moves the pixels near the focus of
    expansion: tracks there fall under τ_s and look "static", and the segmentation would cut the object
    in two. So the tracks called static are tested against the dynamic tracks' rigid motion: one
    perspective-n-point pose (RANSAC, then refitted to its inliers) is fitted to the dynamic tracks; the
    object moves as one body when that pose predicts at least ``min_fraction`` of the dynamic tracks *and*
    of the static tracks within ``inlier_px``, and moves the static tracks' points in 3D by at least
    ``min_motion_ratio`` times the dynamic ones' (median). On an articulated object the moving part's
    pose throws most of the base's tracks off (a door turned 20° moves base points 10 cm from its hinge
    by centimetres); where the base's visible points all lie near the hinge (the laptops of synth-artic)
    the pose predicts them, but because they sit on its axis and hardly move in 3D, while a pushed box's
    "static" points move as far as the rest, along their viewing rays (beyond the paper, which assumes a
    static base).

    Args:
        points_cam: (N, 3) track starts in the camera frame at frame 0, metres (z > 0).
        dst: (N, 2) positions in the target frame, pixels.
        is_dynamic: (N,) bool, True for the dynamic tracks (the others are the static ones).
        K: (3, 3) intrinsics.
        inlier_px: a track is predicted when the pose reprojects it within this distance, pixels.
        min_fraction: share of each set (dynamic, static) the pose must predict.
        min_tracks: fewer dynamic tracks than this: False (nothing to fit).
        min_motion_ratio: the static points' median 3D motion under the pose over the dynamic inliers'.
        seed: OpenCV's RNG seed for RANSAC.

    Returns:
        True when one rigid motion explains both sets (or all tracks are dynamic and it explains them).
    """
    import cv2

    points_cam = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    dst = np.asarray(dst, dtype=np.float64).reshape(-1, 2)
    dynamic = np.asarray(is_dynamic, dtype=bool)
    if int(dynamic.sum()) < max(min_tracks, 6):
        return False
    K = np.asarray(K, dtype=np.float64)
    pose, inliers = pnp_ransac(points_cam[dynamic], dst[dynamic], K, inlier_px, seed)
    if pose is None or inliers.sum() < 6:
        return False
    members = np.flatnonzero(dynamic)[inliers]
    rvec, tvec = pnp_refit(points_cam[members], dst[members], K, pose)
    projected, _ = cv2.projectPoints(points_cam, rvec, tvec, K, None)
    predicted = np.linalg.norm(projected.reshape(-1, 2) - dst, axis=1) <= inlier_px
    if float(predicted[dynamic].mean()) < min_fraction:
        return False
    if not (~dynamic).any():
        return True
    if float(predicted[~dynamic].mean()) < min_fraction:
        return False
    # Predicted, but how: static tracks near a hinge are predicted by the part's rotation because they
    # barely move in 3D (on the axis), a pushed box's because they move along their viewing rays.
    rotation, _ = cv2.Rodrigues(rvec)
    moved_3d = np.linalg.norm(points_cam @ rotation.T + tvec.reshape(1, 3) - points_cam, axis=1)
    return float(np.median(moved_3d[~dynamic])) >= min_motion_ratio * float(np.median(moved_3d[members]))


# ------------------------------------------------------------------------------------ 9. the chain
@dataclass(frozen=True)
class FlowSegmentationConfig:
    """Settings of :func:`segment_parts` (defaults: the paper and DESIGN.md §5 where they say).

    Attributes:
        tau_d: dynamic threshold τ_d, pixels.
        tau_s: static threshold τ_s, pixels.
        t_src: source frame.
        motion_factor: the target frame needs this many τ_d of motion (see :func:`select_frames`).
        n_track_points: points sampled on the object mask at ``t_src``.
        min_point_distance: smallest distance between sampled points, pixels.
        n_pos: positive prompts (k-means clusters of the dynamic points).
        n_neg: negative prompts (clusters of the static points).
        render_supersample: colour samples per pixel axis of the canonical render.
        splat_k: Gaussians composited per pixel in :func:`backproject_mask`.
        splat_scale: Gaussian σ as a multiple of the local point spacing.
        min_seen_weight: a Gaussian whose pixel weight s_d + s_s is below this is unseen (hidden
            Gaussians still collect the tiny weight the 0.99 α clamp lets through; a visible one collects
            about 2πσ², σ in pixels).
        fill_unseen: unseen Gaussians (the back and inside of the object) within ``fill_radius`` local
            spacings of a seen Gaussian take its label (beyond the paper, which leaves them to the
            connectivity step: a closed door's back is then static); the others are static. Done before
            the connectivity refinement.
        fill_radius: reach of ``fill_unseen``, in median local point spacings (the back of a thin
            panel is about one spacing behind its front; a cabinet's inside is farther).
        fill_through: before ``fill_unseen``, an unseen point takes the label of the seen surface its
            inward normal runs into within ``fill_thickness_m`` (:func:`through_thickness_labels`: the
            back of a door or lid thicker than ``fill_radius`` spacings; beyond the paper).
        fill_thickness_m: thickest panel ``fill_through`` reaches through, metres.
        refine_k: neighbours in the connectivity graph.
        binding_percentile: quasi-static motion percentile.
        binding_min_px: smallest quasi-static threshold, pixels.
        binding_radius: binding radius r, metres.
        match_px: a tracked point maps to the nearest visible Gaussian within this distance, pixels.
        region_veto: the segmenter's mask of each part loses the smooth surface regions (the canonical
            mesh's faces as the camera sees them, cut at creases: :func:`surface_regions`) whose tracks
            say they do not move rigidly with the part (:func:`rigid_track_votes`,
            :func:`region_veto`; beyond the paper: the classical segmenter grows over a box's other
            faces where they share the part's texture).
        region_crease_deg: normal change of a crease between regions, degrees.
        region_min_votes: tracks a region needs before its votes count.
        region_min_share: a region stays in a part's mask with at least this share of its votes.
        region_pixel_k: the pixels no region decides are decided by this many nearest voting tracks
            (:func:`region_veto`'s ``pixel_k``; 0: they stay).
        region_pixel_px: how far those tracks may lie from the pixel, pixels.
        change_veto: pixels of the segmenter's dynamic mask that never change colour through the video
            (:func:`unchanged_pixels`) are static (beyond the paper: the classical segmenter grows over
            similarly textured static surfaces).
        change_threshold: grey-level change of :func:`unchanged_pixels`.
        change_min_frames: frames a pixel must change in (:func:`unchanged_pixels`).
        occluder_aware: with human masks, tracks are dropped from the frame they come within
            ``occluder_margin_px`` of the human (:class:`OccluderAwareTracker`) and the change veto
            ignores frames where the human covers a pixel (beyond the paper).
        occluder_margin_px: clearance from the human's mask, pixels. Half the 15-pixel window (7) would
            keep the window clear of the hand, but on the synth-hoi metaworld drawer, which the person
            stands in front of, it ended every track; the forward–backward check catches the rest.
        max_parts: at most this many moving parts (:func:`motion_groups`; 1: the paper's single part).
        group_inlier_px: RANSAC inlier distance of :func:`motion_groups`, pixels.
        whole_body_check: when one rigid motion of the dynamic tracks also predicts the static ones
            (:func:`moves_as_one_body`), the whole object is one moving part (beyond the paper).
        whole_body_fraction: ``min_fraction`` of :func:`moves_as_one_body`.
        seed: seeds point sampling and k-means.
    """

    tau_d: float = 5.0
    tau_s: float = 2.0
    t_src: int = 0
    motion_factor: float = 3.0
    n_track_points: int = 400
    min_point_distance: float = 2.0
    n_pos: int = 8
    n_neg: int = 8
    render_supersample: int = 2
    splat_k: int = 16
    splat_scale: float = 1.5
    min_seen_weight: float = 0.05
    fill_unseen: bool = True
    fill_radius: float = 2.0
    fill_through: bool = True
    fill_thickness_m: float = 0.1
    refine_k: int = 8
    binding_percentile: float = 10.0
    binding_min_px: float = 1.0
    binding_radius: float = 0.05
    match_px: float = 1.5
    region_veto: bool = True
    region_crease_deg: float = 30.0
    region_min_votes: int = 5
    region_min_share: float = 1.0 / 3.0
    region_pixel_k: int = 0
    region_pixel_px: float = 8.0
    change_veto: bool = True
    change_threshold: float = 8.0
    change_min_frames: int = 3
    occluder_aware: bool = True
    occluder_margin_px: float = 3.0
    max_parts: int = 3
    group_inlier_px: float = 3.0
    whole_body_check: bool = True
    whole_body_fraction: float = 0.8
    seed: int = 0


@dataclass(frozen=True)
class SegmentationResult:
    """Output of :func:`segment_parts`.

    Attributes:
        point_is_dynamic: (P,) bool assignment of the canonical points (the Gaussians here).
        pos_prompts: (P', 2) float positive prompts, pixels in the canonical render.
        neg_prompts: (Q', 2) float negative prompts.
        t_src: source frame.
        t_tgt: target frame.
        binding_pairs: (E, 2) int (dynamic point, static point) indices into the canonical points.
        dynamic_mask: (H, W) bool segmenter output on the canonical render (all moving parts).
        diagnostics: counts and intermediate arrays (see :func:`segment_parts`).
        point_part: (P,) int part of each canonical point: 0 static, 1 … K the moving parts (None:
            ``point_is_dynamic`` as 0 / 1).
        part_masks: K (H, W) bool masks, one per moving part (None: ``[dynamic_mask]``).
    """

    point_is_dynamic: np.ndarray
    pos_prompts: np.ndarray
    neg_prompts: np.ndarray
    t_src: int
    t_tgt: int
    binding_pairs: np.ndarray
    dynamic_mask: np.ndarray
    diagnostics: dict[str, Any] = field(default_factory=dict)
    point_part: np.ndarray | None = None
    part_masks: tuple[np.ndarray, ...] | None = None

    @property
    def parts(self) -> np.ndarray:
        """(P,) int part per canonical point (0 static, 1 … K moving)."""
        if self.point_part is not None:
            return self.point_part
        return np.asarray(self.point_is_dynamic, dtype=np.int64)

    @property
    def n_moving_parts(self) -> int:
        """K, the number of moving parts found (0 when nothing moves)."""
        return int(self.parts.max()) if len(self.parts) else 0


def map_tracks_to_gaussians(
    uv_points: np.ndarray, uv_gaussians: np.ndarray, candidates: np.ndarray, max_px: float
) -> np.ndarray:
    """(N,) index of the nearest candidate Gaussian within ``max_px`` of each 2D point, −1 for none."""
    from scipy.spatial import cKDTree

    result = -np.ones(len(uv_points), dtype=np.int64)
    ok = np.isfinite(uv_points).all(axis=1)
    if len(candidates) == 0 or not ok.any():
        return result
    distance, nearest = cKDTree(uv_gaussians[candidates]).query(uv_points[ok], distance_upper_bound=max_px)
    found = np.isfinite(distance)
    result[np.flatnonzero(ok)[found]] = candidates[nearest[found]]
    return result


def segment_parts(
    sample: Sample,
    tracker: PointTracker | None = None,
    segmenter: PromptSegmenter | None = None,
    config: FlowSegmentationConfig | None = None,
) -> SegmentationResult:
    """Flow-based part segmentation of a Sample's canonical object (stages 1–8 of this module).

    Reads only inputs: ``video``, ``masks.object``, ``masks.human`` (when there is one), ``camera`` and
    ``canonical_object``.

    Args:
        sample: the sample (as a method sees it).
        tracker: point tracker (default :class:`LucasKanadeTracker`).
        segmenter: prompt segmenter (default :class:`GrabCutSegmenter`).
        config: settings.

    Returns:
        The assignment of the canonical points, prompts, frames, binding pairs and diagnostics:
        ``n_tracked``, ``n_dynamic_tracks``, ``n_static_tracks``, ``n_ambiguous_tracks``,
        ``n_unseen`` (Gaussians with no pixel weight), ``n_filled_through`` (of them labelled by
        :func:`through_thickness_labels`), ``n_refined`` (changed by connectivity),
        ``s_dynamic`` / ``s_static`` (P,), ``render`` (:class:`CanonicalRender`), ``segmenter_path``.
    """
    config = config or FlowSegmentationConfig()
    tracker = tracker or LucasKanadeTracker()
    segmenter = segmenter or GrabCutSegmenter()
    rng = np.random.default_rng(config.seed)
    video, object_masks, camera = sample.video, sample.masks.object, sample.camera
    canonical = sample.canonical_object
    occluders = sample.masks.human if config.occluder_aware else None
    if occluders is not None:
        tracker = OccluderAwareTracker(tracker, occluders, config.occluder_margin_px)

    t_src, t_tgt = select_frames(
        video, object_masks, tracker, t_src=config.t_src, tau_d=config.tau_d,
        motion_factor=config.motion_factor,
    )  # fmt: skip
    points = sample_track_points(
        object_masks[t_src], video[t_src], config.n_track_points, config.min_point_distance
    )
    tracks, visible = tracker.track(video, points, t_src, t_tgt)
    displacement = np.linalg.norm(tracks[-1] - tracks[0], axis=-1)
    displacement[~(visible[0] & visible[-1])] = np.nan  # a lost track says nothing about its end
    labels = classify_motion(displacement, config.tau_d, config.tau_s)

    # Prompts and the point → Gaussian map live in the canonical (frame-0) image.
    if t_src == 0:
        points0, known0 = points, visible[0]
    else:
        back, back_visible = tracker.track(video, points, t_src, 0)
        points0, known0 = back[-1], back_visible[-1]
    usable = known0 & (labels != AMBIGUOUS)
    pos, neg = kmeans_prompts(points0[usable], labels[usable], config.n_pos, config.n_neg, rng)

    render = render_canonical(sample, supersample=config.render_supersample)

    # Moving parts: rigid motion groups of the dynamic tracks (one group: the paper's single part), each
    # track's frame-0 pixel lifted to 3D with the canonical object's own depth (not ground truth).
    height, width = render.depth.shape
    pixel = np.clip(np.rint(np.nan_to_num(points0)).astype(np.int64), 0, [width - 1, height - 1])
    depth0 = render.depth[pixel[:, 1], pixel[:, 0]].astype(np.float64)
    track_group = np.zeros(len(points), dtype=np.int64)
    grouped = usable & (labels == DYNAMIC) & visible[0] & visible[-1] & (depth0 > 0)
    starts = backproject_pixels(points0[grouped], depth0[grouped], camera.K, np.eye(4))  # camera frame
    if config.whole_body_check:
        liftable = usable & visible[0] & visible[-1] & (depth0 > 0)
        lifted = backproject_pixels(points0[liftable], depth0[liftable], camera.K, np.eye(4))
        if moves_as_one_body(
            lifted, tracks[-1][liftable], labels[liftable] == DYNAMIC, camera.K, config.group_inlier_px,
            config.whole_body_fraction, seed=config.seed,
        ):  # fmt: skip
            n_points = len(canonical.points)
            return SegmentationResult(
                point_is_dynamic=np.ones(n_points, dtype=bool), pos_prompts=pos, neg_prompts=neg, t_src=t_src,
                t_tgt=t_tgt, binding_pairs=np.zeros((0, 2), dtype=np.int64), dynamic_mask=render.mask.copy(),
                diagnostics={
                    "n_tracked": int(len(points)), "n_dynamic_tracks": int((labels == DYNAMIC).sum()),
                    "n_static_tracks": int((labels == STATIC).sum()),
                    "n_ambiguous_tracks": int((labels == AMBIGUOUS).sum()), "render": render,
                    "segmenter_path": "whole body (one rigid motion)", "n_track_groups": 1,
                    "whole_body": True,
                },
                point_part=np.ones(n_points, dtype=np.int64), part_masks=(render.mask.copy(),),
            )  # fmt: skip
    track_group[grouped] = motion_groups(
        starts, tracks[-1][grouped], camera.K, config.max_parts, config.group_inlier_px, seed=config.seed
    )
    n_parts = max(int(track_group.max()), 1)
    segment_with_info = getattr(segmenter, "segment_with_info", None)

    def run_segmenter(positive: np.ndarray, negative: np.ndarray) -> tuple[np.ndarray, str]:
        if segment_with_info is not None:
            mask, path = segment_with_info(render.image, positive, negative, render.mask)
        else:
            mask, path = segmenter.segment(render.image, positive, negative, render.mask), "segment"
        return np.asarray(mask, dtype=bool) & render.mask, path

    if n_parts == 1:
        dynamic_mask, segmenter_path = run_segmenter(pos, neg)
        part_masks = [dynamic_mask]
    else:
        # One segmenter call per part: its tracks' clusters are the positives, the static clusters and
        # the other parts' clusters the negatives; a pixel claimed twice goes to the nearer part's tracks.
        group_points = [points0[grouped & (track_group == k)] for k in range(1, n_parts + 1)]
        group_prompts = [_cluster_centres(members, config.n_pos, rng) for members in group_points]
        part_masks, paths = [], []
        for k in range(n_parts):
            others = [group_prompts[j] for j in range(n_parts) if j != k]
            mask, path = run_segmenter(group_prompts[k], np.concatenate([neg, *others]))
            part_masks.append(mask)
            paths.append(path)
        segmenter_path = "+".join(paths)
        pos = np.concatenate(group_prompts)
        claimed = np.stack(part_masks).sum(axis=0) > 1
        if claimed.any():
            from scipy.spatial import cKDTree

            rows, cols = np.nonzero(claimed)
            pixels = np.column_stack([cols, rows]).astype(np.float64)
            distances = np.stack([cKDTree(members).query(pixels)[0] for members in group_points], axis=1)
            owner = np.argmin(distances, axis=1)
            for k in range(n_parts):
                part_masks[k][rows, cols] = owner == k
        dynamic_mask = np.any(part_masks, axis=0)
    n_region_vetoed = 0
    if config.region_veto:
        liftable = known0 & visible[0] & visible[-1] & (depth0 > 0)
        starts_all = np.full((len(points), 3), np.nan)
        starts_all[liftable] = backproject_pixels(points0[liftable], depth0[liftable], camera.K, np.eye(4))
        votes = rigid_track_votes(
            starts_all, np.where(visible[-1][:, None], tracks[-1], np.nan), labels, track_group, camera.K,
            config.group_inlier_px, seed=config.seed,
        )  # fmt: skip
        regions = surface_regions(canonical.vertices, canonical.faces, camera, config.region_crease_deg)
        part_masks, n_region_vetoed = region_veto(
            list(part_masks), regions, np.where(known0[:, None], points0, np.nan), votes,
            config.region_min_votes, config.region_min_share, config.region_pixel_k, config.region_pixel_px,
            still=labels == STATIC,
        )  # fmt: skip
        dynamic_mask = np.any(part_masks, axis=0)
    n_vetoed = 0
    if config.change_veto:
        unchanged = unchanged_pixels(
            video, object_masks, 0, threshold=config.change_threshold, min_frames=config.change_min_frames,
            occluders=None if occluders is None else dilate_masks(occluders, 1.0),  # its blended edge too
        )
        n_vetoed = int((dynamic_mask & unchanged).sum())
        dynamic_mask &= ~unchanged
        part_masks = [mask & ~unchanged for mask in part_masks]

    means = canonical.points.astype(np.float64)
    spacings = local_spacing(means)
    radii = config.splat_scale * spacings
    median_spacing = float(np.median(spacings))  # metres; the unit of the fills below

    def splat(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return backproject_mask(
            mask, means, radii, np.ones(len(means)), camera, region=render.mask, k=config.splat_k
        )

    s_dynamic, s_static = splat(dynamic_mask)
    seen = (s_dynamic + s_static) >= config.min_seen_weight
    is_dynamic = seen & (s_dynamic > s_static)
    point_part = is_dynamic.astype(np.int64)
    if n_parts > 1:
        s_parts = np.stack([splat(mask)[0] for mask in part_masks], axis=1)  # (P, K)
        point_part = np.where(is_dynamic, np.argmax(s_parts, axis=1) + 1, 0)
    n_filled_through, known = 0, seen
    if config.fill_through and seen.any() and not seen.all():
        point_part, filled = through_thickness_labels(
            means, canonical.point_normals, canonical.vertices, canonical.faces, seen, point_part,
            config.fill_thickness_m, median_spacing,
        )  # fmt: skip
        n_filled_through = int(filled.sum())
        known = seen | filled  # decided: the radius fill below leaves them alone
        is_dynamic = point_part > 0
    if config.fill_unseen and seen.any() and not known.all():
        from scipy.spatial import cKDTree

        reach = config.fill_radius * median_spacing
        # Sources are the seen points only: a filled panel's back would carry its label on to what lies
        # right behind it (a fridge's body behind its door).
        distance, nearest = cKDTree(means[seen]).query(means[~known], distance_upper_bound=reach)
        near = np.isfinite(distance)
        unknown = np.flatnonzero(~known)
        point_part[unknown[near]] = point_part[np.flatnonzero(seen)[nearest[near]]]
        is_dynamic = point_part > 0
    refined = refine_connectivity(means, is_dynamic, k=config.refine_k)
    point_part = np.where(refined, point_part, 0)
    newly_dynamic = refined & (point_part == 0)
    if newly_dynamic.any():  # moved to the dynamic set by the connectivity step: the nearest part's label
        from scipy.spatial import cKDTree

        labelled = np.flatnonzero(point_part > 0)
        if len(labelled):
            _, nearest = cKDTree(means[labelled]).query(means[newly_dynamic])
            point_part[newly_dynamic] = point_part[labelled[nearest]]
        else:
            point_part[newly_dynamic] = 1
    if n_parts > 1:  # renumber so parts are 1 … K' without gaps (a part can lose all its points)
        present = np.unique(point_part[point_part > 0])
        remap = np.zeros(n_parts + 1, dtype=np.int64)
        remap[present] = np.arange(1, len(present) + 1)
        point_part = remap[point_part]
        part_masks = [part_masks[k - 1] for k in present]

    uv_means, _ = project_points(means, camera.K, camera.world2cam)
    point_to_gaussian = map_tracks_to_gaussians(
        np.where(known0[:, None], points0, np.nan), uv_means, np.flatnonzero(render.point_visible),
        config.match_px,
    )  # fmt: skip
    dynamic_tracks = labels == DYNAMIC
    pairs = binding_pairs(
        tracks[:, dynamic_tracks], visible[:, dynamic_tracks], point_to_gaussian[dynamic_tracks], means,
        refined, config.binding_percentile, config.binding_min_px, config.binding_radius,
    )  # fmt: skip
    diagnostics = {
        "n_tracked": int(len(points)),
        "n_dynamic_tracks": int((labels == DYNAMIC).sum()),
        "n_static_tracks": int((labels == STATIC).sum()),
        "n_ambiguous_tracks": int((labels == AMBIGUOUS).sum()),
        "n_unseen": int((~seen).sum()),
        "n_filled_through": n_filled_through,
        "n_refined": int((refined != is_dynamic).sum()),
        "s_dynamic": s_dynamic,
        "s_static": s_static,
        "render": render,
        "segmenter_path": segmenter_path,
        "n_vetoed_pixels": n_vetoed,
        "n_region_vetoed_pixels": n_region_vetoed,
        "n_track_groups": n_parts,
        "track_group": track_group,
        "whole_body": False,
    }
    return SegmentationResult(
        point_is_dynamic=refined,
        pos_prompts=pos,
        neg_prompts=neg,
        t_src=t_src,
        t_tgt=t_tgt,
        binding_pairs=pairs,
        dynamic_mask=dynamic_mask,
        diagnostics=diagnostics,
        point_part=point_part,
        part_masks=tuple(part_masks),
    )
