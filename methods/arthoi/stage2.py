"""ArtHOI Stage II, the 3D contact targets and the losses (paper §3.3 "Stage II", DESIGN.md §5).

With the object's articulation fixed by Stage I, Stage II refines the human's body parameters over all
frames jointly. This module holds its parts, each a function with its own test:

1. :func:`contact_frames`: frames where the object articulates (a part turns or slides between consecutive
   frames more than a threshold), max-pooled over a short window;
2. :func:`contact_region`: human mask ∩ the object model's silhouette ∖ the observed object mask — pixels
   where a body part is in front of the object;
3. :func:`assign_contact_joints`: prior hand joints whose projection falls in the region with enough
   confidence;
4. :func:`lift_contacts`: each kept joint's 2D position lifted to the nearest-to-camera *dynamic* Gaussian
   among its K image-space neighbours, nudged toward the camera → the target K_j(t);
5. the losses: :func:`kinematic_loss` (L_k), :func:`prior_loss` (L_p), :func:`foot_sliding_loss`
   (L_fs, over the intervals of :func:`contact_intervals`), :func:`smoothness_loss` (L_s),
   :func:`collision_loss` (L_c).

Frames: world z-up metres (canonical object = world at frame 0); pixels (u, v) with integer centres; the
camera is static. Tensors are torch float64 unless stated.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from arthoi_bench.geometry.camera import project_points

if TYPE_CHECKING:
    from torch import Tensor

__all__ = [
    "assign_contact_joints",
    "collision_loss",
    "contact_frames",
    "contact_intervals",
    "contact_region",
    "foot_sliding_loss",
    "kinematic_loss",
    "lift_contacts",
    "prior_loss",
    "smoothness_loss",
]


# ------------------------------------------------------------------------------------------ targets
def contact_frames(
    part_transforms: np.ndarray,
    min_rotation_deg: float = 0.2,
    min_translation_m: float = 0.002,
    window: int = 5,
) -> np.ndarray:
    """Frames where the object articulates, from the change of each moving part's pose.

    Frame t is active when some part turned more than ``min_rotation_deg`` or moved more than
    ``min_translation_m`` between t − 1 and t (frame 0 compares with frame 1). The active set is then
    max-pooled over ``window`` frames (centred) so that a frame of jitter-free pause inside a push is kept
    and contact starts a little before the part moves.

    Args:
        part_transforms: (K, T, 4, 4) canonical → world transforms of the moving parts (or (T, 4, 4)).
        min_rotation_deg: rotation between consecutive frames that counts as motion, degrees.
        min_translation_m: translation between consecutive frames that counts as motion, metres.
        window: max-pooling width, frames (odd; 1 = none).

    Returns:
        (T,) bool.
    """
    from scipy.ndimage import maximum_filter1d

    from arthoi_bench.geometry.rotations import geodesic_angle

    transforms = np.asarray(part_transforms, dtype=np.float64)
    if transforms.ndim == 3:
        transforms = transforms[None]
    n_frames = transforms.shape[1]
    if n_frames < 2:
        return np.zeros(n_frames, dtype=bool)
    turn = geodesic_angle(transforms[:, 1:, :3, :3], transforms[:, :-1, :3, :3])  # (K, T − 1) radians
    shift = np.linalg.norm(transforms[:, 1:, :3, 3] - transforms[:, :-1, :3, 3], axis=-1)
    step = ((turn > np.radians(min_rotation_deg)) | (shift > min_translation_m)).any(axis=0)
    moving = np.concatenate([step[:1], step])
    if window > 1:
        moving = maximum_filter1d(moving.astype(np.uint8), size=window, mode="nearest").astype(bool)
    return moving


def contact_region(
    human_mask: np.ndarray, object_silhouette: np.ndarray, object_mask: np.ndarray
) -> np.ndarray:
    """Pixels where the human hides the object: ``M^h ∩ S(G^o) ∖ M^o`` (paper, Stage II step 2).

    Args:
        human_mask: (H, W) bool observed human mask.
        object_silhouette: (H, W) bool silhouette of the reconstructed object at this frame.
        object_mask: (H, W) bool observed object mask.

    Returns:
        (H, W) bool.
    """
    human, silhouette, seen = (
        np.asarray(m, dtype=bool) for m in (human_mask, object_silhouette, object_mask)
    )
    if not (human.shape == silhouette.shape == seen.shape):
        raise ValueError(
            f"contact_region: masks differ in size {human.shape}, {silhouette.shape}, {seen.shape}"
        )
    return human & silhouette & ~seen


def assign_contact_joints(
    joints_uv: np.ndarray,
    region: np.ndarray,
    candidates: np.ndarray,
    confidence: np.ndarray | None = None,
    min_confidence: float = 0.5,
    dilate_px: int = 2,
) -> np.ndarray:
    """The candidate joints whose projection falls in the contact region with enough confidence.

    Args:
        joints_uv: (J, 2) projected prior joints, pixels.
        region: (H, W) bool contact region (:func:`contact_region`).
        candidates: (C,) joint indices allowed to touch (hands and fingers).
        confidence: (J,) per-joint confidence in [0, 1]; None = all 1.
        min_confidence: lowest confidence kept.
        dilate_px: the region is dilated by this first (a joint centre sits inside the hand, the region is
            the hand's visible outline over the object), pixels.

    Returns:
        (n,) int indices of the kept joints (a subset of ``candidates``, in their order).
    """
    import cv2

    region = np.asarray(region, dtype=bool)
    if dilate_px > 0 and region.any():
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate_px + 1, 2 * dilate_px + 1))
        region = cv2.dilate(region.astype(np.uint8), kernel).astype(bool)
    height, width = region.shape
    kept = []
    for j in np.asarray(candidates, dtype=np.int64):
        u, v = np.asarray(joints_uv[j], dtype=np.float64)
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        if confidence is not None and confidence[j] < min_confidence:
            continue
        col, row = int(round(u)), int(round(v))
        if 0 <= col < width and 0 <= row < height and region[row, col]:
            kept.append(int(j))
    return np.asarray(kept, dtype=np.int64)


def lift_contacts(
    points_uv: np.ndarray,
    gaussians_world: np.ndarray,
    K: np.ndarray,
    world2cam: np.ndarray,
    k_neighbours: int = 8,
    offset_m: float = 0.01,
    max_px: float = 6.0,
) -> tuple[np.ndarray, np.ndarray]:
    """3D contact targets: per 2D point, the nearest-to-camera of its K image-space neighbour Gaussians.

    The chosen Gaussian's centre is moved ``offset_m`` toward the camera along its viewing ray (the hand is
    on the surface, not in it).

    Args:
        points_uv: (n, 2) pixels of the kept joints.
        gaussians_world: (G, 3) centres of the *dynamic* Gaussians at this frame, world metres.
        K: (3, 3) intrinsics.
        world2cam: (4, 4) extrinsics.
        k_neighbours: image-space neighbours considered.
        offset_m: distance moved toward the camera, metres.
        max_px: neighbours farther than this in the image are ignored, pixels.

    Returns:
        (n, 3) world targets (NaN where no Gaussian is near) and (n,) bool found.
    """
    from scipy.spatial import cKDTree

    points_uv = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    targets = np.full((len(points_uv), 3), np.nan)
    found = np.zeros(len(points_uv), dtype=bool)
    gaussians_world = np.asarray(gaussians_world, dtype=np.float64)
    if len(points_uv) == 0 or len(gaussians_world) == 0:
        return targets, found
    uv, depth = project_points(gaussians_world, K, world2cam)
    in_front = depth > 0
    index = np.flatnonzero(in_front)
    if len(index) == 0:
        return targets, found
    k = min(k_neighbours, len(index))
    distance, nearest = cKDTree(uv[index]).query(points_uv, k=k, distance_upper_bound=max_px)
    distance, nearest = distance.reshape(len(points_uv), k), nearest.reshape(len(points_uv), k)
    cam2world = np.linalg.inv(world2cam)
    centre = cam2world[:3, 3]
    for i in range(len(points_uv)):
        ok = np.isfinite(distance[i])
        if not ok.any():
            continue
        near = index[nearest[i, ok]]
        chosen = near[np.argmin(depth[near])]
        ray = centre - gaussians_world[chosen]
        targets[i] = gaussians_world[chosen] + offset_m * ray / np.linalg.norm(ray)
        found[i] = True
    return targets, found


def contact_intervals(contacts: np.ndarray, min_length: int = 2) -> list[tuple[int, int]]:
    """Runs of consecutive True frames as ``(start, end)``, ``end`` exclusive, at least ``min_length`` long.

    Args:
        contacts: (T,) bool per-frame contact of one foot joint.
        min_length: shortest run kept, frames.
    """
    contacts = np.asarray(contacts, dtype=bool)
    edges = np.diff(np.concatenate([[0], contacts.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(s), int(e)) for s, e in zip(starts, ends, strict=True) if e - s >= min_length]


# ------------------------------------------------------------------------------------------ losses
def kinematic_loss(joints: Tensor, target_frames: Tensor, target_joints: Tensor, targets: Tensor) -> Tensor:
    """L_k = Σ_t Σ_{j ∈ K_t} ‖J_j(θ(t)) − K_j(t)‖², metres².

    Args:
        joints: (T, J, 3) body joints.
        target_frames: (n,) long frame of each target.
        target_joints: (n,) long joint of each target.
        targets: (n, 3) the targets K_j(t).
    """
    if len(targets) == 0:
        return joints.sum() * 0.0
    return ((joints[target_frames, target_joints] - targets) ** 2).sum()


def prior_loss(
    params: dict[str, Tensor], prior: dict[str, Tensor], weights: dict[str, float] | None = None
) -> Tensor:
    """L_p = Σ_t ‖θ(t) − θ_v(t)‖² (+ η ‖ψ(t) − ψ_v(t)‖² per extra group), summed over the named groups.

    Args:
        params: current body parameters by name, (T, ...) each.
        prior: the prior's parameters, same names and shapes.
        weights: per-name weights (η for the camera/root terms); missing names weigh 1.
    """
    weights = weights or {}
    total = None
    for name, value in params.items():
        term = weights.get(name, 1.0) * ((value - prior[name]) ** 2).sum()
        total = term if total is None else total + term
    if total is None:
        raise ValueError("prior_loss: no parameters")
    return total


def foot_sliding_loss(foot_vertices: Tensor, intervals: list[tuple[int, int]]) -> Tensor:
    """L_fs = Σ_intervals Σ_{t ∈ I} Σ_v ‖v(t) − v̄_I‖², metres²; v̄_I (the interval's mean) stays in the graph.

    Args:
        foot_vertices: (T, V, 3) vertices of one foot.
        intervals: its contact intervals ``(start, end)`` (end exclusive).
    """
    total = foot_vertices.sum() * 0.0
    for start, end in intervals:
        segment = foot_vertices[start:end]
        total = total + ((segment - segment.mean(dim=0, keepdim=True)) ** 2).sum()
    return total


def smoothness_loss(joints: Tensor) -> Tensor:
    """L_s = Σ_t ‖J(t+1) − 2 J(t) + J(t−1)‖², metres² per frame² (the paper names it, not its form).

    Args:
        joints: (T, J, 3) body joints (or any (T, ...) trajectory).
    """
    if joints.shape[0] < 3:
        return joints.sum() * 0.0
    return ((joints[2:] - 2 * joints[1:-1] + joints[:-2]) ** 2).sum()


def collision_loss(hand_vertices: Tensor, object_points: Tensor, delta_m: float = 0.01) -> Tensor:
    """L_c = Σ_t Σ_v Σ_q max(0, δ − ‖v(t) − q(t)‖), metres (the paper's hinge).

    Args:
        hand_vertices: (T, V, 3) hand vertices.
        object_points: (T, Q, 3) or (Q, 3) object surface points (dynamic Gaussians or mesh samples).
        delta_m: the distance δ below which a pair is penalised, metres.
    """
    import torch

    if object_points.ndim == 2:
        object_points = object_points[None].expand(hand_vertices.shape[0], -1, -1)
    distance = torch.cdist(hand_vertices, object_points)
    return torch.clamp(delta_m - distance, min=0.0).sum()
