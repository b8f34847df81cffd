"""Fast CPU backend of :mod:`arthoi_bench.render.gaussians`: numba kernels with a hand-written backward.

:func:`rasterize_numba` runs everything in numba, wrapped in one ``torch.autograd.Function``:

* *projection* (:func:`project_kernel`): the same EWA maths as
  :func:`~arthoi_bench.render.gaussians.project_gaussians` (the ground truth), plus footprint boxes and
  tile ranges; its backward (:func:`project_backward_kernel`) chains screen-space gradients to means,
  quaternions and scales (camera and intrinsics are constants on this path);
* *binning*: each visible Gaussian, in near-to-far order, is appended to the list of every tile its
  footprint box touches, so every tile's list is depth sorted;
* *forward*: one parallel task per tile; each pixel composites its tile's list front to back
  (3DGS rules: α clamp 0.99, skip α < 1/255, stop before T < 1e-4) and remembers where it stopped; per
  row only the columns where α can reach 1/255 are visited, and exp(power) is a running product along
  the row and from one row's first column to the next (:func:`_span_start`, :func:`_next_span_start`:
  a few multiplications per pixel instead of an exp); each tile is its own compiled function, which
  numba optimises better than the body of a ``prange`` loop;
* *backward*: each pixel walks its list back to front from where it stopped, recovering
  ``T_i = T_{i+1} / (1 - α_i)``, and writes dL/d(features, opacity, mean2d, conic) into a slot per
  (tile, Gaussian) entry, so parallel tiles never write to the same memory; the slots are then summed
  per Gaussian.

Screen-space values, transmittances and gradients are float64 whatever the input dtype (float32 results
come out closer to exact than the float32 torch reference). :func:`composite_numba` (compositing only,
after a torch projection) serves the case where the camera needs a gradient. Kernels are cached on disk.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numba
import numpy as np
import torch

from arthoi_bench.render.gaussians import _EXTENT_MARGIN as EXTENT_MARGIN
from arthoi_bench.render.gaussians import ALPHA_MAX, ALPHA_MIN, DILATION, FOV_CLAMP, T_MIN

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


@numba.njit(cache=True, inline="always", error_model="numpy")
def _row_span(mx: float, a: float, b: float, c: float, thr: float, dy: float, c0: int, c1: int
              ) -> tuple[int, int]:
    """Columns of one row (clipped to [c0, c1]) where ``power ≥ thr``, widened to whole pixels.

    ``thr`` is ``log(ALPHA_MIN / opacity)`` less a margin, so every pixel left out has α < 1/255 and the
    kernels' exact tests decide the rest; an empty span has ``lo > hi``.
    """
    disc = (b * dy) * (b * dy) - a * (c * dy * dy + 2 * thr)
    if disc < 0:
        return c0, c0 - 1
    root = np.sqrt(disc)
    lo, hi = np.floor(mx + (-b * dy - root) / a), np.ceil(mx + (-b * dy + root) / a)
    return (c0 if lo < c0 else int(lo)), (c1 if hi > c1 else int(hi))


@numba.njit(cache=True, inline="always")
def _span_start(mx: float, a: float, b: float, c: float, dy: float, col: int) -> tuple[float, float, float]:
    """exp(power) at ``(col, row)`` and the factors that take it one column right and one row down.

    ``power = -(a dx² + c dy²)/2 - b dx dy``, so ``power(dx + 1) - power(dx) = -(a dx + a/2 + b dy)``: that
    difference changes by ``-a`` per column and by ``-b`` per row, and the row-down difference
    ``-(c dy + c/2 + b dx)`` by ``-c`` per row and ``-b`` per column. Along a span and from one span's start
    to the next exp(power) is therefore a running product (two or three multiplications per step instead
    of an exp); see :func:`_next_span_start`.
    """
    dx = col - mx
    return (np.exp(-0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy), np.exp(-(a * dx + 0.5 * a + b * dy)),
            np.exp(-(c * dy + 0.5 * c + b * dx)))


@numba.njit(cache=True, inline="always")
def _next_span_start(gauss: float, right: float, down: float, col: int, span0: int, step_a: float,
                     step_b: float, step_c: float, mx: float, a: float, b: float, c: float, dy: float
                     ) -> tuple[float, float, float]:
    """The :func:`_span_start` values at ``(span0, row)`` from those at ``(col, row - 1)``.

    One row down, then along the row to ``span0``. A Gaussian's non-empty rows within a tile are
    contiguous (an ellipse cut by a slab is convex) and one step changes power by a bounded amount (the
    dilation bounds the conic), so the products neither under- nor overflow; they are recomputed
    directly if they ever come close. The forward and backward kernels call the same functions in the
    same order, hence take the same include/skip decisions; the products agree with a direct exp to
    about 1e-14 relative.
    """
    gauss *= down
    right *= step_b
    down *= step_c
    while col < span0:
        gauss *= right
        right *= step_a
        down *= step_b
        col += 1
    while col > span0:
        right /= step_a
        gauss /= right
        down /= step_b
        col -= 1
    if not 1e-200 < gauss < 1e200:
        return _span_start(mx, a, b, c, dy, span0)
    return gauss, right, down


@numba.njit(cache=True, inline="always")
def _entry_constants(a: float, b: float, c: float, opacity: float) -> tuple[float, float, float, float]:
    """Constants of one (tile, Gaussian) entry: ``(thr, exp(-a), exp(-b), exp(-c))``.

    ``thr`` is the power below which α < 1/255 (less a margin, :func:`_row_span`); the exps are the
    running-product factors of :func:`_span_start` / :func:`_next_span_start`.
    """
    return np.log(ALPHA_MIN / opacity) - 1e-6, np.exp(-a), np.exp(-b), np.exp(-c)


@numba.njit(cache=True, inline="always")
def _span_and_start(mx: float, my: float, a: float, b: float, c: float, thr: float, row: int, c0: int,
                    c1: int, prev_col: int, gauss: float, right: float, down: float, step_a: float,
                    step_b: float, step_c: float) -> tuple[int, int, float, float, float]:
    """Row ``row``'s span (:func:`_row_span`) and the :func:`_span_start` values at its first column.

    ``prev_col`` is the previous row's span start (−1: none, or an empty row since) and ``gauss``,
    ``right``, ``down`` its values; they are carried over by :func:`_next_span_start`. Returns ``(span0,
    span1, gauss, right, down)``; an empty span has ``span0 > span1`` and leaves the values unchanged.
    """
    dy = row - my
    span0, span1 = _row_span(mx, a, b, c, thr, dy, c0, c1)
    if span0 > span1:
        return span0, span1, gauss, right, down
    if prev_col < 0:
        gauss, right, down = _span_start(mx, a, b, c, dy, span0)
    else:
        gauss, right, down = _next_span_start(gauss, right, down, prev_col, span0, step_a, step_b, step_c, mx,
                                              a, b, c, dy)
    return span0, span1, gauss, right, down


@numba.njit(cache=True, error_model="numpy")
def _forward_tile(tile: int, offsets: np.ndarray, ids: np.ndarray, mean2d: np.ndarray, conic: np.ndarray,
                  opacities: np.ndarray, features: np.ndarray, extent: np.ndarray, width: int, height: int,
                  tile_size: int, tiles_x: int, out_acc: np.ndarray, out_t: np.ndarray, out_last: np.ndarray
                  ) -> None:
    """:func:`forward_kernel` for one tile (its own function: numba optimises a ``prange`` body less)."""
    n_channels = features.shape[1]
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
        thr, step_a, step_b, step_c = _entry_constants(a, b, c, opacity)
        start_col = -1  # column of the last span start; -1: none yet (or an empty row since)
        start_gauss = start_right = start_down = 0.0
        for row in range(r0, r1 + 1):
            span0, span1, start_gauss, start_right, start_down = _span_and_start(
                mx, my, a, b, c, thr, row, c0, c1, start_col, start_gauss, start_right, start_down, step_a,
                step_b, step_c)
            if span0 > span1:
                start_col = -1
                continue
            start_col = span0
            gauss, ratio = start_gauss, start_right
            base = (row - row0) * tile_w - col0
            for col in range(span0, span1 + 1):
                here = min(gauss, 1.0)  # exp(power) at this pixel (power ≤ 0: the conic is PD)
                gauss *= ratio
                ratio *= step_a
                p = base + col
                if done[p]:
                    continue
                alpha = min(ALPHA_MAX, opacity * here)
                if alpha < ALPHA_MIN:
                    continue
                t_here = transmittance[p]
                next_t = t_here * (1 - alpha)
                if next_t < T_MIN:
                    done[p] = True
                    n_done += 1
                    continue
                weight = alpha * t_here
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


@numba.njit(cache=True, parallel=True)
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
    for tile in numba.prange(n_tiles):
        _forward_tile(tile, offsets, ids, mean2d, conic, opacities, features, extent, width, height,
                      tile_size, tiles_x, out_acc, out_t, out_last)


@numba.njit(cache=True, error_model="numpy")
def _backward_tile(tile: int, offsets: np.ndarray, ids: np.ndarray, mean2d: np.ndarray, conic: np.ndarray,
                   opacities: np.ndarray, features: np.ndarray, extent: np.ndarray, width: int, height: int,
                   tile_size: int, tiles_x: int, final_t: np.ndarray, last: np.ndarray, grad_acc: np.ndarray,
                   grad_t: np.ndarray, entry_grads: np.ndarray) -> None:
    """:func:`backward_kernel` for one tile."""
    n_channels = features.shape[1]
    col0, row0 = (tile % tiles_x) * tile_size, (tile // tiles_x) * tile_size
    col1, row1 = min(col0 + tile_size, width) - 1, min(row0 + tile_size, height) - 1
    tile_w = col1 - col0 + 1
    n_pixels = tile_w * (row1 - row0 + 1)
    start = offsets[tile]
    transmittance = np.empty(n_pixels)  # T_{i+1} while walking back, starts at T_final
    behind = np.zeros((n_pixels, n_channels))  # Σ_{j>i} f_j α_j T_j
    # Tile-local copies, pixel-major: dL/d(acc), dL/dT_final · T_final and the list end of each pixel.
    pixel_grad = np.empty((n_pixels, n_channels))
    pixel_grad_t = np.empty(n_pixels)
    pixel_last = np.empty(n_pixels, dtype=np.int64)
    end = start
    for row in range(row0, row1 + 1):
        for col in range(col0, col1 + 1):
            p = (row - row0) * tile_w + (col - col0)
            transmittance[p] = final_t[row, col]
            pixel_grad_t[p] = grad_t[row, col] * final_t[row, col]
            pixel_last[p] = last[row, col]
            for ch in range(n_channels):
                pixel_grad[p, ch] = grad_acc[row, col, ch]
            end = max(end, last[row, col])
    grad = np.empty(n_channels + 6)
    for k in range(end - 1, start - 1, -1):
        g = ids[k]
        c0, c1, r0, r1 = _pixel_box(mean2d, extent, g, col0, col1, row0, row1)
        mx, my, a, b, c = mean2d[g, 0], mean2d[g, 1], conic[g, 0], conic[g, 1], conic[g, 2]
        opacity = opacities[g]
        thr, step_a, step_b, step_c = _entry_constants(a, b, c, opacity)
        grad[:] = 0
        g_op = s_x = s_y = s_xx = s_xy = s_yy = 0.0  # Σ dL/dα·gauss and d_power-weighted moments
        start_col = -1  # as in _forward_tile
        start_gauss = start_right = start_down = 0.0
        for row in range(r0, r1 + 1):
            span0, span1, start_gauss, start_right, start_down = _span_and_start(
                mx, my, a, b, c, thr, row, c0, c1, start_col, start_gauss, start_right, start_down, step_a,
                step_b, step_c)
            if span0 > span1:
                start_col = -1
                continue
            start_col = span0
            dy = row - my
            next_gauss, ratio = start_gauss, start_right
            base = (row - row0) * tile_w - col0
            for col in range(span0, span1 + 1):
                gauss = min(next_gauss, 1.0)  # exp(power) at this pixel, as the forward kernel computed it
                next_gauss *= ratio
                ratio *= step_a
                p = base + col
                if k >= pixel_last[p]:
                    continue
                raw_alpha = opacity * gauss
                alpha = min(ALPHA_MAX, raw_alpha)
                if alpha < ALPHA_MIN:
                    continue
                inv = 1 / (1 - alpha)
                t_before = transmittance[p] * inv  # T_i, recovered from T_{i+1}
                weight = alpha * t_before
                d_alpha = -pixel_grad_t[p] * inv
                for ch in range(n_channels):
                    g_c = pixel_grad[p, ch]
                    f_c = features[g, ch]
                    grad[ch] += g_c * weight
                    d_alpha += g_c * (f_c * t_before - behind[p, ch] * inv)
                    behind[p, ch] += f_c * weight
                transmittance[p] = t_before
                if raw_alpha > ALPHA_MAX:
                    continue  # clamped: α no longer depends on opacity or position
                g_op += d_alpha * gauss
                d_power = d_alpha * raw_alpha
                dx = col - mx
                s_x += d_power * dx
                s_y += d_power * dy
                s_xx += d_power * dx * dx
                s_xy += d_power * dx * dy
                s_yy += d_power * dy * dy
        # dx = col - u, so ∂power/∂u = a dx + b dy (and likewise for v); ∂power/∂a = -dx²/2, ...
        grad[n_channels] = g_op
        grad[n_channels + 1] = a * s_x + b * s_y
        grad[n_channels + 2] = b * s_x + c * s_y
        grad[n_channels + 3] = -0.5 * s_xx
        grad[n_channels + 4] = -s_xy
        grad[n_channels + 5] = -0.5 * s_yy
        for j in range(n_channels + 6):
            entry_grads[k, j] = grad[j]


@numba.njit(cache=True, parallel=True)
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
    for tile in numba.prange(n_tiles):
        _backward_tile(tile, offsets, ids, mean2d, conic, opacities, features, extent, width, height,
                       tile_size, tiles_x, final_t, last, grad_acc, grad_t, entry_grads)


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


# ------------------------------------------------------------------------------------------ projection
@numba.njit(cache=True)
def _quat_rot(qw: float, qx: float, qy: float, qz: float) -> tuple:
    """Normalised quaternion (as torch.nn.functional.normalize) and its rotation matrix, row major."""
    norm = max(np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz), 1e-12)
    w, x, y, z = qw / norm, qx / norm, qy / norm, qz / norm
    rot = (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
           2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
           2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))
    return norm, w, x, y, z, rot


@numba.njit(cache=True, parallel=True, error_model="numpy")
def project_kernel(means: np.ndarray, quats: np.ndarray, scales: np.ndarray, opacities: np.ndarray,
                   colors: np.ndarray, cam: np.ndarray, intr: np.ndarray, width: int, height: int,
                   near: float, tile_size: int, mean2d: np.ndarray, conic: np.ndarray, features: np.ndarray,
                   extent: np.ndarray, rects: np.ndarray) -> None:
    """EWA projection as :func:`~arthoi_bench.render.gaussians.project_gaussians` plus ``tile_rects``.

    ``cam`` is the (4, 4) world → camera matrix, ``intr`` the (3, 3) intrinsics. Fills mean2d (N, 2),
    conic (N, 3), features (N, 4) = (colour, camera z), extent (N, 2) and rects (N, 4) (empty
    ``(1, 0, 1, 0)`` when invalid or off screen).
    """
    fx, fy, cx, cy = intr[0, 0], intr[1, 1], intr[0, 2], intr[1, 2]
    lim_x0 = -cx / fx - (FOV_CLAMP - 1) * width / fx
    lim_x1 = (width - cx) / fx + (FOV_CLAMP - 1) * width / fx
    lim_y0 = -cy / fy - (FOV_CLAMP - 1) * height / fy
    lim_y1 = (height - cy) / fy + (FOV_CLAMP - 1) * height / fy
    for g in numba.prange(means.shape[0]):
        mx, my, mz = means[g, 0], means[g, 1], means[g, 2]
        px = cam[0, 0] * mx + cam[0, 1] * my + cam[0, 2] * mz + cam[0, 3]
        py = cam[1, 0] * mx + cam[1, 1] * my + cam[1, 2] * mz + cam[1, 3]
        pz = cam[2, 0] * mx + cam[2, 1] * my + cam[2, 2] * mz + cam[2, 3]
        in_front = pz > near
        zs = pz if in_front else 1.0
        xz, yz = px / zs, py / zs
        u, v = fx * xz + cx, fy * yz + cy
        tx = min(max(xz, lim_x0), lim_x1)
        ty = min(max(yz, lim_y0), lim_y1)
        j00, j02, j11, j12 = fx / zs, -fx * tx / zs, fy / zs, -fy * ty / zs
        # T = J W (2 x 3)
        t00 = j00 * cam[0, 0] + j02 * cam[2, 0]
        t01 = j00 * cam[0, 1] + j02 * cam[2, 1]
        t02 = j00 * cam[0, 2] + j02 * cam[2, 2]
        t10 = j11 * cam[1, 0] + j12 * cam[2, 0]
        t11 = j11 * cam[1, 1] + j12 * cam[2, 1]
        t12 = j11 * cam[1, 2] + j12 * cam[2, 2]
        _, _, _, _, _, r = _quat_rot(quats[g, 0], quats[g, 1], quats[g, 2], quats[g, 3])
        s0, s1, s2 = scales[g, 0], scales[g, 1], scales[g, 2]
        # B = T R S (2 x 3); cov2d = B Bᵀ
        b00 = (t00 * r[0] + t01 * r[3] + t02 * r[6]) * s0
        b01 = (t00 * r[1] + t01 * r[4] + t02 * r[7]) * s1
        b02 = (t00 * r[2] + t01 * r[5] + t02 * r[8]) * s2
        b10 = (t10 * r[0] + t11 * r[3] + t12 * r[6]) * s0
        b11 = (t10 * r[1] + t11 * r[4] + t12 * r[7]) * s1
        b12 = (t10 * r[2] + t11 * r[5] + t12 * r[8]) * s2
        var_x = b00 * b00 + b01 * b01 + b02 * b02 + DILATION
        var_y = b10 * b10 + b11 * b11 + b12 * b12 + DILATION
        cov_xy = b00 * b10 + b01 * b11 + b02 * b12
        det = var_x * var_y - cov_xy * cov_xy
        mean2d[g, 0], mean2d[g, 1] = u, v
        conic[g, 0], conic[g, 1], conic[g, 2] = var_y / det, -cov_xy / det, var_x / det
        features[g, 0], features[g, 1], features[g, 2] = colors[g, 0], colors[g, 1], colors[g, 2]
        features[g, 3] = pz
        opacity = opacities[g]
        k = np.sqrt(2 * np.log(max(opacity / ALPHA_MIN, 1.0)))
        ex, ey = k * np.sqrt(var_x) + EXTENT_MARGIN, k * np.sqrt(var_y) + EXTENT_MARGIN
        extent[g, 0], extent[g, 1] = ex, ey
        valid = in_front and opacity >= ALPHA_MIN and det > 0 and np.isfinite(ex) and np.isfinite(ey)
        lo_x, hi_x = np.floor(mean2d[g, 0] - extent[g, 0]), np.ceil(mean2d[g, 0] + extent[g, 0])
        lo_y, hi_y = np.floor(mean2d[g, 1] - extent[g, 1]), np.ceil(mean2d[g, 1] + extent[g, 1])
        size_x, size_y = width - 1, height - 1
        if valid and hi_x >= 0 and hi_y >= 0 and lo_x <= size_x and lo_y <= size_y:
            rects[g, 0] = int(min(max(lo_x, 0.0), size_x)) // tile_size
            rects[g, 1] = int(min(max(hi_x, 0.0), size_x)) // tile_size
            rects[g, 2] = int(min(max(lo_y, 0.0), size_y)) // tile_size
            rects[g, 3] = int(min(max(hi_y, 0.0), size_y)) // tile_size
        else:
            rects[g, 0], rects[g, 1], rects[g, 2], rects[g, 3] = 1, 0, 1, 0


@numba.njit(cache=True)
def _clamp_grad(x: float, lo: float, hi: float) -> float:
    """Derivative of min(max(x, lo), hi) in x as torch computes it (ties share the gradient equally)."""
    if lo < x < hi:
        return 1.0
    if x == lo or x == hi:
        return 0.5
    return 0.0


@numba.njit(cache=True, parallel=True, error_model="numpy")
def project_backward_kernel(means: np.ndarray, quats: np.ndarray, scales: np.ndarray, cam: np.ndarray,
                            intr: np.ndarray, width: int, height: int, near: float, rects: np.ndarray,
                            grads: np.ndarray, d_means: np.ndarray, d_quats: np.ndarray,
                            d_scales: np.ndarray) -> None:
    """Backward of :func:`project_kernel`: d_means (N, 3), d_quats (N, 4), d_scales (N, 3).

    ``grads`` rows are dL/d(colour, z, opacity, u, v, a, b, c) as ``reduce_entries`` writes them. Gaussians
    outside every tile have zero upstream gradient, hence zero gradient (as in torch).
    """
    fx, fy, cx, cy = intr[0, 0], intr[1, 1], intr[0, 2], intr[1, 2]
    lim_x0 = -cx / fx - (FOV_CLAMP - 1) * width / fx
    lim_x1 = (width - cx) / fx + (FOV_CLAMP - 1) * width / fx
    lim_y0 = -cy / fy - (FOV_CLAMP - 1) * height / fy
    lim_y1 = (height - cy) / fy + (FOV_CLAMP - 1) * height / fy
    for g in numba.prange(means.shape[0]):
        if rects[g, 0] > rects[g, 1]:
            for i in range(3):
                d_means[g, i] = 0.0
                d_scales[g, i] = 0.0
            for i in range(4):
                d_quats[g, i] = 0.0
            continue
        # ---- forward recomputation (the Gaussian is valid: z > near)
        mx, my, mz = means[g, 0], means[g, 1], means[g, 2]
        px = cam[0, 0] * mx + cam[0, 1] * my + cam[0, 2] * mz + cam[0, 3]
        py = cam[1, 0] * mx + cam[1, 1] * my + cam[1, 2] * mz + cam[1, 3]
        pz = cam[2, 0] * mx + cam[2, 1] * my + cam[2, 2] * mz + cam[2, 3]
        xz, yz = px / pz, py / pz
        tx = min(max(xz, lim_x0), lim_x1)
        ty = min(max(yz, lim_y0), lim_y1)
        j00, j02, j11, j12 = fx / pz, -fx * tx / pz, fy / pz, -fy * ty / pz
        t00 = j00 * cam[0, 0] + j02 * cam[2, 0]
        t01 = j00 * cam[0, 1] + j02 * cam[2, 1]
        t02 = j00 * cam[0, 2] + j02 * cam[2, 2]
        t10 = j11 * cam[1, 0] + j12 * cam[2, 0]
        t11 = j11 * cam[1, 1] + j12 * cam[2, 1]
        t12 = j11 * cam[1, 2] + j12 * cam[2, 2]
        norm, w, x, y, z, r = _quat_rot(quats[g, 0], quats[g, 1], quats[g, 2], quats[g, 3])
        s0, s1, s2 = scales[g, 0], scales[g, 1], scales[g, 2]
        # A = T R (2 x 3), B = A S
        a00 = t00 * r[0] + t01 * r[3] + t02 * r[6]
        a01 = t00 * r[1] + t01 * r[4] + t02 * r[7]
        a02 = t00 * r[2] + t01 * r[5] + t02 * r[8]
        a10 = t10 * r[0] + t11 * r[3] + t12 * r[6]
        a11 = t10 * r[1] + t11 * r[4] + t12 * r[7]
        a12 = t10 * r[2] + t11 * r[5] + t12 * r[8]
        b00, b01, b02 = a00 * s0, a01 * s1, a02 * s2
        b10, b11, b12 = a10 * s0, a11 * s1, a12 * s2
        var_x = b00 * b00 + b01 * b01 + b02 * b02 + DILATION
        var_y = b10 * b10 + b11 * b11 + b12 * b12 + DILATION
        cov_xy = b00 * b10 + b01 * b11 + b02 * b12
        det = var_x * var_y - cov_xy * cov_xy
        # ---- backward
        g_z = grads[g, 3]  # the depth channel is camera z itself
        g_u, g_v = grads[g, 5], grads[g, 6]
        g_a, g_b, g_c = grads[g, 7], grads[g, 8], grads[g, 9]
        inv_det = 1.0 / det
        s_num = (g_a * var_y - g_b * cov_xy + g_c * var_x) * inv_det * inv_det
        g_vx = g_c * inv_det - s_num * var_y
        g_vy = g_a * inv_det - s_num * var_x
        g_cxy = -g_b * inv_det + 2 * s_num * cov_xy
        # cov2d = B Bᵀ with dL/dcov2d = [[g_vx, g_cxy], [0, g_vy]]: dL/dB = H B, H = G + Gᵀ
        h00, h01, h11 = 2 * g_vx, g_cxy, 2 * g_vy
        gb00, gb01, gb02 = h00 * b00 + h01 * b10, h00 * b01 + h01 * b11, h00 * b02 + h01 * b12
        gb10, gb11, gb12 = h01 * b00 + h11 * b10, h01 * b01 + h11 * b11, h01 * b02 + h11 * b12
        d_scales[g, 0] = gb00 * a00 + gb10 * a10
        d_scales[g, 1] = gb01 * a01 + gb11 * a11
        d_scales[g, 2] = gb02 * a02 + gb12 * a12
        ga00, ga01, ga02 = gb00 * s0, gb01 * s1, gb02 * s2
        ga10, ga11, ga12 = gb10 * s0, gb11 * s1, gb12 * s2
        # A = T R: dL/dR = Tᵀ dA, dL/dT = dA Rᵀ
        gr0 = t00 * ga00 + t10 * ga10
        gr1 = t00 * ga01 + t10 * ga11
        gr2 = t00 * ga02 + t10 * ga12
        gr3 = t01 * ga00 + t11 * ga10
        gr4 = t01 * ga01 + t11 * ga11
        gr5 = t01 * ga02 + t11 * ga12
        gr6 = t02 * ga00 + t12 * ga10
        gr7 = t02 * ga01 + t12 * ga11
        gr8 = t02 * ga02 + t12 * ga12
        gt00 = ga00 * r[0] + ga01 * r[1] + ga02 * r[2]
        gt01 = ga00 * r[3] + ga01 * r[4] + ga02 * r[5]
        gt02 = ga00 * r[6] + ga01 * r[7] + ga02 * r[8]
        gt10 = ga10 * r[0] + ga11 * r[1] + ga12 * r[2]
        gt11 = ga10 * r[3] + ga11 * r[4] + ga12 * r[5]
        gt12 = ga10 * r[6] + ga11 * r[7] + ga12 * r[8]
        # T = J W: dL/dJ = dT Wᵀ (only J's four non-zero entries depend on the mean)
        gj00 = gt00 * cam[0, 0] + gt01 * cam[0, 1] + gt02 * cam[0, 2]
        gj02 = gt00 * cam[2, 0] + gt01 * cam[2, 1] + gt02 * cam[2, 2]
        gj11 = gt10 * cam[1, 0] + gt11 * cam[1, 1] + gt12 * cam[1, 2]
        gj12 = gt10 * cam[2, 0] + gt11 * cam[2, 1] + gt12 * cam[2, 2]
        g_z -= (gj00 * j00 + gj02 * j02 + gj11 * j11 + gj12 * j12) / pz
        g_xz = g_u * fx - gj02 * fx / pz * _clamp_grad(xz, lim_x0, lim_x1)
        g_yz = g_v * fy - gj12 * fy / pz * _clamp_grad(yz, lim_y0, lim_y1)
        g_px, g_py = g_xz / pz, g_yz / pz
        g_z -= (g_xz * xz + g_yz * yz) / pz
        for i in range(3):
            d_means[g, i] = cam[0, i] * g_px + cam[1, i] * g_py + cam[2, i] * g_z
        # rotation matrix of the normalised quaternion (w, x, y, z)
        gw = 2 * (-z * gr1 + y * gr2 + z * gr3 - x * gr5 - y * gr6 + x * gr7)
        gx = 2 * (y * gr1 + z * gr2 + y * gr3 - 2 * x * gr4 - w * gr5 + z * gr6 + w * gr7 - 2 * x * gr8)
        gy = 2 * (-2 * y * gr0 + x * gr1 + w * gr2 + x * gr3 + z * gr5 - w * gr6 + z * gr7 - 2 * y * gr8)
        gz = 2 * (-2 * z * gr0 - w * gr1 + x * gr2 + w * gr3 - 2 * z * gr4 + y * gr5 + x * gr6 + y * gr7)
        dot = w * gw + x * gx + y * gy + z * gz
        raw = np.sqrt(quats[g, 0] ** 2 + quats[g, 1] ** 2 + quats[g, 2] ** 2 + quats[g, 3] ** 2)
        if raw > 1e-12:
            d_quats[g, 0] = (gw - w * dot) / norm
            d_quats[g, 1] = (gx - x * dot) / norm
            d_quats[g, 2] = (gy - y * dot) / norm
            d_quats[g, 3] = (gz - z * dot) / norm
        else:
            d_quats[g, 0], d_quats[g, 1] = gw / norm, gx / norm
            d_quats[g, 2], d_quats[g, 3] = gy / norm, gz / norm


@numba.njit(cache=True)
def bin_sorted(depth: np.ndarray, rects: np.ndarray, tiles_x: int, n_tiles: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """Stable depth sort of the Gaussians with a non-empty tile range, then :func:`bin_gaussians`."""
    n = rects.shape[0]
    visible = np.empty(n, dtype=np.int64)
    n_visible = 0
    for g in range(n):
        if rects[g, 0] <= rects[g, 1]:
            visible[n_visible] = g
            n_visible += 1
    visible = visible[:n_visible]
    keys = np.empty(n_visible, dtype=depth.dtype)
    for i in range(n_visible):
        keys[i] = depth[visible[i]]
    order = visible[np.argsort(keys, kind="mergesort")]
    return bin_gaussians(rects, order, tiles_x, n_tiles)


@numba.njit(cache=True)
def finish_kernel(acc: np.ndarray, final_t: np.ndarray, background: np.ndarray, rgb: np.ndarray,
                  alpha: np.ndarray, depth: np.ndarray) -> None:
    """Outputs: rgb = acc + T·background, alpha = 1 - T, depth = acc_z / alpha (0 if alpha ≤ 1e-10)."""
    for row in range(acc.shape[0]):
        for col in range(acc.shape[1]):
            t = final_t[row, col]
            for ch in range(3):
                rgb[row, col, ch] = acc[row, col, ch] + t * background[ch]
            a = 1 - t
            alpha[row, col] = a
            depth[row, col] = acc[row, col, 3] / a if a > 1e-10 else 0.0


@numba.njit(cache=True)
def finish_backward(acc: np.ndarray, final_t: np.ndarray, background: np.ndarray, grad_rgb: np.ndarray,
                    grad_alpha: np.ndarray, grad_depth: np.ndarray, grad_acc: np.ndarray,
                    grad_t: np.ndarray) -> None:
    """Backward of :func:`finish_kernel`: fills grad_acc (H, W, 4) and grad_t (H, W)."""
    for row in range(acc.shape[0]):
        for col in range(acc.shape[1]):
            g_t = -grad_alpha[row, col]
            for ch in range(3):
                grad_acc[row, col, ch] = grad_rgb[row, col, ch]
                g_t += grad_rgb[row, col, ch] * background[ch]
            a = 1 - final_t[row, col]
            if a > 1e-10:
                grad_acc[row, col, 3] = grad_depth[row, col] / a
                g_t += grad_depth[row, col] * acc[row, col, 3] / (a * a)
            else:
                grad_acc[row, col, 3] = 0.0
            grad_t[row, col] = g_t


class _RasterizeFunction(torch.autograd.Function):
    """Projection + compositing in numba; differentiable in means, quats, scales, opacities, colours."""

    @staticmethod
    def forward(ctx: Any, means: Tensor, quats: Tensor, scales: Tensor, opacities: Tensor, colors: Tensor,
                cam: np.ndarray, intr: np.ndarray, background: np.ndarray, width: int, height: int,
                tile_size: int, near: float) -> tuple[Tensor, Tensor, Tensor]:
        inputs = [_np(means), _np(quats), _np(scales), _np(opacities), _np(colors)]
        # Screen-space values, transmittances and gradients are kept in float64 whatever the input dtype:
        # it costs next to nothing here and keeps float32 results as close to exact as the reference's.
        dtype = np.float64
        n = inputs[0].shape[0]
        mean2d = np.empty((n, 2), dtype=dtype)
        conic = np.empty((n, 3), dtype=dtype)
        features = np.empty((n, 4), dtype=dtype)
        extent = np.empty((n, 2), dtype=dtype)
        rects = np.empty((n, 4), dtype=np.int64)
        project_kernel(*inputs, cam, intr, width, height, near, tile_size, mean2d, conic, features, extent,
                       rects)
        tiles_x = (width + tile_size - 1) // tile_size
        n_tiles = tiles_x * ((height + tile_size - 1) // tile_size)
        offsets, ids = bin_sorted(features[:, 3], rects, tiles_x, n_tiles)
        acc = np.empty((height, width, 4), dtype=dtype)
        final_t = np.empty((height, width), dtype=dtype)
        last = np.empty((height, width), dtype=np.int64)
        forward_kernel(offsets, ids, mean2d, conic, inputs[3], features, extent, width, height, tile_size,
                       acc, final_t, last)
        rgb = np.empty((height, width, 3), dtype=dtype)
        alpha = np.empty((height, width), dtype=dtype)
        depth = np.empty((height, width), dtype=dtype)
        finish_kernel(acc, final_t, background, rgb, alpha, depth)
        ctx.out_dtype = means.dtype
        ctx.saved = (inputs, cam, intr, background, width, height, tile_size, near, mean2d, conic, features,
                     extent, rects, offsets, ids, acc, final_t, last)
        out = means.dtype
        return torch.from_numpy(rgb).to(out), torch.from_numpy(alpha).to(out), torch.from_numpy(depth).to(out)

    @staticmethod
    def backward(ctx: Any, grad_rgb: Tensor, grad_alpha: Tensor, grad_depth: Tensor
                 ) -> tuple[Tensor | None, ...]:
        (inputs, cam, intr, background, width, height, tile_size, near, mean2d, conic, features, extent,
         rects, offsets, ids, acc, final_t, last) = ctx.saved
        means, quats, scales, opacities, _ = inputs
        dtype = np.float64
        grad_acc = np.empty((height, width, 4), dtype=dtype)
        grad_t = np.empty((height, width), dtype=dtype)
        finish_backward(acc, final_t, background, _np(grad_rgb), _np(grad_alpha), _np(grad_depth), grad_acc,
                        grad_t)
        n = means.shape[0]
        entry_grads = np.zeros((ids.shape[0], 10), dtype=dtype)
        backward_kernel(offsets, ids, mean2d, conic, opacities, features, extent, width, height, tile_size,
                        final_t, last, grad_acc, grad_t, entry_grads)
        per_gaussian = np.zeros((n, 10), dtype=dtype)
        reduce_entries(ids, entry_grads, per_gaussian)
        d_means = np.empty((n, 3), dtype=dtype)
        d_quats = np.empty((n, 4), dtype=dtype)
        d_scales = np.empty((n, 3), dtype=dtype)
        project_backward_kernel(means, quats, scales, cam, intr, width, height, near, rects, per_gaussian,
                                d_means, d_quats, d_scales)
        out = ctx.out_dtype
        grads = torch.from_numpy(per_gaussian).to(out)
        return (torch.from_numpy(d_means).to(out), torch.from_numpy(d_quats).to(out),
                torch.from_numpy(d_scales).to(out), grads[:, 4], grads[:, :3], None, None, None, None, None,
                None, None)


def rasterize_numba(means: Tensor, quats: Tensor, scales: Tensor, opacities: Tensor, colors: Tensor,
                    world2cam: Tensor, K: Tensor, width: int, height: int, background: Tensor | None,
                    tile_size: int, near: float) -> tuple[Tensor, Tensor, Tensor]:
    """Projection and compositing in numba (same result as the torch reference; no camera gradient).

    Args:
        means: (N, 3) centres, world, metres.
        quats: (N, 4) orientations, wxyz.
        scales: (N, 3) standard deviations, metres.
        opacities: (N,) in [0, 1].
        colors: (N, 3) RGB.
        world2cam: (4, 4) world → OpenCV camera (treated as a constant).
        K: (3, 3) intrinsics (treated as a constant).
        width: image width, pixels.
        height: image height, pixels.
        background: (3,) colour behind the Gaussians (a constant); None is black.
        tile_size: tile side, pixels.
        near: near plane, metres.

    Returns:
        rgb (H, W, 3), alpha (H, W) and alpha-normalised depth (H, W), as ``rasterize`` defines them, in
        ``means``' dtype (computed in float64).
    """
    dtype = means.dtype
    bg = np.zeros(3) if background is None else _np(background).astype(np.float64)
    return _RasterizeFunction.apply(means, quats.to(dtype), scales.to(dtype), opacities.to(dtype),
                                    colors.to(dtype), _np(world2cam.to(dtype)), _np(K.to(dtype)), bg, width,
                                    height, tile_size, float(near))
