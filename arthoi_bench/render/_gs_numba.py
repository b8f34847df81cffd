"""Fast CPU compositing for :mod:`arthoi_bench.render.gaussians`: numba kernels with a hand-written backward.

The projection stays in torch (autograd differentiates it); only the per-pixel compositing, the costly
part, runs here, wrapped in a ``torch.autograd.Function``:

* *binning*: each visible Gaussian, in near-to-far order, is appended to the list of every tile its
  footprint box touches, so every tile's list is depth sorted;
* *forward*: one parallel task per tile; each pixel composites its tile's list front to back
  (3DGS rules: α clamp 0.99, skip α < 1/255, stop before T < 1e-4) and remembers where it stopped;
* *backward*: each pixel walks its list back to front from where it stopped, recovering
  ``T_i = T_{i+1} / (1 - α_i)``, and writes dL/d(features, opacity, mean2d, conic) into a slot per
  (tile, Gaussian) entry, so parallel tiles never write to the same memory; the slots are then summed
  per Gaussian.

Kernels compile for float32 and float64 (gradcheck) and are cached on disk.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numba
import numpy as np
import torch

from arthoi_bench.render.gaussians import ALPHA_MAX, ALPHA_MIN, T_MIN

if TYPE_CHECKING:
    from torch import Tensor

    from arthoi_bench.render.gaussians import Projected


@numba.njit(cache=True)
def bin_gaussians(rects: np.ndarray, order: np.ndarray, tiles_x: int, n_tiles: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Depth-sorted per-tile lists of Gaussian ids.

    Args:
        rects: (N, 4) int64 inclusive tile ranges ``(tx0, tx1, ty0, ty1)``; empty when ``tx0 > tx1``.
        order: (N,) int64 Gaussian ids sorted near to far.
        tiles_x: tiles per row.
        n_tiles: number of tiles.

    Returns:
        offsets (n_tiles + 1,) into ids (E,): tile t owns ``ids[offsets[t]:offsets[t + 1]]``.
    """
    counts = np.zeros(n_tiles + 1, dtype=np.int64)
    for g in order:
        for ty in range(rects[g, 2], rects[g, 3] + 1):
            for tx in range(rects[g, 0], rects[g, 1] + 1):
                counts[ty * tiles_x + tx + 1] += 1
    offsets = np.cumsum(counts)
    ids = np.empty(offsets[-1], dtype=np.int64)
    cursor = offsets[:-1].copy()
    for g in order:
        for ty in range(rects[g, 2], rects[g, 3] + 1):
            for tx in range(rects[g, 0], rects[g, 1] + 1):
                tile = ty * tiles_x + tx
                ids[cursor[tile]] = g
                cursor[tile] += 1
    return offsets, ids


@numba.njit(cache=True, inline="always")
def _pixel_box(mean2d: np.ndarray, extent: np.ndarray, g: int, col0: int, col1: int, row0: int,
               row1: int) -> tuple[int, int, int, int]:
    """Inclusive pixel range of Gaussian g's footprint clipped to a tile (empty when lo > hi)."""
    c0 = max(col0, int(np.floor(mean2d[g, 0] - extent[g, 0])))
    c1 = min(col1, int(np.ceil(mean2d[g, 0] + extent[g, 0])))
    r0 = max(row0, int(np.floor(mean2d[g, 1] - extent[g, 1])))
    r1 = min(row1, int(np.ceil(mean2d[g, 1] + extent[g, 1])))
    return c0, c1, r0, r1


