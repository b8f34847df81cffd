"""Canonical object Gaussians (paper §3.1) initialised from the Sample's canonical geometry.

Each canonical surface point becomes one Gaussian: its mean is the point, its colour the point's colour,
its opacity high, and its shape a flat disc in the surface's tangent plane whose radius is the local
point spacing (mean distance to the k nearest neighbours), so neighbouring discs overlap and cover the
surface without holes. The thin axis follows the point normal. Frames: canonical = world at frame 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arthoi_bench.api import CanonicalObject


@dataclass(frozen=True)
class GaussianCloud:
    """3D Gaussians (numpy; methods move them to torch for optimisation).

    Attributes:
        means: (N, 3) world metres (canonical frame).
        quats: (N, 4) unit quaternions wxyz, rotating the local axes (x, y tangent; z normal) to world.
        scales: (N, 3) standard deviations along the local axes, metres.
        opacities: (N,) in (0, 1).
        colors: (N, 3) RGB in [0, 1].
        point_index: (N,) index of the canonical surface point each Gaussian came from.
    """

    means: np.ndarray
    quats: np.ndarray
    scales: np.ndarray
    opacities: np.ndarray
    colors: np.ndarray
    point_index: np.ndarray

    def __len__(self) -> int:
        return len(self.means)


def quat_from_normals(normals: np.ndarray) -> np.ndarray:
    """Quaternions (wxyz) of rotations taking +z to each unit normal (shortest arc).

    Args:
        normals: (N, 3) unit vectors.

    Returns:
        (N, 4) unit quaternions; a normal equal to −z maps to a half-turn about x.
    """
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(np.broadcast_to(z, normals.shape), normals)
    w = 1.0 + normals @ z  # 1 + cos(angle); the shortest-arc quaternion before normalisation
    quats = np.column_stack([w, axis])
    opposite = w < 1e-9
    quats[opposite] = [0.0, 1.0, 0.0, 0.0]
    return quats / np.linalg.norm(quats, axis=1, keepdims=True)


def gaussians_from_canonical(
    canonical: CanonicalObject,
    max_gaussians: int | None = None,
    k_neighbours: int = 3,
    opacity: float = 0.9,
    thickness_ratio: float = 0.1,
    rng: np.random.Generator | None = None,
) -> GaussianCloud:
    """Build flat surface Gaussians from the canonical coloured surface points.

    Args:
        canonical: the sample's canonical object (points, point_colors, point_normals).
        max_gaussians: subsample the points (uniformly at random with ``rng``) to at most this many.
        k_neighbours: neighbours used for the local spacing.
        opacity: initial opacity of every Gaussian.
        thickness_ratio: scale along the normal relative to the tangent scale.
        rng: randomness for subsampling (default: seed 0).

    Returns:
        The Gaussian cloud.
    """
    from scipy.spatial import cKDTree

    n_points = len(canonical.points)
    index = np.arange(n_points)
    if max_gaussians is not None and n_points > max_gaussians:
        rng = np.random.default_rng(0) if rng is None else rng
        index = np.sort(rng.choice(n_points, size=max_gaussians, replace=False))
    means = canonical.points[index].astype(np.float64)
    distances, _ = cKDTree(means).query(means, k=k_neighbours + 1)
    spacing = distances[:, 1:].mean(axis=1)  # column 0 is the point itself
    spacing = np.maximum(spacing, 1e-4)
    scales = np.column_stack([spacing, spacing, thickness_ratio * spacing])
    return GaussianCloud(
        means=means,
        quats=quat_from_normals(canonical.point_normals[index].astype(np.float64)),
        scales=scales,
        opacities=np.full(len(index), opacity),
        colors=canonical.point_colors[index].astype(np.float64) / 255.0,
        point_index=index,
    )
