"""Differentiable 3D Gaussian splatting rasterizer (one stateless function, three backends).

``rasterize`` renders RGB, alpha and expected depth of a set of 3D Gaussians seen by an OpenCV pinhole
camera (``docs/conventions.md``: x right, y down, z forward, ``world2cam`` extrinsics, pixel centres at
integer coordinates, so a Gaussian whose mean projects to ``(u, v)`` peaks at pixel column ``u``, row
``v``). The maths follows 3D Gaussian Splatting (Kerbl et al. 2023) and gsplat:

1. *Projection* (torch here; the numba backend has its own kernels): quaternion + scale → 3D covariance
   ``Σ = R S Sᵀ Rᵀ``; EWA splatting ``Σ' = J W Σ Wᵀ Jᵀ`` with the 3DGS clamp of the Jacobian's view
   direction to 1.3× the field of view, plus a 0.3 px² dilation; conic = ``Σ'⁻¹``.
2. *Compositing*: front to back in camera depth order, ``α = min(0.99, o · exp(-½ dᵀ Σ'⁻¹ d))``,
   contributions with ``α < 1/255`` skipped, exclusive transmittance ``T_i = Π_{j<i} (1 - α_j)``, and a
   pixel stops when the next ``T`` would fall below 1e-4.

Backends: ``"torch"`` (the readable reference below, ground truth of the tests), ``"numba"`` (tile-binned
compiled kernels with a hand-written backward, :mod:`arthoi_bench.render._gs_numba`) and ``"gsplat"``
(CUDA only). Each Gaussian's screen-space footprint is the box where ``α`` can reach 1/255 (an
opacity-aware 3σ-like bound), so tile culling never drops a contribution and the CPU backends render the
same image whatever the tile size.

Rigid parts: apply a differentiable SE(3) with :func:`transform_gaussians` to a group's means and
quaternions before calling ``rasterize``; gradients then reach the transform through means and quats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import torch

if TYPE_CHECKING:
    from torch import Tensor

Backend = Literal["torch", "numba", "gsplat", "auto"]

ALPHA_MAX = 0.99
"""Upper clamp of a single Gaussian's alpha (3DGS), keeps ``1 - α`` invertible in the backward."""
ALPHA_MIN = 1.0 / 255.0
"""Contributions with a smaller alpha are skipped (3DGS)."""
T_MIN = 1e-4
"""A pixel stops compositing when its transmittance would fall below this (3DGS early termination)."""
DILATION = 0.3
"""Screen-space low-pass filter added to the 2D covariance diagonal, px²."""
FOV_CLAMP = 1.3
"""The Jacobian is evaluated at view directions clamped to this multiple of the half field of view."""
_EXTENT_MARGIN = 0.5
"""Extra pixels on each footprint half-width so that rounding never culls a contribution."""


@dataclass(frozen=True)
class RasterOutput:
    """What :func:`rasterize` returns.

    Attributes:
        rgb: (H, W, 3) composited colour, background included.
        alpha: (H, W) accumulated opacity ``1 - T_final`` in [0, 1].
        depth: (H, W) alpha-*normalised* expected camera-space z in metres,
            ``Σ w_i z_i / Σ w_i`` with ``w_i = α_i T_i``; 0 where alpha < 1e-10 (no surface).
    """

    rgb: Tensor
    alpha: Tensor
    depth: Tensor


@dataclass(frozen=True)
class Projected:
    """Screen-space Gaussians, the interface between projection and compositing.

    Attributes:
        mean2d: (N, 2) projected mean ``(u, v)`` in pixels.
        conic: (N, 3) inverse 2D covariance ``(a, b, c)``: ``dᵀ Σ'⁻¹ d = a dx² + 2 b dx dy + c dy²``.
        depth: (N,) camera-space z of the mean, metres.
        extent: (N, 2) half-widths of the footprint box in pixels (no gradient).
        valid: (N,) bool, in front of the near plane and able to reach alpha 1/255.
    """

    mean2d: Tensor
    conic: Tensor
    depth: Tensor
    extent: Tensor
    valid: Tensor


