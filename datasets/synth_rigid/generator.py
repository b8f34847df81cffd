"""Seeded generator of synth-rigid: an Anny human pushing or lifting a rigid object, with GT and a prior.

Per sample (``np.random.default_rng([seed, index])``, the object's own draws from
``default_rng([seed, index, 1])``), as synth-hoi's generator
(:mod:`arthoi_bench.datasets.synth_hoi.generator`) does it:

1. an adult phenotype and its idle pose on the floor (synth-hoi's);
2. the object (:mod:`~arthoi_bench.datasets.synth_rigid.objects`), sized to the person;
3. the push or lift and its motion, solved by synth-hoi's IK
   (:mod:`~arthoi_bench.datasets.synth_rigid.motion`);
4. synth-hoi's camera choice (:func:`~arthoi_bench.datasets.synth_hoi.generator.choose_camera`), the
   object as its "moving part" and the table (lift) as its static base;
5. the frames, ray cast as in synth-hoi: labels 0 background, floor and table, 2 the object (part 1;
   part 0 is an empty static base, see :mod:`~arthoi_bench.datasets.synth_rigid.storage`), 255 the human;
6. ground truth and the pose prior (synth-hoi's error model; the hand miss on the primary hand).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from arthoi_bench.datasets.synth_hoi.motion import ScenarioConfig
from arthoi_bench.datasets.synth_hoi.prior import PriorErrorConfig
from arthoi_bench.datasets.synth_hoi.storage import HUMAN_LABEL
from arthoi_bench.datasets.synth_rigid.motion import HANDS, RigidScenarioConfig
from arthoi_bench.datasets.synth_rigid.storage import FORMAT_VERSION, SCENE_MESH_FILE, write_rigid_sample

NAME = "synth-rigid"
#: Bump whenever generation changes what a seed produces: a cached set of another version is regenerated.
GENERATOR_VERSION = "1"
_FLOOR_LABEL = 253  # the floor's label while rendering; stored as 0 (background)
_SUPPORT_LABEL = 252  # the table's; stored as 0 (it is scene, not object)
#: The object's label in the label images: 1 + k for part k = 1 (part 0 is the empty static base).
OBJECT_LABEL = 2

#: The default set: push and lift, boxes and chairs.
DEFAULT_SAMPLES: tuple[str, ...] = (
    "push-box",
    "lift-box",
    "push-chair",
    "lift-box",
    "push-box",
    "push-chair",
)


@dataclass(frozen=True)
class SynthRigidConfig:
    """Generation settings (part of the set's identity: stored in the manifest)."""

    width: int = 192
    """Image width, pixels (synth-hoi's)."""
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
    samples: tuple[str, ...] = DEFAULT_SAMPLES
    """One sample per entry: its object kind (``push-box``, ``push-chair`` or ``lift-box``)."""
    scenario: ScenarioConfig = ScenarioConfig()
    """synth-hoi's scenario constants (idle pose, phases, hands, lean, steps, IK)."""
    rigid: RigidScenarioConfig = RigidScenarioConfig()
    """The push and lift constants."""
    prior: PriorErrorConfig = PriorErrorConfig()
    """The error model of the pose prior (synth-hoi's)."""


def _camera_view(obj) -> SimpleNamespace:
    """The object as synth-hoi's :func:`choose_camera` sees an articulated one: part 1 moves, part 0 stays.

    Part 0 is the table (lift) or nothing; part 1 is the object, "opened" by its displacement.
    """
    import trimesh

    static = (
        obj.support if obj.support is not None else trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int))
    )
    asset = SimpleNamespace(
        parts=(SimpleNamespace(mesh=static), SimpleNamespace(mesh=obj.mesh)),
        posed_mesh=lambda k, q: obj.posed_mesh(q) if k else static.copy(),
        part_transform=lambda k, q: obj.transform(q) if k else np.eye(4),
    )
    return SimpleNamespace(asset=asset, part=asset.parts[1])


