"""Rotation and rigid-transform helpers (numpy, float64 inside).

Conventions (docs/conventions.md): rotations are 3×3 matrices or unit quaternions in **wxyz** order;
rigid transforms are 4×4 homogeneous matrices named ``a2b`` (they map points in frame ``a`` to frame
``b``). Angles are radians.
"""

from __future__ import annotations

import numpy as np


def geodesic_angle(rot_a: np.ndarray, rot_b: np.ndarray) -> np.ndarray:
    """Geodesic angle between rotations, ``acos(clip((tr(R_a R_bᵀ) − 1) / 2, −1, 1))``.

    Args:
        rot_a: (..., 3, 3) rotation matrices.
        rot_b: (..., 3, 3) rotation matrices, broadcastable against ``rot_a``.

    Returns:
        (...,) angles in radians, in [0, π].
    """
    rel_trace = np.einsum("...ij,...ij->...", rot_a, rot_b)  # tr(R_a R_bᵀ)
    return np.arccos(np.clip((rel_trace - 1.0) / 2.0, -1.0, 1.0))


def axis_angle_to_matrix(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Rodrigues' formula.

    Args:
        axis: (..., 3) rotation axes (normalised here).
        angle: (...,) angles in radians (right-hand rule about ``axis``).

    Returns:
        (..., 3, 3) rotation matrices.
    """
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = np.asarray(angle, dtype=np.float64)[..., None, None]
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    skew = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(axis.shape[:-1] + (3, 3))
    eye = np.broadcast_to(np.eye(3), skew.shape)
    return eye + np.sin(angle) * skew + (1.0 - np.cos(angle)) * (skew @ skew)


def matrix_to_axis_angle(rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`axis_angle_to_matrix`, robust near 0 and π.

    Args:
        rot: (..., 3, 3) rotation matrices.

    Returns:
        axis (..., 3) unit vectors (arbitrary but finite for the identity) and angle (...,) in [0, π].
    """
    rot = np.asarray(rot, dtype=np.float64)
    angle = geodesic_angle(rot, np.broadcast_to(np.eye(3), rot.shape))
    skew_part = np.stack(
        [rot[..., 2, 1] - rot[..., 1, 2], rot[..., 0, 2] - rot[..., 2, 0], rot[..., 1, 0] - rot[..., 0, 1]],
        axis=-1,
    )
    # Near π the skew part vanishes; take the axis from the symmetric part (R + I)/2 = a aᵀ instead.
    sym = (rot + np.eye(3)) / 2.0
    col = np.argmax(np.einsum("...ii->...i", sym), axis=-1)
    axis_from_sym = np.take_along_axis(sym, col[..., None, None].repeat(3, axis=-1), axis=-2)[..., 0, :]
    axis_from_sym = axis_from_sym * np.sign(
        np.sum(axis_from_sym * skew_part, axis=-1, keepdims=True) + 1e-300
    )
    use_sym = (angle > np.pi - 1e-3)[..., None]
    axis = np.where(use_sym, axis_from_sym, skew_part)
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    default = np.broadcast_to(np.array([0.0, 0.0, 1.0]), axis.shape)
    axis = np.where(norm > 1e-12, axis / np.maximum(norm, 1e-300), default)
    return axis, angle


def quat_wxyz_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) to rotation matrix.

    Args:
        quat: (..., 4) quaternions in wxyz order (normalised here).

    Returns:
        (..., 3, 3) rotation matrices.
    """
    q = np.asarray(quat, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]  # fmt: skip
    return np.stack(rows, axis=-1).reshape(q.shape[:-1] + (3, 3))


def make_transform(rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """Stack rotations and translations into homogeneous transforms.

    Args:
        rot: (..., 3, 3) rotations.
        trans: (..., 3) translations.

    Returns:
        (..., 4, 4) transforms.
    """
    rot = np.asarray(rot, dtype=np.float64)
    out = np.zeros(rot.shape[:-2] + (4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = trans
    out[..., 3, 3] = 1.0
    return out


def invert_transform(a2b: np.ndarray) -> np.ndarray:
    """Invert rigid transforms without a general matrix inverse.

    Args:
        a2b: (..., 4, 4) rigid transforms.

    Returns:
        (..., 4, 4) ``b2a``.
    """
    rot_t = np.swapaxes(a2b[..., :3, :3], -1, -2)
    return make_transform(rot_t, -np.einsum("...ij,...j->...i", rot_t, a2b[..., :3, 3]))


def apply_transform(a2b: np.ndarray, points_a: np.ndarray) -> np.ndarray:
    """Map points with a rigid transform.

    Args:
        a2b: (4, 4) or (..., 4, 4) transform.
        points_a: (N, 3) or (..., N, 3) points in frame ``a``.

    Returns:
        Points in frame ``b``, same shape as ``points_a``.
    """
    return points_a @ np.swapaxes(a2b[..., :3, :3], -1, -2) + a2b[..., None, :3, 3]


def revolute_transform(axis: np.ndarray, pivot: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` about the line through ``pivot`` with direction ``axis``.

    Args:
        axis: (3,) direction (normalised here).
        pivot: (3,) a point on the axis.
        angle: radians, right-hand rule.

    Returns:
        (4, 4) transform; ``pivot`` is a fixed point.
    """
    rot = axis_angle_to_matrix(axis, angle)
    pivot = np.asarray(pivot, dtype=np.float64)
    return make_transform(rot, pivot - rot @ pivot)


def prismatic_transform(axis: np.ndarray, displacement: float) -> np.ndarray:
    """Translation by ``displacement`` metres along the unit ``axis``; returns (4, 4)."""
    axis = np.asarray(axis, dtype=np.float64)
    return make_transform(np.eye(3), displacement * axis / np.linalg.norm(axis))


def kabsch(points_src: np.ndarray, points_dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Least-squares rigid transform (no scale) mapping ``points_src`` onto ``points_dst``.

    Args:
        points_src: (N, 3) points, N ≥ 3, not collinear.
        points_dst: (N, 3) corresponding points.
        weights: optional (N,) non-negative weights.

    Returns:
        (4, 4) ``src2dst`` minimising Σ wᵢ ‖R pᵢ + t − qᵢ‖².
    """
    w = np.ones(len(points_src)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    mu_src = w @ points_src
    mu_dst = w @ points_dst
    cov = (points_src - mu_src).T @ ((points_dst - mu_dst) * w[:, None])
    u, _, vt = np.linalg.svd(cov)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return make_transform(rot, mu_dst - rot @ mu_src)
