"""Render an interaction sequence (deforming human + posed object + floor) to a video, and write MP4s.

This is the renderer X-CLIP scores when a result carries no video of its own (issue 3, item 7): the
paper scores the *synthesized* motion, so the human and object meshes a method produced are drawn from
the sample's camera with deliberately plain shading — one flat colour for the human, another for the
object, a light grey floor — so that the score depends on the motion and not on a method's texture.

Conventions: those of :mod:`arthoi_bench.render.raycast` (world z-up metres, OpenCV camera, pixel centres
at integer image coordinates; the ray of pixel (row v, column u) passes through image point (u, v)).

Shading: Lambert with a *headlight* (the light sits at the camera centre, so the light direction at a hit
is the ray direction) plus ambient, two-sided (``|n · d|``) because body-model and asset meshes do not
all wind their faces the same way: ``rgb = colour · (ambient + (1 − ambient) |n · d|)``. Geometric face
normals, one sample per pixel (no anti-aliasing: X-CLIP resizes frames to 224² anyway).

Unlike :class:`~arthoi_bench.render.raycast.SceneRenderer`, which moves rays instead of rigid geometry,
a human mesh deforms, so one Embree BVH holding the human and the posed object is built per frame, and
only the rays inside the image rectangle of the meshes' bounding box are cast. Measured on the 2-core
box: about 60 ms per 192×144 frame for a 27.5k-face body plus a 5k-face object, of which about 45 ms is
``embreex`` copying the triangles in (it has no vertex-update call); about 8 ms for box meshes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from arthoi_bench.render.raycast import PinholeCamera, camera_rays

__all__ = [
    "BACKGROUND",
    "FLOOR_COLOR",
    "HUMAN_COLOR",
    "LABEL_FLOOR",
    "LABEL_HUMAN",
    "LABEL_OBJECT",
    "OBJECT_COLOR",
    "FrameRender",
    "render_frame",
    "render_sequence",
    "write_mp4",
]

#: Default colours, RGB in [0, 1]: a warm flat human, a blue object, a light grey floor, a dark background.
HUMAN_COLOR: tuple[float, float, float] = (0.85, 0.62, 0.45)
OBJECT_COLOR: tuple[float, float, float] = (0.30, 0.50, 0.85)
FLOOR_COLOR: tuple[float, float, float] = (0.80, 0.80, 0.80)
BACKGROUND: tuple[float, float, float] = (0.15, 0.15, 0.18)
#: Labels of :attr:`FrameRender.labels` (0 = background).
LABEL_HUMAN, LABEL_OBJECT, LABEL_FLOOR = 1, 2, 3

_NO_HIT = np.float32(np.inf)
_NEAR = 1e-4  # metres; a bounding box reaching closer to the camera plane gets every ray


class CameraLike(Protocol):
    """Anything with pinhole attributes: :class:`arthoi_bench.api.Camera` or :class:`PinholeCamera`."""

    K: np.ndarray
    world2cam: np.ndarray
    width: int
    height: int


class SequenceLike(Protocol):
    """The fields of :class:`arthoi_bench.metrics.sequence.InteractionSequence` the renderer reads."""

    human_vertices: np.ndarray
    human_faces: np.ndarray
    object_vertices: np.ndarray
    object_faces: np.ndarray
    floor_height: float
    fps: float


@dataclass(frozen=True)
class FrameRender:
    """One rendered frame.

    Attributes:
        rgb: (H, W, 3) uint8 shaded colour.
        labels: (H, W) uint8: 0 background, :data:`LABEL_HUMAN`, :data:`LABEL_OBJECT`, :data:`LABEL_FLOOR`.
        depth: (H, W) float32 camera-frame z of the surface seen through the pixel centre, metres; 0 where
            nothing is hit.
    """

    rgb: np.ndarray
    labels: np.ndarray
    depth: np.ndarray


def _as_pinhole(camera: CameraLike) -> PinholeCamera:
    if isinstance(camera, PinholeCamera):
        return camera
    return PinholeCamera(camera.K, camera.world2cam, int(camera.width), int(camera.height))


class _FrameCaster:
    """Everything about a frame that depends only on the camera and the floor, computed once per video."""

    def __init__(
        self, camera: PinholeCamera, floor_height: float | None, floor_radius: float, ambient: float
    ) -> None:
        if not 0.0 <= ambient <= 1.0:
            raise ValueError(f"ambient must be in [0, 1], got {ambient}")
        self.camera = camera
        self.ambient = float(ambient)
        origins, directions = camera_rays(camera)  # ray v * W + u through pixel centre (u, v)
        self.centre = origins[0]
        self.directions = np.ascontiguousarray(directions, np.float32)  # (N, 3) unit, world
        # Camera z of a hit = ray length × the ray direction's camera-z component.
        self.z_per_length = (directions @ camera.world2cam[2, :3]).astype(np.float32)
        n_rays = len(directions)
        self.floor_t = np.full(n_rays, _NO_HIT, np.float32)
        self.floor_cos = np.abs(directions[:, 2]).astype(np.float32)  # floor normal is +z
        if floor_height is not None:
            dz = directions[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                t_floor = (float(floor_height) - self.centre[2]) / dz
            ahead = np.isfinite(t_floor) & (t_floor > 0)  # rays parallel to or leaving the floor miss it
            t_floor = np.where(ahead, t_floor, 0.0)
            reach = np.linalg.norm(t_floor[:, None] * directions[:, :2], axis=1)
            on_floor = ahead & (reach <= floor_radius)
            self.floor_t[on_floor] = t_floor[on_floor]

    def _candidate_rays(self, vertices: Sequence[np.ndarray]) -> np.ndarray | None:
        """Rays inside the image rectangle of the meshes' bounding box, or None for all rays.

        Only rays through that rectangle can hit a mesh; a box reaching behind the camera plane gets
        every ray (its projection is unbounded).
        """
        lo = np.min([v.min(axis=0) for v in vertices], axis=0)
        hi = np.max([v.max(axis=0) for v in vertices], axis=0)
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        uv, z = self.camera.project(corners)
        if np.any(z <= _NEAR):
            return None
        width, height = self.camera.width, self.camera.height
        c0, r0 = np.maximum(np.floor(uv.min(axis=0) - 1.0), 0).astype(int)  # 1 px covers float32 rays
        c1 = int(min(np.ceil(uv[:, 0].max() + 1.0), width - 1))
        r1 = int(min(np.ceil(uv[:, 1].max() + 1.0), height - 1))
        if c0 > c1 or r0 > r1:
            return np.zeros(0, np.int64)
        return (np.arange(r0, r1 + 1)[:, None] * width + np.arange(c0, c1 + 1)[None, :]).reshape(-1)

    def cast(
        self, meshes: Sequence[tuple[np.ndarray, np.ndarray]], palette: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-ray (label (N,) uint8, ray length (N,) float32, shaded RGB (N, 3) uint8) of one frame."""
        t_hit = self.floor_t.copy()
        label = np.where(np.isfinite(t_hit), LABEL_FLOOR, 0).astype(np.uint8)
        cos_incidence = np.where(label > 0, self.floor_cos, 0.0).astype(np.float32)
        present = [(i, np.asarray(v, np.float64), np.asarray(f)) for i, (v, f) in enumerate(meshes) if len(f)]
        rays = self._candidate_rays([v for _, v, _ in present]) if present else np.zeros(0, np.int64)
        if rays is None or len(rays):
            dirs = self.directions if rays is None else self.directions[rays]
            # Centre the BVH near the origin: float32 vertices far from it lose millimetres.
            offset = 0.5 * (
                np.min([v.min(axis=0) for _, v, _ in present], axis=0)
                + np.max([v.max(axis=0) for _, v, _ in present], axis=0)
            )
            scene = rtcore_scene.EmbreeScene()
            for _, vertices, faces in present:
                # Plain ndarrays: embreex copies ndarray subclasses (trimesh's TrackedArray) far slower.
                TriangleMesh(
                    scene=scene,
                    vertices=np.ascontiguousarray(vertices - offset, np.float32),
                    indices=np.ascontiguousarray(faces, np.int32),
                )
            origins = np.empty((len(dirs), 3), np.float32)
            origins[:] = (self.centre - offset).astype(np.float32)
            hits = scene.run(origins, dirs, output=1)
            ray_index = np.arange(len(t_hit)) if rays is None else rays
            # Meshes are nearer than the floor where both are hit (a floor hit below a foot is hidden).
            hit = (hits["primID"] >= 0) & (hits["tfar"] < t_hit[ray_index])
            target = ray_index[hit]
            geom_label = np.array([1 + i for i, _, _ in present], np.uint8)  # geomID = order added
            label[target] = geom_label[hits["geomID"][hit]]
            t_hit[target] = hits["tfar"][hit]
            normal = hits["Ng"][hit]
            normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-20)
            cos_incidence[target] = np.abs(np.einsum("ij,ij->i", normal, dirs[hit]))
        # Headlight: the light direction at a hit is the ray direction, hence |n · d|.
        shade = np.where(label > 0, self.ambient + (1.0 - self.ambient) * cos_incidence, 1.0)
        rgb = np.clip(palette[label] * shade[:, None].astype(np.float32) * 255.0 + 0.5, 0.0, 255.0)
        return label, t_hit, rgb.astype(np.uint8)

    def render(self, meshes: Sequence[tuple[np.ndarray, np.ndarray]], palette: np.ndarray) -> FrameRender:
        """One :class:`FrameRender` of the meshes (palette rows: background, human, object, floor)."""
        label, t_hit, rgb = self.cast(meshes, palette)
        depth = np.where(label > 0, t_hit, 0.0) * self.z_per_length
        height, width = self.camera.height, self.camera.width
        return FrameRender(
            rgb=rgb.reshape(height, width, 3),
            labels=label.reshape(height, width),
            depth=depth.astype(np.float32).reshape(height, width),
        )