# ------------------------------------------------------------------------------------------ rotations
def quat_to_rotmat(quats: Tensor) -> Tensor:
    """Rotation matrices of quaternions (normalised first, so any non-zero quaternion is fine).

    Args:
        quats: (..., 4) quaternions, wxyz.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    w, x, y, z = torch.nn.functional.normalize(quats, dim=-1).unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]
    return torch.stack(rows, dim=-1).reshape(*quats.shape[:-1], 3, 3)


def rotmat_to_quat(rotmat: Tensor) -> Tensor:
    """Unit quaternion (wxyz, w ≥ 0) of one rotation matrix, differentiable (Shepperd's method).

    Args:
        rotmat: (3, 3) rotation matrix.

    Returns:
        (4,) quaternion, wxyz.
    """
    m = rotmat
    diag = torch.stack([m[0, 0] + m[1, 1] + m[2, 2], m[0, 0], m[1, 1], m[2, 2]])
    # Branch on the largest of (trace, diagonal) so the square root stays far from zero; the choice is
    # piecewise constant, so gradients are those of the chosen formula.
    branch = int(torch.argmax(diag.detach()))
    if branch == 0:
        s = 2 * torch.sqrt(1 + diag[0])
        q = torch.stack([s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    elif branch == 1:
        s = 2 * torch.sqrt(1 + m[0, 0] - m[1, 1] - m[2, 2])
        q = torch.stack([(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s])
    elif branch == 2:
        s = 2 * torch.sqrt(1 + m[1, 1] - m[0, 0] - m[2, 2])
        q = torch.stack([(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s])
    else:
        s = 2 * torch.sqrt(1 + m[2, 2] - m[0, 0] - m[1, 1])
        q = torch.stack([(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4])
    return q if branch == 0 or q[0].detach() >= 0 else -q


def quat_multiply(q1: Tensor, q2: Tensor) -> Tensor:
    """Hamilton product ``q1 ⊗ q2`` (rotation by ``q2`` first, then ``q1``).

    Args:
        q1: (..., 4) wxyz.
        q2: (..., 4) wxyz, broadcastable with ``q1``.

    Returns:
        (..., 4) wxyz.
    """
    w1, x1, y1, z1 = q1.unbind(-1)
    w2, x2, y2, z2 = q2.unbind(-1)
    return torch.stack([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ], dim=-1)


def transform_gaussians(
    means: Tensor, quats: Tensor, transform: Tensor, mask: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """Apply a rigid transform ``a2b`` to Gaussians, differentiably in all three inputs.

    Scales are unchanged by a rigid motion. Typical use: a part's canonical Gaussians and its per-frame
    ``T_d(t)`` (canonical → world), or a camera-space pose of a group.

    Args:
        means: (N, 3) centres in frame a, metres.
        quats: (N, 4) orientations in frame a, wxyz (need not be normalised).
        transform: (4, 4) rigid transform a → b (a torch tensor; its rotation block must be orthonormal).
        mask: (N,) bool, the group to move; the others are returned unchanged. None moves all.

    Returns:
        means (N, 3) and quats (N, 4) in frame b.
    """
    rotation, translation = transform[:3, :3], transform[:3, 3]
    moved_means = means @ rotation.T + translation
    moved_quats = quat_multiply(rotmat_to_quat(rotation).to(quats.dtype), quats)
    if mask is None:
        return moved_means, moved_quats
    keep = mask[:, None]
    return torch.where(keep, moved_means, means), torch.where(keep, moved_quats, quats)


# ------------------------------------------------------------------------------------------ projection
def project_gaussians(
    means: Tensor, quats: Tensor, scales: Tensor, opacities: Tensor, world2cam: Tensor, K: Tensor,
    width: int, height: int, near: float = 0.01,
) -> Projected:
    """EWA projection of 3D Gaussians to screen space (3DGS, with its Jacobian clamp and dilation).

    Args:
        means: (N, 3) centres, world, metres.
        quats: (N, 4) orientations, wxyz.
        scales: (N, 3) standard deviations along the local axes, metres (linear, not log).
        opacities: (N,) in [0, 1].
        world2cam: (4, 4) world → OpenCV camera.
        K: (3, 3) intrinsics, pixels, pixel centres at integers.
        width: image width W, pixels.
        height: image height H, pixels.
        near: Gaussians with camera z ≤ near are dropped, metres.

    Returns:
        The projected Gaussians; entries of invalid ones are finite but meaningless.
    """
    rot_w2c, t_w2c = world2cam[:3, :3], world2cam[:3, 3]
    cam = means @ rot_w2c.T + t_w2c
    z = cam[:, 2]
    in_front = z > near
    # Behind-camera Gaussians get a harmless depth so no inf/NaN enters the graph (their gradient is 0).
    z_safe = torch.where(in_front, z, torch.ones_like(z))
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    x_over_z, y_over_z = cam[:, 0] / z_safe, cam[:, 1] / z_safe
    mean2d = torch.stack([fx * x_over_z + cx, fy * y_over_z + cy], dim=-1)

    # 3DGS evaluates the affine approximation at a view direction clamped to 1.3× the field of view,
    # which keeps Gaussians far outside the image from exploding; limits per side allow an off-centre cx.
    extra_x, extra_y = (FOV_CLAMP - 1) * width / fx, (FOV_CLAMP - 1) * height / fy
    tx = torch.minimum(torch.maximum(x_over_z, -cx / fx - extra_x), (width - cx) / fx + extra_x)
    ty = torch.minimum(torch.maximum(y_over_z, -cy / fy - extra_y), (height - cy) / fy + extra_y)
    zeros = torch.zeros_like(z)
    jac = torch.stack([
        torch.stack([fx / z_safe, zeros, -fx * tx / z_safe], dim=-1),
        torch.stack([zeros, fy / z_safe, -fy * ty / z_safe], dim=-1),
    ], dim=-2)  # (N, 2, 3)

    rot = quat_to_rotmat(quats)
    rs = rot * scales[:, None, :]
    cov_world = rs @ rs.transpose(-1, -2)
    jw = jac @ rot_w2c
    cov2d = jw @ cov_world @ jw.transpose(-1, -2)
    var_x = cov2d[:, 0, 0] + DILATION
    var_y = cov2d[:, 1, 1] + DILATION
    cov_xy = cov2d[:, 0, 1]
    det = var_x * var_y - cov_xy * cov_xy
    conic = torch.stack([var_y / det, -cov_xy / det, var_x / det], dim=-1)

    # Opacity-aware footprint: α ≥ 1/255 needs dᵀΣ'⁻¹d ≤ 2 ln(255 o), and the ellipse of that Mahalanobis
    # radius k fits in the box of half-widths k·sqrt(Σ'_xx), k·sqrt(Σ'_yy).
    with torch.no_grad():
        ratio = (opacities.detach() / ALPHA_MIN).clamp(min=1.0)
        k = torch.sqrt(2 * torch.log(ratio))
        extent = torch.stack([k * var_x.sqrt(), k * var_y.sqrt()], dim=-1) + _EXTENT_MARGIN
        valid = in_front & (opacities.detach() >= ALPHA_MIN) & (det > 0) & torch.isfinite(extent).all(-1)
    return Projected(mean2d=mean2d, conic=conic, depth=z, extent=extent, valid=valid)


def tile_rects(projected: Projected, width: int, height: int, tile_size: int) -> Tensor:
    """Inclusive tile ranges touched by each Gaussian's footprint.

    Args:
        projected: screen-space Gaussians.
        width: image width, pixels.
        height: image height, pixels.
        tile_size: tile side, pixels.

    Returns:
        (N, 4) int64 ``(tx0, tx1, ty0, ty1)``; a Gaussian off screen or invalid has ``tx0 > tx1``.
    """
    with torch.no_grad():
        lo = (projected.mean2d.detach() - projected.extent).floor()
        hi = (projected.mean2d.detach() + projected.extent).ceil()
        size = torch.tensor([width - 1, height - 1], dtype=lo.dtype)
        visible = projected.valid & (hi >= 0).all(-1) & (lo <= size).all(-1)
        # Clamp in float before the cast: extents of near-camera Gaussians can exceed int64.
        lo = torch.minimum(torch.maximum(lo, torch.zeros_like(lo)), size).long() // tile_size
        hi = torch.minimum(torch.maximum(hi, torch.zeros_like(hi)), size).long() // tile_size
        rects = torch.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]], dim=-1)
        rects[~visible] = torch.tensor([1, 0, 1, 0])
    return rects


# ------------------------------------------------------------------------------------------ reference
def composite_dense(pixels: Tensor, mean2d: Tensor, conic: Tensor, opacities: Tensor,
                    features: Tensor) -> tuple[Tensor, Tensor]:
    """Front-to-back compositing of depth-sorted Gaussians at every pixel (the reference formula).

    Args:
        pixels: (P, 2) pixel centres ``(u, v)``.
        mean2d: (M, 2) projected means, sorted near to far.
        conic: (M, 3) conics ``(a, b, c)``.
        opacities: (M,) in [0, 1].
        features: (M, C) per-Gaussian values to composite (colour and camera z).

    Returns:
        accumulated features (P, C) ``Σ_i f_i α_i T_i`` and final transmittance (P,).
    """
    d = pixels[:, None, :] - mean2d[None, :, :]  # (P, M, 2)
    dx, dy = d[..., 0], d[..., 1]
    a, b, c = conic.unbind(-1)
    power = -0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy
    alpha = torch.clamp(opacities * torch.exp(power), max=ALPHA_MAX)
    alpha = torch.where((power <= 0) & (alpha >= ALPHA_MIN), alpha, torch.zeros_like(alpha))
    one_minus = 1 - alpha
    after = torch.cumprod(one_minus, dim=1)  # transmittance after each Gaussian
    # Early termination: a Gaussian is used only if the transmittance after it stays ≥ T_MIN; since the
    # running product only decreases, that keeps exactly the prefix a sequential loop would composite.
    used = after.detach() >= T_MIN
    alpha = torch.where(used, alpha, torch.zeros_like(alpha))
    one_minus = 1 - alpha
    ones = torch.ones(one_minus.shape[0], 1, dtype=one_minus.dtype)
    transmittance = torch.cumprod(torch.cat([ones, one_minus], dim=1), dim=1)
    weights = alpha * transmittance[:, :-1]
    return weights @ features, transmittance[:, -1]


def _composite_torch(projected: Projected, opacities: Tensor, features: Tensor, width: int, height: int,
                     tile_size: int) -> tuple[Tensor, Tensor]:
    """Reference compositing, one tile at a time to bound memory; returns (H, W, C) and (H, W)."""
    order = torch.argsort(projected.depth.detach(), stable=True)
    rects = tile_rects(projected, width, height, tile_size)[order]
    n_channels = features.shape[1]
    rows = []
    for ty in range(math.ceil(height / tile_size)):
        row = []
        for tx in range(math.ceil(width / tile_size)):
            us = torch.arange(tx * tile_size, min((tx + 1) * tile_size, width), dtype=features.dtype)
            vs = torch.arange(ty * tile_size, min((ty + 1) * tile_size, height), dtype=features.dtype)
            grid_v, grid_u = torch.meshgrid(vs, us, indexing="ij")
            pixels = torch.stack([grid_u.reshape(-1), grid_v.reshape(-1)], dim=-1)
            hit = (rects[:, 0] <= tx) & (rects[:, 1] >= tx) & (rects[:, 2] <= ty) & (rects[:, 3] >= ty)
            ids = order[hit]
            acc, final_t = composite_dense(pixels, projected.mean2d[ids], projected.conic[ids],
                                           opacities[ids], features[ids])
            row.append((acc.reshape(len(vs), len(us), n_channels), final_t.reshape(len(vs), len(us))))
        rows.append(row)
    acc = torch.cat([torch.cat([r[0] for r in row], dim=1) for row in rows], dim=0)
    final_t = torch.cat([torch.cat([r[1] for r in row], dim=1) for row in rows], dim=0)
    return acc, final_t


# ------------------------------------------------------------------------------------------ gsplat
def _gsplat_available() -> bool:
    if not torch.cuda.is_available():
        return False
    try:
        import gsplat  # noqa: F401
    except ImportError:
        return False
    return True


def _rasterize_gsplat(means: Tensor, quats: Tensor, scales: Tensor, opacities: Tensor, colors: Tensor,
                      world2cam: Tensor, K: Tensor, width: int, height: int, tile_size: int,
                      near: float) -> tuple[Tensor, Tensor, Tensor]:
    """Render with gsplat (CUDA); returns accumulated rgb (H, W, 3), accumulated z (H, W), alpha (H, W)."""
    if not torch.cuda.is_available():
        raise RuntimeError("backend='gsplat' needs a CUDA device, and torch.cuda.is_available() is False")
    try:
        import gsplat
    except ImportError as error:
        raise RuntimeError(
            "backend='gsplat' needs the gsplat package (pip install gsplat; it also imports 'packaging'); "
            f"import failed: {error}"
        ) from error
    # gsplat puts pixel centres at integer + 0.5; shifting the principal point by +0.5 makes a mean that
    # projects to (u, v) in our convention land on gsplat pixel (u, v) too.
    k_shifted = K.clone()
    k_shifted[0, 2] = k_shifted[0, 2] + 0.5
    k_shifted[1, 2] = k_shifted[1, 2] + 0.5
    device = means.device if means.is_cuda else torch.device("cuda")
    renders, alphas, _ = gsplat.rasterization(
        means.to(device), quats.to(device), scales.to(device), opacities.to(device), colors.to(device),
        viewmats=world2cam[None].to(device), Ks=k_shifted[None].to(device), width=width, height=height,
        near_plane=near, eps2d=DILATION, tile_size=tile_size, render_mode="RGB+D", packed=False,
    )
    return renders[0, ..., :3], renders[0, ..., 3], alphas[0, ..., 0]


# ------------------------------------------------------------------------------------------ public API
def _numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_backend(backend: Backend) -> Literal["torch", "numba", "gsplat"]:
    """The backend ``"auto"`` stands for here: gsplat on CUDA, else numba if importable, else torch."""
    if backend != "auto":
        return backend
    if _gsplat_available():
        return "gsplat"
    return "numba" if _numba_available() else "torch"


def rasterize(
    means: Tensor,
    quats: Tensor,
    scales: Tensor,
    opacities: Tensor,
    colors: Tensor,
    world2cam: Tensor,
    K: Tensor,
    width: int,
    height: int,
    background: Tensor | None = None,
    backend: Backend = "auto",
    tile_size: int = 16,
    near: float = 0.01,
) -> RasterOutput:
    """Render 3D Gaussians with a pinhole camera; differentiable w.r.t. every Gaussian parameter.

    Gradients reach means, quats, scales, opacities and colours (and ``world2cam``/``K`` through the
    projection on the CPU backends). A rigid group's pose is optimised by moving its means and quats with
    :func:`transform_gaussians` before this call.

    Args:
        means: (N, 3) centres, world, metres.
        quats: (N, 4) orientations, wxyz, normalised internally.
        scales: (N, 3) standard deviations along the local axes, metres (linear; pass ``exp(log_scales)``).
        opacities: (N,) in [0, 1] (not logits; pass ``sigmoid(logits)``).
        colors: (N, 3) RGB, usually in [0, 1].
        world2cam: (4, 4) world → OpenCV camera.
        K: (3, 3) intrinsics, pixels, pixel centres at integer coordinates.
        width: image width W, pixels.
        height: image height H, pixels.
        background: (3,) colour behind the Gaussians; None is black.
        backend: "torch" (reference), "numba" (fast CPU), "gsplat" (CUDA) or "auto" (gsplat on CUDA,
            else numba if installed, else torch).
        tile_size: tile side in pixels for binning.
        near: near plane, metres; Gaussians with camera z ≤ near are ignored.

    Returns:
        rgb (H, W, 3), alpha (H, W) and alpha-normalised expected depth (H, W), in ``means``' dtype
        (float32 by default; float64 works on the CPU backends, e.g. for gradcheck).

    Raises:
        RuntimeError: the requested backend's requirements (CUDA, gsplat, numba) are missing.
    """
    chosen = resolve_backend(backend)
    dtype = means.dtype
    world2cam = world2cam.to(dtype)
    K = K.to(dtype)
    if chosen == "gsplat":
        acc_rgb, acc_z, alpha = _rasterize_gsplat(means, quats, scales, opacities, colors, world2cam, K,
                                                  width, height, tile_size, near)
        final_t = 1 - alpha
    elif chosen == "numba" and not any(t is not None and t.requires_grad for t in (world2cam, K, background)):
        if not _numba_available():
            raise RuntimeError("backend='numba' needs the numba package (pip install 'numba>=0.60')")
        from arthoi_bench.render._gs_numba import rasterize_numba

        # Projection, binning, compositing, background and depth normalisation, forward and backward, all in
        # numba kernels (the camera and background are constants here; otherwise see below).
        rgb, alpha, depth = rasterize_numba(means, quats, scales, opacities, colors, world2cam, K, width,
                                            height, background, tile_size, near)
        return RasterOutput(rgb=rgb, alpha=alpha, depth=depth)
    else:
        projected = project_gaussians(means, quats, scales, opacities, world2cam, K, width, height, near)
        # Camera z rides along as a fourth channel, so depth needs no extra pass and gets its gradient.
        features = torch.cat([colors.to(dtype), projected.depth[:, None]], dim=-1)
        if chosen == "torch":
            acc, final_t = _composite_torch(projected, opacities, features, width, height, tile_size)
        elif chosen == "numba":
            if not _numba_available():
                raise RuntimeError("backend='numba' needs the numba package (pip install 'numba>=0.60')")
            from arthoi_bench.render._gs_numba import composite_numba

            rects = tile_rects(projected, width, height, tile_size)
            acc, final_t = composite_numba(projected, rects, opacities, features, width, height, tile_size)
        else:
            raise ValueError(f"unknown backend {backend!r}; expected 'torch', 'numba', 'gsplat' or 'auto'")
        acc_rgb, acc_z = acc[..., :3], acc[..., 3]
        alpha = 1 - final_t
    if background is None:
        rgb = acc_rgb
    else:
        rgb = acc_rgb + final_t[..., None] * background.to(acc_rgb)
    has_surface = alpha > 1e-10
    depth = torch.where(has_surface, acc_z / torch.where(has_surface, alpha, torch.ones_like(alpha)),
                        torch.zeros_like(acc_z))
    return RasterOutput(rgb=rgb, alpha=alpha, depth=depth)
