"""Inverse kinematics on Anny: per frame, Adam on chosen pose rotations so joints reach their targets.

For one frame, with the root (``transl``, ``global_orient``) given, the free pose slots θ_s (axis-angle,
radians, of :data:`~arthoi_bench.body.anny_model.POSE_JOINTS`) minimise

    L(θ) = Σ_k w_k |J_k(θ) − p_k|² + Σ_s λ_s |θ_s − θ_s^ref|² + μ Σ_s |θ_s − θ_s^init|²

(J_k joint positions of :class:`~arthoi_bench.datasets.synth_hoi.skeleton.AnnySkeleton`, metres; p_k their
targets; θ^ref the pose the regulariser pulls towards; θ^init the warm start, the previous frame's
solution, so μ also smooths the motion). Adam with a learning rate decaying geometrically over the
iterations (a fixed rate would leave the joints jittering by about lr × lever arm); it stops early when
every target is within ``tolerance_m`` and the loss no longer decreases.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arthoi_bench.body.anny_model import POSE_JOINTS
from arthoi_bench.datasets.synth_hoi.skeleton import AnnySkeleton


@dataclass(frozen=True)
class IKConfig:
    """Optimiser settings of :func:`solve_frame`."""

    lr: float = 0.02
    """Initial Adam learning rate, radians per step."""
    lr_final: float = 0.001
    """Learning rate reached at the last iteration (geometric decay)."""
    iterations: int = 12
    """Maximum Adam steps per frame (the warm-started pass before :func:`refine_sequence`)."""
    tolerance_m: float = 0.0015
    """Early stop once every target is this close (metres) and the loss stalls."""
    refine_iterations: int = 150
    """Adam steps of the joint refinement of all frames (:func:`refine_sequence`)."""
    refine_lr: float = 0.01
    """Initial learning rate of the refinement, radians per step (decays to ``lr_final``)."""
    smooth_weight: float = 0.1
    """ν of the refinement: weight of the second difference of the rotations, per square radian."""


@dataclass(frozen=True)
class Target:
    """A joint and where it should be: at a point, or (with ``normal``) on a plane.

    Attributes:
        joint: row of :meth:`AnnySkeleton.joints` (a canonical joint index, or an extra bone's row).
        point: (3,) world target, metres (a point of the plane for a plane target).
        weight: w_k, per square metre.
        normal: (3,) unit plane normal: the residual is then only the distance to the plane.
    """

    joint: int
    point: np.ndarray
    weight: float = 1.0
    normal: np.ndarray | None = None


def _residuals(positions, points, normals):
    """Point residuals, or their component along the normal where a normal is given (rows ≠ 0)."""
    residual = positions - points
    along = (residual * normals).sum(-1, keepdim=True) * normals
    plane = (normals != 0).any(-1, keepdim=True)
    return residual.where(~plane, along)


def slot(name: str) -> int:
    """The pose slot (index into ``pose`` (21, 3)) of a canonical joint name."""
    return POSE_JOINTS.index(name)


def solve_frame(
    skeleton: AnnySkeleton,
    transl: np.ndarray,
    global_orient: np.ndarray,
    init_pose: np.ndarray,
    targets: Sequence[Target],
    free_slots: Sequence[int],
    reference: np.ndarray,
    slot_weights: np.ndarray,
    temporal_weight: float,
    config: IKConfig = IKConfig(),
    iterations: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Solve one frame.

    Args:
        skeleton: the body's skeleton.
        transl: (3,) pelvis, world metres.
        global_orient: (3,) root axis-angle, radians.
        init_pose: (21, 3) warm start (the slots not in ``free_slots`` stay as given).
        targets: joint targets.
        free_slots: pose slots optimised.
        reference: (21, 3) θ^ref.
        slot_weights: (21,) λ_s per square radian.
        temporal_weight: μ per square radian.
        config: optimiser settings.
        iterations: overrides ``config.iterations`` (e.g. more for a cold start).

    Returns:
        pose (21, 3) float64 and the final distance of each target, (len(targets),) metres.
    """
    import torch

    steps = config.iterations if iterations is None else iterations
    free = torch.as_tensor(list(free_slots), dtype=torch.long)
    dtype = torch.float64
    base = torch.as_tensor(np.asarray(init_pose, np.float64)).clone()
    start = base[free].clone()
    ref = torch.as_tensor(np.asarray(reference, np.float64))[free]
    lam = torch.as_tensor(np.asarray(slot_weights, np.float64))[free][:, None]
    joints = torch.as_tensor([t.joint for t in targets], dtype=torch.long)
    points = torch.as_tensor(np.array([t.point for t in targets], np.float64))
    normals = torch.as_tensor(
        np.array([np.zeros(3) if t.normal is None else t.normal for t in targets], float)
    )
    weights = torch.as_tensor([t.weight for t in targets], dtype=dtype)[:, None]
    root_t = torch.as_tensor(np.asarray(transl, np.float64))[None]
    root_r = torch.as_tensor(np.asarray(global_orient, np.float64))[None]
    theta = start.clone().requires_grad_(True)
    optimiser = torch.optim.Adam([theta], lr=config.lr)
    decay = (config.lr_final / config.lr) ** (1.0 / max(steps - 1, 1))
    best_loss, best_theta = np.inf, start.clone()
    previous = np.inf
    for step in range(steps):
        optimiser.param_groups[0]["lr"] = config.lr * decay**step
        pose = base.index_put((free,), theta)
        positions = skeleton.joints(root_t, root_r, pose[None])[0, joints]
        residual = _residuals(positions, points, normals)
        loss = (weights * residual**2).sum() + (lam * (theta - ref) ** 2).sum()
        loss = loss + temporal_weight * ((theta - start) ** 2).sum()
        value = float(loss.detach())
        if value < best_loss:
            best_loss, best_theta = value, theta.detach().clone()
        distance = residual.detach().norm(dim=1)
        if float(distance.max()) < config.tolerance_m and previous - value < 1e-3 * value:
            break
        previous = value
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    pose = base.index_put((free,), best_theta)
    with torch.no_grad():
        final = skeleton.joints(root_t, root_r, pose[None])[0, joints]
    return pose.numpy(), _residuals(final, points, normals).norm(dim=1).numpy()


@dataclass(frozen=True)
class SequenceTargets:
    """Joint targets of a sequence of frames.

    Attributes:
        joints: (K,) rows of :meth:`AnnySkeleton.joints`.
        points: (T, K, 3) world targets, metres (any value where the weight is 0).
        weights: (T, K) w_tk per square metre (0: no target in that frame).
        normals: (T, K, 3) plane normals of plane targets, zeros for point targets (None: all points).
    """

    joints: np.ndarray
    points: np.ndarray
    weights: np.ndarray
    normals: np.ndarray | None = None


def refine_sequence(
    skeleton: AnnySkeleton,
    transl: np.ndarray,
    global_orient: np.ndarray,
    init_pose: np.ndarray,
    targets: SequenceTargets,
    free_slots: Sequence[int],
    reference: np.ndarray,
    slot_weights: np.ndarray,
    smooth_weight: float,
    frames: slice,
    frame_weights: np.ndarray | None = None,
    iterations: int = 150,
    lr: float = 0.01,
    lr_final: float = 0.0005,
) -> np.ndarray:
    """Refine the per-frame solutions of a sequence jointly, with a smoothness term.

    Over the frames in ``frames`` (the others stay fixed and anchor the ends), Adam minimises

        Σ_t Σ_k w_tk |J_k(θ_t) − p_tk|² + Σ_t m_t Σ_s λ_s |θ_ts − θ_s^ref|²
            + ν Σ_t |θ_{t+1} − 2 θ_t + θ_{t−1}|²

    (ν = ``smooth_weight``, per square radian, on the second difference of the free slots: it removes the
    frame-to-frame jitter of independent per-frame solutions and blends the ends of the IK interval into
    the fixed frames around it).

    Args:
        skeleton: the body's skeleton.
        transl: (T, 3) pelvis, world metres.
        global_orient: (T, 3) root axis-angle, radians.
        init_pose: (T, 21, 3) per-frame solutions (e.g. of :func:`solve_frame`, warm-started in order).
        targets: the joint targets.
        free_slots: pose slots optimised.
        reference: (21, 3) θ^ref, or (T, 21, 3) one per frame.
        slot_weights: (21,) λ_s per square radian.
        smooth_weight: ν.
        frames: the frames optimised (a slice with step 1).
        frame_weights: (T,) m_t, multiplier of the regulariser per frame (default 1), e.g. large where the
            motion must settle into the reference pose.
        iterations: Adam steps.
        lr: initial learning rate, radians per step; decays geometrically to ``lr_final``.
        lr_final: final learning rate.

    Returns:
        (T, 21, 3) float64 pose.
    """
    import torch

    free = torch.as_tensor(list(free_slots), dtype=torch.long)
    full = torch.as_tensor(np.asarray(init_pose, np.float64)).clone()
    start, stop = frames.start, frames.stop
    lo, hi = max(start - 1, 0), min(stop + 1, len(full))  # one fixed frame on each side, if any
    inner = slice(start - lo, stop - lo)
    window = full[lo:hi]
    theta = window[inner][:, free].clone().requires_grad_(True)
    ref = torch.as_tensor(np.asarray(reference, np.float64))
    ref = ref[frames][:, free] if ref.ndim == 3 else ref[free]
    lam = torch.as_tensor(np.asarray(slot_weights, np.float64))[free][:, None]
    if frame_weights is not None:
        lam = lam * torch.as_tensor(np.asarray(frame_weights, np.float64)[frames])[:, None, None]
    joints = torch.as_tensor(targets.joints, dtype=torch.long)
    points = torch.as_tensor(targets.points[frames], dtype=torch.float64)
    weights = torch.as_tensor(targets.weights[frames], dtype=torch.float64)[..., None]
    normals = (
        torch.zeros_like(points) if targets.normals is None else torch.as_tensor(targets.normals[frames])
    )
    root_t = torch.as_tensor(np.asarray(transl[frames], np.float64))
    root_r = torch.as_tensor(np.asarray(global_orient[frames], np.float64))
    fixed = window[:, free]
    optimiser = torch.optim.Adam([theta], lr=lr)
    decay = (lr_final / lr) ** (1.0 / max(iterations - 1, 1))
    index = torch.arange(start, stop)
    for step in range(iterations):
        optimiser.param_groups[0]["lr"] = lr * decay**step
        pose = full[index].clone()
        pose[:, free] = theta
        positions = skeleton.joints(root_t, root_r, pose)[:, joints]
        loss = (weights * _residuals(positions, points, normals) ** 2).sum() + (
            lam * (theta - ref) ** 2
        ).sum()
        chain = torch.cat([fixed[: inner.start], theta, fixed[inner.stop :]])
        loss = loss + smooth_weight * ((chain[2:] - 2 * chain[1:-1] + chain[:-2]) ** 2).sum()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    result = full.clone()
    result[start:stop, free] = theta.detach()
    return result.numpy()


def solve_sequence(
    skeleton: AnnySkeleton,
    transl: np.ndarray,
    global_orient: np.ndarray,
    pose: np.ndarray,
    targets: SequenceTargets,
    plane: np.ndarray,
    free_slots: Sequence[int],
    reference: np.ndarray,
    slot_weights: np.ndarray,
    frames: slice,
    config: IKConfig,
) -> np.ndarray:
    """Per-frame IK over ``frames`` (each warm-started from the last), then :func:`refine_sequence`.

    The refinement's regulariser grows over the 4 frames at each end of ``frames``, so the motion leaves
    and re-enters the poses around it smoothly (the hand targets there are the idle hand, which other
    poses reach too).

    Args:
        skeleton: the body's skeleton.
        transl: (T, 3) pelvis, world metres.
        global_orient: (T, 3) root axis-angle, radians.
        pose: (T, 21, 3) the poses outside ``frames`` and the warm starts of the free slots' others.
        targets: the joint targets (points, weights, plane normals) of every frame.
        plane: (T, K) bool, which targets are planes (their normal in ``targets.normals``).
        free_slots: pose slots the IK moves.
        reference: (21, 3) the regularisation pose.
        slot_weights: (21,) regularisation weight per slot.
        frames: the frames solved.
        config: IK settings (``smooth_weight``, ``refine_iterations``, ``refine_lr``, ``lr_final``).

    Returns:
        (T, 21, 3) the new poses.
    """
    pose = np.array(pose, dtype=np.float64)
    free = list(free_slots)
    previous = pose[0].copy()
    for frame in range(frames.start, frames.stop):
        frame_targets = [
            Target(
                int(j), targets.points[frame, k], float(targets.weights[frame, k]),
                targets.normals[frame, k] if plane[frame, k] else None,
            )  # fmt: skip
            for k, j in enumerate(targets.joints)
            if targets.weights[frame, k] > 0
        ]
        warm = pose[frame].copy()
        warm[free] = previous[free]
        previous, _ = solve_frame(
            skeleton, transl[frame], global_orient[frame], warm, frame_targets, free, reference, slot_weights,
            temporal_weight=1e-4, config=config,
        )  # fmt: skip
        pose[frame] = previous
    t = np.arange(len(pose))
    ends = np.maximum(0, 1 - (t - frames.start) / 4) + np.maximum(0, 1 - (frames.stop - 1 - t) / 4)
    return refine_sequence(
        skeleton, transl, global_orient, pose, targets, free, reference, slot_weights, config.smooth_weight,
        frames, frame_weights=1 + 100 * ends**2, iterations=config.refine_iterations, lr=config.refine_lr,
        lr_final=config.lr_final,
    )  # fmt: skip


def _frame(direction: np.ndarray, pole: np.ndarray) -> np.ndarray:
    """(..., 3, 3) orthonormal frames with columns: direction, pole ⊥ direction, their cross product."""
    u = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
    w = pole - (pole * u).sum(-1, keepdims=True) * u
    w = w / np.maximum(np.linalg.norm(w, axis=-1, keepdims=True), 1e-12)
    return np.stack([u, w, np.cross(u, w)], axis=-1)


def leg_ik(
    rest_joints: np.ndarray,
    transl: np.ndarray,
    global_orient: np.ndarray,
    side: str,
    ankle: np.ndarray,
    toe: np.ndarray,
    max_stretch: float = 0.9995,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form two-bone IK of one leg: hip, knee and ankle rotations putting ankle and toe on targets.

    The knee bends in the plane of the hip–ankle line and the forward direction between the body's and
    the foot's.

    In anny's ``"local-ref"`` parametrisation a posed bone vector is the product of the rotations of its
    ancestors applied to the rest vector (SMPL-X's convention): with G_hip = R_root D_hip,
    G_knee = G_hip D_knee, G_ankle = G_knee D_ankle the knee is hip + G_hip (rest knee − rest hip), and so on.
    The world rotations G are built from two-vector frames (segment direction, knee pole), which makes the
    knee a hinge, and turned into the deltas D. A target beyond ``max_stretch`` × the leg length is
    approached with the leg straight along the hip–target line (the ankle then misses it).

    Args:
        rest_joints: (N_BONE_JOINTS, 3) rest skeleton (zero pose, pelvis at the origin, no root rotation).
        transl: (T, 3) pelvis, world metres.
        global_orient: (T, 3) root axis-angle, radians.
        side: ``"left"`` or ``"right"``.
        ankle: (T, 3) ankle targets, world metres.
        toe: (T, 3) toe-base (``*_foot`` joint) targets, world metres.
        max_stretch: largest hip–ankle distance as a fraction of thigh + shin length.

    Returns:
        axis-angle rotations (T, 3, 3) of the hip, knee and ankle slots, and (T,) ankle misses in metres.
    """
    from scipy.spatial.transform import Rotation

    from arthoi_bench.body import JOINT_INDEX

    hip_rest, knee_rest, ankle_rest, toe_rest = (
        rest_joints[JOINT_INDEX[f"{side}_{name}"]] for name in ("hip", "knee", "ankle", "foot")
    )
    thigh, shin, foot = knee_rest - hip_rest, ankle_rest - knee_rest, toe_rest - ankle_rest
    l1, l2 = np.linalg.norm(thigh), np.linalg.norm(shin)
    root = Rotation.from_rotvec(global_orient).as_matrix()  # (T, 3, 3)
    hip = transl + root @ (hip_rest - rest_joints[JOINT_INDEX["pelvis"]])
    forward_rest = np.array([0.0, -1.0, 0.0])
    toe_dir = toe - ankle
    toe_dir[:, 2] = 0.0
    toe_dir /= np.maximum(np.linalg.norm(toe_dir, axis=1, keepdims=True), 1e-9)
    pole = root @ forward_rest + toe_dir  # between the body's and the foot's forward directions
    pole[:, 2] = 0.0
    reach = ankle - hip
    distance = np.linalg.norm(reach, axis=1)
    clamped = np.clip(distance, abs(l1 - l2) + 1e-6, max_stretch * (l1 + l2))
    along = reach / distance[:, None]
    side_dir = pole - (pole * along).sum(1, keepdims=True) * along
    side_dir /= np.maximum(np.linalg.norm(side_dir, axis=1, keepdims=True), 1e-12)
    cos_hip = np.clip((l1**2 + clamped**2 - l2**2) / (2 * l1 * clamped), -1.0, 1.0)
    knee = hip + l1 * (cos_hip[:, None] * along + np.sqrt(1 - cos_hip**2)[:, None] * side_dir)
    reached = hip + clamped[:, None] * along
    rest_thigh = _frame(thigh, forward_rest)
    rest_shin = _frame(shin, forward_rest)
    rest_foot = _frame(foot, np.array([0.0, 0.0, 1.0]))
    g_hip = _frame(knee - hip, pole) @ rest_thigh.T
    g_knee = _frame(reached - knee, pole) @ rest_shin.T
    g_ankle = _frame(toe - ankle, np.broadcast_to([0.0, 0.0, 1.0], toe.shape)) @ rest_foot.T
    t = lambda m: np.swapaxes(m, -1, -2)  # noqa: E731
    deltas = np.stack([t(root) @ g_hip, t(g_hip) @ g_knee, t(g_knee) @ g_ankle], axis=1)  # (T, 3, 3, 3)
    rotvecs = Rotation.from_matrix(deltas.reshape(-1, 3, 3)).as_rotvec().reshape(len(transl), 3, 3)
    return rotvecs, np.linalg.norm(reached - ankle, axis=1)
