"""Seeded generator of monocular videos of articulated objects with ground truth (synth-artic).

Each sample: one asset (real MJCF assets from Meta-World and the Gymnasium-Robotics kitchen, or a
procedural one) standing on a textured floor, a fixed camera on the side from which the moving parts
stay visible, and each moving part opening with an eased profile (ease-in/out, sometimes pausing
half-way; the two doors of a two-door cabinet start at different times). Surfaces carry a band-limited
procedural texture in part-local coordinates, so it moves with the part and a point tracker can
follow it. Frames are ray cast (Embree) with 2×2 supersampling.

Everything random is drawn from ``np.random.default_rng([seed, sample_index])``: the same seed gives
the same set, other seeds give other, equally valid sets (other cameras, profiles, colours, textures
and procedural dimensions).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.datasets.synth_artic.assets import list_assets
from arthoi_bench.datasets.synth_artic.storage import FORMAT_VERSION, write_sample

#: Bump whenever generation changes what a seed produces: a cached set of another version is regenerated.
#: "2": cameras on the hinge side (docs/datasets.md); some "1" sets on disk predate that rule.
GENERATOR_VERSION = "2"

#: The default set: every real asset and every procedural kind once (12 samples).
DEFAULT_ASSETS: tuple[str, ...] = tuple(list_assets())

PROMPTS = {
    "door": "A door swings open.",
    "drawer": "A drawer slides open.",
    "laptop": "A laptop lid opens.",
    "microwave": "A microwave door opens.",
    "fridge": "A fridge door opens.",
    "cabinet": "A cabinet door opens.",
    "two_door_cabinet": "Both doors of a cabinet open.",
    "slide_cabinet": "A sliding cabinet door opens.",
}

MAX_REVOLUTE_OPENING = np.deg2rad(100.0)  # beyond this a door leaf turns edge-on to most cameras
MAX_TWO_DOOR_OPENING = np.deg2rad(70.0)  # one camera must see both leaves' outer faces


@dataclass(frozen=True)
class SynthConfig:
    """Generation settings (part of the set's identity: stored in the manifest)."""

    width: int = 192
    height: int = 144
    fps: float = 30.0
    min_frames: int = 60
    max_frames: int = 120
    supersample: int = 2
    n_points: int = 20000
    assets: tuple[str, ...] = DEFAULT_ASSETS


def opening_profile(n_frames: int, rng: np.random.Generator, delay: int = 0) -> np.ndarray:
    """A natural opening profile in [0, 1]: a still start, eased motion, maybe a pause, a still end.

    Args:
        n_frames: T.
        rng: randomness source.
        delay: extra still frames at the start (staggers several parts).

    Returns:
        (T,) monotone non-decreasing, 0 at t = 0 and 1 at the end.
    """
    start = int(rng.integers(4, 12)) + delay
    end = int(rng.integers(3, 10))
    pause = int(rng.integers(6, 16)) if rng.random() < 0.4 else 0
    moving = max(n_frames - start - end - pause, 8)
    ease = lambda x: 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))  # noqa: E731 - zero-velocity ends
    t = np.arange(n_frames, dtype=np.float64)
    if pause == 0:
        return ease((t - start) / moving)
    level = float(rng.uniform(0.35, 0.65))
    first = max(int(round(moving * level)), 3)
    second_start = start + first + pause
    profile = level * ease((t - start) / first)
    return np.where(
        t < second_start, profile, level + (1.0 - level) * ease((t - second_start) / (moving - first))
    )


def camera_direction(asset, rng: np.random.Generator) -> tuple[float, float]:
    """Azimuth (from the front, about +z) and elevation of a camera that keeps the moving parts visible.

    The surface a tracker follows is the one seen in frame 0, so the camera must keep it facing the
    camera through the whole opening. With a door's outer normal turning by θ and the camera turned by
    a from the front, the face stays visible while θ − a < 90° when the camera sits on the hinge side,
    but only while θ + a < 90° on the free-edge side: so side-hinged doors are viewed from the hinge
    side. A lid hinged at the back (laptop) turns its outer face backwards: it is viewed from behind
    and above, where it stays visible up to about 140°. Two-door cabinets are viewed nearly head-on;
    their openings are capped (see ``MAX_TWO_DOOR_OPENING``). Drawers are viewed from the front, raised.

    Returns:
        (azimuth, elevation) in radians.
    """
    deg = np.deg2rad
    first = asset.parts[1]
    vertical_hinge = first.joint_type == "revolute" and abs(first.axis[2]) > 0.9
    if vertical_hinge and asset.num_moving == 1:
        hinge_side = np.sign(first.pivot[0] - first.mesh.centroid[0]) or 1.0
        return hinge_side * rng.uniform(deg(20), deg(40)), rng.uniform(deg(12), deg(32))
    if first.joint_type == "revolute" and not vertical_hinge:
        return rng.choice([-1.0, 1.0]) * rng.uniform(deg(130), deg(165)), rng.uniform(deg(25), deg(45))
    if vertical_hinge:
        return rng.uniform(-deg(5), deg(5)), rng.uniform(deg(12), deg(30))
    return rng.choice([-1.0, 1.0]) * rng.uniform(deg(5), deg(30)), rng.uniform(deg(20), deg(40))


