"""Monocular videos rendered from ground-truth part meshes, for the real-data loaders (artgs, partnet).

A real articulated-object dataset gives part meshes at a start state and a joint (axis, pivot, states);
the benchmark needs a video. :func:`render_articulated_sample` turns the first into the second: the joint
state is interpolated from its start to its end value over ``n_frames`` (an eased profile by default),
each frame is ray cast with :class:`arthoi_bench.render.raycast.SceneRenderer` (synth-artic's renderer),
and the surfaces carry synth-artic's band-limited procedural texture in part-local coordinates (so it
moves with the part and a point tracker can follow it; the real datasets' own colours are not used).

Frames and units: docs/conventions.md (world z-up, OpenCV camera, integer pixel centres, canonical =
frame 0, ``part_transforms[k, t]`` maps canonical points of part ``k`` to world at frame ``t``).
Everything random is drawn from a generator seeded by the sample id, so a sample renders identically
every time it is loaded.
"""

from __future__ import annotations

import types
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from arthoi_bench.api import (
    Camera,
    CanonicalObject,
    DatasetError,
    GroundTruth,
    Masks,
    Sample,
    Scene,
    ValidationError,
)

__all__ = [
    "ArticulatedObject",
    "VideoConfig",
    "choose_view",
    "opening_fraction",
    "render_articulated_sample",
    "resize_intrinsics",
    "sample_rng",
]


@dataclass(frozen=True)
class VideoConfig:
    """How a real articulated object becomes a monocular video (part of a loaded dataset's identity)."""

    n_frames: int = 60
    """Frames T of the video (joint state from start, t = 0, to end, t = T − 1)."""
    fps: float = 30.0
    """Frames per second."""
    max_size: int = 192
    """Longest image side in pixels; a larger dataset camera is scaled down (intrinsics scaled)."""
    supersample: int = 2
    """Colour samples per pixel along each axis (depth and labels are pixel-centre samples)."""
    n_points: int = 20000
    """Surface samples P of the canonical object."""
    profile: Literal["ease", "linear"] = "ease"
    """Opening profile: cosine ease-in/out (still ends) or linear; both are 0.5 at t = (T − 1) / 2."""


@dataclass(frozen=True)
class ArticulatedObject:
    """An articulated object in its frame-0 (canonical) state with its ground-truth motion.

    Part 0 is the static base; parts 1… move.

    Attributes:
        meshes: K trimesh meshes, world metres, frame-0 state.
        names: K part names.
        joint_types: K of ``fixed`` | ``revolute`` | ``prismatic``.
        axes: (K, 3) unit joint axes, world at frame 0 (zeros for fixed parts).
        pivots: (K, 3) a point on each axis, world at frame 0.
        transforms: (K, T, 4, 4) float64 canonical → world at frame t; identity at t = 0.
        states: (K, T) float64 joint state per frame (radians or metres, the dataset's zero).
    """

    meshes: Sequence[Any]
    names: tuple[str, ...]
    joint_types: tuple[str, ...]
    axes: np.ndarray
    pivots: np.ndarray
    transforms: np.ndarray
    states: np.ndarray


def sample_rng(sample_id: str, salt: int = 0) -> np.random.Generator:
    """A generator seeded by the sample id (CRC-32) and ``salt``: the same id draws the same values."""
    return np.random.default_rng([zlib.crc32(sample_id.encode()), salt])


def opening_fraction(n_frames: int, profile: str = "ease") -> np.ndarray:
    """(T,) fraction of the start → end motion at each frame: 0 at t = 0, 1 at t = T − 1.

    ``ease``: ``0.5 − 0.5 cos(π t / (T − 1))`` (zero velocity at both ends); ``linear``: ``t / (T − 1)``.
    Both are exactly 0.5 at the middle frame of an odd T.
    """
    if n_frames < 2:
        raise ValueError(f"n_frames must be at least 2, got {n_frames}")
    x = np.arange(n_frames, dtype=np.float64) / (n_frames - 1)
    if profile == "linear":
        return x
    if profile == "ease":
        return 0.5 - 0.5 * np.cos(np.pi * x)
    raise ValueError(f"unknown opening profile '{profile}' (ease, linear)")


