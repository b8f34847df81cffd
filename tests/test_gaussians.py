"""Gaussian rasterizer: analytic cases, numba vs the torch reference, gradchecks, rigid-group gradients."""

from __future__ import annotations

import math

import pytest
import torch

from arthoi_bench.render.gaussians import (
    composite_dense,
    project_gaussians,
    quat_to_rotmat,
    rasterize,
    resolve_backend,
    transform_gaussians,
)

pytest.importorskip("numba")

CPU_BACKENDS = ("torch", "numba")


def pinhole(focal: float, width: int, height: int, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    return torch.tensor([[focal, 0, (width - 1) / 2], [0, focal, (height - 1) / 2], [0, 0, 1]], dtype=dtype)


def random_scene(n: int, seed: int, dtype: torch.dtype = torch.float64, log_scale: tuple = (-4.5, -3.0)):
    """N Gaussians in a slab 2.5–3.5 m in front of an identity camera."""
    gen = torch.Generator().manual_seed(seed)
    means = torch.stack([torch.rand(n, generator=gen) * 2 - 1, torch.rand(n, generator=gen) * 1.5 - 0.75,
                         torch.rand(n, generator=gen) + 2.5], dim=-1)
    quats = torch.randn(n, 4, generator=gen)
    scales = torch.exp(torch.rand(n, 3, generator=gen) * (log_scale[1] - log_scale[0]) + log_scale[0])
    opacities = torch.rand(n, generator=gen) * 0.9 + 0.05
    colors = torch.rand(n, 3, generator=gen)
    return [t.to(dtype).requires_grad_() for t in (means, quats, scales, opacities, colors)]


def isotropic(center: list[float], sigma: float, opacity: float, color: list[float]):
    means = torch.tensor([center], dtype=torch.float64)
    quats = torch.tensor([[1.0, 0, 0, 0]], dtype=torch.float64)
    scales = torch.full((1, 3), sigma, dtype=torch.float64)
    return means, quats, scales, torch.tensor([opacity], dtype=torch.float64), torch.tensor([color],
                                                                                             dtype=torch.float64)


def weighted_loss(out, dtype: torch.dtype) -> torch.Tensor:
    h, w, _ = out.rgb.shape
    ramp = torch.linspace(0, 1, h * w * 3, dtype=dtype).reshape(h, w, 3)
    return (out.rgb * ramp).sum() + (out.alpha ** 2).sum() + 0.1 * out.depth.sum()


EYE = torch.eye(4, dtype=torch.float64)


# ------------------------------------------------------------------------------------------ analytic
@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_single_gaussian_peaks_at_projected_integer_pixel(backend: str) -> None:
    width, height, focal = 40, 30, 50.0
    K = pinhole(focal, width, height)
    col, row, z = 27, 11, 2.0  # the mean projects exactly onto pixel (27, 11)
    center = [(col - K[0, 2].item()) * z / focal, (row - K[1, 2].item()) * z / focal, z]
    out = rasterize(*isotropic(center, 0.05, 0.8, [0.2, 0.9, 0.4]), EYE, K, width, height,
                    background=torch.tensor([0.0, 0.0, 1.0]), backend=backend)
    peak = int(torch.argmax(out.alpha))
    assert (peak // width, peak % width) == (row, col)
    assert out.alpha[row, col].item() == pytest.approx(0.8, abs=1e-12)
    expected = torch.tensor([0.2 * 0.8, 0.9 * 0.8, 0.4 * 0.8 + 0.2], dtype=torch.float64)
    torch.testing.assert_close(out.rgb[row, col], expected, atol=1e-12, rtol=0)
    assert out.depth[row, col].item() == pytest.approx(z)
    # Symmetric fall-off about the peak: the pixel centre is at the integer coordinate.
    assert out.alpha[row, col - 1].item() == pytest.approx(out.alpha[row, col + 1].item(), rel=1e-9)
    assert out.alpha[row - 1, col].item() == pytest.approx(out.alpha[row + 1, col].item(), rel=1e-9)


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_nearer_gaussian_occludes(backend: str) -> None:
    width, height = 21, 21  # the optical axis hits pixel (10, 10)
    K = pinhole(20.0, width, height)
    near = isotropic([0.0, 0.0, 2.0], 0.3, 0.99, [1.0, 0.0, 0.0])
    far = isotropic([0.0, 0.0, 4.0], 0.6, 0.99, [0.0, 1.0, 0.0])
    # The far one comes first in memory, so only the depth sort can put the near one in front.
    params = [torch.cat([f, n]) for f, n in zip(far, near, strict=True)]
    out = rasterize(*params, EYE, K, width, height, backend=backend)
    centre = out.rgb[10, 10]
    assert centre[0].item() == pytest.approx(0.99, abs=1e-9)
    assert centre[1].item() == pytest.approx(0.01 * 0.99, abs=1e-9)
    assert out.depth[10, 10].item() == pytest.approx((0.99 * 2 + 0.0099 * 4) / 0.9999, rel=1e-9)


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_depth_of_a_flat_layer(backend: str) -> None:
    width, height, z = 32, 24, 1.7
    grid = torch.stack(torch.meshgrid(torch.linspace(-1.0, 1.0, 16), torch.linspace(-0.75, 0.75, 12),
                                      indexing="ij"), dim=-1).reshape(-1, 2).to(torch.float64)
    n = grid.shape[0]
    means = torch.cat([grid, torch.full((n, 1), z, dtype=torch.float64)], dim=-1)
    quats = torch.tensor([[1.0, 0, 0, 0]], dtype=torch.float64).expand(n, 4)
    scales = torch.tensor([[0.08, 0.08, 0.001]], dtype=torch.float64).expand(n, 3)
    out = rasterize(means, quats, scales, torch.full((n,), 0.7, dtype=torch.float64),
                    torch.rand(n, 3, dtype=torch.float64), EYE, pinhole(25.0, width, height), width, height,
                    backend=backend)
    covered = out.alpha > 0.5
    assert covered.float().mean() > 0.5
    torch.testing.assert_close(out.depth[covered], torch.full_like(out.depth[covered], z))
    assert (out.depth[out.alpha == 0] == 0).all()


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_background_fills_uncovered_pixels(backend: str) -> None:
    width, height = 24, 16
    K = pinhole(20.0, width, height)
    params = isotropic([0.0, 0.0, 3.0], 0.05, 0.9, [1.0, 1.0, 1.0])
    background = torch.tensor([0.25, 0.5, 0.75], dtype=torch.float64)
    out = rasterize(*params, EYE, K, width, height, background=background, backend=backend)
    black = rasterize(*params, EYE, K, width, height, backend=backend)
    torch.testing.assert_close(out.rgb[0, 0], background)
    torch.testing.assert_close(black.rgb[0, 0], torch.zeros(3, dtype=torch.float64))
    torch.testing.assert_close(out.rgb, black.rgb + (1 - out.alpha)[..., None] * background)


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_scene_behind_camera_gives_background_and_finite_gradients(backend: str) -> None:
    params = random_scene(20, seed=3)
    with torch.no_grad():
        params[0][:, 2] *= -1  # everything behind the camera
        params[0][0, 2] = 0.0  # and one exactly on the camera plane
    background = torch.tensor([0.3, 0.1, 0.6], dtype=torch.float64)
    out = rasterize(*params, EYE, pinhole(30.0, 16, 12), 16, 12, background=background, backend=backend)
    torch.testing.assert_close(out.rgb, background.expand(12, 16, 3))
    assert (out.alpha == 0).all() and (out.depth == 0).all()
    grads = torch.autograd.grad(weighted_loss(out, torch.float64), params, allow_unused=True)
    for grad in grads:
        assert grad is None or (torch.isfinite(grad).all() and (grad == 0).all())


def test_auto_backend_and_missing_gsplat_message() -> None:
    if not torch.cuda.is_available():
        assert resolve_backend("auto") == "numba"
        with pytest.raises(RuntimeError, match="CUDA"):
            rasterize(*isotropic([0, 0, 2.0], 0.1, 0.5, [1, 1, 1]), EYE, pinhole(10.0, 8, 8), 8, 8,
                      backend="gsplat")


# ------------------------------------------------------------------------------------------ fast vs reference
def test_tiling_does_not_change_the_image() -> None:
    width, height = 40, 28
    params = random_scene(60, seed=5, log_scale=(-4.0, -2.5))
    K = pinhole(35.0, width, height)
    tiled = [rasterize(*params, EYE, K, width, height, backend=b, tile_size=s)
             for b in CPU_BACKENDS for s in (4, 16)]
    # The dense formula over all pixels at once, without any tile culling.
    proj = project_gaussians(*params[:4], EYE, K, width, height)
    order = torch.argsort(proj.depth, stable=True)
    order = order[proj.valid[order]]
    vs, us = torch.meshgrid(torch.arange(height), torch.arange(width), indexing="ij")
    pixels = torch.stack([us.reshape(-1), vs.reshape(-1)], dim=-1).to(torch.float64)
    acc, final_t = composite_dense(pixels, proj.mean2d[order], proj.conic[order], params[3][order],
                                   params[4][order])
    for out in tiled:
        torch.testing.assert_close(out.rgb.reshape(-1, 3), acc, atol=1e-12, rtol=0)
        torch.testing.assert_close(out.alpha.reshape(-1), 1 - final_t, atol=1e-12, rtol=0)


def test_numba_matches_reference_float64() -> None:
    width, height = 64, 48
    params = random_scene(200, seed=0)
    K = pinhole(60.0, width, height)
    background = torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64)
    results = {}
    for backend in CPU_BACKENDS:
        out = rasterize(*params, EYE, K, width, height, background=background, backend=backend)
        results[backend] = (out, torch.autograd.grad(weighted_loss(out, torch.float64), params))
    (ref, ref_grads), (fast, fast_grads) = results["torch"], results["numba"]
    assert ref.alpha.max() > 0.9 and (ref.alpha > 0).float().mean() > 0.3  # a scene with real overlap
    for name in ("rgb", "alpha", "depth"):
        torch.testing.assert_close(getattr(fast, name), getattr(ref, name), atol=1e-10, rtol=1e-10)
    for fast_grad, ref_grad in zip(fast_grads, ref_grads, strict=True):
        torch.testing.assert_close(fast_grad, ref_grad, atol=1e-9, rtol=1e-9)


def test_numba_matches_reference_on_thin_tilted_gaussians() -> None:
    """Needle-like Gaussians at many angles, over many 4-px tiles: the numba kernels walk exp(power) from
    one row's span start to the next by running products (spans shifting left and right by several
    pixels per row); values and gradients must still be the reference's."""
    width, height = 48, 40
    n = 24
    gen = torch.Generator().manual_seed(3)
    angles = torch.linspace(0, math.pi, n + 1, dtype=torch.float64)[:-1]
    means = torch.stack([torch.rand(n, generator=gen, dtype=torch.float64) * 1.2 - 0.6,
                         torch.rand(n, generator=gen, dtype=torch.float64) * 0.9 - 0.45,
                         torch.full((n,), 3.0, dtype=torch.float64)], dim=-1)
    # A rotation about the optical axis sets the needle's direction in the image.
    quats = torch.stack([torch.cos(angles / 2), torch.zeros(n, dtype=torch.float64),
                         torch.zeros(n, dtype=torch.float64), torch.sin(angles / 2)], dim=-1)
    scales = torch.tensor([[0.25, 0.004, 0.004]], dtype=torch.float64).repeat(n, 1)  # ~12 px by the dilation
    opacities = torch.rand(n, generator=gen, dtype=torch.float64) * 0.5 + 0.45
    colors = torch.rand(n, 3, generator=gen, dtype=torch.float64)
    params = [t.requires_grad_() for t in (means, quats, scales, opacities, colors)]
    K = pinhole(50.0, width, height)
    results = {}
    for backend in CPU_BACKENDS:
        out = rasterize(*params, EYE, K, width, height, background=torch.tensor([0.3, 0.1, 0.2],
                        dtype=torch.float64), backend=backend, tile_size=4)
        results[backend] = (out, torch.autograd.grad(weighted_loss(out, torch.float64), params))
    (ref, ref_grads), (fast, fast_grads) = results["torch"], results["numba"]
    assert (ref.alpha > 0.5).sum() > 100  # the needles do cover the image
    for name in ("rgb", "alpha", "depth"):
        torch.testing.assert_close(getattr(fast, name), getattr(ref, name), atol=1e-10, rtol=1e-10)
    for fast_grad, ref_grad in zip(fast_grads, ref_grads, strict=True):
        torch.testing.assert_close(fast_grad, ref_grad, atol=1e-9, rtol=1e-9)


def test_numba_matches_reference_float32() -> None:
    """float32: both sides round differently (eps 6e-8) over ~100 composited terms per pixel.

    Depth divides by alpha and position gradients scale with the conic (up to ~1e2 here), so errors are
    compared relative to each quantity's largest magnitude: 1e-5 of it.
    """
    width, height = 64, 48
    params = random_scene(200, seed=1, dtype=torch.float32)
    K = pinhole(60.0, width, height, torch.float32)
    results = {}
    for backend in CPU_BACKENDS:
        out = rasterize(*params, EYE.float(), K, width, height, backend=backend)
        results[backend] = (out, torch.autograd.grad(weighted_loss(out, torch.float32), params))
    (ref, ref_grads), (fast, fast_grads) = results["torch"], results["numba"]
    assert fast.rgb.dtype == torch.float32
    for name in ("rgb", "alpha", "depth"):
        a, b = getattr(fast, name), getattr(ref, name)
        assert (a - b).abs().max() <= 1e-5 * max(b.abs().max().item(), 1.0)
    for fast_grad, ref_grad in zip(fast_grads, ref_grads, strict=True):
        assert (fast_grad - ref_grad).abs().max() <= 1e-5 * ref_grad.abs().max()


# ------------------------------------------------------------------------------------------ gradients
def tiny_scene():
    means = torch.tensor([[0.05, -0.02, 2.0], [-0.08, 0.04, 2.4], [0.02, 0.06, 2.2]], dtype=torch.float64)
    quats = torch.tensor([[0.9, 0.1, -0.2, 0.3], [0.7, -0.3, 0.5, 0.1], [1.0, 0.2, 0.1, -0.1]],
                         dtype=torch.float64)
    scales = torch.tensor([[0.06, 0.04, 0.05], [0.05, 0.08, 0.03], [0.04, 0.05, 0.07]], dtype=torch.float64)
    opacities = torch.tensor([0.6, 0.7, 0.5], dtype=torch.float64)
    colors = torch.tensor([[0.9, 0.2, 0.1], [0.1, 0.8, 0.3], [0.2, 0.3, 0.9]], dtype=torch.float64)
    return [t.requires_grad_() for t in (means, quats, scales, opacities, colors)]


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_gradcheck_tiny_scene(backend: str) -> None:
    width, height = 12, 10
    K = pinhole(40.0, width, height)
    background = torch.tensor([0.2, 0.1, 0.3], dtype=torch.float64)

    def render(*params: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = rasterize(*params, EYE, K, width, height, background=background, backend=backend,
                        tile_size=4)
        return out.rgb, out.alpha, out.depth

    assert torch.autograd.gradcheck(render, tuple(tiny_scene()), eps=1e-6, atol=1e-6, rtol=1e-4)


def se3_exp(twist: torch.Tensor) -> torch.Tensor:
    """(6,) (rotation vector, translation) → (4, 4), rotation by Rodrigues' formula."""
    rotvec, translation = twist[:3], twist[3:]
    angle = torch.sqrt((rotvec * rotvec).sum() + 1e-30)
    x, y, z = (rotvec / angle).unbind()
    zero = torch.zeros((), dtype=twist.dtype)
    skew = torch.stack([torch.stack([zero, -z, y]), torch.stack([z, zero, -x]), torch.stack([-y, x, zero])])
    rotation = torch.eye(3, dtype=twist.dtype) + torch.sin(angle) * skew \
        + (1 - torch.cos(angle)) * skew @ skew
    top = torch.cat([rotation, translation[:, None]], dim=1)
    return torch.cat([top, torch.tensor([[0, 0, 0, 1.0]], dtype=twist.dtype)], dim=0)


def test_transform_gaussians_rotates_covariances() -> None:
    means, quats, *_ = random_scene(5, seed=8)
    transform = se3_exp(torch.tensor([0.3, -1.2, 2.0, 0.1, 0.2, -0.3], dtype=torch.float64))
    moved_means, moved_quats = transform_gaussians(means, quats, transform)
    torch.testing.assert_close(moved_means, means @ transform[:3, :3].T + transform[:3, 3])
    torch.testing.assert_close(quat_to_rotmat(moved_quats), transform[:3, :3] @ quat_to_rotmat(quats))
    mask = torch.tensor([True, False, True, False, False])
    part_means, part_quats = transform_gaussians(means, quats, transform, mask)
    torch.testing.assert_close(part_means[~mask], means[~mask])
    torch.testing.assert_close(part_quats[mask], moved_quats[mask])


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_rigid_group_pose_gradient_matches_finite_differences(backend: str) -> None:
    width, height = 12, 10
    K = pinhole(40.0, width, height)
    means, quats, scales, opacities, colors = (t.detach() for t in tiny_scene())
    group = torch.tensor([True, False, True])
    twist = torch.tensor([0.05, -0.1, 0.08, 0.01, -0.02, 0.03], dtype=torch.float64, requires_grad=True)

    def render(twist: torch.Tensor) -> tuple[torch.Tensor, ...]:
        moved_means, moved_quats = transform_gaussians(means, quats, se3_exp(twist), group)
        out = rasterize(moved_means, moved_quats, scales, opacities, colors, EYE, K, width, height,
                        backend=backend, tile_size=4)
        return out.rgb, out.alpha, out.depth

    assert torch.autograd.gradcheck(render, (twist,), eps=1e-6, atol=1e-6, rtol=1e-4)
    loss = sum(o.sum() for o in render(twist))
    (grad,) = torch.autograd.grad(loss, twist)
    assert grad.abs().max() > 1e-3 and math.isfinite(grad.abs().sum().item())


# ------------------------------------------------------------------------------------------ gsplat
@pytest.mark.gpu
def test_gsplat_matches_numba() -> None:
    pytest.importorskip("gsplat")
    width, height = 64, 48
    params = random_scene(200, seed=0, dtype=torch.float32)
    K = pinhole(60.0, width, height, torch.float32)
    fast = rasterize(*params, EYE.float(), K, width, height, backend="numba")
    gpu = rasterize(*[p.detach().cuda() for p in params], EYE.float().cuda(), K.cuda(), width, height,
                    backend="gsplat")
    # gsplat culls at 3σ rather than at the 1/255 footprint, so faint edges may differ slightly.
    assert (gpu.rgb.cpu() - fast.rgb.detach()).abs().mean() < 1e-3
    assert (gpu.alpha.cpu() - fast.alpha.detach()).abs().max() < 2e-2