def arm_length(skeleton) -> float:
    """Length of the left arm (shoulder → elbow → wrist → middle-finger base bones), metres."""
    import torch

    from arthoi_bench.body import JOINT_INDEX

    zero = torch.zeros(1, 3, dtype=torch.float64)
    with torch.no_grad():
        rest = skeleton.joints(zero, zero, torch.zeros(1, 21, 3, dtype=torch.float64))[0].numpy()
    chain = rest[[JOINT_INDEX[f"left_{name}"] for name in ("shoulder", "elbow", "wrist", "middle1")]]
    return float(np.linalg.norm(np.diff(chain, axis=0), axis=1).sum())


def draw_setup(index: int, kind: str, seed: int, config: SynthRigidConfig):
    """Phenotype, idle body, object and length of sample ``index`` (the first draws of :func:`build_sample`).

    Returns:
        A ``SimpleNamespace`` with ``body``, ``skeleton``, ``phenotype``, ``pelvis_height``,
        ``idle_vertices``, ``obj``, ``n_frames`` and ``rng`` (advanced past these draws).
    """
    from arthoi_bench.body.anny_model import AnnyBody
    from arthoi_bench.datasets.synth_hoi.generator import idle_body
    from arthoi_bench.datasets.synth_hoi.motion import draw_phenotype
    from arthoi_bench.datasets.synth_hoi.skeleton import AnnySkeleton
    from arthoi_bench.datasets.synth_rigid.objects import make_rigid_object

    rng = np.random.default_rng([seed, index])
    body = AnnyBody()
    phenotype = draw_phenotype(rng)
    skeleton = AnnySkeleton(body, phenotype)
    pelvis_height, shoulder_height, idle_vertices = idle_body(body, skeleton, phenotype, config.scenario)
    arm = arm_length(skeleton)
    obj = make_rigid_object(kind, np.random.default_rng([seed, index, 1]), shoulder_height, arm)
    n_frames = int(rng.integers(config.min_frames, config.max_frames + 1))
    return SimpleNamespace(
        body=body, skeleton=skeleton, phenotype=phenotype, pelvis_height=pelvis_height,
        idle_vertices=idle_vertices, obj=obj, n_frames=n_frames, rng=rng,
    )  # fmt: skip