def resize_intrinsics(K: np.ndarray, width: int, height: int, max_size: int) -> tuple[np.ndarray, int, int]:
    """Scale a camera down so that its longest side is at most ``max_size`` pixels.

    With integer pixel centres a pixel edge sits at ``c − 0.5``; scaling the image by ``s`` maps image
    coordinate ``u`` to ``s (u + 0.5) − 0.5``, so ``f' = s f`` and ``c' = s (c + 0.5) − 0.5``.

    Args:
        K: (3, 3) intrinsics in pixels (integer pixel centres).
        width: W in pixels.
        height: H in pixels.
        max_size: the largest allowed side.

    Returns:
        (K', W', H'); the inputs unchanged when the image is already small enough.
    """
    scale = max_size / max(width, height)
    if scale >= 1.0:
        return np.asarray(K, np.float64).copy(), int(width), int(height)
    new_w, new_h = max(1, round(width * scale)), max(1, round(height * scale))
    sx, sy = new_w / width, new_h / height
    out = np.asarray(K, np.float64).copy()
    out[0, 0], out[0, 1], out[1, 1] = K[0, 0] * sx, K[0, 1] * sx, K[1, 1] * sy
    out[0, 2] = sx * (K[0, 2] + 0.5) - 0.5
    out[1, 2] = sy * (K[1, 2] + 0.5) - 0.5
    return out, new_w, new_h


def _as_trimesh(mesh: Any) -> Any:
    import trimesh

    return trimesh.Trimesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces), process=False)