def _palette(
    colors: Sequence[Sequence[float]], background: Sequence[float], floor_color: Sequence[float]
) -> np.ndarray:
    """(4, 3) float32 colour per label: background, human, object, floor (unused meshes keep defaults)."""
    mesh_colors = [*colors, *(HUMAN_COLOR, OBJECT_COLOR)[len(colors) :]]
    return np.array([background, mesh_colors[0], mesh_colors[1], floor_color], np.float32)


def render_frame(
    camera: CameraLike,
    meshes: Sequence[tuple[np.ndarray, np.ndarray]],
    colors: Sequence[Sequence[float]] | None = None,
    floor_height: float | None = 0.0,
    floor_color: Sequence[float] = FLOOR_COLOR,
    floor_radius: float = 20.0,
    background: Sequence[float] = BACKGROUND,
    ambient: float = 0.3,
) -> FrameRender:
    """Ray cast one frame of up to two triangle meshes and an optional floor plane ``z = floor_height``.

    Args:
        camera: the camera (``K`` (3, 3) pixels, ``world2cam`` (4, 4), ``width``, ``height``).
        meshes: up to two ``(vertices (V, 3) world metres, faces (F, 3) int)`` pairs: the human, then the
            object (a mesh with no faces is skipped). Mesh i gets label ``1 + i``.
        colors: one RGB in [0, 1] per mesh (default: :data:`HUMAN_COLOR`, :data:`OBJECT_COLOR`).
        floor_height: height of the floor plane in metres, or None for no floor.
        floor_color: RGB in [0, 1] of the floor.
        floor_radius: the floor is drawn within this horizontal distance (m) of the camera, so a camera
            looking level does not see a hard horizon line at infinity.
        background: RGB in [0, 1] where no surface is hit.
        ambient: ambient fraction in [0, 1] of the shading.

    Returns:
        The frame's :class:`FrameRender`.
    """
    if len(meshes) > 2:
        raise ValueError(f"render_frame draws the human and the object: at most 2 meshes, got {len(meshes)}")
    colors = [HUMAN_COLOR, OBJECT_COLOR][: len(meshes)] if colors is None else list(colors)
    if len(colors) < len(meshes):
        raise ValueError(f"{len(meshes)} meshes but {len(colors)} colours")
    caster = _FrameCaster(_as_pinhole(camera), floor_height, floor_radius, ambient)
    return caster.render(meshes, _palette(colors, background, floor_color))


