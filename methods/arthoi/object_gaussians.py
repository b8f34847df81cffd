"""Canonical object Gaussians (paper §3.1) initialised from the Sample's canonical geometry.

Each canonical surface point becomes one Gaussian: its mean is the point, its colour the point's colour,
its opacity high, and its shape a flat disc in the surface's tangent plane whose radius is the local
point spacing (mean distance to the k nearest neighbours), so neighbouring discs overlap and cover the
surface without holes. The thin axis follows the point normal. Frames: canonical = world at frame 0.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from arthoi_bench.api import CanonicalObject

if TYPE_CHECKING:
    from torch import Tensor

    from arthoi_bench.api import Sample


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

    def select(self, index: np.ndarray) -> GaussianCloud:
        """The Gaussians at ``index`` (an int index array or an (N,) bool mask), every field alike."""
        return GaussianCloud(*(getattr(self, f.name)[index] for f in fields(self)))


def posed_means(means: np.ndarray, part_of_gaussian: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Gaussian centres with part k moved by ``poses[k − 1]`` (part 0, the static base, stays).

    Args:
        means: (N, 3) canonical centres, metres.
        part_of_gaussian: (N,) int part, 0 static, 1 … K moving.
        poses: (K, 4, 4) canonical → world transforms of the moving parts.

    Returns:
        (N, 3) world centres, metres.
    """
    from arthoi_bench.geometry.rotations import apply_transform

    moved = np.array(means, dtype=np.float64, copy=True)
    for k, pose in enumerate(np.asarray(poses, dtype=np.float64), start=1):
        on_part = part_of_gaussian == k
        moved[on_part] = apply_transform(pose, moved[on_part])
    return moved


def gaussian_normals(sample: Sample, cloud: GaussianCloud) -> np.ndarray:
    """(N, 3) canonical outward normals of the object Gaussians (their canonical points' normals)."""
    return np.asarray(sample.canonical_object.point_normals, dtype=np.float64)[cloud.point_index]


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


SILHOUETTE_TEMPERATURE = 0.03
"""Default τ of :func:`soft_silhouette` (alpha units)."""


def soft_silhouette(alpha: Tensor, temperature: float = SILHOUETTE_TEMPERATURE) -> Tensor:
    """Differentiable alpha threshold ``sigmoid((α − ½)/τ)``: the silhouette of a Gaussian render.

    The paper's silhouette is "alpha thresholding", which has no gradient; this is its smooth version.

    Args:
        alpha: (H, W) accumulated opacity in [0, 1].
        temperature: τ; smaller is closer to a hard threshold.

    Returns:
        (H, W) soft silhouette in (0, 1).
    """
    import torch

    return torch.sigmoid((alpha - 0.5) / temperature)


def fit_appearance(
    cloud: GaussianCloud,
    image: np.ndarray,
    mask: np.ndarray,
    K: np.ndarray,
    world2cam: np.ndarray,
    iterations: int = 60,
    lr: float = 0.05,
    silhouette_weight: float = 0.5,
    background: tuple[float, float, float] = (0.0, 0.0, 0.0),
    backend: str = "auto",
) -> tuple[GaussianCloud, np.ndarray]:
    """Fit colours and opacities (only) so the render of the canonical Gaussians matches frame 0.

    The geometry stays fixed: frame 0 *is* the canonical state, so only appearance (colours, which the
    point colours give without shading, and opacities) is adjusted. Colours and opacities are optimised
    as logits so they stay in (0, 1). Pixels outside the object mask are compared with the background,
    and the render's alpha with the mask (silhouette term), so Gaussians do not bleed outside it.

    Args:
        cloud: initial Gaussians (e.g. :func:`gaussians_from_canonical`).
        image: (H, W, 3) uint8 frame 0.
        mask: (H, W) bool object mask of frame 0.
        K: (3, 3) intrinsics; world2cam: (4, 4) extrinsics.
        world2cam: (4, 4) world → camera.
        iterations: Adam steps.
        lr: Adam learning rate on the logits.
        silhouette_weight: weight β of the alpha-vs-mask L2 term.
        background: RGB in [0, 1] the render is composited over (pixels outside the mask are ignored
            for colour, so its value matters little).
        backend: rasterizer backend.

    Returns:
        The fitted cloud and the (iterations,) loss curve.
    """
    import torch

    from arthoi_bench.render.gaussians import rasterize

    height, width = mask.shape
    dtype = torch.float32
    target = torch.as_tensor(image, dtype=dtype) / 255.0
    target_mask = torch.as_tensor(mask, dtype=dtype)
    means = torch.as_tensor(cloud.means, dtype=dtype)
    quats = torch.as_tensor(cloud.quats, dtype=dtype)
    scales = torch.as_tensor(cloud.scales, dtype=dtype)
    eps = 1e-4
    color_logits = torch.logit(
        torch.as_tensor(cloud.colors, dtype=dtype).clamp(eps, 1 - eps)
    ).requires_grad_()
    opacity_logits = torch.logit(
        torch.as_tensor(cloud.opacities, dtype=dtype).clamp(eps, 1 - eps)
    ).requires_grad_()
    optimiser = torch.optim.Adam([color_logits, opacity_logits], lr=lr)
    cam = (torch.as_tensor(world2cam, dtype=dtype), torch.as_tensor(K, dtype=dtype))
    bg = torch.tensor(background, dtype=dtype)
    losses = np.empty(iterations)
    for step in range(iterations):
        optimiser.zero_grad()
        out = rasterize(
            means, quats, scales, torch.sigmoid(opacity_logits), torch.sigmoid(color_logits),
            cam[0], cam[1], width, height, background=bg, backend=backend,  # type: ignore[arg-type]
        )  # fmt: skip
        colour_error = ((out.rgb - target) ** 2).sum(-1) * target_mask
        loss = colour_error.sum() / target_mask.sum().clamp(min=1.0)
        loss = loss + silhouette_weight * ((out.alpha - target_mask) ** 2).mean()
        loss.backward()
        optimiser.step()
        losses[step] = float(loss.detach())
    fitted = GaussianCloud(
        means=cloud.means,
        quats=cloud.quats,
        scales=cloud.scales,
        opacities=torch.sigmoid(opacity_logits).detach().double().numpy(),
        colors=torch.sigmoid(color_logits).detach().double().numpy(),
        point_index=cloud.point_index,
    )
    return fitted, losses