@numba.njit(cache=True, parallel=True, fastmath=False)
def forward_kernel(offsets: np.ndarray, ids: np.ndarray, mean2d: np.ndarray, conic: np.ndarray,
                   opacities: np.ndarray, features: np.ndarray, extent: np.ndarray, width: int, height: int,
                   tile_size: int, out_acc: np.ndarray, out_t: np.ndarray, out_last: np.ndarray) -> None:
    """Composite every pixel front to back; fills out_acc (H, W, C), out_t (H, W), out_last (H, W).

    Each tile walks its list once and updates only the pixels inside a Gaussian's footprint box (outside
    it α < 1/255, so the result equals a per-pixel loop over the whole list). ``out_last`` is one past
    the list position of the last Gaussian a pixel used (its tile start if none).
    """
    tiles_x = (width + tile_size - 1) // tile_size
    n_tiles = tiles_x * ((height + tile_size - 1) // tile_size)
    n_channels = features.shape[1]
    for tile in numba.prange(n_tiles):
        col0, row0 = (tile % tiles_x) * tile_size, (tile // tiles_x) * tile_size
        col1, row1 = min(col0 + tile_size, width) - 1, min(row0 + tile_size, height) - 1
        tile_w = col1 - col0 + 1
        n_pixels = tile_w * (row1 - row0 + 1)
        start, end = offsets[tile], offsets[tile + 1]
        transmittance = np.ones(n_pixels)
        acc = np.zeros((n_pixels, n_channels))
        last = np.full(n_pixels, start)
        done = np.zeros(n_pixels, dtype=np.bool_)
        n_done = 0
        for k in range(start, end):
            g = ids[k]
            c0, c1, r0, r1 = _pixel_box(mean2d, extent, g, col0, col1, row0, row1)
            mx, my, a, b, c = mean2d[g, 0], mean2d[g, 1], conic[g, 0], conic[g, 1], conic[g, 2]
            opacity = opacities[g]
            for row in range(r0, r1 + 1):
                dy = row - my
                for col in range(c0, c1 + 1):
                    p = (row - row0) * tile_w + (col - col0)
                    if done[p]:
                        continue
                    dx = col - mx
                    power = -0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy
                    if power > 0:
                        continue
                    alpha = min(ALPHA_MAX, opacity * np.exp(power))
                    if alpha < ALPHA_MIN:
                        continue
                    next_t = transmittance[p] * (1 - alpha)
                    if next_t < T_MIN:
                        done[p] = True
                        n_done += 1
                        continue
                    weight = alpha * transmittance[p]
                    for ch in range(n_channels):
                        acc[p, ch] += weight * features[g, ch]
                    transmittance[p] = next_t
                    last[p] = k + 1
            if n_done == n_pixels:
                break
        for row in range(row0, row1 + 1):
            for col in range(col0, col1 + 1):
                p = (row - row0) * tile_w + (col - col0)
                for ch in range(n_channels):
                    out_acc[row, col, ch] = acc[p, ch]
                out_t[row, col] = transmittance[p]
                out_last[row, col] = last[p]


@numba.njit(cache=True, parallel=True, fastmath=False)
def backward_kernel(offsets: np.ndarray, ids: np.ndarray, mean2d: np.ndarray, conic: np.ndarray,
                    opacities: np.ndarray, features: np.ndarray, extent: np.ndarray, width: int,
                    height: int, tile_size: int, final_t: np.ndarray, last: np.ndarray, grad_acc: np.ndarray,
                    grad_t: np.ndarray, entry_grads: np.ndarray) -> None:
    """Per-entry gradients; entry_grads (E, C + 6) rows are dL/d(features, opacity, u, v, a, b, c).

    Back to front over the tile's list, each entry updating the pixels of its footprint box that used it
    (``k < last``), so an entry's gradient is summed in registers and written once.
    """
    tiles_x = (width + tile_size - 1) // tile_size
    n_tiles = tiles_x * ((height + tile_size - 1) // tile_size)
    n_channels = features.shape[1]
    for tile in numba.prange(n_tiles):
        col0, row0 = (tile % tiles_x) * tile_size, (tile // tiles_x) * tile_size
        col1, row1 = min(col0 + tile_size, width) - 1, min(row0 + tile_size, height) - 1
        tile_w = col1 - col0 + 1
        n_pixels = tile_w * (row1 - row0 + 1)
        start = offsets[tile]
        transmittance = np.empty(n_pixels)  # T_{i+1} while walking back, starts at T_final
        behind = np.zeros((n_pixels, n_channels))  # Σ_{j>i} f_j α_j T_j
        end = start
        for row in range(row0, row1 + 1):
            for col in range(col0, col1 + 1):
                p = (row - row0) * tile_w + (col - col0)
                transmittance[p] = final_t[row, col]
                end = max(end, last[row, col])
        grad = np.empty(n_channels + 6)
        for k in range(end - 1, start - 1, -1):
            g = ids[k]
            c0, c1, r0, r1 = _pixel_box(mean2d, extent, g, col0, col1, row0, row1)
            mx, my, a, b, c = mean2d[g, 0], mean2d[g, 1], conic[g, 0], conic[g, 1], conic[g, 2]
            opacity = opacities[g]
            grad[:] = 0
            for row in range(r0, r1 + 1):
                dy = row - my
                for col in range(c0, c1 + 1):
                    if k >= last[row, col]:
                        continue
                    p = (row - row0) * tile_w + (col - col0)
                    dx = col - mx
                    power = -0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy
                    if power > 0:
                        continue
                    gauss = np.exp(power)
                    raw_alpha = opacity * gauss
                    alpha = min(ALPHA_MAX, raw_alpha)
                    if alpha < ALPHA_MIN:
                        continue
                    t_before = transmittance[p] / (1 - alpha)  # T_i, recovered from T_{i+1}
                    weight = alpha * t_before
                    d_alpha = -grad_t[row, col] * final_t[row, col] / (1 - alpha)
                    for ch in range(n_channels):
                        g_c = grad_acc[row, col, ch]
                        grad[ch] += g_c * weight
                        d_alpha += g_c * (features[g, ch] * t_before - behind[p, ch] / (1 - alpha))
                        behind[p, ch] += features[g, ch] * weight
                    transmittance[p] = t_before
                    if raw_alpha > ALPHA_MAX:
                        continue  # clamped: α no longer depends on opacity or position
                    grad[n_channels] += d_alpha * gauss
                    d_power = d_alpha * opacity * gauss
                    # dx = col - u, so ∂power/∂u = a dx + b dy (and likewise for v).
                    grad[n_channels + 1] += d_power * (a * dx + b * dy)
                    grad[n_channels + 2] += d_power * (b * dx + c * dy)
                    grad[n_channels + 3] += d_power * (-0.5 * dx * dx)
                    grad[n_channels + 4] += d_power * (-dx * dy)
                    grad[n_channels + 5] += d_power * (-0.5 * dy * dy)
            for j in range(n_channels + 6):
                entry_grads[k, j] = grad[j]


@numba.njit(cache=True)
def reduce_entries(ids: np.ndarray, entry_grads: np.ndarray, out: np.ndarray) -> None:
    """Sum per-entry gradient rows into per-Gaussian rows: out (N, C + 6)."""
    for k in range(ids.shape[0]):
        g = ids[k]
        for j in range(entry_grads.shape[1]):
            out[g, j] += entry_grads[k, j]


def _np(tensor: Tensor) -> np.ndarray:
    return tensor.detach().contiguous().numpy()


class _CompositeFunction(torch.autograd.Function):
    """Compositing with the numba kernels; differentiable in mean2d, conic, opacities and features."""

    @staticmethod
    def forward(ctx: Any, mean2d: Tensor, conic: Tensor, opacities: Tensor, features: Tensor,
                extent: Tensor, offsets: np.ndarray, ids: np.ndarray, width: int, height: int, tile_size: int
                ) -> tuple[Tensor, Tensor]:
        arrays = [_np(mean2d), _np(conic), _np(opacities), _np(features), _np(extent)]
        dtype = arrays[3].dtype
        acc = np.zeros((height, width, features.shape[1]), dtype=dtype)
        final_t = np.ones((height, width), dtype=dtype)
        last = np.zeros((height, width), dtype=np.int64)
        forward_kernel(offsets, ids, *arrays, width, height, tile_size, acc, final_t, last)
        ctx.saved = (offsets, ids, arrays, width, height, tile_size, final_t, last)
        return torch.from_numpy(acc), torch.from_numpy(final_t)

    @staticmethod
    def backward(ctx: Any, grad_acc: Tensor, grad_t: Tensor) -> tuple[Tensor | None, ...]:
        offsets, ids, arrays, width, height, tile_size, final_t, last = ctx.saved
        mean2d, conic, opacities, features, extent = arrays
        n_channels = features.shape[1]
        entry_grads = np.zeros((ids.shape[0], n_channels + 6), dtype=features.dtype)
        backward_kernel(offsets, ids, mean2d, conic, opacities, features, extent, width, height, tile_size,
                        final_t, last, _np(grad_acc).astype(features.dtype, copy=False),
                        _np(grad_t).astype(features.dtype, copy=False), entry_grads)
        per_gaussian = np.zeros((features.shape[0], n_channels + 6), dtype=features.dtype)
        reduce_entries(ids, entry_grads, per_gaussian)
        grads = torch.from_numpy(per_gaussian)
        return (grads[:, n_channels + 1:n_channels + 3], grads[:, n_channels + 3:], grads[:, n_channels],
                grads[:, :n_channels], None, None, None, None, None, None)


def composite_numba(projected: Projected, rects: Tensor, opacities: Tensor, features: Tensor, width: int,
                    height: int, tile_size: int) -> tuple[Tensor, Tensor]:
    """Tile-binned compositing of projected Gaussians (same result as the torch reference).

    Args:
        projected: screen-space Gaussians (N of them).
        rects: (N, 4) tile ranges from :func:`~arthoi_bench.render.gaussians.tile_rects`.
        opacities: (N,) in [0, 1].
        features: (N, C) values to composite.
        width: image width, pixels.
        height: image height, pixels.
        tile_size: tile side, pixels.

    Returns:
        accumulated features (H, W, C) and final transmittance (H, W).
    """
    tiles_x = (width + tile_size - 1) // tile_size
    n_tiles = tiles_x * ((height + tile_size - 1) // tile_size)
    order = torch.argsort(projected.depth.detach(), stable=True)
    offsets, ids = bin_gaussians(_np(rects).astype(np.int64), _np(order).astype(np.int64), tiles_x, n_tiles)
    dtype = features.dtype
    return _CompositeFunction.apply(projected.mean2d.to(dtype), projected.conic.to(dtype),
                                    opacities.to(dtype), features, projected.extent.to(dtype), offsets, ids,
                                    width, height, tile_size)