def render_sequence(
    sequence: SequenceLike,
    camera: CameraLike,
    frames: Sequence[int] | None = None,
    human_color: Sequence[float] = HUMAN_COLOR,
    object_color: Sequence[float] = OBJECT_COLOR,
    floor: bool = True,
    background: Sequence[float] = BACKGROUND,
    ambient: float = 0.3,
    out_path: str | Path | None = None,
    fps: float | None = None,
) -> np.ndarray:
    """Render the human and the posed object of a sequence, frame by frame, from a fixed camera.

    Args:
        sequence: an :class:`~arthoi_bench.metrics.sequence.InteractionSequence` (human vertices
            (T, V, 3), faces (F, 3); object vertices (T, Vo, 3), faces (Fo, 3); floor height; fps),
            world z-up metres.
        camera: the sample's camera (``K``, ``world2cam``, ``width``, ``height``).
        frames: indices of the frames to render, in the order wanted (default: all T). X-CLIP renders
            only the frames it samples.
        human_color: flat RGB in [0, 1] of the human.
        object_color: flat RGB in [0, 1] of the object.
        floor: draw the floor plane ``z = sequence.floor_height`` (light grey).
        background: RGB in [0, 1] where nothing is hit.
        ambient: ambient fraction in [0, 1] of the shading.
        out_path: when given, also write the video there as an MP4 (:func:`write_mp4`).
        fps: frame rate of the MP4 (default: the sequence's fps).

    Returns:
        (N, H, W, 3) uint8 RGB video, N = number of rendered frames, H × W the camera's size.
    """
    pinhole = _as_pinhole(camera)
    n_frames = int(np.shape(sequence.human_vertices)[0])
    indices = list(range(n_frames)) if frames is None else [int(i) for i in frames]
    if any(i < 0 or i >= n_frames for i in indices):
        raise ValueError(f"frame indices must lie in [0, {n_frames}), got {indices}")
    caster = _FrameCaster(pinhole, float(sequence.floor_height) if floor else None, 20.0, ambient)
    palette = _palette([human_color, object_color], background, FLOOR_COLOR)
    video = np.empty((len(indices), pinhole.height, pinhole.width, 3), np.uint8)
    for k, t in enumerate(indices):
        meshes = [
            (sequence.human_vertices[t], sequence.human_faces),
            (sequence.object_vertices[t], sequence.object_faces),
        ]
        video[k] = caster.render(meshes, palette).rgb
    if out_path is not None:
        write_mp4(video, out_path, fps=float(sequence.fps) if fps is None else fps)
    return video


