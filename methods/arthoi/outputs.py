"""Files the ``arthoi`` method (and the ``rigid`` baseline) write beside a result, for people to look at.

Per sample, in the run's ``artifacts/<sample id>/`` folder (see :meth:`Context.artifact_dir`):

- ``gaussians.ply``: the canonical object Gaussians (binary little-endian PLY, opens in MeshLab /
  CloudCompare / Blender): ``x y z`` (metres, world = canonical frame 0), ``red green blue`` (the fitted
  colours, uchar), ``part`` (uchar: 0 static, 1 … K the moving parts) and ``opacity`` (float).
- ``overlay.mp4``: the input video with the reconstruction rendered over it (Gaussians at each frame's
  pose, tinted by part — static blue, moving parts orange, green, pink — 50 % blend) beside the input.
- ``stage1_loss.png``: Stage I's final loss and iteration count per frame and the loss curves of a few
  frames.

Everything here reads the method's outputs only; nothing feeds back into the result.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arthoi_bench.fileio import atomic_write_bytes

if TYPE_CHECKING:
    from arthoi_bench.api.sample import Camera
    from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud

__all__ = ["PART_TINTS", "overlay_frames", "write_gaussians_ply", "write_loss_plot", "write_overlay_mp4"]

#: RGB tints in [0, 1] of the static (0) and moving (1, 2, …; the last repeats) Gaussians in the overlay.
PART_TINTS = np.array([[0.15, 0.45, 1.0], [1.0, 0.55, 0.0], [0.2, 0.85, 0.3], [0.9, 0.2, 0.7]])


def write_gaussians_ply(path: str | Path, cloud: GaussianCloud, part: np.ndarray) -> Path:
    """Write the Gaussian centres with colour, part and opacity as a binary PLY point cloud.

    Args:
        path: output file (parent folders are created; written atomically).
        cloud: the canonical Gaussians (means in metres, colours in [0, 1]).
        part: (N,) part of each Gaussian: bool (moving or not) or int (0 static, 1 … K moving), < 256.

    Returns:
        The path written.
    """
    n = len(cloud.means)
    labels = np.asarray(part).astype(np.int64).reshape(-1)
    if len(labels) != n:
        raise ValueError(f"write_gaussians_ply: {n} Gaussians but {len(labels)} part labels")
    vertex = np.empty(
        n,
        dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
               ("part", "u1"), ("opacity", "<f4")],
    )  # fmt: skip
    means = np.asarray(cloud.means, dtype=np.float64)
    colours = np.clip(np.asarray(cloud.colors, dtype=np.float64) * 255 + 0.5, 0, 255).astype(np.uint8)
    vertex["x"], vertex["y"], vertex["z"] = means[:, 0], means[:, 1], means[:, 2]
    vertex["red"], vertex["green"], vertex["blue"] = colours[:, 0], colours[:, 1], colours[:, 2]
    vertex["part"] = labels.astype(np.uint8)
    vertex["opacity"] = np.asarray(cloud.opacities, dtype=np.float64)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment arthoi-bench canonical object Gaussians\n"
        "comment part: 0 static, 1 ... K moving parts; units metres; frame: world at frame 0\n"
        f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar part\n"
        "property float opacity\nend_header\n"
    )
    path = Path(path)
    atomic_write_bytes(path, header.encode("ascii") + vertex.tobytes())
    return path


def overlay_frames(
    video: np.ndarray,
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    part_transforms: np.ndarray,
    camera: Camera,
    blend: float = 0.5,
    backend: str = "auto",
) -> np.ndarray:
    """The input frames with the reconstruction blended over them, beside the plain input.

    Args:
        video: (T, H, W, 3) uint8 input frames.
        cloud: canonical Gaussians.
        part_of_gaussian: (N,) int part index k of each Gaussian (into ``part_transforms``).
        part_transforms: (K, T, 4, 4) canonical → world per part and frame.
        camera: the camera.
        blend: weight of the tinted render where it covers the frame, in [0, 1].
        backend: rasterizer backend.

    Returns:
        (T, H, 2W, 3) uint8: left the overlay, right the input.
    """
    import torch

    from arthoi_bench.render.gaussians import rasterize, transform_gaussians

    part = np.asarray(part_of_gaussian, dtype=np.int64)
    tint = PART_TINTS[np.clip(part, 0, len(PART_TINTS) - 1)]
    colours = torch.as_tensor(0.5 * np.asarray(cloud.colors) + 0.5 * tint, dtype=torch.float32)
    means0 = torch.as_tensor(np.asarray(cloud.means), dtype=torch.float32)
    quats0 = torch.as_tensor(np.asarray(cloud.quats), dtype=torch.float32)
    scales = torch.as_tensor(np.asarray(cloud.scales), dtype=torch.float32)
    opacities = torch.as_tensor(np.asarray(cloud.opacities), dtype=torch.float32)
    world2cam = torch.as_tensor(np.asarray(camera.world2cam), dtype=torch.float64)
    K = torch.as_tensor(np.asarray(camera.K), dtype=torch.float64)
    masks = [torch.as_tensor(part == k) for k in range(len(part_transforms))]
    height, width = video.shape[1:3]
    frames = []
    with torch.no_grad():
        for t in range(len(video)):
            means, quats = means0, quats0
            for k, mask in enumerate(masks):
                pose = torch.as_tensor(np.asarray(part_transforms[k, t]), dtype=torch.float32)
                means, quats = transform_gaussians(means, quats, pose, mask)
            out = rasterize(
                means, quats, scales, opacities, colours, world2cam, K, width, height, backend=backend
            )
            alpha = out.alpha.numpy()[..., None]
            colour = np.clip(out.rgb.numpy() / np.maximum(alpha, 1e-6), 0.0, 1.0)  # un-premultiplied
            frame = video[t].astype(np.float64) / 255.0
            weight = blend * alpha
            frames.append(np.concatenate([(1 - weight) * frame + weight * colour, frame], axis=1))
    return np.clip(np.stack(frames) * 255 + 0.5, 0, 255).astype(np.uint8)


def write_overlay_mp4(
    path: str | Path,
    video: np.ndarray,
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    part_transforms: np.ndarray,
    camera: Camera,
    fps: float,
    backend: str = "auto",
) -> Path:
    """:func:`overlay_frames` written as an H.264 MP4 (see :func:`write_mp4`)."""
    from arthoi_bench.render.mesh_video import write_mp4

    frames = overlay_frames(video, cloud, part_of_gaussian, part_transforms, camera, backend=backend)
    return write_mp4(frames, path, fps=fps)


def write_loss_plot(path: str | Path, loss_curves: np.ndarray, iterations: np.ndarray, title: str) -> Path:
    """Plot Stage I's losses: final loss and iterations per frame, and the curves of a few frames.

    Args:
        path: output PNG.
        loss_curves: (T, I) loss per iteration, NaN where not run (row 0 is all NaN).
        iterations: (T,) iterations run per frame.
        title: figure title (e.g. the sample id).

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = np.asarray(loss_curves, dtype=np.float64)
    n_frames = len(curves)
    with np.errstate(all="ignore"):
        best = np.array([np.nanmin(c) if np.isfinite(c).any() else np.nan for c in curves])
    fig, (ax_frames, ax_curves) = plt.subplots(1, 2, figsize=(10, 3.4))
    ax_frames.plot(np.arange(n_frames), best, color="C0")
    ax_frames.set_xlabel("frame")
    ax_frames.set_ylabel("best loss", color="C0")
    ax_frames.set_yscale("log")
    twin = ax_frames.twinx()
    twin.plot(np.arange(n_frames), iterations, color="C1", lw=0.8)
    twin.set_ylabel("iterations", color="C1")
    shown = np.unique(np.linspace(1, max(1, n_frames - 1), num=min(5, max(1, n_frames - 1))).astype(int))
    for t in shown:
        if t < n_frames and np.isfinite(curves[t]).any():
            ax_curves.plot(curves[t][np.isfinite(curves[t])], label=f"frame {t}")
    ax_curves.set_xlabel("iteration")
    ax_curves.set_ylabel("loss")
    ax_curves.set_yscale("log")
    ax_curves.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
