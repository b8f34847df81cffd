"""Files the arthoi method writes for people: PLY of the segmented Gaussians, overlay MP4, loss plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from arthoi_bench.api import Camera
from arthoi_bench.geometry.camera import project_points
from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud
from arthoi_bench.methods.arthoi.outputs import (
    PART_TINTS,
    overlay_frames,
    write_gaussians_ply,
    write_loss_plot,
    write_overlay_mp4,
)
from arthoi_bench.render.raycast import look_at

WIDTH, HEIGHT = 48, 40


def _cloud(n: int = 200) -> tuple[GaussianCloud, np.ndarray]:
    rng = np.random.default_rng(0)
    means = np.column_stack([rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n), np.full(n, 2.0)])
    cloud = GaussianCloud(
        means=means, quats=np.tile([1.0, 0, 0, 0], (n, 1)), scales=np.tile([0.02, 0.02, 0.002], (n, 1)),
        opacities=np.full(n, 0.9), colors=rng.uniform(0, 1, (n, 3)), point_index=np.arange(n),
    )  # fmt: skip
    return cloud, means[:, 0] > 0


def _camera() -> Camera:
    K = np.array([[40.0, 0, (WIDTH - 1) / 2], [0, 40.0, (HEIGHT - 1) / 2], [0, 0, 1]])
    world2cam = look_at(eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, 2.0), up=(0.0, -1.0, 0.0))
    return Camera(K=K, world2cam=world2cam, width=WIDTH, height=HEIGHT)


def _read_ply(path: Path) -> tuple[str, np.ndarray]:
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    dtype = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
             ("part", "u1"), ("opacity", "<f4")]  # fmt: skip
    return data[:end].decode("ascii"), np.frombuffer(data[end:], dtype=dtype)


def test_ply_round_trip(tmp_path: Path) -> None:
    cloud, dynamic = _cloud()
    path = write_gaussians_ply(tmp_path / "sub" / "gaussians.ply", cloud, dynamic)
    header, vertex = _read_ply(path)
    assert header.startswith("ply\nformat binary_little_endian 1.0\n")
    assert f"element vertex {len(dynamic)}\n" in header
    xyz = np.column_stack([vertex["x"], vertex["y"], vertex["z"]])
    np.testing.assert_allclose(xyz, cloud.means, atol=1e-6)
    np.testing.assert_array_equal(vertex["part"], dynamic.astype(np.uint8))
    np.testing.assert_array_equal(vertex["red"], np.round(cloud.colors[:, 0] * 255).astype(np.uint8))
    np.testing.assert_allclose(vertex["opacity"], 0.9, atol=1e-6)


def test_ply_rejects_mismatched_labels(tmp_path: Path) -> None:
    import pytest

    cloud, dynamic = _cloud()
    with pytest.raises(ValueError, match="part labels"):
        write_gaussians_ply(tmp_path / "g.ply", cloud, dynamic[:-1])


def test_overlay_follows_the_moving_part() -> None:
    cloud, dynamic = _cloud()
    camera = _camera()
    video = np.full((2, HEIGHT, WIDTH, 3), 128, dtype=np.uint8)
    shift = np.eye(4)
    shift[0, 3] = 0.4  # the dynamic half moves 0.4 m to the right at frame 1 (8 px at 2 m, f = 40)
    transforms = np.stack([np.stack([np.eye(4), np.eye(4)]), np.stack([np.eye(4), shift])])  # (K, T, 4, 4)
    frames = overlay_frames(video, cloud, dynamic.astype(np.int64), transforms, camera)
    assert frames.shape == (2, HEIGHT, 2 * WIDTH, 3) and frames.dtype == np.uint8
    np.testing.assert_array_equal(frames[:, :, WIDTH:], video)  # right half: the plain input
    uv, _ = project_points(cloud.means, camera.K, camera.world2cam)
    right_edge = int(np.ceil(uv[dynamic, 0].max()))
    # Frame 0: nothing right of the dynamic half; frame 1: the moved half, orange-tinted, is there.
    beyond = frames[:, HEIGHT // 2 - 3 : HEIGHT // 2 + 3, right_edge + 3 : right_edge + 7].astype(float)
    assert np.abs(beyond[0] - 128).max() < 2
    orange = PART_TINTS[1] - PART_TINTS[0]
    assert ((beyond[1].reshape(-1, 3) - 128) @ orange > 0).all()


def test_overlay_mp4_and_loss_plot_are_written(tmp_path: Path) -> None:
    import av

    cloud, dynamic = _cloud()
    video = np.full((3, HEIGHT, WIDTH, 3), 90, dtype=np.uint8)
    transforms = np.broadcast_to(np.eye(4), (2, 3, 4, 4)).copy()
    labels = dynamic.astype(int)
    path = write_overlay_mp4(tmp_path / "o.mp4", video, cloud, labels, transforms, _camera(), 10.0)
    with av.open(str(path)) as container:
        decoded = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(decoded) == 3 and decoded[0].shape == (HEIGHT, 2 * WIDTH, 3)
    curves = np.full((4, 10), np.nan)
    curves[1:, :6] = np.linspace(1.0, 0.1, 6)
    png = write_loss_plot(tmp_path / "loss.png", curves, np.array([0, 6, 6, 6]), "test")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
