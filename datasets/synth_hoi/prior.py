"""The pose prior of synth-hoi: the ground-truth motion corrupted as a monocular estimator would.

ArtHOI starts Stage II from a monocular estimate (GVHMR in the paper) whose errors are a depth / scale
ambiguity along the camera ray, per-joint rotation errors that drift slowly, frame-to-frame jitter and
hands that do not quite touch what they hold. :func:`corrupt_motion` applies those, seeded, in this order
(every constant is a field of :class:`PriorErrorConfig`, documented in docs/datasets.md):

1. **Rotation noise** on every pose joint and the root orientation: R' = R(ε) R, ε(t) ∈ R³ per joint a
   temporally smooth Gaussian process (white noise filtered by a Gaussian of ``rotation_noise_frames``,
   rescaled to a per-component std of ``rotation_noise_deg``) plus white jitter
   (``jitter_rotation_deg`` per component and frame).
2. **Hand miss**: a per-sequence offset o of length U(``hand_miss_m``) in a random direction; over the
   contact frames the grasping arm (shoulder, elbow, wrist) is re-solved by IK (Adam over all those
   frames at once, regularised towards the noisy arm), with the ground-truth root, so that its wrist sits
   at the ground-truth wrist + o; over ``hand_miss_ramp_frames`` before and after, the wrist target blends
   (cosine) from the noisy wrist into that. During contact the prior's wrist is thus |o| (2–6 cm) from
   the truth, pose-wise.
3. **Root translation**: smooth drift (``translation_drift_m`` per axis, same filter) and white jitter
   (``jitter_translation_m`` per axis and frame).
4. **Depth error**: the pelvis is moved along its camera ray by a per-sequence relative error
   s, |s| ~ U(``depth_error``), random sign: p_cam ↦ (1 + s) p_cam (the body keeps its size, as a
   monocular estimator that gets the scale of the scene wrong).
5. **Shape**: the phenotype plus N(0, ``phenotype_noise``) per entry, clipped to [0, 1].

**Foot contacts** (T, 4) in (left ankle, left toe, right ankle, right toe) order: a ground-truth foot
joint is in contact when it is less than ``contact_height_m`` above its height in the idle pose and moves
slower than ``contact_speed_mps``; each frame and joint of the estimate is then flipped with probability
``contact_flip_probability``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arthoi_bench.body import FOOT_JOINTS, JOINT_INDEX
from arthoi_bench.datasets.synth_hoi.ik import SequenceTargets, refine_sequence, slot
from arthoi_bench.datasets.synth_hoi.skeleton import AnnySkeleton


@dataclass(frozen=True)
class PriorErrorConfig:
    """The error model of the pose prior (module docstring; docs/datasets.md, synth-hoi)."""

    rotation_noise_deg: float = 1.5
    """Std of each axis-angle component of the smooth per-joint rotation noise, degrees."""
    rotation_noise_frames: float = 6.0
    """Correlation length of the smooth noises: std of the Gaussian filter, frames (0.2 s at 30 fps)."""
    jitter_rotation_deg: float = 0.2
    """Std of the white per-frame rotation jitter, per axis-angle component, degrees."""
    jitter_translation_m: float = 0.002
    """Std of the white per-frame jitter of the root translation, per axis, metres."""
    translation_drift_m: float = 0.01
    """Std of the smooth drift of the root translation, per axis, metres."""
    depth_error: tuple[float, float] = (0.01, 0.04)
    """Range of |s|, the per-sequence relative error of the pelvis depth along its camera ray."""
    hand_miss_m: tuple[float, float] = (0.02, 0.06)
    """Range of the per-sequence wrist offset during contact, metres."""
    hand_miss_ramp_frames: int = 4
    """Frames over which the hand miss fades in before and out after the contact frames."""
    hand_miss_iterations: int = 120
    """Adam steps of the hand-miss IK (all affected frames at once)."""
    phenotype_noise: float = 0.03
    """Std of the noise on each phenotype entry (in [0, 1] units)."""
    contact_height_m: float = 0.025
    """Ground-truth foot contact: a foot joint at most this far above its idle height …"""
    contact_speed_mps: float = 0.15
    """… and slower than this, metres per second."""
    contact_flip_probability: float = 0.04
    """Probability that the estimated contact of one foot joint in one frame is flipped."""


@dataclass(frozen=True)
class PosePriorArrays:
    """A corrupted motion.

    Attributes:
        transl: (T, 3) pelvis, world metres.
        global_orient: (T, 3) axis-angle, radians.
        pose: (T, 21, 3) axis-angle, radians.
        phenotype: (6,) in [0, 1].
        foot_contacts: (T, 4) bool estimated contacts (left ankle, left toe, right ankle, right toe).
        depth_error: s, the relative depth error applied.
        hand_offset: (3,) o, the wrist offset during contact, world metres.
    """

    transl: np.ndarray
    global_orient: np.ndarray
    pose: np.ndarray
    phenotype: np.ndarray
    foot_contacts: np.ndarray
    depth_error: float
    hand_offset: np.ndarray


def smooth_noise(rng: np.random.Generator, shape: tuple[int, ...], sigma_frames: float) -> np.ndarray:
    """Temporally smooth Gaussian noise along axis 0 with unit variance per entry.

    White noise filtered by a Gaussian of std ``sigma_frames`` frames and divided by the kernel's L2 norm.
    """
    from scipy.ndimage import gaussian_filter1d

    white = rng.standard_normal(shape)
    if sigma_frames <= 0:
        return white
    impulse = np.zeros(8 * int(np.ceil(sigma_frames)) + 1)
    impulse[len(impulse) // 2] = 1.0
    norm = np.linalg.norm(gaussian_filter1d(impulse, sigma_frames, mode="constant"))
    return gaussian_filter1d(white, sigma_frames, axis=0, mode="reflect") / norm


def _compose(rotvec_noise: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """rotvec(R(noise) R(rotvec)), both (..., 3)."""
    from scipy.spatial.transform import Rotation

    shape = rotvec.shape
    noise = Rotation.from_rotvec(rotvec_noise.reshape(-1, 3))
    return (noise * Rotation.from_rotvec(rotvec.reshape(-1, 3))).as_rotvec().reshape(shape)


def foot_contacts_from_joints(
    joints: np.ndarray, idle_heights: np.ndarray, fps: float, config: PriorErrorConfig
) -> np.ndarray:
    """Ground-truth foot contacts (T, 4) of :data:`~arthoi_bench.body.FOOT_JOINTS`.

    Args:
        joints: (T, 28, 3) canonical joints, world metres.
        idle_heights: (4,) heights of the foot joints in the idle pose (standing), metres.
        fps: frames per second.
        config: thresholds.
    """
    feet = joints[:, [JOINT_INDEX[name] for name in FOOT_JOINTS]]  # (T, 4, 3)
    speed = np.zeros(feet.shape[:2])
    step = np.linalg.norm(np.diff(feet, axis=0), axis=2) * fps
    speed[1:] = step
    speed[0] = step[0] if len(step) else 0.0
    low = feet[..., 2] <= idle_heights + config.contact_height_m
    return low & (speed < config.contact_speed_mps)


def corrupt_motion(
    skeleton: AnnySkeleton,
    transl: np.ndarray,
    global_orient: np.ndarray,
    pose: np.ndarray,
    phenotype: np.ndarray,
    contact: np.ndarray,
    hand: str,
    world2cam: np.ndarray,
    gt_foot_contacts: np.ndarray,
    rng: np.random.Generator,
    config: PriorErrorConfig = PriorErrorConfig(),
) -> PosePriorArrays:
    """Apply the error model (module docstring) to a ground-truth Anny motion.

    Args:
        skeleton: the skeleton of the ground-truth phenotype (for the hand-miss IK).
        transl: (T, 3) ground-truth pelvis, world metres.
        global_orient: (T, 3) ground-truth root axis-angle.
        pose: (T, 21, 3) ground-truth pose.
        phenotype: (6,) ground-truth phenotype.
        contact: (T,) bool ground-truth hand contact frames.
        hand: the grasping hand, ``"left"`` or ``"right"``.
        world2cam: (4, 4) the camera extrinsics (the depth error is along its rays).
        gt_foot_contacts: (T, 4) ground-truth foot contacts (:func:`foot_contacts_from_joints`).
        rng: randomness source (drawn in a fixed order).
        config: the error model.

    Returns:
        The prior.
    """
    import torch

    n_frames = len(transl)
    deg = np.deg2rad
    # 1. Rotation noise on the pose and the root orientation.
    rot_noise = deg(config.rotation_noise_deg) * smooth_noise(
        rng, (n_frames, 22, 3), config.rotation_noise_frames
    )
    rot_noise += deg(config.jitter_rotation_deg) * rng.standard_normal((n_frames, 22, 3))
    noisy_pose = _compose(rot_noise[:, 1:], pose)
    noisy_orient = _compose(rot_noise[:, 0], global_orient)
    # 2. Hand miss: re-solve the grasping arm so its wrist sits at the true wrist + o during contact.
    direction = rng.standard_normal(3)
    offset = rng.uniform(*config.hand_miss_m) * direction / np.linalg.norm(direction)
    ramp = np.zeros(n_frames)
    frames = np.flatnonzero(contact)
    if len(frames):
        distance = np.abs(np.arange(n_frames)[:, None] - frames[None]).min(axis=1)
        ramp = np.clip(1.0 - distance / (config.hand_miss_ramp_frames + 1), 0.0, 1.0)
        ramp = 0.5 - 0.5 * np.cos(np.pi * ramp)
        wrist = JOINT_INDEX[f"{hand}_wrist"]
        root = (torch.as_tensor(transl), torch.as_tensor(global_orient))
        with torch.no_grad():
            true_wrist = skeleton.joints(*root, torch.as_tensor(pose))[:, wrist].numpy()
            noisy_wrist = skeleton.joints(*root, torch.as_tensor(noisy_pose))[:, wrist].numpy()
        # Blend from the noisy wrist into true wrist + o, so the arm changes continuously at the ramp ends.
        wrist_targets = (1 - ramp[:, None]) * noisy_wrist + ramp[:, None] * (true_wrist + offset)
        arm = [slot(f"{hand}_{joint}") for joint in ("shoulder", "elbow", "wrist")]
        weights = np.zeros(21)
        weights[arm] = 1e-4
        active = np.flatnonzero(ramp > 0)
        span = slice(int(active[0]), int(active[-1]) + 1)
        targets = SequenceTargets(
            joints=np.array([wrist]),
            points=wrist_targets[:, None],
            weights=(ramp > 0)[:, None] * 1.0,
        )
        noisy_pose = refine_sequence(
            skeleton, transl, global_orient, noisy_pose, targets, arm, noisy_pose.copy(), weights,
            smooth_weight=0.0, frames=span, iterations=config.hand_miss_iterations, lr=0.02, lr_final=0.001,
        )  # fmt: skip
    # 3. Root translation drift and jitter, 4. depth error along the camera ray.
    noisy_transl = transl + config.translation_drift_m * smooth_noise(
        rng, (n_frames, 3), config.rotation_noise_frames
    )
    noisy_transl += config.jitter_translation_m * rng.standard_normal((n_frames, 3))
    depth_error = float(rng.choice([-1.0, 1.0]) * rng.uniform(*config.depth_error))
    rotation, translation = world2cam[:3, :3], world2cam[:3, 3]
    pelvis_cam = noisy_transl @ rotation.T + translation
    noisy_transl = ((1.0 + depth_error) * pelvis_cam - translation) @ rotation
    # 5. Shape, and the foot-contact estimate.
    noisy_phenotype = np.clip(phenotype + config.phenotype_noise * rng.standard_normal(phenotype.shape), 0, 1)
    flips = rng.random(gt_foot_contacts.shape) < config.contact_flip_probability
    return PosePriorArrays(
        transl=noisy_transl,
        global_orient=noisy_orient,
        pose=noisy_pose,
        phenotype=noisy_phenotype,
        foot_contacts=gt_foot_contacts ^ flips,
        depth_error=depth_error,
        hand_offset=offset,
    )
