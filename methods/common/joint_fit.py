"""Fit a 1-DoF joint (fixed, revolute or prismatic) to a part's per-frame rigid transforms.

The transforms map canonical (frame-0) points of the part to world points at frame t. They are first
made relative to frame 0 (``M_t = T_t T_0⁻¹``) so that a first transform that is not exactly the
identity does not bias the fit; axes, pivots and states are then expressed in world at frame 0.

- **revolute** (largest rotation angle above ``min_rotation_rad``): the axis is the angle-weighted mean
  of the per-frame rotation axes (signs aligned with the axis of the largest rotation; axes far from a
  first estimate are dropped in a second pass); the pivot solves ``(I − R_t) p = t_t`` stacked over
  frames in least squares — a rotation about a line through p leaves p fixed — with the free position
  along the axis pinned at the point closest to ``reference_point``; the state is the twist angle of
  ``R_t`` about the axis (swing–twist decomposition), signed.
- **prismatic**: the axis is the principal direction (SVD) of the displacements of the reference
  point; the state is the displacement along it.
- **fixed**: the reference point moves less than ``fixed_translation_m`` and the rotation stays under
  ``fixed_rotation_rad`` in every frame.

Axis sign: the state of largest magnitude is positive (for a monotonic opening that is the final one).
"""

from __future__ import annotations

import numpy as np

from arthoi_bench.api.result import JointEstimate
from arthoi_bench.geometry.rotations import apply_transform, invert_transform, matrix_to_axis_angle

__all__ = ["fit_joint", "revolute_pivot"]


def fit_joint(
    part_transforms: np.ndarray,
    min_rotation_rad: float = float(np.deg2rad(5.0)),
    reference_point: np.ndarray | None = None,
    fixed_translation_m: float = 1e-3,
    fixed_rotation_rad: float = float(np.deg2rad(0.5)),
    axis_outlier_rad: float = float(np.deg2rad(15.0)),
) -> JointEstimate:
    """Estimate the joint that best explains a part's motion.

    Args:
        part_transforms: (T, 4, 4) canonical (frame 0) → world at frame t, rigid.
        min_rotation_rad: a part whose largest rotation exceeds this is revolute, else prismatic.
        reference_point: (3,) world point at frame 0, e.g. the part's centroid. The revolute pivot is
            the point of the axis closest to it, the displacements that decide prismatic / fixed are its
            displacements, and it is the prismatic ``pivot``. Default: the world origin.
        fixed_translation_m: below this displacement (metres) in every frame, and…
        fixed_rotation_rad: …below this rotation (radians) in every frame, the part is ``"fixed"``.
        axis_outlier_rad: per-frame rotation axes further than this from the first mean are left out
            of the second averaging pass (their frames still give states).

    Returns:
        A :class:`JointEstimate` in world at frame 0: unit ``axis`` (zeros for fixed), ``pivot`` and
        (T,) ``states`` in radians (revolute) or metres (prismatic), 0 at frame 0.
    """
    transforms = np.asarray(part_transforms, dtype=np.float64)
    if transforms.ndim != 3 or transforms.shape[1:] != (4, 4) or len(transforms) == 0:
        raise ValueError(f"fit_joint: part_transforms must be (T, 4, 4), got {transforms.shape}")
    reference = np.zeros(3) if reference_point is None else np.asarray(reference_point, dtype=np.float64)
    relative = transforms @ invert_transform(transforms[0])
    rotations, translations = relative[:, :3, :3], relative[:, :3, 3]
    axes, angles = matrix_to_axis_angle(rotations)
    displacements = apply_transform(relative, reference[None, :])[:, 0] - reference  # (T, 3)

    max_displacement = np.linalg.norm(displacements, axis=1).max()
    if angles.max() < fixed_rotation_rad and max_displacement < fixed_translation_m:
        return JointEstimate("fixed", np.zeros(3), reference.copy(), np.zeros(len(transforms)))
    if angles.max() > min_rotation_rad:
        return _fit_revolute(rotations, translations, axes, angles, reference, axis_outlier_rad)
    return _fit_prismatic(displacements, reference)


def _fit_revolute(
    rotations: np.ndarray,
    translations: np.ndarray,
    axes: np.ndarray,
    angles: np.ndarray,
    reference: np.ndarray,
    axis_outlier_rad: float,
) -> JointEstimate:
    # Axis-angle returns angles in [0, π]; a door that swings back and forth flips its axis instead of
    # its angle, so align every axis with the one of the largest rotation before averaging.
    sign = np.where(axes @ axes[np.argmax(angles)] < 0.0, -1.0, 1.0)
    aligned = axes * sign[:, None]
    axis = _normalise(angles @ aligned)
    # Small rotations have noisy axes; the angle weights already damp them, this pass drops the rest.
    keep = np.arccos(np.clip(aligned @ axis, -1.0, 1.0)) <= axis_outlier_rad
    if (angles * keep).sum() > 0:
        axis = _normalise((angles * keep) @ aligned)

    pivot = revolute_pivot(rotations, translations, axis, reference)
    # Twist about the axis: for the quaternion (cos θ/2, sin θ/2 · a_t) it is 2 atan2(sin θ/2 a_t·a, cos θ/2),
    # exact for rotations about a and insensitive to the (noisy) swing part.
    states = 2.0 * np.arctan2(np.sin(angles / 2.0) * (axes @ axis), np.cos(angles / 2.0))
    axis, states = _positive_largest(axis, states)
    return JointEstimate("revolute", axis, pivot, states)


def revolute_pivot(
    rotations: np.ndarray, translations: np.ndarray, axis: np.ndarray, reference: np.ndarray
) -> np.ndarray:
    """The point of a hinge with direction ``axis`` that best explains the motions, closest to ``reference``.

    Args:
        rotations: (T, 3, 3) rotations of the motions (world at frame 0).
        translations: (T, 3) their translations, metres.
        axis: (3,) unit hinge direction.
        reference: (3,) world point, metres.

    Returns:
        (3,) pivot, metres: the least-squares solution of ``(I − R_t) p = t_t`` nearest ``reference``.
    """
    # (I − R_t) p = t_t has the whole axis line as solutions; the extra row aᵀ p = aᵀ ref picks the
    # point closest to the reference. It is weighted like the largest rows so noise cannot tilt it.
    lhs = (np.eye(3)[None] - rotations).reshape(-1, 3)
    rhs = translations.reshape(-1)
    weight = max(1.0, float(np.linalg.norm(lhs, 2)))
    lhs = np.vstack([lhs, weight * axis[None, :]])
    rhs = np.concatenate([rhs, [weight * axis @ reference]])
    pivot = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    return pivot + axis * (axis @ (reference - pivot))  # exactly the closest point of the line


def _fit_prismatic(displacements: np.ndarray, reference: np.ndarray) -> JointEstimate:
    # Uncentred SVD: the model is d_t = s_t · a through the origin (d_0 = 0), not a line fit.
    axis = np.linalg.svd(displacements, full_matrices=False)[2][0]
    axis, states = _positive_largest(axis, displacements @ axis)
    return JointEstimate("prismatic", axis, reference.copy(), states)


def _positive_largest(axis: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flip axis and states together so that the state of largest magnitude is positive."""
    if states[np.argmax(np.abs(states))] < 0.0:
        return -axis, -states
    return axis, states


def _normalise(vector: np.ndarray) -> np.ndarray:
    return vector / np.linalg.norm(vector)
