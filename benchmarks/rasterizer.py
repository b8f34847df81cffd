"""Forward + backward time of the Gaussian rasterizer backends (torch reference vs numba) in one run.

Scene: N Gaussians spread over a 2 m × 1.5 m slab 2.5–3.5 m in front of the camera (focal = image
width), scales log-uniform in [e^-4.5, e^-3] m (about 0.5–2.5 px σ at 128²), opacities in [0.05, 0.95];
the loss is a weighted sum of rgb, alpha and depth. Times are medians of ``--repeat`` runs after a warm-up
(the numba warm-up includes JIT compilation or loading the on-disk cache, reported separately).

    python benchmarks/rasterizer.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numba
import torch

from arthoi_bench.render.gaussians import rasterize

CASES = ((2_000, 128, 128), (10_000, 256, 256))


def make_scene(n: int, width: int, height: int, seed: int = 0) -> tuple[list[torch.Tensor], torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    means = torch.stack([torch.rand(n, generator=gen) * 2 - 1, torch.rand(n, generator=gen) * 1.5 - 0.75,
                         torch.rand(n, generator=gen) + 2.5], dim=-1)
    quats = torch.randn(n, 4, generator=gen)
    scales = torch.exp(torch.rand(n, 3, generator=gen) * 1.5 - 4.5) * (width / 128)
    opacities = torch.rand(n, generator=gen) * 0.9 + 0.05
    colors = torch.rand(n, 3, generator=gen)
    K = torch.tensor([[float(width), 0, (width - 1) / 2], [0, float(width), (height - 1) / 2], [0, 0, 1]])
    return [t.requires_grad_() for t in (means, quats, scales, opacities, colors)], K


def step(params: list[torch.Tensor], K: torch.Tensor, width: int, height: int, backend: str) -> float:
    start = time.perf_counter()
    out = rasterize(*params, torch.eye(4), K, width, height, background=torch.tensor([0.1, 0.2, 0.3]),
                    backend=backend)
    loss = out.rgb.square().sum() + out.alpha.sum() + 0.1 * out.depth.sum()
    torch.autograd.grad(loss, params)
    return time.perf_counter() - start


def timed(params: list[torch.Tensor], K: torch.Tensor, width: int, height: int, backend: str,
          repeat: int) -> tuple[float, float]:
    """(warm-up seconds, median seconds)."""
    warm = step(params, K, width, height, backend)
    return warm, statistics.median(step(params, K, width, height, backend) for _ in range(repeat))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    all_threads = numba.config.NUMBA_NUM_THREADS
    print(f"numba {numba.__version__}, torch {torch.__version__}, torch threads {torch.get_num_threads()}, "
          f"numba threads {all_threads}; forward+backward, median of {args.repeat}")
    ok = True
    for n, width, height in CASES:
        params, K = make_scene(n, width, height)
        ref_warm, ref = timed(params, K, width, height, "torch", max(1, args.repeat // 2))
        numba.set_num_threads(all_threads)
        jit, fast = timed(params, K, width, height, "numba", args.repeat)
        # One core: numba and torch (which runs the loss and autograd glue) both single-threaded.
        torch_threads = torch.get_num_threads()
        numba.set_num_threads(1)
        torch.set_num_threads(1)
        _, fast_one = timed(params, K, width, height, "numba", args.repeat)
        numba.set_num_threads(all_threads)
        torch.set_num_threads(torch_threads)
        speedup = ref / fast
        print(f"{n:>6} Gaussians @ {width}x{height}: torch {ref * 1e3:8.1f} ms | numba {fast * 1e3:6.1f} ms "
              f"({all_threads} threads), {fast_one * 1e3:6.1f} ms (1 thread) | numba/torch {fast / ref:.4f} "
              f"(speed-up {speedup:.0f}x) | warm-up: numba {jit:.2f} s, torch {ref_warm:.2f} s")
        target = speedup >= 20
        print(f"    target numba >= 20x faster than torch: {'PASS' if target else 'FAIL'}")
        ok &= target
        if (n, width) == (2_000, 128):
            one_core = fast_one < 0.020
            print(f"    target 2k @ 128² under 20 ms on one core: {'PASS' if one_core else 'FAIL'} "
                  f"({fast_one * 1e3:.1f} ms)")
            ok &= one_core
    print("all targets met" if ok else "some targets missed")


if __name__ == "__main__":
    main()
