"""Seeded generator of synth-hoi: an Anny human opening an articulated object, with GT and a pose prior.

Per sample (``np.random.default_rng([seed, index])``, the object's own draws from
``default_rng([seed, index, 1])``):

1. an adult phenotype (:func:`~arthoi_bench.datasets.synth_hoi.motion.draw_phenotype`) and its idle
   pose on the floor;
2. the object (:mod:`~arthoi_bench.datasets.synth_hoi.objects`), on a stand when its grasp point is low;
3. the interaction and its motion, solved by IK (:mod:`~arthoi_bench.datasets.synth_hoi.motion`);
4. a static camera (:func:`choose_camera`) from which the moving part, the grasping hand and the body
   are best visible, far enough for human and object to stay in view;
5. the frames, ray cast (Embree, :class:`~arthoi_bench.render.raycast.SceneRenderer`) with the body as
   a per-frame world mesh: RGB (2×2 supersampled), depth and labels (0 background and floor, 1 + k
   part k, :data:`~arthoi_bench.datasets.synth_hoi.storage.HUMAN_LABEL` (255) the human);
6. ground truth (part transforms, joint states, Anny parameters, contact frames) and the pose prior
   (:mod:`~arthoi_bench.datasets.synth_hoi.prior`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.datasets.synth_hoi.motion import ScenarioConfig
from arthoi_bench.datasets.synth_hoi.prior import PriorErrorConfig
from arthoi_bench.datasets.synth_hoi.storage import FORMAT_VERSION, HUMAN_LABEL, write_hoi_sample

NAME = "synth-hoi"
#: Bump whenever generation changes what a seed produces: a cached set of another version is regenerated.
GENERATOR_VERSION = "1"
_FLOOR_LABEL = 253  # the floor's label while rendering; stored as 0 (background)

#: The default set: every asset once, the door, fridge and drawer kinds twice (other draws).
DEFAULT_ASSETS: tuple[str, ...] = (
    "proc-door",
    "proc-fridge",
    "kitchen-microwave",
    "proc-cabinet",
    "proc-drawer",
    "proc-microwave",
    "metaworld-drawer",
    "proc-door",
    "proc-fridge",
)

PROMPTS = {
    "door": "The person is opening the door.",
    "fridge": "The person is opening the fridge.",
    "cabinet": "The person is opening the cabinet.",
    "drawer": "The person is opening the drawer.",
    "microwave": "The person is opening the microwave.",
}


@dataclass(frozen=True)
class SynthHOIConfig:
    """Generation settings (part of the set's identity: stored in the manifest)."""

    width: int = 192
    """Image width, pixels (synth-artic's default)."""
    height: int = 144
    """Image height, pixels."""
    fps: float = 30.0
    """Frames per second."""
    min_frames: int = 60
    """Fewest frames of a sample (the drawn length; the phases may add a few)."""
    max_frames: int = 90
    """Most frames of a sample."""
    supersample: int = 2
    """Colour samples per pixel along each axis."""
    n_points: int = 20000
    """Canonical surface samples of the object."""
    assets: tuple[str, ...] = DEFAULT_ASSETS
    """One sample per entry, in order."""
    scenario: ScenarioConfig = ScenarioConfig()
    """The interaction scenario."""
    prior: PriorErrorConfig = PriorErrorConfig()
    """The error model of the pose prior."""


def idle_body(
    body, skeleton, phenotype: np.ndarray, scenario: ScenarioConfig
) -> tuple[float, float, np.ndarray]:
    """Pelvis height that puts the idle soles on the floor, the shoulder height, idle vertices (V, 3).

    The vertices have the pelvis at the origin and heading 0.
    """
    import torch

    from arthoi_bench.body import JOINT_INDEX
    from arthoi_bench.datasets.synth_hoi.motion import idle_pose

    zero = torch.zeros(1, 3, dtype=torch.float64)
    with torch.no_grad():
        rest = skeleton.joints(zero, zero, torch.zeros(1, 21, 3, dtype=torch.float64))[0].numpy()
    pose = idle_pose(scenario, rest)[None]
    params = {"transl": np.zeros((1, 3)), "global_orient": np.zeros((1, 3)), "pose": pose}
    vertices, joints = body.forward(params, {"phenotype": phenotype})
    pelvis_height = float(-vertices[0, :, 2].min())
    shoulder = pelvis_height + float(joints[0, JOINT_INDEX["left_shoulder"], 2])
    return pelvis_height, shoulder, vertices[0]


def _points_of_interest(obj, openings: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """World points that must stay in view: object vertices at three openings, body vertices over time."""
    pts = [obj.asset.parts[0].mesh.vertices]
    for q in (openings.min(), openings.max(), openings[len(openings) // 2]):
        pts.append(obj.asset.posed_mesh(1, float(q)).vertices)
    pts.append(vertices[:: max(1, len(vertices) // 12), ::7].reshape(-1, 3))
    return np.concatenate(pts)


def _visible(intersector, eye: np.ndarray, points: np.ndarray, tolerance: float = 0.01) -> np.ndarray:
    """Whether each point is the first surface its camera ray meets (within ``tolerance`` metres)."""
    directions = points - eye
    distance = np.linalg.norm(directions, axis=1)
    directions /= distance[:, None]
    locations, ray_index, _ = intersector.intersects_location(
        np.broadcast_to(eye, points.shape), directions, multiple_hits=False
    )
    first = np.full(len(points), np.inf)
    first[ray_index] = np.linalg.norm(locations - eye, axis=1)
    return first >= distance - tolerance


def choose_camera(
    obj,
    openings: np.ndarray,
    vertices: np.ndarray,
    faces: np.ndarray,
    hand_vertices: np.ndarray,
    contact: np.ndarray,
    heading: np.ndarray,
    rng: np.random.Generator,
    config: SynthHOIConfig,
):
    """A static camera looking at the interaction, human and object in view.

    Ten azimuths (±15°, ±30°, ±45°, ±60°, ±75° from the object's front, jittered by U(−5°, 5°)) at one
    elevation U(10°, 25°) are scored by ray casting five contact frames: the visible fraction of
    moving-part surface points facing the camera, plus half the visible fraction of the grasping hand's
    vertices, plus a quarter of the visible body vertices, plus a fifth of |sin| of the angle between
    the body's heading and the view (a side view of the person beats a view of the back). The best is
    placed at the smallest distance that keeps every object and body vertex 4 % inside the image
    border; horizontal field of view U(45°, 60°).

    Args:
        obj: the :class:`~arthoi_bench.datasets.synth_hoi.objects.HOIObject`.
        openings: (T,) joint states.
        vertices: (T, V, 3) body vertices, world metres.
        faces: (F, 3) body triangles.
        hand_vertices: indices of the grasping hand's vertices.
        contact: (T,) bool contact frames.
        heading: (T,) the body's heading ψ per frame (it faces (sin ψ, −cos ψ, 0)), radians.
        rng: randomness source.
        config: image size.

    Returns:
        The :class:`~arthoi_bench.render.raycast.PinholeCamera`.
    """
    import trimesh

    from arthoi_bench.render.raycast import PinholeCamera, intrinsics_from_fov, look_at

    n_frames = len(openings)
    points = _points_of_interest(obj, openings, vertices)
    low, high = points.min(0), points.max(0)
    centre = 0.5 * (low + high)
    azimuths = np.deg2rad(np.array([-75, -60, -45, -30, -15, 15, 30, 45, 60, 75]) + rng.uniform(-5, 5, 10))
    elevation = np.deg2rad(rng.uniform(10.0, 25.0))
    fov_x = rng.uniform(np.deg2rad(45), np.deg2rad(60))
    held = np.flatnonzero(contact)
    frames = (
        np.unique(np.linspace(held[0], held[-1], 5).round().astype(int)) if len(held) else [n_frames // 2]
    )
    part_samples, face_index = trimesh.sample.sample_surface(obj.part.mesh, 400, seed=0)
    part_normals = obj.part.mesh.face_normals[face_index]
    scenes = []
    for t in frames:
        closed2open = obj.asset.part_transform(1, float(openings[t]))
        mesh = trimesh.util.concatenate(
            [
                obj.asset.parts[0].mesh,
                obj.asset.posed_mesh(1, float(openings[t])),
                trimesh.Trimesh(vertices[t], faces, process=False),
            ]
        )
        pts = part_samples @ closed2open[:3, :3].T + closed2open[:3, 3]
        scenes.append(
            (t, trimesh.ray.ray_pyembree.RayMeshIntersector(mesh), pts, part_normals @ closed2open[:3, :3].T)
        )
    radius = 0.5 * np.linalg.norm(high - low)
    scores = []
    for azimuth in azimuths:
        direction = np.array(
            [np.sin(azimuth) * np.cos(elevation), -np.cos(azimuth) * np.cos(elevation), np.sin(elevation)]
        )
        eye = centre + 3.0 * radius * direction
        score = 0.0
        for t, intersector, pts, normals in scenes:
            facing = ((eye - pts) * normals).sum(1) > 0
            part_visible = _visible(intersector, eye, pts) & facing
            hands = _visible(intersector, eye, vertices[t, hand_vertices[::8]])
            body = _visible(intersector, eye, vertices[t, ::50])
            forward = np.array([np.sin(heading[t]), -np.cos(heading[t])])
            side = abs(forward[0] * direction[1] - forward[1] * direction[0]) / np.linalg.norm(direction[:2])
            score += part_visible.mean() + 0.5 * hands.mean() + 0.25 * body.mean() + 0.2 * side
        scores.append(score / len(scenes))
    azimuth = azimuths[int(np.argmax(scores))]
    direction = np.array(
        [np.sin(azimuth) * np.cos(elevation), -np.cos(azimuth) * np.cos(elevation), np.sin(elevation)]
    )
    K = intrinsics_from_fov(config.width, config.height, fov_x)
    margin = 0.04

    def inside(distance: float) -> bool:
        camera = PinholeCamera(K, look_at(centre + distance * direction, centre), config.width, config.height)
        uv, z = camera.project(points)
        return bool(
            (z > 0.1).all()
            & (uv[:, 0] >= margin * config.width).all()
            & (uv[:, 0] <= (1 - margin) * config.width - 1).all()
            & (uv[:, 1] >= margin * config.height).all()
            & (uv[:, 1] <= (1 - margin) * config.height - 1).all()
        )

    near, far = 0.5 * radius, 3.0 * radius
    while not inside(far):
        far *= 1.5
    for _ in range(30):
        middle = 0.5 * (near + far)
        near, far = (near, middle) if inside(middle) else (middle, far)
    eye = centre + far * direction
    return PinholeCamera(K, look_at(eye, centre), config.width, config.height), far


@dataclass(frozen=True, eq=False)
class SampleSetup:
    """The first draws of a sample: body, object and length (cheap; the rest of the sample follows).

    Attributes:
        body: the Anny body model; skeleton: its skeleton for ``phenotype``.
        phenotype: (6,) the drawn phenotype.
        pelvis_height: idle pelvis height above the floor, metres.
        idle_vertices: (V, 3) idle body, pelvis at the origin, heading 0.
        obj: the :class:`~arthoi_bench.datasets.synth_hoi.objects.HOIObject`.
        n_frames: the drawn length (the timeline may add a few frames).
        rng: the sample's generator, advanced past these draws.
    """

    body: Any
    skeleton: Any
    phenotype: np.ndarray
    pelvis_height: float
    idle_vertices: np.ndarray
    obj: Any
    n_frames: int
    rng: np.random.Generator


def draw_setup(index: int, asset_name: str, seed: int, config: SynthHOIConfig) -> SampleSetup:
    """Phenotype, idle body, object and length of sample ``index`` (first draws of :func:`build_sample`)."""
    from arthoi_bench.body.anny_model import AnnyBody
    from arthoi_bench.datasets.synth_hoi.motion import draw_phenotype
    from arthoi_bench.datasets.synth_hoi.objects import load_hoi_object
    from arthoi_bench.datasets.synth_hoi.skeleton import AnnySkeleton

    rng = np.random.default_rng([seed, index])
    body = AnnyBody()
    phenotype = draw_phenotype(rng)
    skeleton = AnnySkeleton(body, phenotype)
    pelvis_height, shoulder_height, idle_vertices = idle_body(body, skeleton, phenotype, config.scenario)
    obj = load_hoi_object(asset_name, np.random.default_rng([seed, index, 1]), shoulder_height)
    n_frames = int(rng.integers(config.min_frames, config.max_frames + 1))
    return SampleSetup(body, skeleton, phenotype, pelvis_height, idle_vertices, obj, n_frames, rng)


def build_sample(
    index: int, asset_name: str, seed: int, config: SynthHOIConfig, render_threads: int | None = None
) -> dict[str, Any]:
    """Draw, solve and render one sample; returns what :func:`write_hoi_sample` stores, and timings.

    Args:
        index: sample index in the set (seeds its generator with ``seed``).
        asset_name: one of :data:`~arthoi_bench.datasets.synth_hoi.objects.HOI_ASSETS`.
        seed: set seed.
        config: generation settings.
        render_threads: ray-casting threads (default: the renderer's, up to two).
    """
    import trimesh

    from arthoi_bench.body import FOOT_JOINTS, JOINT_INDEX
    from arthoi_bench.datasets.synth_artic.generator import ConstantColor, canonical_geometry, part_textures
    from arthoi_bench.datasets.synth_hoi.appearance import human_vertex_colors
    from arthoi_bench.datasets.synth_hoi.motion import idle_outlines, solve_motion
    from arthoi_bench.datasets.synth_hoi.prior import corrupt_motion, foot_contacts_from_joints
    from arthoi_bench.render.raycast import RenderPart, SceneRenderer, WorldMesh

    timings: dict[str, float] = {}
    clock = time.perf_counter()
    setup = draw_setup(index, asset_name, seed, config)
    body, skeleton, phenotype, obj, rng = setup.body, setup.skeleton, setup.phenotype, setup.obj, setup.rng
    idle_vertices = setup.idle_vertices
    sets = body.vertex_sets()
    outlines = idle_outlines(idle_vertices, (sets["left_foot"], sets["right_foot"]))
    motion = solve_motion(
        obj, skeleton, phenotype, setup.pelvis_height, outlines, setup.n_frames, rng, config.scenario
    )
    timings["motion"] = time.perf_counter() - clock
    params = {"transl": motion.transl, "global_orient": motion.global_orient, "pose": motion.pose}
    vertices, joints = body.forward(params, {"phenotype": phenotype})
    faces = body.faces()
    openings = motion.timeline.openings
    n_frames = len(openings)
    hand = motion.plan.hand
    contact = (
        np.linalg.norm(joints[:, JOINT_INDEX[f"{hand}_middle1"]] - motion.grasp_points, axis=1)
        < config.scenario.contact_threshold_m
    )
    clock = time.perf_counter()
    hand_vertices = body.vertex_sets()[f"{hand}_hand"]
    camera, distance = choose_camera(
        obj, openings, vertices, faces, hand_vertices, contact, motion.global_orient[:, 2], rng, config
    )
    timings["camera"] = time.perf_counter() - clock
    metres_per_pixel = distance / camera.K[0, 0]

    # Object: canonical = frame 0 = closed, so part transforms are the closed → open motions.
    n_parts = len(obj.asset.parts)
    transforms = np.stack(
        [
            np.stack([obj.asset.part_transform(k, openings[t] if k else 0.0) for t in range(n_frames)])
            for k in range(n_parts)
        ]
    )
    canonical_meshes = [obj.asset.posed_mesh(k, 0.0) for k in range(n_parts)]
    textures = part_textures(obj.asset.parts, rng, metres_per_pixel)
    floor = trimesh.creation.box(extents=[14.0, 14.0, 0.02])
    floor.apply_translation([camera.center[0] * 0.5, camera.center[1] * 0.5, -0.01])
    floor_color = rng.uniform(0.35, 0.55) * np.ones(3) + rng.uniform(-0.03, 0.03, 3)
    human_colors = human_vertex_colors(body, idle_vertices, rng)
    parts = [
        RenderPart(m, tex, k + 1) for k, (m, tex) in enumerate(zip(canonical_meshes, textures, strict=True))
    ]
    renderer = SceneRenderer(
        parts + [RenderPart(floor, ConstantColor(floor_color), _FLOOR_LABEL)],
        camera,
        supersample=config.supersample,
        num_threads=render_threads,
    )
    clock = time.perf_counter()
    rgb = np.empty((n_frames, config.height, config.width, 3), np.uint8)
    labels = np.empty((n_frames, config.height, config.width), np.uint8)
    depth = np.empty((n_frames, config.height, config.width), np.float32)
    for t in range(n_frames):
        out = renderer.render(
            [*transforms[:, t], np.eye(4)],
            world_meshes=[WorldMesh(vertices[t], faces, human_colors, HUMAN_LABEL)],
        )
        rgb[t], depth[t] = out.rgb, out.depth
        labels[t] = np.where(out.labels == _FLOOR_LABEL, 0, out.labels)
    timings["render"] = time.perf_counter() - clock
    geometry = canonical_geometry(canonical_meshes, textures, config.n_points, rng)

    # Pose prior.
    clock = time.perf_counter()
    idle_heights = joints[0, [JOINT_INDEX[name] for name in FOOT_JOINTS], 2]  # frame 0 stands idle
    gt_feet = foot_contacts_from_joints(joints, idle_heights, config.fps, config.prior)
    prior = corrupt_motion(
        skeleton, motion.transl, motion.global_orient, motion.pose, phenotype, contact, hand,
        camera.world2cam, gt_feet, rng, config.prior,
    )  # fmt: skip
    timings["prior"] = time.perf_counter() - clock
    category = obj.asset.category
    meta = {
        "id": f"{index:02d}-{asset_name}",
        "fps": config.fps,
        "prompt": PROMPTS[category],
        "camera": {"K": camera.K.tolist(), "world2cam": camera.world2cam.tolist()},
        "scene": {"floor_height": 0.0},
        "parts": [
            {
                "name": p.name,
                "joint_type": p.joint_type,
                "axis": p.axis.tolist(),
                "pivot": p.pivot.tolist(),
                "open_range": float(p.open_range),
            }
            for p in obj.asset.parts
        ],
        "human": {
            "body_model": "anny",
            "label": HUMAN_LABEL,
            "hand": hand,
            "phases": {
                "reach_start": motion.timeline.reach_start,
                "grasp": motion.timeline.grasp,
                "move_start": motion.timeline.move_start,
                "move_end": motion.timeline.move_end,
                "release": motion.timeline.release,
                "idle_again": motion.timeline.idle_again,
            },
        },
        "provenance": {
            "dataset": NAME,
            "generator_version": GENERATOR_VERSION,
            "seed": seed,
            "index": index,
            "asset": obj.asset.name,
            "category": category,
            "source": obj.asset.source,
            "stand_height_m": round(obj.stand_height, 4),
        },
    }
    return {
        "meta": meta,
        "rgb": rgb,
        "labels": labels,
        "depth": depth,
        **{k: geometry[k] for k in ("mesh_vertices", "mesh_faces", "mesh_colors", "points", "point_colors")},
        "point_normals": geometry["point_normals"],
        "ground_truth": {
            "part_transforms": transforms,
            "joint_states": np.stack([np.zeros(n_frames), openings]),
            "point_part_labels": geometry["point_part_labels"],
            "vertex_part_labels": geometry["vertex_part_labels"],
            "contact_frames": contact,
            "grasp_points": motion.grasp_points,
            "middle1_targets": motion.middle1_targets,
            "wrist_targets": motion.wrist_targets,
            "foot_contacts": gt_feet,
            "prior_depth_error": np.float64(prior.depth_error),
            "prior_hand_offset": prior.hand_offset,
        },
        "human_motion": {**params, "phenotype": phenotype},
        "pose_prior": {
            "transl": prior.transl,
            "global_orient": prior.global_orient,
            "pose": prior.pose,
            "phenotype": prior.phenotype,
            "foot_contacts": prior.foot_contacts,
        },
        "timings": timings,
    }


def _write_one(job: tuple[int, str, int, SynthHOIConfig, Path, int | None]) -> dict[str, Any]:
    import torch
    from threadpoolctl import threadpool_limits

    index, asset_name, seed, config, folder, render_threads = job
    start = time.perf_counter()
    torch.set_num_threads(1)  # the IK's small tensors gain nothing from threads; a second worker does
    with threadpool_limits(limits=1):
        data = build_sample(index, asset_name, seed, config, render_threads)
    meta = data.pop("meta")
    timings = data.pop("timings")
    write_hoi_sample(folder / meta["id"], meta, **data)
    digest = hashlib.sha256()
    for name in (
        "meta.json",
        "ground_truth.npz",
        "canonical_points.npz",
        "human_motion.npz",
        "pose_prior.npz",
    ):
        digest.update((folder / meta["id"] / name).read_bytes())
    return {
        "entry": {
            "id": meta["id"],
            "digest": digest.hexdigest()[:16],
            "asset": asset_name,
            "category": meta["provenance"]["category"],
            "n_frames": int(data["rgb"].shape[0]),
        },
        "seconds": {
            "total": round(time.perf_counter() - start, 1),
            **{k: round(v, 1) for k, v in timings.items()},
        },
    }


def is_complete(folder: Path, config: SynthHOIConfig | None = None) -> bool:
    """Whether ``folder`` holds a complete set of the current versions (and of ``config``, if given)."""
    from arthoi_bench.datasets.synth_artic.generator import manifest_is_current

    return manifest_is_current(folder, config, GENERATOR_VERSION, FORMAT_VERSION)


def generate_set(
    root: Path,
    seed: int,
    name: str = NAME,
    config: SynthHOIConfig = SynthHOIConfig(),
    show_progress: bool = True,
    force: bool = False,
    workers: int | None = None,
) -> Path:
    """Generate a set into ``<root>/<name>/seed-<seed>`` unless a complete one is cached there.

    Written into a temporary sibling folder and renamed into place when complete. Per-sample generation
    times go to the manifest's ``sample_seconds`` (outside the digest, which identifies the data).

    Args:
        root: data root.
        seed: set seed.
        name: dataset name (folder).
        config: generation settings.
        show_progress: progress bar on stderr.
        force: regenerate even when a complete set is cached.
        workers: processes (default: one per core, at most two: each holds an Anny model, about 1.5 GB).

    Returns:
        The set folder.
    """
    from arthoi_bench.datasets.synth_artic.storage import set_folder, write_set

    folder = set_folder(root, name, seed)
    if is_complete(folder, config) and not force:
        return folder
    workers = max(1, min(workers or min(2, os.cpu_count() or 1), len(config.assets)))

    def make_jobs(partial: Path, render_threads: int | None) -> list[tuple]:
        return [(i, asset, seed, config, partial, render_threads) for i, asset in enumerate(config.assets)]

    def manifest(results: list[dict[str, Any]], seconds: float) -> dict[str, Any]:
        return {
            "dataset": name,
            "format_version": FORMAT_VERSION,
            "generator_version": GENERATOR_VERSION,
            "seed": seed,
            "config": dataclasses.asdict(config),
            "samples": [r["entry"] for r in results],
            "generation_seconds": seconds,
            "sample_seconds": {r["entry"]["id"]: r["seconds"] for r in results},
        }

    description = f"synth {name} seed {seed}"
    return write_set(folder, make_jobs, _write_one, workers, manifest, description, show_progress)
