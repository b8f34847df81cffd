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
   among its K image-space neighbours, nudged toward the camera → the target K_j(t); with
   ``contact_hold`` (beyond the paper), :func:`hold_grasps` then gives each joint one grasp point per
   contact interval, held in its part's frame on every frame of the interval;
5. the losses: :func:`kinematic_loss` (L_k), :func:`prior_loss` (L_p), :func:`foot_sliding_loss`
   (L_fs, over the intervals of :func:`contact_intervals`), :func:`smoothness_loss` (L_s),
   :func:`collision_loss` (L_c, the paper's hinge; by default Stage II replaces it with the mesh term of
   :mod:`~arthoi_bench.methods.arthoi.mesh_collision`, ``collision_mesh``).

Frames: world z-up metres (canonical object = world at frame 0); pixels (u, v) with integer centres; the
camera is static. Tensors are torch float64 unless stated.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from arthoi_bench.geometry.camera import project_points

if TYPE_CHECKING:
    from torch import Tensor

    from arthoi_bench.methods.arthoi.mesh_collision import MeshCollider

__all__ = [
    "ContactTargets",
    "Stage2Config",
    "Stage2Problem",
    "assign_contact_joints",
    "collision_loss",
    "collision_loss_dense",
    "contact_frames",
    "contact_intervals",
    "contact_region",
    "derive_contact_targets",
    "foot_sliding_loss",
    "frame_windows",
    "hold_grasps",
    "kinematic_loss",
    "kinematic_surface_loss",
    "lift_contacts",
    "lift_contacts_indexed",
    "prior_loss",
    "run_stage2",
    "smoothness_loss",
    "touching_hands",
    "weighted_median",
]


# ------------------------------------------------------------------------------------------ targets
def contact_frames(
    part_transforms: np.ndarray,
    min_rotation_deg: float = 0.2,
    min_translation_m: float = 0.002,
    window: int = 5,
    half_span: int = 2,
) -> np.ndarray:
    """Frames where the object articulates, from the change of each moving part's pose.

    Frame t is active when some part turned more than ``min_rotation_deg`` or moved more than
    ``min_translation_m`` per frame, measured as the change from frame t − h to t + h divided by 2h
    (h = ``half_span``, clipped at the ends of the video). The active set is then max-pooled over
    ``window`` frames (centred) so that a frame of jitter-free pause inside a push is kept and contact
    starts a little before the part moves.

    A centred difference rather than the change from t − 1 to t (``half_span`` = 0 gives that): a
    reconstruction jitters while the part is still, and jitter does not add up over frames while
    motion does. With frame-to-frame changes 77 of the 82 frames of the synth-hoi door were "moving"
    (Stage I jitters by a median 0.12° per frame at rest; 38 true contact frames); with h = 2, 43 (32 of
    them true contact frames; on the true transforms all 27 it finds are).

    Args:
        part_transforms: (K, T, 4, 4) canonical → world transforms of the moving parts (or (T, 4, 4)).
        min_rotation_deg: rotation per frame that counts as motion, degrees.
        min_translation_m: translation per frame that counts as motion, metres.
        window: max-pooling width, frames (odd; 1 = none).
        half_span: h of the centred difference, frames (0: from t − 1 to t).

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
    frames = np.arange(n_frames)
    if half_span > 0:
        before = np.clip(frames - half_span, 0, n_frames - 1)
        after = np.clip(frames + half_span, 0, n_frames - 1)
    else:  # frame 0 compares with frame 1
        before, after = np.maximum(frames - 1, 0), np.maximum(frames, 1)
    span = np.maximum(after - before, 1)
    start, end = transforms[:, before], transforms[:, after]  # (K, T, 4, 4)
    turn = geodesic_angle(end[..., :3, :3], start[..., :3, :3]) / span  # (K, T) radians per frame
    shift = np.linalg.norm(end[..., :3, 3] - start[..., :3, 3], axis=-1) / span  # metres per frame
    moving = ((turn > np.radians(min_rotation_deg)) | (shift > min_translation_m)).any(axis=0)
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
    targets, chosen = lift_contacts_indexed(points_uv, gaussians_world, K, world2cam, k_neighbours, offset_m,
                                            max_px)  # fmt: skip
    return targets, chosen >= 0


def lift_contacts_indexed(
    points_uv: np.ndarray,
    gaussians_world: np.ndarray,
    K: np.ndarray,
    world2cam: np.ndarray,
    k_neighbours: int = 8,
    offset_m: float = 0.01,
    max_px: float = 6.0,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`lift_contacts` with the index of the Gaussian each target was lifted to.

    Returns:
        (n, 3) world targets (NaN where no Gaussian is near) and (n,) int index into ``gaussians_world``
        of each target's Gaussian (−1 where none).
    """
    from scipy.spatial import cKDTree

    points_uv = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    targets = np.full((len(points_uv), 3), np.nan)
    chosen = np.full(len(points_uv), -1, dtype=np.int64)
    gaussians_world = np.asarray(gaussians_world, dtype=np.float64)
    if len(points_uv) == 0 or len(gaussians_world) == 0:
        return targets, chosen
    uv, depth = project_points(gaussians_world, K, world2cam)
    in_front = depth > 0
    index = np.flatnonzero(in_front)
    if len(index) == 0:
        return targets, chosen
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
        chosen[i] = near[np.argmin(depth[near])]
        ray = centre - gaussians_world[chosen[i]]
        targets[i] = gaussians_world[chosen[i]] + offset_m * ray / np.linalg.norm(ray)
    return targets, chosen


