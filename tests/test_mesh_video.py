"""Tests of arthoi_bench/render/mesh_video.py: silhouettes where the projection puts them, MP4 round trip."""

from __future__ import annotations

import av
import numpy as np
import pytest
import trimesh

from arthoi_bench.render.mesh_video import (
    HUMAN_COLOR,
    LABEL_FLOOR,
    LABEL_HUMAN,
    LABEL_OBJECT,
    render_frame,
    render_sequence,
    write_mp4,
)
from arthoi_bench.render.raycast import PinholeCamera, intrinsics_from_fov, look_at
from arthoi_bench.testing import toy_sequence

W, H = 64, 48
EYE_DISTANCE = 3.0


@pytest.fixture
def camera() -> PinholeCamera:
    """Level camera 3 m in front (−y) of the origin at 1 m height, looking along +y."""
    K = intrinsics_from_fov(W, H, np.deg2rad(60.0))
    return PinholeCamera(K, look_at((0.0, -EYE_DISTANCE, 1.0), (0.0, 0.0, 1.0)), W, H)


def _box(extents, centre) -> tuple[np.ndarray, np.ndarray]:
    box = trimesh.creation.box(extents=extents)
    return np.asarray(box.vertices) + np.asarray(centre), np.asarray(box.faces)


def _pixel_grid() -> tuple[np.ndarray, np.ndarray]:
    return np.meshgrid(np.arange(W), np.arange(H))  # pixel centres at integer (u, v)


def _front_face_rect(camera: PinholeCamera, extents, centre) -> tuple[float, float, float, float]:
    """Image rectangle (umin, umax, vmin, vmax) of a box's face towards the camera (−y side)."""
    hx, hy, hz = np.asarray(extents) / 2
    cx, cy, cz = centre
    corners = np.array([[cx + sx * hx, cy - hy, cz + sz * hz] for sx in (-1, 1) for sz in (-1, 1)])
    uv, _ = camera.project(corners)
    return uv[:, 0].min(), uv[:, 0].max(), uv[:, 1].min(), uv[:, 1].max()


