"""Human Gaussians on the body surface, driven by the body model (for L_r^h of Stage II).

One isotropic Gaussian sits on each of a subset of the body's vertices; it moves with its vertex, so the
body model's skinning drives it (no Gaussian-specific deformation). Colours and opacities are fitted to
frame 0 inside the human mask, with the body at the prior's frame-0 pose; scales are fixed from the
spacing of the chosen vertices.

:func:`human_render_loss` returns the L_r^h of a window of frames: per frame, the mean over the human's
box (mask plus a margin) of ``M^h ‖R(G^h) − I‖²`` plus ``β^h (S(α) − M^h)²``, where the silhouette term
skips pixels of the observed object mask (the object may hide the human there, and the human Gaussians
are rendered without the object); the frames' terms are summed. Frames: world z-up metres; the camera is
static.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from torch import Tensor

__all__ = ["HumanGaussians", "fit_human_gaussians", "human_render_loss"]


@dataclass(frozen=True)
class HumanGaussians:
    """Gaussians carried by body vertices.

    Attributes:
        vertex_index: (N,) int body vertex of each Gaussian.
        scales: (N,) isotropic standard deviation, metres.
        opacities: (N,) in (0, 1).
        colors: (N, 3) RGB in [0, 1].
    """

    vertex_index: np.ndarray
    scales: np.ndarray
    opacities: np.ndarray
    colors: np.ndarray


def _box(mask: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    rows, cols = np.nonzero(mask)
    height, width = mask.shape
    if len(rows) == 0:
        return 0, 0, width, height
    x0, y0 = max(int(cols.min()) - margin, 0), max(int(rows.min()) - margin, 0)
    return x0, y0, min(int(cols.max()) + margin + 1, width), min(int(rows.max()) + margin + 1, height)


def _render(
    means: Tensor,
    gaussians: HumanGaussians,
    colours: Tensor,
    opacities: Tensor,
    K: np.ndarray,
    world2cam: np.ndarray,
    box: tuple[int, int, int, int],
    backend: str,
):  # noqa: ANN202
    import torch

    from arthoi_bench.render.gaussians import rasterize

    x0, y0, x1, y1 = box
    k_crop = torch.as_tensor(np.asarray(K), dtype=torch.float32).clone()
    k_crop[0, 2] -= x0
    k_crop[1, 2] -= y0
    n = len(gaussians.vertex_index)
    scales = torch.as_tensor(gaussians.scales, dtype=torch.float32)[:, None].expand(n, 3)
    quats = torch.tensor([1.0, 0.0, 0.0, 0.0]).expand(n, 4)
    w2c = torch.as_tensor(np.asarray(world2cam), dtype=torch.float32)
    return rasterize(
        means.to(torch.float32), quats, scales, opacities, colours, w2c, k_crop, x1 - x0, y1 - y0,
        backend=backend,
    )  # fmt: skip


def fit_human_gaussians(
    vertices: np.ndarray,
    image: np.ndarray,
    human_mask: np.ndarray,
    K: np.ndarray,
    world2cam: np.ndarray,
    max_gaussians: int = 3000,
    iterations: int = 60,
    rng: np.random.Generator | None = None,
    backend: str = "auto",
    margin_px: int = 4,
) -> HumanGaussians:
    """Gaussians on a subset of the body's vertices with colours and opacities fitted to one frame.

    Args:
        vertices: (V, 3) the body's vertices at that frame, world metres.
        image: (H, W, 3) uint8 the frame.
        human_mask: (H, W) bool its human mask.
        K: (3, 3) intrinsics.
        world2cam: (4, 4) extrinsics.
        max_gaussians: at most this many vertices carry a Gaussian (drawn with ``rng``).
        iterations: Adam steps of the colour/opacity fit (0: colours sampled at the projections only).
        rng: draws the vertex subset (None: every ⌈V / max⌉-th vertex).
        backend: rasterizer backend.
        margin_px: margin of the rendered box around the mask, pixels.

    Returns:
        The Gaussians.
    """
    import torch
    from scipy.spatial import cKDTree

    from arthoi_bench.geometry.camera import project_points

    vertices = np.asarray(vertices, dtype=np.float64)
    n_vertices = len(vertices)
    if n_vertices <= max_gaussians:
        index = np.arange(n_vertices)
    elif rng is None:
        index = np.arange(0, n_vertices, int(np.ceil(n_vertices / max_gaussians)))
    else:
        index = np.sort(rng.choice(n_vertices, size=max_gaussians, replace=False))
    chosen = vertices[index]
    spacing, _ = cKDTree(chosen).query(chosen, k=2)
    scales = np.full(len(index), 0.6 * float(np.median(spacing[:, 1])))
    # Start from the colour under each projection (inside the mask; grey elsewhere).
    uv, _ = project_points(chosen, K, world2cam)
    height, width = human_mask.shape
    pixel = np.rint(np.nan_to_num(uv, nan=-1.0)).astype(np.int64)
    inside = (pixel[:, 0] >= 0) & (pixel[:, 0] < width) & (pixel[:, 1] >= 0) & (pixel[:, 1] < height)
    colours = np.full((len(index), 3), 0.5)
    on_mask = inside.copy()
    on_mask[inside] = np.asarray(human_mask, dtype=bool)[pixel[inside, 1], pixel[inside, 0]]
    colours[on_mask] = np.asarray(image)[pixel[on_mask, 1], pixel[on_mask, 0]] / 255.0
    opacities = np.full(len(index), 0.9)
    gaussians = HumanGaussians(index, scales, opacities, colours)
    if iterations <= 0 or not np.asarray(human_mask).any():
        return gaussians
    box = _box(np.asarray(human_mask, dtype=bool), margin_px)
    x0, y0, x1, y1 = box
    target = torch.as_tensor(np.asarray(image)[y0:y1, x0:x1] / 255.0, dtype=torch.float32)
    mask = torch.as_tensor(np.asarray(human_mask, dtype=bool)[y0:y1, x0:x1], dtype=torch.float32)
    colour_logit = torch.logit(
        torch.as_tensor(colours, dtype=torch.float32).clamp(0.02, 0.98)
    ).requires_grad_()
    opacity_logit = torch.logit(torch.as_tensor(opacities, dtype=torch.float32)).requires_grad_()
    optimiser = torch.optim.Adam([colour_logit, opacity_logit], lr=0.05)
    means = torch.as_tensor(chosen)
    for _ in range(iterations):
        optimiser.zero_grad()
        out = _render(
            means,
            gaussians,
            torch.sigmoid(colour_logit),
            torch.sigmoid(opacity_logit),
            K,
            world2cam,
            box,
            backend,
        )
        loss = (mask[..., None] * (out.rgb - target) ** 2).mean() + ((out.alpha - mask) ** 2).mean()
        loss.backward()
        optimiser.step()
    return HumanGaussians(
        index, scales, torch.sigmoid(opacity_logit).detach().numpy().astype(np.float64),
        torch.sigmoid(colour_logit).detach().numpy().astype(np.float64),
    )  # fmt: skip


def human_render_loss(
    gaussians: HumanGaussians,
    video: np.ndarray,
    human_masks: np.ndarray,
    object_masks: np.ndarray,
    K: np.ndarray,
    world2cam: np.ndarray,
    beta: float = 0.1,
    margin_px: int = 4,
    backend: str = "auto",
) -> Callable[[Tensor, Tensor], Tensor]:
    """L_r^h of a window of frames (see the module docstring) as ``loss(vertices (B, V, 3), frames (B,))``.

    Args:
        gaussians: the human Gaussians.
        video: (T, H, W, 3) uint8.
        human_masks: (T, H, W) bool.
        object_masks: (T, H, W) bool observed object masks (excluded from the silhouette term).
        K: (3, 3) intrinsics.
        world2cam: (4, 4) extrinsics.
        beta: weight β^h of the silhouette term.
        margin_px: margin of each frame's box around its human mask, pixels.
        backend: rasterizer backend.
    """
    import torch

    colours = torch.as_tensor(gaussians.colors, dtype=torch.float32)
    opacities = torch.as_tensor(gaussians.opacities, dtype=torch.float32)
    index = torch.as_tensor(gaussians.vertex_index, dtype=torch.long)
    human_masks = np.asarray(human_masks, dtype=bool)
    object_masks = np.asarray(object_masks, dtype=bool)

    def loss(vertices: Tensor, frames: Tensor) -> Tensor:
        total = vertices.sum() * 0.0
        for b, t in enumerate(frames.tolist()):
            if not human_masks[t].any():
                continue
            box = _box(human_masks[t], margin_px)
            x0, y0, x1, y1 = box
            out = _render(vertices[b, index], gaussians, colours, opacities, K, world2cam, box, backend)
            target = torch.as_tensor(video[t, y0:y1, x0:x1] / 255.0, dtype=torch.float32)
            mask = torch.as_tensor(human_masks[t, y0:y1, x0:x1], dtype=torch.float32)
            free = torch.as_tensor(~object_masks[t, y0:y1, x0:x1], dtype=torch.float32)
            photometric = (mask[..., None] * (out.rgb - target) ** 2).mean()
            silhouette = (free * (out.alpha - mask) ** 2).mean()
            total = total + (photometric + beta * silhouette).to(vertices.dtype)
        return total

    return loss