def touching_hands(
    frames: np.ndarray, hands: np.ndarray, lifts: np.ndarray, active: np.ndarray, margin_m: float
) -> np.ndarray:
    """Which contact targets belong to a touching hand: per contact interval, hands far behind the nearest.

    Within each run of active frames, a hand's lift is the median distance from its prior joints to their
    targets there. The hand with the smallest lift touches; another hand's targets in that run are kept
    only when its lift is at most ``margin_m`` more than that (two hands on one part, as when lifting a
    box, lift alike). The free hand of a one-handed push projects into the contact region wherever it
    passes in front of the object, and its targets lie on the surface behind it: its lift exceeds the
    touching hand's by about the depth between them, while an error the prior shares between both hands
    (depth along the camera ray) leaves the difference alone.

    Args:
        frames: (n,) int frame of each target.
        hands: (n,) int hand of each target's joint (any labels, e.g. 0 left, 1 right).
        lifts: (n,) distance from each target's prior joint (or hand) to the target, metres.
        active: (T,) bool contact frames (:func:`contact_frames`); every target's frame is active.
        margin_m: how much farther than the nearest hand's a hand's median lift may be, metres (≤ 0:
            every target is kept).

    Returns:
        (n,) bool, True for the targets kept.
    """
    frames = np.asarray(frames, dtype=np.int64)
    hands = np.asarray(hands, dtype=np.int64)
    lifts = np.asarray(lifts, dtype=np.float64)
    keep = np.ones(len(frames), dtype=bool)
    if margin_m <= 0 or len(frames) == 0:
        return keep
    for start, end in contact_intervals(np.asarray(active, dtype=bool), min_length=1):
        inside = (frames >= start) & (frames < end)
        present = np.unique(hands[inside])
        if len(present) < 2:
            continue
        median = {int(h): float(np.median(lifts[inside & (hands == h)])) for h in present}
        nearest = min(median.values())
        for hand, lift in median.items():
            if lift > nearest + margin_m:
                keep[inside & (hands == hand)] = False
    return keep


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