def write_mp4(frames: np.ndarray, path: str | Path, fps: float = 30.0, crf: int = 18) -> Path:
    """Write an RGB video as H.264 MP4 (yuv420p, playable everywhere) with PyAV.

    yuv420p needs even sizes, so an odd width or height is padded by repeating the last column or row;
    the file then holds (H + H % 2) × (W + W % 2) frames.

    Args:
        frames: (T, H, W, 3) uint8 RGB.
        path: output file (parent folders are created).
        fps: frames per second (a rational close to it is used, e.g. 30000/1001 stays exact).
        crf: x264 constant rate factor (lower = better; 18 is visually lossless).

    Returns:
        The path written.
    """
    from fractions import Fraction

    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8 or len(frames) == 0:
        raise ValueError(
            f"frames must be a non-empty (T, H, W, 3) uint8 array, got {frames.dtype} {frames.shape}"
        )
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps}")
    pad_h, pad_w = frames.shape[1] % 2, frames.shape[2] % 2
    if pad_h or pad_w:
        frames = np.pad(frames, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)), mode="edge")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        import av
    except ImportError:  # pragma: no cover - PyAV is the tested path; imageio is a fallback
        import imageio.v3 as iio

        iio.imwrite(path, frames, fps=fps, codec="libx264")
        return path
    with av.open(str(path), mode="w") as container:
        stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
        stream.width, stream.height = frames.shape[2], frames.shape[1]
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": str(int(crf))}
        for frame in frames:
            for packet in stream.encode(
                av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")
            ):
                container.mux(packet)
        for packet in stream.encode():  # flush the encoder's delayed frames
            container.mux(packet)
    return path