def pixel_gaussians(
    canonical: CanonicalObject,
    frame_depth: np.ndarray,
    image: np.ndarray,
    mask: np.ndarray,
    K: np.ndarray,
    world2cam: np.ndarray,
    stride: int = 1,
    opacity: float = 0.9,
    footprint_ratio: float = 0.6,
    thickness_ratio: float = 0.1,
) -> GaussianCloud:
    """One flat Gaussian per object pixel of frame 0, on the canonical surface, with the pixel's colour.

    Surface samples of the canonical object carry its texture only as finely as they are spaced (20k
    samples over a whole cabinet leave a few per video pixel at best, and a Gaussian render of them is
    visibly blurred); the first video frame carries it at the video's resolution. Each object pixel is
    lifted onto the canonical surface with the canonical object's own depth render at that pixel (the
    canonical object *is* frame 0), so nothing here reads ground-truth depth.

    Args:
        canonical: the canonical object (its points and normals give each Gaussian its orientation and
            the canonical point it stands for).
        frame_depth: (H, W) camera-z depth of the canonical mesh rendered with the sample's camera, metres,
            0 where no surface (e.g. ``CanonicalRender.depth``).
        image: (H, W, 3) uint8 frame 0.
        mask: (H, W) bool object mask of frame 0 (pixels of occluders are skipped).
        K: (3, 3) intrinsics, pixels.
        world2cam: (4, 4) extrinsics.
        stride: take every ``stride``-th pixel along each axis.
        opacity: opacity of every Gaussian.
        footprint_ratio: tangent standard deviation as a fraction of the pixel footprint ``z / f``
            (times ``stride``).
        thickness_ratio: scale along the normal relative to the tangent scale.

    Returns:
        The cloud; ``point_index`` is the nearest canonical surface point of each Gaussian.
    """
    from scipy.spatial import cKDTree

    from arthoi_bench.geometry.camera import backproject_pixels

    depth = np.asarray(frame_depth, dtype=np.float64)
    keep = np.asarray(mask, dtype=bool) & (depth > 0)
    grid = np.zeros_like(keep)
    grid[::stride, ::stride] = True
    rows, cols = np.nonzero(keep & grid)
    uv = np.column_stack([cols, rows]).astype(np.float64)
    z = depth[rows, cols]
    K = np.asarray(K, dtype=np.float64)
    means = backproject_pixels(uv, z, K, np.asarray(world2cam, dtype=np.float64))
    _, nearest = cKDTree(canonical.points).query(means)
    nearest = np.asarray(nearest, dtype=np.int64)
    focal = 0.5 * (float(K[0][0]) + float(K[1][1]))
    tangent = footprint_ratio * stride * z / focal
    return GaussianCloud(
        means=means,
        quats=quat_from_normals(canonical.point_normals[nearest].astype(np.float64)),
        scales=np.column_stack([tangent, tangent, thickness_ratio * tangent]),
        opacities=np.full(len(means), opacity),
        colors=np.asarray(image)[rows, cols].astype(np.float64) / 255.0,
        point_index=nearest,
    )


def concatenate_clouds(*clouds: GaussianCloud) -> GaussianCloud:
    """One cloud holding the Gaussians of all ``clouds`` in order."""
    columns = (np.concatenate([getattr(c, f.name) for c in clouds]) for f in fields(GaussianCloud))
    return GaussianCloud(*columns)