def _camera_for(asset, openings: np.ndarray, rng: np.random.Generator, config: SynthConfig):
    """Pick a camera that keeps the whole motion in view and the moving parts visible."""
    from arthoi_bench.render.raycast import PinholeCamera, intrinsics_from_fov, look_at

    corners = []
    for k in range(len(asset.parts)):
        for q in (openings[k].min(), openings[k].max(), openings[k][len(openings[k]) // 2]):
            corners.append(asset.posed_mesh(k, q).bounds)
    corners = np.concatenate(corners)
    low, high = corners.min(0), corners.max(0)
    centre = 0.5 * (low + high)
    radius = 0.5 * np.linalg.norm(high - low)
    azimuth, elevation = camera_direction(asset, rng)
    fov_x = rng.uniform(np.deg2rad(45), np.deg2rad(60))
    fov_y = 2 * np.arctan(np.tan(fov_x / 2) * config.height / config.width)
    distance = radius / np.sin(min(fov_x, fov_y) / 2) * rng.uniform(0.75, 0.9)
    # front is -y after placement; turn it by the azimuth about z.
    direction = np.array(
        [np.sin(azimuth) * np.cos(elevation), -np.cos(azimuth) * np.cos(elevation), np.sin(elevation)]
    )
    eye = centre + distance * direction
    K = intrinsics_from_fov(config.width, config.height, fov_x)
    return PinholeCamera(K, look_at(eye, centre), config.width, config.height), centre, distance


def build_sample(
    index: int, asset_name: str, seed: int, config: SynthConfig, render_threads: int | None = None
) -> dict[str, Any]:
    """Draw and render one sample; returns the arrays and metadata :func:`write_sample` stores."""
    import trimesh

    from arthoi_bench.datasets.synth_artic.assets import load_asset
    from arthoi_bench.render.raycast import RenderPart, SceneRenderer

    rng = np.random.default_rng([seed, index])
    asset = load_asset(asset_name, rng=np.random.default_rng([seed, index, 1]))
    n_frames = int(rng.integers(config.min_frames, config.max_frames + 1))
    n_parts = len(asset.parts)
    openings = np.zeros((n_parts, n_frames))
    for k in range(1, n_parts):
        part = asset.parts[k]
        limit = (
            min(part.open_range, MAX_REVOLUTE_OPENING) if part.joint_type == "revolute" else part.open_range
        )
        final = limit * rng.uniform(0.55, 0.9)
        delay = int(rng.integers(0, n_frames // 4)) if k > 1 else 0
        openings[k] = final * opening_profile(n_frames, rng, delay=delay)
    camera, centre, distance = _camera_for(asset, openings, rng, config)
    metres_per_pixel = distance / camera.K[0, 0]

    # Canonical = frame 0. Part transforms map canonical points to world at t.
    closed2canonical = [asset.part_transform(k, openings[k, 0]) for k in range(n_parts)]
    canonical_meshes = [asset.posed_mesh(k, openings[k, 0]) for k in range(n_parts)]
    transforms = np.stack(
        [
            np.stack(
                [
                    asset.part_transform(k, openings[k, t]) @ np.linalg.inv(closed2canonical[k])
                    for t in range(n_frames)
                ]
            )
            for k in range(n_parts)
        ]
    )
    textures = part_textures(asset.parts, rng, metres_per_pixel)
    floor = trimesh.creation.box(extents=[8.0, 8.0, 0.02])
    floor.apply_translation([centre[0], centre[1], -0.01])
    floor_color = rng.uniform(0.35, 0.55) * np.ones(3) + rng.uniform(-0.03, 0.03, 3)
    floor_texture = ConstantColor(floor_color)  # untextured: only the object needs trackable texture
    floor_label = 255
    parts = [
        RenderPart(mesh, tex, k + 1)
        for k, (mesh, tex) in enumerate(zip(canonical_meshes, textures, strict=True))
    ]
    renderer = SceneRenderer(
        parts + [RenderPart(floor, floor_texture, floor_label)],
        camera,
        supersample=config.supersample,
        num_threads=render_threads,
    )
    rgb = np.empty((n_frames, config.height, config.width, 3), np.uint8)
    labels = np.empty((n_frames, config.height, config.width), np.uint8)
    depth = np.empty((n_frames, config.height, config.width), np.float32)
    for t in range(n_frames):
        out = renderer.render([*transforms[:, t], np.eye(4)])
        rgb[t], depth[t] = out.rgb, out.depth
        labels[t] = np.where(out.labels == floor_label, 0, out.labels)

    geometry = canonical_geometry(canonical_meshes, textures, config.n_points, rng)
    meta = {
        "id": f"{index:02d}-{asset_name}",
        "fps": config.fps,
        "prompt": PROMPTS[asset.category],
        "camera": {"K": camera.K.tolist(), "world2cam": camera.world2cam.tolist()},
        "scene": {"floor_height": 0.0},
        "parts": [
            {
                "name": p.name,
                "joint_type": p.joint_type,
                "axis": p.axis.tolist(),
                "pivot": (closed2canonical[k][:3, :3] @ p.pivot + closed2canonical[k][:3, 3]).tolist(),
                "open_range": float(p.open_range),
            }
            for k, p in enumerate(asset.parts)
        ],
        "provenance": {
            "dataset": "synth-artic",
            "generator_version": GENERATOR_VERSION,
            "seed": seed,
            "index": index,
            "asset": asset.name,
            "category": asset.category,
            "source": asset.source,
        },
    }
    return {
        "meta": meta,
        "rgb": rgb,
        "labels": labels,
        "depth": depth,
        "mesh_vertices": geometry["mesh_vertices"],
        "mesh_faces": geometry["mesh_faces"],
        "mesh_colors": geometry["mesh_colors"],
        "points": geometry["points"],
        "point_colors": geometry["point_colors"],
        "point_normals": geometry["point_normals"],
        "ground_truth": {
            "part_transforms": transforms,
            "joint_states": openings,
            "point_part_labels": geometry["point_part_labels"],
            "vertex_part_labels": geometry["vertex_part_labels"],
        },
    }


def part_textures(parts, rng: np.random.Generator, metres_per_pixel: float) -> list:
    """One band-limited procedural texture per part, its colour near the part's base colour.

    The finest texture wave is about 4 pixels at the object's distance: sharp enough to track, no
    aliasing. Draws 4 values from ``rng`` per part, in part order.

    Args:
        parts: the asset's parts (``base_color`` (3,) in [0, 1]).
        rng: randomness source.
        metres_per_pixel: the image footprint of a pixel at the object's distance.

    Returns:
        :class:`~arthoi_bench.render.texture.ProceduralTexture` per part.
    """
    from arthoi_bench.render.texture import ProceduralTexture

    textures = []
    for part in parts:
        base = np.clip(0.28 + 0.5 * np.clip(part.base_color, 0, 1) + rng.uniform(-0.06, 0.06, 3), 0.2, 0.8)
        textures.append(
            ProceduralTexture(
                seed=int(rng.integers(2**31)),
                base_color=base,
                feature_scale=max(5.5 * metres_per_pixel, 0.01),
            )
        )
    return textures


def canonical_geometry(
    meshes: list, textures: list, n_points: int, rng: np.random.Generator
) -> dict[str, Any]:
    """The canonical object: coloured mesh and coloured surface samples (albedo, unshaded), part labels.

    Args:
        meshes: per part, its trimesh in the canonical (frame-0) state, world metres.
        textures: per part, a callable (N, 3) local points → (N, 3) RGB in [0, 1].
        n_points: surface samples P.
        rng: draws the sampling seed (one value).

    Returns:
        ``mesh_vertices`` (V, 3), ``mesh_faces`` (F, 3), ``mesh_colors`` (V, 3) uint8, ``points`` (P, 3),
        ``point_colors`` (P, 3) uint8, ``point_normals`` (P, 3), ``point_part_labels`` (P,) int16,
        ``vertex_part_labels`` (V,) int16.
    """
    import trimesh

    vertices = np.concatenate([m.vertices for m in meshes])
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets[:-1], strict=True)])
    vertex_labels = np.repeat(np.arange(len(meshes)), [len(m.vertices) for m in meshes])
    vertex_colors = np.concatenate(
        [_to_uint8(tex(m.vertices)) for m, tex in zip(meshes, textures, strict=True)]
    )
    combined = trimesh.Trimesh(vertices, faces, process=False)
    points, face_index = trimesh.sample.sample_surface(combined, n_points, seed=int(rng.integers(2**31)))
    point_labels = vertex_labels[faces[:, 0]][face_index]
    point_colors = np.empty((len(points), 3), np.uint8)
    for k, tex in enumerate(textures):
        sel = point_labels == k
        point_colors[sel] = _to_uint8(tex(points[sel]))
    return {
        "mesh_vertices": vertices,
        "mesh_faces": faces,
        "mesh_colors": vertex_colors,
        "points": points,
        "point_colors": point_colors,
        "point_normals": combined.face_normals[face_index],
        "point_part_labels": point_labels.astype(np.int16),
        "vertex_part_labels": vertex_labels.astype(np.int16),
    }


@dataclass(frozen=True)
class ConstantColor:
    """A texture of one colour: (N, 3) points → (N, 3) RGB ``color`` (in [0, 1])."""

    color: np.ndarray

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) copies of the colour."""
        return np.broadcast_to(self.color, points.shape)


def _to_uint8(colors: np.ndarray) -> np.ndarray:
    return np.round(np.clip(colors, 0, 1) * 255).astype(np.uint8)


def _write_one(job: tuple[int, str, int, SynthConfig, Path, int]) -> dict[str, Any]:
    from threadpoolctl import threadpool_limits

    index, asset_name, seed, config, folder, render_threads = job
    # BLAS threads fight the renderer's ray threads (and the other worker) for the cores: measured
    # 2.6x slower per sample with two workers and default BLAS threading, 1.1x with one BLAS thread.
    with threadpool_limits(limits=1):
        data = build_sample(index, asset_name, seed, config, render_threads=render_threads)
    meta = data.pop("meta")
    write_sample(folder / meta["id"], meta, **data)
    # Content digest of what defines the sample (camera, motion, geometry): other data, other digest.
    digest = hashlib.sha256()
    for name in ("meta.json", "ground_truth.npz", "canonical_points.npz"):
        digest.update((folder / meta["id"] / name).read_bytes())
    return {
        "id": meta["id"],
        "digest": digest.hexdigest()[:16],
        "asset": asset_name,
        "category": meta["provenance"]["category"],
        "n_frames": int(data["rgb"].shape[0]),
    }


def is_complete(folder: Path, config: SynthConfig | None = None) -> bool:
    """Whether ``folder`` holds a complete set of the current versions (and of ``config``, if given)."""
    return manifest_is_current(folder, config, GENERATOR_VERSION, FORMAT_VERSION)


def manifest_is_current(folder: Path, config: Any, generator_version: int, format_version: int) -> bool:
    """Whether ``folder/manifest.json`` records a finished set of these versions (and this config).

    Shared by the synthetic datasets' ``is_complete``: a missing or corrupt manifest, another config (a
    dataclass, compared as JSON) or another generator/format version all mean "regenerate".
    """
    from arthoi_bench.fileio import read_json

    path = Path(folder) / "manifest.json"
    if not path.is_file():
        return False
    try:
        manifest = read_json(path)
    except Exception:  # a corrupt manifest means an incomplete set: regenerate
        return False
    if config is not None and manifest.get("config") != json.loads(json.dumps(dataclasses.asdict(config))):
        return False
    versions = (manifest.get("generator_version"), manifest.get("format_version"))
    return versions == (generator_version, format_version)


def generate_set(
    root: Path,
    seed: int,
    name: str = "synth-artic",
    config: SynthConfig = SynthConfig(),
    show_progress: bool = True,
    force: bool = False,
    workers: int | None = None,
) -> Path:
    """Generate a set into ``<root>/<name>/seed-<seed>`` unless a complete one is cached there.

    The set is written into a temporary sibling folder and renamed into place when complete, so an
    interrupted generation never leaves a half set that looks valid.

    Args:
        root: data root.
        seed: set seed.
        name: dataset name (folder).
        config: generation settings.
        show_progress: progress bar on stderr.
        force: regenerate even when a complete set is cached.
        workers: processes (default: one per core).

    Returns:
        The set folder.
    """
    from arthoi_bench.datasets.synth_artic.storage import set_folder, write_set

    folder = set_folder(root, name, seed)
    if is_complete(folder, config) and not force:
        return folder
    workers = max(1, min(workers or os.cpu_count() or 1, len(config.assets)))

    def make_jobs(partial: Path, render_threads: int | None) -> list[tuple]:
        # One process per core; each renders and writes whole samples (the renderer's Python-side
        # shading is single-threaded, so processes scale where threads do not).
        return [(i, asset, seed, config, partial, render_threads) for i, asset in enumerate(config.assets)]

    def manifest(entries: list[dict[str, Any]], seconds: float) -> dict[str, Any]:
        return {
            "dataset": name,
            "format_version": FORMAT_VERSION,
            "generator_version": GENERATOR_VERSION,
            "seed": seed,
            "config": dataclasses.asdict(config),
            "samples": entries,
            "generation_seconds": seconds,
        }

    description = f"synth {name} seed {seed}"
    return write_set(folder, make_jobs, _write_one, workers, manifest, description, show_progress)