def build_sample(
    index: int, kind: str, seed: int, config: SynthRigidConfig, render_threads: int | None = None
) -> dict[str, Any]:
    """Draw, solve and render one sample; returns what :func:`write_rigid_sample` stores, and timings.

    Args:
        index: sample index in the set (seeds its generator with ``seed``).
        kind: object kind (``push-box``, ``push-chair``, ``lift-box``).
        seed: set seed.
        config: generation settings.
        render_threads: ray-casting threads (default: the renderer's, up to two).
    """
    import trimesh

    from arthoi_bench.body import FOOT_JOINTS, JOINT_INDEX
    from arthoi_bench.datasets.synth_artic.generator import ConstantColor, canonical_geometry, part_textures
    from arthoi_bench.datasets.synth_hoi.appearance import human_vertex_colors
    from arthoi_bench.datasets.synth_hoi.generator import choose_camera
    from arthoi_bench.datasets.synth_hoi.prior import corrupt_motion, foot_contacts_from_joints
    from arthoi_bench.datasets.synth_rigid.motion import solve_rigid_motion
    from arthoi_bench.render.raycast import RenderPart, SceneRenderer, WorldMesh

    timings: dict[str, float] = {}
    clock = time.perf_counter()
    setup = draw_setup(index, kind, seed, config)
    body, skeleton, phenotype, obj, rng = setup.body, setup.skeleton, setup.phenotype, setup.obj, setup.rng
    sets = body.vertex_sets()
    motion = solve_rigid_motion(
        obj, skeleton, phenotype, setup.pelvis_height, setup.idle_vertices,
        (sets["left_foot"], sets["right_foot"]), setup.n_frames, rng, config.scenario, config.rigid,
    )  # fmt: skip
    timings["motion"] = time.perf_counter() - clock
    params = {"transl": motion.transl, "global_orient": motion.global_orient, "pose": motion.pose}
    vertices, joints = body.forward(params, {"phenotype": phenotype})
    faces = body.faces()
    displacement = motion.displacement
    n_frames = len(displacement)
    threshold = config.scenario.contact_threshold_m
    hand_grasps = np.full((n_frames, 2, 3), np.nan)
    hand_contact = np.zeros((n_frames, 2), bool)
    for k, hand in enumerate(HANDS):
        if hand in motion.hands:
            hand_grasps[:, k] = motion.targets[hand]["grasp_points"]
            distance = np.linalg.norm(joints[:, JOINT_INDEX[f"{hand}_middle1"]] - hand_grasps[:, k], axis=1)
            hand_contact[:, k] = distance < threshold
    contact = hand_contact.any(axis=1)
    clock = time.perf_counter()
    hand_vertices = np.concatenate([sets[f"{hand}_hand"] for hand in motion.hands])
    camera, distance = choose_camera(
        _camera_view(obj), displacement, vertices, faces, hand_vertices, contact, motion.global_orient[:, 2],
        rng, config,
    )  # fmt: skip
    timings["camera"] = time.perf_counter() - clock
    metres_per_pixel = distance / camera.K[0, 0]

    transforms = np.stack(
        [np.broadcast_to(np.eye(4), (n_frames, 4, 4)), [obj.transform(q) for q in displacement]]
    )
    support = SimpleNamespace(base_color=obj.support_color)
    textures = part_textures([obj, support], rng, metres_per_pixel)
    floor = trimesh.creation.box(extents=[14.0, 14.0, 0.02])
    floor.apply_translation([camera.center[0] * 0.5, camera.center[1] * 0.5, -0.01])
    floor_color = rng.uniform(0.35, 0.55) * np.ones(3) + rng.uniform(-0.03, 0.03, 3)
    human_colors = human_vertex_colors(body, setup.idle_vertices, rng)
    parts = [
        RenderPart(obj.mesh, textures[0], OBJECT_LABEL),
        RenderPart(floor, ConstantColor(floor_color), _FLOOR_LABEL),
    ]
    if obj.support is not None:
        parts.append(RenderPart(obj.support, textures[1], _SUPPORT_LABEL))
    renderer = SceneRenderer(parts, camera, supersample=config.supersample, num_threads=render_threads)
    clock = time.perf_counter()
    rgb = np.empty((n_frames, config.height, config.width, 3), np.uint8)
    labels = np.empty((n_frames, config.height, config.width), np.uint8)
    depth = np.empty((n_frames, config.height, config.width), np.float32)
    for t in range(n_frames):
        out = renderer.render(
            [transforms[1, t], *([np.eye(4)] * (len(parts) - 1))],
            world_meshes=[WorldMesh(vertices[t], faces, human_colors, HUMAN_LABEL)],
        )
        rgb[t], depth[t] = out.rgb, out.depth
        labels[t] = np.where(np.isin(out.labels, (_FLOOR_LABEL, _SUPPORT_LABEL)), 0, out.labels)
    timings["render"] = time.perf_counter() - clock
    geometry = canonical_geometry([obj.mesh], textures[:1], config.n_points, rng)

    clock = time.perf_counter()
    idle_heights = joints[0, [JOINT_INDEX[name] for name in FOOT_JOINTS], 2]  # frame 0 stands idle
    gt_feet = foot_contacts_from_joints(joints, idle_heights, config.fps, config.prior)
    primary = motion.primary
    prior = corrupt_motion(
        skeleton, motion.transl, motion.global_orient, motion.pose, phenotype,
        hand_contact[:, HANDS.index(primary)], primary, camera.world2cam, gt_feet, rng, config.prior,
    )  # fmt: skip
    timings["prior"] = time.perf_counter() - clock
    verb = "pushing" if obj.action == "push" else "lifting"
    meta = {
        "id": f"{index:02d}-{kind}",
        "fps": config.fps,
        "prompt": f"The person is {verb} the {obj.category}.",
        "camera": {"K": camera.K.tolist(), "world2cam": camera.world2cam.tolist()},
        "scene": {"floor_height": 0.0, "mesh": SCENE_MESH_FILE if obj.support is not None else None},
        "parts": [
            {"name": "static base (empty)", "joint_type": "fixed", "axis": [0.0, 0.0, 0.0],
             "pivot": [0.0, 0.0, 0.0], "open_range": 0.0},
            {"name": obj.category, "joint_type": "prismatic", "axis": obj.axis.tolist(),
             "pivot": obj.centroid.tolist(), "open_range": float(motion.plan.final_opening)},
        ],
        "human": {
            "body_model": "anny", "label": HUMAN_LABEL, "hand": primary, "hands": list(motion.hands),
            "phases": motion.phases,
        },
        "provenance": {
            "dataset": NAME, "generator_version": GENERATOR_VERSION, "seed": seed, "index": index,
            "asset": kind, "category": obj.category, "action": obj.action,
            "source": "procedural (synth-rigid)",
            "dimensions_m": {k: round(float(v), 4) for k, v in obj.parameters.items()},
        },
    }  # fmt: skip
    primary_targets = motion.targets[primary]
    return {
        "meta": meta,
        "rgb": rgb,
        "labels": labels,
        "depth": depth,
        **{k: geometry[k] for k in ("mesh_vertices", "mesh_faces", "mesh_colors", "points", "point_colors")},
        "point_normals": geometry["point_normals"],
        "ground_truth": {
            "part_transforms": transforms,
            "joint_states": np.stack([np.zeros(n_frames), displacement]),
            "point_part_labels": (geometry["point_part_labels"] + 1).astype(np.int16),
            "vertex_part_labels": (geometry["vertex_part_labels"] + 1).astype(np.int16),
            "contact_frames": contact,
            "grasp_points": primary_targets["grasp_points"],
            "middle1_targets": primary_targets["middle1"],
            "wrist_targets": primary_targets["wrist"],
            "hand_grasp_points": hand_grasps,
            "hand_contact_frames": hand_contact,
            "hand_middle1_targets": _per_hand(motion, "middle1", n_frames),
            "hand_wrist_targets": _per_hand(motion, "wrist", n_frames),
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
        "scene_mesh": None
        if obj.support is None
        else {"vertices": np.asarray(obj.support.vertices), "faces": np.asarray(obj.support.faces)},
        "timings": timings,
        "checks": ik_errors(
            {
                "hand_contact_frames": hand_contact,
                "hand_middle1_targets": _per_hand(motion, "middle1", n_frames),
                "hand_wrist_targets": _per_hand(motion, "wrist", n_frames),
            },
            joints,
        ),
    }


def _per_hand(motion, key: str, n_frames: int) -> np.ndarray:
    """(T, 2, 3) a target of the left and right hand, NaN for a hand that does not hold."""
    out = np.full((n_frames, 2, 3), np.nan)
    for k, hand in enumerate(HANDS):
        if hand in motion.hands:
            out[:, k] = motion.targets[hand][key]
    return out


def ik_errors(ground_truth: dict[str, np.ndarray], joints: np.ndarray) -> dict[str, float]:
    """IK errors during contact: middle-finger bases and wrists of the holding hands from their targets.

    Args:
        ground_truth: the ``ground_truth.npz`` arrays.
        joints: (T, 28, 3) GT canonical joints.

    Returns:
        ``middle1_mean``, ``middle1_max``, ``wrist_mean``, ``wrist_max`` in metres over the holding
        hands' contact frames.
    """
    from arthoi_bench.body import JOINT_INDEX

    middle1, wrist = [], []
    for k, hand in enumerate(HANDS):
        held = ground_truth["hand_contact_frames"][:, k] & np.isfinite(
            ground_truth["hand_middle1_targets"][:, k, 0]
        )
        for name, store in (("middle1", middle1), ("wrist", wrist)):
            error = joints[:, JOINT_INDEX[f"{hand}_{name}"]] - ground_truth[f"hand_{name}_targets"][:, k]
            store.append(np.linalg.norm(error, axis=1)[held])
    middle1_all, wrist_all = np.concatenate(middle1), np.concatenate(wrist)
    return {
        "middle1_mean": float(middle1_all.mean()), "middle1_max": float(middle1_all.max()),
        "wrist_mean": float(wrist_all.mean()), "wrist_max": float(wrist_all.max()),
    }  # fmt: skip


def _write_one(job: tuple[int, str, int, SynthRigidConfig, Path, int | None]) -> dict[str, Any]:
    import torch
    from threadpoolctl import threadpool_limits

    index, kind, seed, config, folder, render_threads = job
    start = time.perf_counter()
    torch.set_num_threads(1)  # the IK's small tensors gain nothing from threads; a second worker does
    with threadpool_limits(limits=1):
        data = build_sample(index, kind, seed, config, render_threads)
    checks = {k: round(v, 4) for k, v in data.pop("checks").items()}
    meta = data.pop("meta")
    timings = data.pop("timings")
    write_rigid_sample(folder / meta["id"], meta, **data)
    digest = hashlib.sha256()
    names = ["meta.json", "ground_truth.npz", "canonical_points.npz", "human_motion.npz", "pose_prior.npz"]
    if meta["scene"]["mesh"]:
        names.append(meta["scene"]["mesh"])
    for name in names:
        digest.update((folder / meta["id"] / name).read_bytes())
    return {
        "entry": {
            "id": meta["id"],
            "digest": digest.hexdigest()[:16],
            "asset": kind,
            "category": meta["provenance"]["category"],
            "action": meta["provenance"]["action"],
            "n_frames": int(data["rgb"].shape[0]),
        },
        "seconds": {
            "total": round(time.perf_counter() - start, 1),
            **{k: round(v, 1) for k, v in timings.items()},
        },
        "checks": checks,
    }


def is_complete(folder: Path, config: SynthRigidConfig | None = None) -> bool:
    """Whether ``folder`` holds a complete set of the current versions (and of ``config``, if given)."""
    from arthoi_bench.datasets.synth_artic.generator import manifest_is_current

    return manifest_is_current(folder, config, GENERATOR_VERSION, FORMAT_VERSION)


def generate_set(
    root: Path,
    seed: int,
    name: str = NAME,
    config: SynthRigidConfig = SynthRigidConfig(),
    show_progress: bool = True,
    force: bool = False,
    workers: int | None = None,
) -> Path:
    """Generate a set into ``<root>/<name>/seed-<seed>`` unless a complete one is cached there.

    As synth-hoi's :func:`~arthoi_bench.datasets.synth_hoi.generator.generate_set`: written into a
    temporary sibling folder and renamed into place when complete; per-sample generation times go to
    the manifest's ``sample_seconds`` and the IK errors during contact (metres) to ``sample_checks``
    (both outside the digest, which identifies the data).

    Args:
        root: data root.
        seed: set seed.
        name: dataset name (folder).
        config: generation settings.
        show_progress: progress bar on stderr.
        force: regenerate even when a complete set is cached.
        workers: processes (default: one per core, at most two: each holds an Anny model).

    Returns:
        The set folder.
    """
    from arthoi_bench.datasets.synth_artic.storage import set_folder, write_set

    folder = set_folder(root, name, seed)
    if is_complete(folder, config) and not force:
        return folder
    workers = max(1, min(workers or min(2, os.cpu_count() or 1), len(config.samples)))

    def make_jobs(partial: Path, render_threads: int | None) -> list[tuple]:
        return [(i, kind, seed, config, partial, render_threads) for i, kind in enumerate(config.samples)]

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
            "sample_checks": {r["entry"]["id"]: r["checks"] for r in results},
        }

    description = f"synth {name} seed {seed}"
    return write_set(folder, make_jobs, _write_one, workers, manifest, description, show_progress)


__all__ = [
    "DEFAULT_SAMPLES",
    "GENERATOR_VERSION",
    "NAME",
    "OBJECT_LABEL",
    "SynthRigidConfig",
    "build_sample",
    "draw_setup",
    "generate_set",
    "ik_errors",
    "is_complete",
]
