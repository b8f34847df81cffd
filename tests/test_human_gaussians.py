"""Human Gaussians on body vertices (methods/arthoi/human_gaussians.py): fit and the render loss."""

from __future__ import annotations

import numpy as np
import torch

from arthoi_bench.methods.arthoi.human_gaussians import fit_human_gaussians, human_render_loss
from arthoi_bench.render.gaussians import rasterize

K = np.array([[120.0, 0.0, 47.5], [0.0, 120.0, 63.5], [0.0, 0.0, 1.0]])
WIDTH, HEIGHT = 96, 128


def _sheet() -> tuple[np.ndarray, np.ndarray]:
    """A 0.4 m × 0.8 m 'body' of vertices at 2 m with blocky colours."""
    xs, ys = np.arange(-0.2, 0.2, 0.01), np.arange(-0.4, 0.4, 0.01)
    gx, gy = np.meshgrid(xs, ys)
    vertices = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 2.0)])
    block = (np.floor((gx.ravel() + 0.2) / 0.05) * 31 + np.floor((gy.ravel() + 0.4) / 0.05)).astype(int)
    palette = np.random.default_rng(2).uniform(0.1, 0.9, size=(block.max() + 1, 3))
    return vertices, palette[block]


def _video(vertices: np.ndarray, colours: np.ndarray, shifts: list[float]) -> tuple[np.ndarray, np.ndarray]:
    frames, masks = [], []
    n = len(vertices)
    for dx in shifts:
        out = rasterize(
            torch.as_tensor(vertices + [dx, 0.0, 0.0], dtype=torch.float32),
            torch.tensor([1.0, 0.0, 0.0, 0.0]).expand(n, 4), torch.full((n, 3), 0.006),
            torch.full((n,), 0.95), torch.as_tensor(colours, dtype=torch.float32), torch.eye(4),
            torch.as_tensor(K, dtype=torch.float32), WIDTH, HEIGHT,
        )  # fmt: skip
        frames.append(np.clip(out.rgb.numpy() * 255 + 0.5, 0, 255).astype(np.uint8))
        masks.append(out.alpha.numpy() > 0.5)
    return np.stack(frames), np.stack(masks)


def test_fit_then_render_loss_recovers_a_known_shift() -> None:
    vertices, colours = _sheet()
    video, masks = _video(vertices, colours, [0.0, 0.02, 0.04])
    gaussians = fit_human_gaussians(vertices, video[0], masks[0], K, np.eye(4), max_gaussians=2000,
                                    rng=np.random.default_rng(0))  # fmt: skip
    assert len(gaussians.vertex_index) == 2000 and gaussians.scales.min() > 0
    no_object = np.zeros_like(masks)
    loss = human_render_loss(gaussians, video, masks, no_object, K, np.eye(4))
    at_rest = loss(torch.as_tensor(vertices[None]), torch.tensor([0]))
    assert at_rest.item() < 0.01
    shift = torch.zeros(1, dtype=torch.float64, requires_grad=True)
    optimiser = torch.optim.Adam([shift], lr=2e-3)
    base = torch.as_tensor(vertices)
    for _ in range(60):
        optimiser.zero_grad()
        moved = base + torch.cat([shift, torch.zeros(2, dtype=torch.float64)])
        value = loss(moved[None], torch.tensor([2]))
        value.backward()
        optimiser.step()
    assert abs(shift.item() - 0.04) < 0.004, shift.item()


def test_render_loss_ignores_the_silhouette_where_the_object_is() -> None:
    vertices, colours = _sheet()
    video, masks = _video(vertices, colours, [0.0])
    gaussians = fit_human_gaussians(
        vertices, video[0], masks[0], K, np.eye(4), max_gaussians=1000, iterations=0
    )
    shown = masks.copy()
    shown[0, :, :48] = False  # the object hides the human's left half ...
    object_masks = np.zeros_like(masks)
    object_masks[0, :, :48] = True  # ... where the object is seen
    hidden = human_render_loss(gaussians, video, shown, object_masks, K, np.eye(4), beta=1.0)
    blind = human_render_loss(gaussians, video, shown, np.zeros_like(masks), K, np.eye(4), beta=1.0)
    at = torch.as_tensor(vertices[None])
    assert hidden(at, torch.tensor([0])).item() < blind(at, torch.tensor([0])).item()