def kinematic_surface_loss(
    vertices: Tensor,
    target_frames: Tensor,
    target_joints: Tensor,
    targets: Tensor,
    joint_vertices: Mapping[int, Tensor],
) -> Tensor:
    """L_k on the hand's surface: Σ_t Σ_{j ∈ K_t} min_{v ∈ H_j} ‖v(t) − K_j(t)‖², metres².

    The target is a point of the object's surface that the hand touches (the paper lifts it to the
    object and names fingertips among the joints it pulls there); a wrist or a finger's base joint lies
    inside the hand, centimetres from that surface (on synth-hoi's grasps the true wrist is 3–12 cm from
    the object). Here each target pulls the nearest vertex of the joint's hand H_j (chosen on a detached
    copy each step, then only its distance is differentiated), so the hand's skin reaches the target
    and its joints keep their distance from it.

    Args:
        vertices: (T, V, 3) body vertices.
        target_frames: (n,) long frame of each target.
        target_joints: (n,) long joint of each target.
        targets: (n, 3) the targets K_j(t).
        joint_vertices: joint index → (C,) long vertices of its hand; every target joint must be a key.

    Raises:
        KeyError: a target's joint has no vertex set.
    """
    total = vertices.sum() * 0.0
    for joint in sorted(set(target_joints.tolist())):
        chosen = target_joints == joint
        candidates = joint_vertices[int(joint)]
        points = vertices[target_frames[chosen]][:, candidates]  # (n_j, C, 3)
        squared = ((points - targets[chosen][:, None]) ** 2).sum(dim=-1)  # (n_j, C)
        nearest = squared.detach().argmin(dim=1)
        total = total + squared.gather(1, nearest[:, None]).sum()
    return total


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

    Only pairs closer than δ contribute (value and gradient), so they are found first on detached copies
    with a k-d tree per frame, and only their distances are differentiated: the same loss and gradient
    as the dense all-pairs form (:func:`collision_loss_dense`, the test's reference), without its
    T × V × Q distance matrix (16 frames × about 1500 hand vertices × up to 4000 object points per
    Stage II step: 60 % of Stage II's time on the synth-hoi door).

    Args:
        hand_vertices: (T, V, 3) hand vertices.
        object_points: (T, Q, 3) or (Q, 3) object surface points (dynamic Gaussians or mesh samples).
        delta_m: the distance δ below which a pair is penalised, metres.
    """
    import torch
    from scipy.spatial import cKDTree

    if object_points.ndim == 2:
        object_points = object_points[None].expand(hand_vertices.shape[0], -1, -1)
    hands = hand_vertices.detach().cpu().numpy()
    points = object_points.detach().cpu().numpy()
    frames, vertices, targets = [], [], []
    for t in range(hands.shape[0]):
        near = cKDTree(hands[t]).sparse_distance_matrix(cKDTree(points[t]), delta_m, output_type="ndarray")
        if len(near):
            frames.append(np.full(len(near), t, dtype=np.int64))
            vertices.append(near["i"].astype(np.int64))
            targets.append(near["j"].astype(np.int64))
    if not frames:
        return hand_vertices.sum() * 0.0
    t_idx, v_idx, q_idx = (torch.as_tensor(np.concatenate(a)) for a in (frames, vertices, targets))
    distance = (hand_vertices[t_idx, v_idx] - object_points[t_idx, q_idx]).norm(dim=-1)
    return torch.clamp(delta_m - distance, min=0.0).sum()


def signed_collision_loss(
    vertices: Tensor,
    object_points: Tensor,
    object_normals: Tensor,
    delta_m: float = 0.01,
    reach_m: float = 0.03,
    footprint_m: float | None = None,
) -> Tensor:
    """L_c with a side (beyond the paper): ``Σ_t Σ_v max(0, δ − n_q · (v − q))`` over body vertices v.

    q is v's nearest object point within ``reach_m`` (found on detached copies with a k-d tree per frame)
    and n_q its outward normal; vertices with no object point that near add nothing. The paper's hinge
    ``max(0, δ − ‖v − q‖)`` has no inside: a vertex that has passed through the surface is pushed away
    from the nearest surface point, i.e. further in. Here a vertex in front of the surface is held δ
    off it and one behind it is pushed back out along the normal.

    Args:
        vertices: (T, V, 3) body vertices (hands), metres.
        object_points: (T, Q, 3) object surface points (Gaussian centres) at the same frames.
        object_normals: (T, Q, 3) their unit outward normals.
        delta_m: the clearance δ, metres.
        reach_m: only object points this close to a vertex count, metres.
        footprint_m: only pairs whose offset along the surface (off the normal line) is at most this
            count, metres: a vertex beside a panel's edge has its nearest point on the edge, behind
            whose plane it may lie without being inside. None: every pair within reach.
    """
    import torch
    from scipy.spatial import cKDTree

    verts = vertices.detach().cpu().numpy()
    points = object_points.detach().cpu().numpy()
    frames, kept, nearest = [], [], []
    for t in range(verts.shape[0]):
        distance, index = cKDTree(points[t]).query(verts[t], distance_upper_bound=reach_m)
        near = np.flatnonzero(np.isfinite(distance))
        if len(near):
            frames.append(np.full(len(near), t, dtype=np.int64))
            kept.append(near.astype(np.int64))
            nearest.append(np.asarray(index, dtype=np.int64)[near])
    if not frames:
        return vertices.sum() * 0.0
    t_idx, v_idx, q_idx = (torch.as_tensor(np.concatenate(a)) for a in (frames, kept, nearest))
    offset = vertices[t_idx, v_idx] - object_points[t_idx, q_idx]
    normal = object_normals[t_idx, q_idx]
    signed = (offset * normal).sum(dim=-1)
    if footprint_m is not None:  # only vertices over the point's own patch of surface (not beside an edge)
        tangential = (offset - signed[:, None] * normal).detach().norm(dim=-1)
        signed = signed[tangential <= footprint_m]
    return torch.clamp(delta_m - signed, min=0.0).sum()


def collision_loss_dense(hand_vertices: Tensor, object_points: Tensor, delta_m: float = 0.01) -> Tensor:
    """:func:`collision_loss` over all pairs (``torch.cdist``): the reference it is tested against."""
    import torch

    if object_points.ndim == 2:
        object_points = object_points[None].expand(hand_vertices.shape[0], -1, -1)
    distance = torch.cdist(hand_vertices, object_points)
    return torch.clamp(delta_m - distance, min=0.0).sum()


# ------------------------------------------------------------------------------------------ optimisation
WINDOW_SCHEDULES = ("random", "sweep")


def frame_windows(
    n_frames: int, window: int, iterations: int, rng: np.random.Generator, schedule: str = "random"
) -> Iterator[np.ndarray]:
    """The frames of each iteration's window: ``iterations`` runs of consecutive frame indices.

    ``random``: a start drawn uniformly from [0, T − W] per iteration; frame t < W is then in a window with
    probability (t + 1) / (T − W + 1), so the video's first and last frames get few updates (frame 0 of
    an 80-frame video, W = 16: about 5 of 300 iterations, a middle frame 74). ``sweep``: passes over the
    video, each cut into windows of W at a random phase φ ∈ [0, W) (the first window [0, φ), the last
    the remainder) and visited in random order: every frame is in exactly one window per pass, as in
    the paper's full batch every frame is in every step (W = T: every window is the whole video).

    Args:
        n_frames: T.
        window: W, frames per window (1 ≤ W ≤ T).
        iterations: how many windows.
        rng: draws the starts (random) or the phases and orders (sweep).
        schedule: one of :data:`WINDOW_SCHEDULES`.

    Yields:
        (n,) int64 consecutive frame indices, 1 ≤ n ≤ W.
    """
    if schedule not in WINDOW_SCHEDULES:
        raise ValueError(f"window_schedule {schedule!r} is not one of {', '.join(WINDOW_SCHEDULES)}")
    if not 1 <= window <= n_frames:
        raise ValueError(f"window {window} must be within 1 and the frame count {n_frames}")
    if schedule == "random":
        for _ in range(iterations):
            start = int(rng.integers(0, n_frames - window + 1))
            yield np.arange(start, start + window)
        return
    produced = 0
    while produced < iterations:
        phase = int(rng.integers(0, window)) if window < n_frames else 0  # W = T: the full batch
        edges = np.unique(np.concatenate([[0], np.arange(phase, n_frames, window), [n_frames]]))
        for index in rng.permutation(len(edges) - 1):
            if produced == iterations:
                return
            yield np.arange(edges[index], edges[index + 1])
            produced += 1


@dataclass(frozen=True)
class Stage2Config:
    """Settings of Stage II (loss weights: the paper's §4 values; λ_r^h = 1).

    The paper runs 1000 full-batch iterations on a GPU. On a CPU each iteration here is one window of
    ``batch_frames`` consecutive frames (drawn with the run's seed as ``window_schedule`` says,
    :func:`frame_windows`), so the body model is evaluated on a fraction of the video per step; the
    windows cover every frame many times over.
    """

    iterations: int = field(default=300, metadata={"help": "Stage II Adam iterations"})
    batch_frames: int = field(default=16, metadata={"help": "consecutive frames per iteration (0: all)"})
    window_schedule: str = field(
        default="random",
        metadata={"help": "how the windows are drawn: random (a start drawn uniformly, the video's ends in "
                  "few windows) or sweep (passes over the video at a random phase: every frame in one "
                  "window per pass; frame_windows)"},
    )  # fmt: skip
    lr_pose: float = field(default=1e-3, metadata={"help": "Adam lr of the joint rotations, radians"})
    lr_root: float = field(
        default=1e-3, metadata={"help": "Adam lr of root rotation (rad) and translation (m)"}
    )
    lambda_k: float = field(default=1e4, metadata={"help": "weight λ_k of the kinematic (contact) loss"})
    lambda_p: float = field(default=1.0, metadata={"help": "weight λ_p of the prior loss"})
    lambda_fs: float = field(default=10.0, metadata={"help": "weight λ_fs of the foot-sliding loss"})
    lambda_s: float = field(default=1e4, metadata={"help": "weight λ_s of the smoothness loss"})
    lambda_c: float = field(default=1e5, metadata={"help": "weight λ_c of the collision loss"})
    lambda_r: float = field(default=1.0, metadata={"help": "weight of L_r^h (per-frame means over the crop)"})
    beta_silhouette: float = field(default=0.1, metadata={"help": "β^h of the human silhouette term"})
    eta_root: float = field(default=1.0, metadata={"help": "η: prior weight of the root parameters"})
    collision_delta_m: float = field(default=0.01, metadata={"help": "δ of the collision hinge, metres"})
    collision_signed: bool = field(
        default=False,
        metadata={"help": "L_c on the side of the surface (normals; all object parts) instead of the paper's "
                  "unsigned hinge on moving-part points"},
    )  # fmt: skip
    collision_reach_m: float = field(
        default=0.03, metadata={"help": "signed L_c: object points within this of a vertex count, metres"}
    )
    collision_footprint_m: float = field(
        default=0.015,
        metadata={"help": "signed L_c: a pair counts only within this of the point's normal line, metres "
                  "(0: no limit)"},
    )  # fmt: skip
    collision_clearance_m: float = field(
        default=0.0,
        metadata={"help": "signed L_c: vertices closer than this in front of the surface count too, metres"},
    )
    collision_body: bool = field(
        default=False,
        metadata={"help": "L_c also on the rest of the body: with collision_mesh the mesh term on every "
                  "vertex, else a non-hand vertex behind any object Gaussian is pushed back out along its "
                  "normal (signed form, all parts); beyond the paper; not in joint_opt"},
    )  # fmt: skip
    collision_body_reach_m: float = field(
        default=0.10, metadata={"help": "collision_body: object points within this of a vertex count, metres"}
    )
    collision_mesh: bool = field(
        default=True,
        metadata={"help": "L_c against the object's mesh posed by Stage I: a vertex inside a solid, or "
                  "within mesh_clearance_m of it, is pushed out along the surface normal (instead of the "
                  "paper's hinge on Gaussians; beyond the paper; hands, with collision_body every vertex)"},
    )  # fmt: skip
    mesh_clearance_m: float = field(
        default=0.002, metadata={"help": "collision_mesh: distance kept from the object's surface, metres"}
    )
    contact_max_lift_m: float = field(
        default=0.0,
        metadata={"help": "a contact target farther than this from its prior joint is dropped, metres "
                  "(≤ 0: none; stands in for the joint confidence a prior file does not carry; the callers "
                  "measure it from the hand's nearest vertex with kinematic_surface)"},
    )  # fmt: skip
    contact_hand_margin_m: float = field(
        default=0.0,
        metadata={"help": "per contact interval, the targets of a hand whose median distance to its targets "
                  "exceeds the nearest hand's by more than this are dropped (the free hand), metres (≤ 0: "
                  "none; touching_hands)"},
    )  # fmt: skip
    kinematic_surface: bool = field(
        default=False,
        metadata={"help": "L_k pulls the nearest vertex of the joint's hand to each target, not the joint "
                  "(needs Stage2Problem.joint_vertices; kinematic_surface_loss)"},
    )  # fmt: skip
    contact_hold: bool = field(
        default=False,
        metadata={"help": "per contact interval, each joint's targets become one grasp point held in its "
                  "part's frame on every frame of the interval (hold_grasps)"},
    )  # fmt: skip
    contact_hold_weight_m: float = field(
        default=0.0,
        metadata={"help": "contact_hold: each target weighs 1 / max(lift, this) in the grasp's median, "
                  "metres (≤ 0: equal weights)"},
    )  # fmt: skip
    use_Lk: bool = field(default=True, metadata={"help": "use the kinematic loss L_k"})
    use_Ls: bool = field(default=True, metadata={"help": "use the smoothness loss L_s"})
    use_Lr: bool = field(default=True, metadata={"help": "use the human reconstruction loss L_r^h"})
    seed: int = 0


@dataclass(frozen=True)
class ContactTargets:
    """3D contact targets K_j(t) (paper, Stage II steps 1–4).

    Attributes:
        frames: (n,) int frame of each target.
        joints: (n,) int canonical joint index of each target.
        targets: (n, 3) world metres.
        contact_frames: (T,) bool frames where the object articulates.
    """

    frames: np.ndarray
    joints: np.ndarray
    targets: np.ndarray
    contact_frames: np.ndarray


def weighted_median(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Coordinate-wise weighted median: per column, the smallest value whose weight share reaches 1/2.

    Args:
        values: (n, d) values.
        weights: (n,) non-negative weights, not all zero.

    Returns:
        (d,) the medians (with equal weights the lower median of an even count).
    """
    values = np.asarray(values, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    out = np.empty(values.shape[1])
    for d in range(values.shape[1]):
        order = np.argsort(values[:, d], kind="stable")
        share = np.cumsum(weights[order]) / weights.sum()
        out[d] = values[order[np.searchsorted(share, 0.5)], d]
    return out


def hold_grasps(
    targets: ContactTargets,
    part_transforms: np.ndarray,
    target_parts: np.ndarray,
    weights: np.ndarray | None = None,
) -> ContactTargets:
    """Each joint's targets of a contact interval replaced by one grasp point held in its part's frame.

    A hand that opens a part holds one point of it while the part moves: within a run of contact frames
    (``targets.contact_frames``), a joint's targets expressed in the frame of the part they lie on are
    one point up to the lifting's error. Per interval and joint, that point is the coordinate-wise median
    of the targets taken into the part's canonical frame (the part is the one most of them lie on), and
    the joint gets it, posed by the part's transform, as its target on *every* frame of the interval:
    frames where the hand was not seen over the object (it is beside or behind it, or the contact region
    is empty) get a target too, and one frame's stray lift is outvoted (beyond the paper, which pulls
    each frame's joint to that frame's lift).

    Args:
        targets: per-frame targets (:func:`derive_contact_targets`).
        part_transforms: (K, T, 4, 4) canonical → world transforms of the moving parts.
        target_parts: (n,) index into ``part_transforms`` of the part each target lies on.
        weights: (n,) weight of each target in the median (None: equal weights, ``np.median``).

    Returns:
        The held targets, frames ascending within each interval (intervals and joints in order).
    """
    from arthoi_bench.geometry.rotations import apply_transform, invert_transform

    transforms = np.asarray(part_transforms, dtype=np.float64)
    if transforms.ndim == 3:
        transforms = transforms[None]
    parts = np.asarray(target_parts, dtype=np.int64)
    weights = None if weights is None else np.asarray(weights, dtype=np.float64)
    frames_out, joints_out, targets_out = [], [], []
    for start, end in contact_intervals(np.asarray(targets.contact_frames, dtype=bool), min_length=1):
        inside = (targets.frames >= start) & (targets.frames < end)
        for joint in np.unique(targets.joints[inside]):
            chosen = inside & (targets.joints == joint)
            part = int(np.bincount(parts[chosen]).argmax())
            on_part = chosen & (parts == part)
            to_part = invert_transform(transforms[part, targets.frames[on_part]])  # world → canonical
            local = apply_transform(to_part, targets.targets[on_part][:, None])[:, 0]  # (n, 3)
            grasp = np.median(local, axis=0) if weights is None else weighted_median(local, weights[on_part])
            span = np.arange(start, end)
            posed = apply_transform(transforms[part, span], np.broadcast_to(grasp, (len(span), 1, 3)))[:, 0]
            frames_out.append(span)
            joints_out.append(np.full(len(span), joint, dtype=np.int64))
            targets_out.append(posed)
    if not frames_out:
        return ContactTargets(
            np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 3)), targets.contact_frames
        )
    return ContactTargets(
        np.concatenate(frames_out), np.concatenate(joints_out), np.concatenate(targets_out),
        targets.contact_frames,
    )  # fmt: skip


def derive_contact_targets(
    prior_joints: np.ndarray,
    human_masks: np.ndarray,
    object_masks: np.ndarray,
    object_silhouettes: np.ndarray,
    dynamic_points: Callable[[int], np.ndarray],
    part_transforms: np.ndarray,
    K: np.ndarray,
    world2cam: np.ndarray,
    candidates: np.ndarray,
    k_neighbours: int = 8,
    offset_m: float = 0.01,
    max_lift_m: float = 0.0,
    lift_from: tuple[np.ndarray, Mapping[int, np.ndarray]] | None = None,
    hand_of: Mapping[int, int] | None = None,
    hand_margin_m: float = 0.0,
    dynamic_parts: np.ndarray | None = None,
    hold: bool = False,
    hold_weight_m: float = 0.0,
) -> ContactTargets:
    """Steps 1–4 of the paper's Stage II over a video.

    ``max_lift_m`` stands in for the paper's joint confidence, which a prior read from a file does not
    carry: a target farther than that from its prior joint is dropped. The contact region is every pixel
    where the human hides the object, so a hand that merely passes in front of it (the free hand, the
    reaching hand before it arrives) projects into it too; its target then lies on the surface far
    behind it, and pulling it there drags the body away from the prior. With ``lift_from`` the distance
    is measured from the nearest vertex of the joint's hand instead (what ``kinematic_surface`` pulls).
    ``hand_margin_m`` drops such a hand by comparison instead: per contact interval, the targets of a hand
    whose median lift exceeds the nearest hand's by more than that (:func:`touching_hands`).

    Args:
        prior_joints: (T, J, 3) the prior's joints, world metres.
        human_masks: (T, H, W) bool observed human masks.
        object_masks: (T, H, W) bool observed object masks.
        object_silhouettes: (T, H, W) bool silhouettes of the reconstructed object.
        dynamic_points: t ↦ (G, 3) the moving parts' Gaussian centres at frame t, world metres.
        part_transforms: (K, T, 4, 4) moving-part transforms from Stage I.
        K: (3, 3) intrinsics.
        world2cam: (4, 4) extrinsics.
        candidates: joint indices that may touch (hands).
        k_neighbours: image-space neighbours of the lifting step.
        offset_m: the lifting step's offset toward the camera, metres.
        max_lift_m: largest distance from a prior joint to its target, metres (≤ 0: no limit).
        lift_from: ``(prior_vertices (T, V, 3), joint → (C,) hand vertices)``: ``max_lift_m`` and
            ``hand_margin_m`` are measured from the nearest of the joint's hand vertices of the prior; None:
            from the joint.
        hand_of: each candidate joint → its hand (any int label); needed when ``hand_margin_m`` > 0.
        hand_margin_m: see :func:`touching_hands`, metres (≤ 0: off).
        dynamic_parts: (G,) index into ``part_transforms`` of each of ``dynamic_points(t)``'s points (the
            same order every frame); None: every point is on part 0.
        hold: per contact interval, each joint's targets become one grasp point held in its part's frame
            on every frame of the interval (:func:`hold_grasps`), after the filters.
        hold_weight_m: with ``hold``, each target weighs 1 / max(lift, this) in the grasp's median (the
            lift as the filters measure it), metres (≤ 0: equal weights).

    Returns:
        The targets (joints without a dynamic Gaussian nearby, farther than ``max_lift_m`` from it, or of
        a hand ``hand_margin_m`` behind the nearest, are dropped).

    Raises:
        ValueError: ``hand_margin_m`` > 0 without a hand for every candidate in ``hand_of``.
    """
    if hand_margin_m > 0 and (hand_of is None or any(int(j) not in hand_of for j in candidates)):
        raise ValueError("derive_contact_targets: hand_margin_m needs hand_of for every candidate joint")
    active = contact_frames(part_transforms)
    frames, joints, targets, lifts, parts = [], [], [], [], []
    for t in np.flatnonzero(active):
        region = contact_region(human_masks[t], object_silhouettes[t], object_masks[t])
        if not region.any():
            continue
        uv, _ = project_points(prior_joints[t], K, world2cam)
        kept = assign_contact_joints(uv, region, candidates)
        if len(kept) == 0:
            continue
        lifted, gaussian = lift_contacts_indexed(
            uv[kept], dynamic_points(int(t)), K, world2cam, k_neighbours, offset_m
        )
        found = gaussian >= 0
        on_part = np.zeros(len(kept), dtype=np.int64)  # the part of the Gaussian each target is lifted to
        if dynamic_parts is not None:
            on_part[found] = np.asarray(dynamic_parts, dtype=np.int64)[gaussian[found]]
        lift = np.full(len(kept), np.nan)  # read only by the two filters and the hold's weights
        if max_lift_m > 0 or hand_margin_m > 0 or (hold and hold_weight_m > 0):
            if lift_from is None:
                lift = np.linalg.norm(lifted - prior_joints[t, kept], axis=1)
            else:
                vertices, hands = lift_from
                lift = np.array([
                    np.linalg.norm(vertices[t, hands[int(j)]] - point, axis=1).min()
                    for j, point in zip(kept, lifted, strict=True)
                ])  # fmt: skip
        if max_lift_m > 0:
            found &= lift <= max_lift_m  # NaN (not found) compares False
        chosen = zip(kept[found], lifted[found], lift[found], on_part[found], strict=True)
        for j, target, distance, part in chosen:
            frames.append(int(t))
            joints.append(int(j))
            targets.append(target)
            lifts.append(float(distance))
            parts.append(int(part))
    frames_arr, joints_arr = np.asarray(frames, dtype=np.int64), np.asarray(joints, dtype=np.int64)
    targets_arr = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
    parts_arr, lifts_arr = np.asarray(parts, dtype=np.int64), np.asarray(lifts, dtype=np.float64)
    if hand_margin_m > 0 and len(frames_arr):
        hands_arr = np.array([hand_of[int(j)] for j in joints_arr], dtype=np.int64)
        keep = touching_hands(frames_arr, hands_arr, lifts_arr, active, hand_margin_m)
        frames_arr, joints_arr, targets_arr = frames_arr[keep], joints_arr[keep], targets_arr[keep]
        parts_arr, lifts_arr = parts_arr[keep], lifts_arr[keep]
    result = ContactTargets(frames_arr, joints_arr, targets_arr, active)
    if not hold:
        return result
    # A target the prior's hand is near counts more in the grasp: 1 / max(lift, hold_weight_m).
    weights = 1.0 / np.maximum(lifts_arr, hold_weight_m) if hold_weight_m > 0 else None
    return hold_grasps(result, part_transforms, parts_arr, weights)


@dataclass(frozen=True)
class Stage2Problem:
    """What Stage II optimises against (all frames of one video).

    Attributes:
        body: ``body(params) → (vertices (T, V, 3), joints (T, J, 3))``, differentiable torch, for the
            given frames' parameters (every parameter (T, ...)).
        prior: the prior's parameters by name, (T, ...) float64 numpy; the start of the optimisation.
        root_names: which parameters are the root (η and ``lr_root`` apply), e.g. transl, global_orient.
        targets: the contact targets.
        foot_vertices: name → (V_f,) vertex indices of each foot (``left_foot``, ``right_foot``).
        foot_contacts: (T, 2) bool contact of each foot (left, right), or None.
        hand_vertices: (V_h,) vertex indices of the hands (for L_c).
        object_points: t ↦ (Q, 3) object surface points at frame t (for L_c), or None.
        object_normals: t ↦ (Q, 3) their outward normals (the signed L_c), or None.
        render_loss: ``render_loss(vertices (B, V, 3), frames (B,)) → scalar`` (L_r^h), or None.
        body_vertices: (V_b,) the other body vertices (``collision_body``), or None.
        surface_points: t ↦ (S, 3) every object Gaussian at frame t (``collision_body``), or None.
        surface_normals: t ↦ (S, 3) their outward normals, or None.
        collider: the object's mesh posed by Stage I (``collision_mesh``), or None.
        joint_vertices: joint index → (C,) vertices of that joint's hand (``kinematic_surface``), or None.
    """

    body: Callable[[dict[str, Tensor]], tuple[Tensor, Tensor]]
    prior: Mapping[str, np.ndarray]
    root_names: tuple[str, ...]
    targets: ContactTargets
    foot_vertices: Mapping[str, np.ndarray]
    foot_contacts: np.ndarray | None
    hand_vertices: np.ndarray
    object_points: Callable[[int], np.ndarray] | None = None
    object_normals: Callable[[int], np.ndarray] | None = None
    render_loss: Callable[[Tensor, Tensor], Tensor] | None = None
    body_vertices: np.ndarray | None = None
    surface_points: Callable[[int], np.ndarray] | None = None
    surface_normals: Callable[[int], np.ndarray] | None = None
    collider: MeshCollider | None = None
    joint_vertices: Mapping[int, np.ndarray] | None = None


@dataclass(frozen=True)
class HumanLossTensors:
    """A :class:`Stage2Problem`'s index arrays and targets as torch tensors (built once per optimisation)."""

    target_frames: Tensor
    target_joints: Tensor
    targets: Tensor
    hands: Tensor
    feet: Mapping[str, Tensor]
    body: Tensor
    joint_vertices: Mapping[int, Tensor] = field(default_factory=dict)

    @classmethod
    def of(cls, problem: Stage2Problem) -> HumanLossTensors:
        """Convert ``problem``'s targets, hand, foot and other body vertex sets (``body``: empty if None)."""
        import torch

        body = np.zeros(0, dtype=np.int64) if problem.body_vertices is None else problem.body_vertices
        joint_vertices = problem.joint_vertices or {}
        return cls(
            torch.as_tensor(problem.targets.frames), torch.as_tensor(problem.targets.joints),
            torch.as_tensor(problem.targets.targets),
            torch.as_tensor(np.asarray(problem.hand_vertices, dtype=np.int64)),
            {k: torch.as_tensor(np.asarray(v, dtype=np.int64)) for k, v in problem.foot_vertices.items()},
            torch.as_tensor(np.asarray(body, dtype=np.int64)),
            {int(j): torch.as_tensor(np.asarray(v, dtype=np.int64)) for j, v in joint_vertices.items()},
        )  # fmt: skip


def human_window_loss(
    problem: Stage2Problem,
    batch: Mapping[str, Tensor],
    prior_batch: Mapping[str, Tensor],
    frames: np.ndarray,
    vertices: Tensor,
    joints: Tensor,
    config: Stage2Config,
    tensors: HumanLossTensors,
    object_points: Tensor | None = None,
    object_normals: Tensor | None = None,
) -> Tensor:
    """Stage II's loss on a window of consecutive frames (all terms but those switched off).

    Args:
        problem: the targets, vertex sets, foot contacts, object points and render loss.
        batch: the window's body parameters (B, ...).
        prior_batch: the prior's parameters on the window, same shapes.
        frames: (B,) consecutive frame indices of the window.
        vertices: (B, V, 3) ``problem.body(batch)``'s vertices.
        joints: (B, J, 3) its joints.
        config: weights and switches.
        tensors: :meth:`HumanLossTensors.of` of ``problem``.
        object_points: (B, Q, 3) object points of L_c (differentiable: joint optimisation moves the
            object with the human); None reads ``problem.object_points`` (fixed).
        object_normals: (B, Q, 3) their outward normals (the signed L_c), or None (with ``object_points``
            None: ``problem.object_normals``).

    Returns:
        ``λ_p L_p + λ_k L_k + λ_s L_s + λ_fs L_fs + λ_c L_c + λ_r L_r^h``, scalar. L_c: with
        ``collision_mesh`` and ``problem.collider``, the mesh term on the hands (every vertex with
        ``collision_body``); else the paper's hinge (or the signed form) on the hands, and with
        ``collision_body`` the signed term of the other vertices against ``problem.surface_points``.
    """
    import torch

    start, window = int(frames[0]), len(frames)
    weights = {n: config.eta_root for n in problem.root_names}
    loss = config.lambda_p * prior_loss(batch, prior_batch, weights)
    if config.use_Lk and len(tensors.targets):
        inside = (tensors.target_frames >= start) & (tensors.target_frames < start + window)
        frames_in, joints_in = tensors.target_frames[inside] - start, tensors.target_joints[inside]
        if config.kinematic_surface:
            if not tensors.joint_vertices:
                raise ValueError("Stage II: kinematic_surface needs the problem's joint_vertices")
            term = kinematic_surface_loss(
                vertices, frames_in, joints_in, tensors.targets[inside], tensors.joint_vertices
            )
        else:
            term = kinematic_loss(joints, frames_in, joints_in, tensors.targets[inside])
        loss = loss + config.lambda_k * term
    if config.use_Ls:
        loss = loss + config.lambda_s * smoothness_loss(joints)
    if problem.foot_contacts is not None:
        for side, name in enumerate(("left_foot", "right_foot")):
            intervals = contact_intervals(np.asarray(problem.foot_contacts)[frames, side])
            loss = loss + config.lambda_fs * foot_sliding_loss(vertices[:, tensors.feet[name]], intervals)
    mesh_term = config.collision_mesh and problem.collider is not None
    if object_points is None and problem.object_points is not None and not mesh_term:
        object_points = torch.stack([torch.as_tensor(problem.object_points(int(t))) for t in frames])
        if problem.object_normals is not None:
            object_normals = torch.stack([torch.as_tensor(problem.object_normals(int(t))) for t in frames])
    if mesh_term:
        from arthoi_bench.methods.arthoi.mesh_collision import mesh_collision_loss

        tested = vertices if config.collision_body else vertices[:, tensors.hands]
        loss = loss + config.lambda_c * mesh_collision_loss(
            tested, frames, problem.collider, config.mesh_clearance_m
        )
    elif object_points is not None and len(tensors.hands):
        hands = vertices[:, tensors.hands]
        if config.collision_signed and object_normals is not None:
            collision = signed_collision_loss(
                hands, object_points, object_normals, config.collision_clearance_m, config.collision_reach_m,
                config.collision_footprint_m if config.collision_footprint_m > 0 else None,
            )
        else:
            collision = collision_loss(hands, object_points, config.collision_delta_m)
        loss = loss + config.lambda_c * collision
    surfaces = problem.surface_points is not None and problem.surface_normals is not None
    if config.collision_body and not mesh_term and surfaces:
        if len(tensors.body):
            surface = torch.stack([torch.as_tensor(problem.surface_points(int(t))) for t in frames])
            normals = torch.stack([torch.as_tensor(problem.surface_normals(int(t))) for t in frames])
            body = vertices[:, tensors.body]
            loss = loss + config.lambda_c * signed_collision_loss(
                body, surface.to(body.dtype), normals.to(body.dtype), config.collision_clearance_m,
                config.collision_body_reach_m,
                config.collision_footprint_m if config.collision_footprint_m > 0 else None,
            )  # fmt: skip
    if config.use_Lr and problem.render_loss is not None:
        loss = loss + config.lambda_r * problem.render_loss(vertices, torch.as_tensor(frames))
    return loss


def run_stage2(
    problem: Stage2Problem, config: Stage2Config | None = None
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Refine the body parameters over all frames (paper, Stage II; Adam, windows of frames).

    Per iteration, on a window of frames: ``λ_r L_r^h + λ_p L_p + λ_fs L_fs + λ_s L_s + λ_k L_k + λ_c L_c``
    (sums as the paper writes them; L_p over the window's parameters, η on the root). Foot-sliding intervals
    are the runs of each foot's contacts, cut to the window.

    Returns:
        The refined parameters (same names and shapes as the prior, float64) and the loss per iteration.
    """
    import torch

    config = config or Stage2Config()
    names = list(problem.prior)
    prior = {n: torch.as_tensor(np.asarray(problem.prior[n]), dtype=torch.float64) for n in names}
    params = {n: prior[n].clone().requires_grad_(True) for n in names}
    groups = [
        {"params": [params[n]], "lr": config.lr_root if n in problem.root_names else config.lr_pose}
        for n in names
    ]
    optimiser = torch.optim.Adam(groups)
    n_frames = int(next(iter(prior.values())).shape[0])
    window = n_frames if config.batch_frames <= 0 else min(config.batch_frames, n_frames)
    rng = np.random.default_rng(config.seed)
    tensors = HumanLossTensors.of(problem)
    history = []
    for frames in frame_windows(n_frames, window, config.iterations, rng, config.window_schedule):
        start, stop = int(frames[0]), int(frames[-1]) + 1
        optimiser.zero_grad()
        batch = {n: params[n][start:stop] for n in names}
        vertices, joints = problem.body(batch)
        loss = human_window_loss(
            problem, batch, {n: prior[n][start:stop] for n in names}, frames, vertices, joints, config,
            tensors,
        )  # fmt: skip
        loss.backward()
        optimiser.step()
        history.append(float(loss.detach()))
    refined = {n: params[n].detach().numpy().copy() for n in names}
    return refined, np.asarray(history)