def choose_view(obj: ArticulatedObject, cameras: Sequence[Any], size: int = 48) -> int:
    """The camera from which every moving part stays best visible through the motion.

    Each candidate renders part labels at about ``size`` pixels (one sample per pixel) at the first,
    middle and last frame. Score: first, whether every vertex of every frame projects into the image in
    front of the camera (the whole motion in view); then the smallest pixel count of any moving part in
    any of the three frames; then the object's pixel count. Ties go to the earlier camera.

    Args:
        obj: the object and its motion.
        cameras: candidate :class:`~arthoi_bench.render.raycast.PinholeCamera` objects.
        size: longest side of the low-resolution test renders.

    Returns:
        The index of the best camera.
    """
    from arthoi_bench.render.raycast import PinholeCamera, RenderPart, SceneRenderer
    from arthoi_bench.render.texture import ProceduralTexture

    n_frames = obj.transforms.shape[1]
    frames = sorted({0, (n_frames - 1) // 2, n_frames - 1})
    meshes = [_as_trimesh(m) for m in obj.meshes]
    flat = ProceduralTexture(seed=0)
    moving = [k for k, kind in enumerate(obj.joint_types) if kind != "fixed"] or list(range(len(meshes)))
    best: tuple | None = None
    best_index = 0
    for index, camera in enumerate(cameras):
        K, width, height = resize_intrinsics(camera.K, camera.width, camera.height, size)
        small = PinholeCamera(K, camera.world2cam, width, height)
        inside = True
        for t in frames:
            for mesh, transform in zip(meshes, obj.transforms[:, t], strict=True):
                uv, z = small.project(mesh.vertices @ transform[:3, :3].T + transform[:3, 3])
                inside &= bool(
                    (z > 0).all()
                    and (uv >= -0.5).all()
                    and (uv[:, 0] <= width - 0.5).all()
                    and (uv[:, 1] <= height - 0.5).all()
                )
        renderer = SceneRenderer(
            [RenderPart(m, flat, k + 1) for k, m in enumerate(meshes)], small, supersample=1, num_threads=1
        )
        counts = np.array(
            [np.bincount(renderer.render(list(obj.transforms[:, t])).labels.ravel(), minlength=256)
             for t in frames]
        )  # fmt: skip
        score = (inside, int(counts[:, [k + 1 for k in moving]].min()), int(counts[:, 1:].sum()))
        if best is None or score > best:
            best, best_index = score, index
    return best_index


def render_articulated_sample(
    sample_id: str,
    obj: ArticulatedObject,
    camera: Any,
    config: VideoConfig,
    where: str,
    prompt: str = "",
    provenance: Mapping[str, Any] | None = None,
) -> Sample:
    """Render the object's motion from a fixed camera into a :class:`Sample` with ground truth.

    Args:
        sample_id: the sample id (also seeds the textures and the surface sampling).
        obj: the object in its frame-0 state and its per-frame part transforms (T = ``config.n_frames``).
        camera: a :class:`~arthoi_bench.render.raycast.PinholeCamera` (already at the output size).
        config: rendering settings.
        where: what to name in errors (the scene folder or file).
        prompt: the sample's text.
        provenance: where the sample comes from.

    Returns:
        The sample: video (T, H, W, 3), object mask = rendered labels > 0, the canonical object with
        procedural colours, and ground truth (depth, part masks 1 + k, part transforms, joints, labels).

    Raises:
        DatasetError: the object leaves no pixel in some frame (a degenerate mesh or camera), naming
            ``where``.
    """
    from arthoi_bench.datasets.synth_artic.generator import canonical_geometry, part_textures
    from arthoi_bench.render.raycast import RenderPart, SceneRenderer

    n_parts, n_frames = obj.transforms.shape[:2]
    rng = sample_rng(sample_id)
    meshes = [_as_trimesh(m) for m in obj.meshes]
    centre = np.concatenate([m.vertices for m in meshes]).mean(axis=0)
    distance = float(np.linalg.norm(camera.world2cam[:3, :3] @ centre + camera.world2cam[:3, 3]))
    parts = [types.SimpleNamespace(base_color=rng.uniform(0.25, 0.75, 3)) for _ in range(n_parts)]
    textures = part_textures(parts, rng, distance / float(camera.K[0, 0]))
    renderer = SceneRenderer(
        [RenderPart(m, tex, k + 1) for k, (m, tex) in enumerate(zip(meshes, textures, strict=True))],
        camera,
        supersample=config.supersample,
    )
    shape = (n_frames, camera.height, camera.width)
    rgb = np.empty(shape + (3,), np.uint8)
    labels = np.empty(shape, np.uint8)
    depth = np.empty(shape, np.float32)
    for t in range(n_frames):
        out = renderer.render(list(obj.transforms[:, t]))
        rgb[t], labels[t], depth[t] = out.rgb, out.labels, out.depth
    geometry = canonical_geometry(meshes, textures, config.n_points, rng)
    canonical = CanonicalObject(
        vertices=np.asarray(geometry["mesh_vertices"], np.float32),
        faces=np.asarray(geometry["mesh_faces"], np.int32),
        vertex_colors=geometry["mesh_colors"],
        points=np.asarray(geometry["points"], np.float32),
        point_colors=geometry["point_colors"],
        point_normals=np.asarray(geometry["point_normals"], np.float32),
    )
    ground_truth = GroundTruth(
        depth=depth,
        part_masks=labels,
        part_transforms=np.asarray(obj.transforms, np.float64),
        joint_types=tuple(obj.joint_types),
        joint_axes=np.asarray(obj.axes, np.float64),
        joint_pivots=np.asarray(obj.pivots, np.float64),
        joint_states=np.asarray(obj.states, np.float64),
        point_part_labels=geometry["point_part_labels"],
        vertex_part_labels=geometry["vertex_part_labels"],
        part_names=tuple(obj.names),
    )
    floor = float(min(m.vertices[:, 2].min() for m in meshes))
    try:
        return Sample(
            id=sample_id,
            video=rgb,
            fps=float(config.fps),
            camera=Camera(
                np.asarray(camera.K, np.float64),
                np.asarray(camera.world2cam, np.float64),
                camera.width,
                camera.height,
            ),
            masks=Masks(object=labels > 0),
            canonical_object=canonical,
            prompt=prompt,
            scene=Scene(floor_height=floor),
            ground_truth=ground_truth,
            provenance=dict(provenance or {}),
        )
    except ValidationError as exc:
        raise DatasetError(f"{where}: {exc}") from None