def test_box_human_appears_where_projection_says(camera):
    # The optical axis goes through the box centre, so the silhouette is exactly the front face: the
    # back face projects inside it.
    extents, centre = (0.4, 0.3, 1.0), (0.0, 0.0, 1.0)
    frame = render_frame(camera, [_box(extents, centre)], floor_height=None)
    umin, umax, vmin, vmax = _front_face_rect(camera, extents, centre)
    u, v = _pixel_grid()
    inside = (u > umin + 0.5) & (u < umax - 0.5) & (v > vmin + 0.5) & (v < vmax - 0.5)
    outside = (u < umin - 0.5) | (u > umax + 0.5) | (v < vmin - 0.5) | (v > vmax + 0.5)
    assert inside.sum() > 100 and outside.sum() > 100
    assert np.all(frame.labels[inside] == LABEL_HUMAN)
    assert np.all(frame.labels[outside] == 0)
    # Camera z of the front face: 3 m to the box centre minus half its depth.
    np.testing.assert_allclose(frame.depth[inside], EYE_DISTANCE - 0.15, atol=1e-4)
    assert np.all(frame.depth[outside] == 0)
    # Headlight along the face normal: full Lambert term, flat human colour.
    centre_px = frame.rgb[H // 2, W // 2].astype(float)
    np.testing.assert_allclose(centre_px, np.asarray(HUMAN_COLOR) * 255, atol=3.0)


def test_human_occludes_object_and_floor_lies_below(camera):
    human_extents, human_centre = (0.4, 0.3, 1.0), (0.0, 0.0, 1.0)
    cube_extents, cube_centre = (1.2, 0.5, 1.2), (0.0, 1.5, 1.0)  # behind the human, wider
    frame = render_frame(camera, [_box(human_extents, human_centre), _box(cube_extents, cube_centre)])
    u, v = _pixel_grid()
    hu0, hu1, hv0, hv1 = _front_face_rect(camera, human_extents, human_centre)
    cu0, cu1, cv0, cv1 = _front_face_rect(camera, cube_extents, cube_centre)
    in_human = (u > hu0 + 0.5) & (u < hu1 - 0.5) & (v > hv0 + 0.5) & (v < hv1 - 0.5)
    in_cube_only = (
        (u > cu0 + 0.5) & (u < cu1 - 0.5) & (v > cv0 + 0.5) & (v < cv1 - 0.5)
        & ((u < hu0 - 0.5) | (u > hu1 + 0.5) | (v < hv0 - 0.5) | (v > hv1 + 0.5))
    )  # fmt: skip
    assert np.all(frame.labels[in_human] == LABEL_HUMAN)
    assert in_cube_only.sum() > 50 and np.all(frame.labels[in_cube_only] == LABEL_OBJECT)
    # Level camera 1 m above the floor: the floor seen through pixel row v (below the horizon row cy)
    # lies at camera depth z = fy · 1 m / (v − cy); pixel (40, 52) is right of the cube, below it.
    row, col = 40, 52
    assert frame.labels[row, col] == LABEL_FLOOR
    fy, cy = camera.K[1, 1], camera.K[1, 2]
    assert frame.depth[row, col] == pytest.approx(fy * 1.0 / (row - cy), rel=1e-5)
    assert not np.any(frame.labels[: int(cy)] == LABEL_FLOOR)  # nothing above the horizon


def test_render_sequence_follows_the_motion_and_selects_frames(camera):
    # The toy sequence's box human (pelvis above the origin) stepping along +x by 0.1 m per frame.
    seq = toy_sequence(n_frames=4)
    shift = np.array([0.1, 0.0, 0.0]) * np.arange(4)[:, None]
    seq = toy_sequence(
        joints=seq.joints + shift[:, None], object_mesh=(seq.object_vertices + [0, 3, 0], seq.object_faces)
    )
    video = render_sequence(seq, camera)
    assert video.shape == (4, H, W, 3) and video.dtype == np.uint8
    human = np.all(np.abs(video.astype(float) - np.asarray(HUMAN_COLOR) * 255) < 60, axis=-1)
    columns = [np.flatnonzero(human[t].any(axis=0)) for t in range(4)]
    centres_px = np.array([0.5 * (c.min() + c.max()) for c in columns])
    vertices = seq.human_vertices
    front = vertices[:, vertices[0, :, 1] == vertices[0, :, 1].min()]  # the face towards the camera
    expected = camera.project(front.mean(axis=1))[0][:, 0]
    np.testing.assert_allclose(centres_px, expected, atol=1.0)
    assert np.all(np.diff(centres_px) > 0)  # +x is image right for this camera
    np.testing.assert_array_equal(render_sequence(seq, camera, frames=[3, 1]), video[[3, 1]])
    with pytest.raises(ValueError, match="frame indices"):
        render_sequence(seq, camera, frames=[4])


@pytest.mark.parametrize("size", [(48, 64), (47, 63)])
def test_mp4_round_trip(tmp_path, size):
    height, width = size
    rng = np.random.default_rng(0)
    # Smooth content (a moving gradient) so x264 at crf 18 stays close to the input.
    ramp = np.linspace(0, 200, width)[None, :, None] + np.linspace(0, 50, height)[:, None, None]
    frames = np.stack(
        [np.clip(ramp + 5 * t + rng.normal(0, 1, (height, width, 3)), 0, 255) for t in range(6)]
    )
    frames = frames.astype(np.uint8)
    path = write_mp4(frames, tmp_path / "sub" / "video.mp4", fps=30.0)
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        decoded = np.stack([f.to_ndarray(format="rgb24") for f in container.decode(stream)])
        rate = stream.average_rate
    even = (height + height % 2, width + width % 2)  # odd sizes are padded for yuv420p
    assert decoded.shape == (6, *even, 3)
    assert float(rate) == pytest.approx(30.0)
    error = np.abs(decoded[:, :height, :width].astype(float) - frames.astype(float)).mean()
    assert error < 4.0


def test_render_sequence_writes_the_mp4(tmp_path, camera):
    seq = toy_sequence(n_frames=3)
    video = render_sequence(seq, camera, out_path=tmp_path / "seq.mp4")
    with av.open(str(tmp_path / "seq.mp4")) as container:
        n = sum(1 for _ in container.decode(video=0))
    assert n == len(video) == 3


def test_bad_inputs_are_refused(tmp_path, camera):
    with pytest.raises(ValueError, match="uint8"):
        write_mp4(np.zeros((2, 4, 4, 3), np.float32), tmp_path / "a.mp4")
    with pytest.raises(ValueError, match="at most 2 meshes"):
        render_frame(camera, [_box((1, 1, 1), (0, 0, 0))] * 3)
