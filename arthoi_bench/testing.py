"""Tiny in-memory plugins for tests and plugin authors: a ``toy`` dataset and a ``dummy`` method.

Register them without installing anything::

    ARTHOI_BENCH_PLUGINS=arthoi_bench.testing:PLUGINS arthoi-bench run --method dummy --dataset toy

The toy samples are analytic: a unit-square "door" of surface points rotating about the z axis through
the origin by a known angle per frame; the video is a flat image with a rectangular object mask (no
method here looks at pixels). The dummy method answers with a door rotation of ``angle_scale`` times
the truth it cannot see — it estimates the angle from nothing but a fixed schedule — so tests know its
error in closed form.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api import (
    Ablation,
    Camera,
    CanonicalObject,
    DatasetSpec,
    GroundTruth,
    HOIResult,
    HumanMotion,
    Masks,
    MethodSpec,
    ObjectMotion,
    PosePrior,
    Sample,
)
from arthoi_bench.geometry.rotations import make_transform, revolute_transform

TOY_FINAL_ANGLE = np.deg2rad(60.0)


def toy_door_angles(n_frames: int) -> np.ndarray:
    """(T,) door angles in radians: a linear opening from 0 to 60°."""
    return np.linspace(0.0, TOY_FINAL_ANGLE, n_frames)


def make_toy_sample(sample_id: str = "toy-0", n_frames: int = 6, width: int = 16, height: int = 12) -> Sample:
    """An analytic door sample (K = 2 parts: a static base and a door about +z through the origin)."""
    grid = np.stack(np.meshgrid(np.linspace(0.05, 1.0, 6), np.linspace(0.0, 1.0, 6)), -1).reshape(-1, 2)
    door = np.column_stack([grid[:, 0], np.zeros(len(grid)), grid[:, 1]])
    base = np.column_stack([-grid[:, 0], 0.2 * np.ones(len(grid)), grid[:, 1]])
    points = np.concatenate([base, door]).astype(np.float32)
    labels = np.repeat([0, 1], len(grid))
    angles = toy_door_angles(n_frames)
    transforms = np.stack(
        [
            np.broadcast_to(np.eye(4), (n_frames, 4, 4)),
            np.stack([revolute_transform([0, 0, 1], [0, 0, 0], a) for a in angles]),
        ]
    )
    mask = np.zeros((n_frames, height, width), bool)
    mask[:, 2:-2, 3:-3] = True
    K = np.array([[20.0, 0, width / 2], [0, 20.0, height / 2], [0, 0, 1]])
    world2cam = make_transform(np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]), [0.0, 0.5, 3.0])
    gt = GroundTruth(
        part_transforms=transforms,
        joint_types=("fixed", "revolute"),
        joint_axes=np.array([[0.0, 0, 0], [0, 0, 1]]),
        joint_pivots=np.zeros((2, 3)),
        joint_states=np.stack([np.zeros(n_frames), angles]),
        point_part_labels=labels,
        part_names=("base", "door"),
        depth=np.full((n_frames, height, width), 3.0, np.float32),
    )
    # Two triangles per grid cell, for each 6 × 6 panel (base, then door).
    cell = np.array([[0, 1, 7], [0, 7, 6]])
    corners = np.array([r * 6 + c for r in range(5) for c in range(5)])
    panel = (corners[:, None, None] + cell[None]).reshape(-1, 3)
    faces = np.concatenate([panel, panel + len(grid)]).astype(np.int32)
    canonical = CanonicalObject(
        vertices=points,
        faces=faces,
        vertex_colors=np.full((len(points), 3), 128, np.uint8),
        points=points,
        point_colors=np.full((len(points), 3), 128, np.uint8),
        point_normals=np.tile(np.array([[0.0, -1.0, 0.0]], np.float32), (len(points), 1)),
    )
    return Sample(
        id=sample_id,
        video=np.full((n_frames, height, width, 3), 90, np.uint8),
        fps=30.0,
        camera=Camera(K, world2cam, width, height),
        masks=Masks(object=mask),
        canonical_object=canonical,
        prompt="a door opens",
        ground_truth=gt,
        provenance={"dataset": "toy"},
    )


@dataclass
class ToyDataset:
    """``n`` analytic samples ``toy-0 … toy-{n-1}`` with 6 + i frames each."""

    root: Path = Path(".")
    n: int = 4
    name: str = "toy"

    def ids(self) -> list[str]:
        """Sample ids."""
        return [f"toy-{i}" for i in range(self.n)]

    def get(self, sample_id: str) -> Sample:
        """Build one sample."""
        return make_toy_sample(sample_id, n_frames=6 + int(sample_id.split("-")[1]))

    def fingerprint(self) -> dict[str, Any]:
        """Identity of the data."""
        return {"name": self.name, "version": "1", "seed": 0, "n": self.n}


@dataclass(frozen=True)
class DummyConfig:
    """Options of the dummy method."""

    angle_scale: float = field(
        default=0.5, metadata={"help": "answer this fraction of the toy door's schedule"}
    )
    noise_deg: float = field(
        default=0.0, metadata={"help": "add seeded noise (degrees) to each frame's angle"}
    )
    sleep_s: float = field(default=0.0, metadata={"help": "sleep per sample (to test interruption)"})


def _run_dummy(sample: Sample, config: DummyConfig, ctx: Any) -> HOIResult:
    time.sleep(config.sleep_s)
    angles = config.angle_scale * toy_door_angles(sample.n_frames)
    angles = angles + np.deg2rad(config.noise_deg) * ctx.rng.standard_normal(sample.n_frames) * (angles > 0)
    door = np.stack([revolute_transform([0, 0, 1], [0, 0, 0], a) for a in angles])
    transforms = np.stack([np.broadcast_to(np.eye(4), door.shape).copy(), door])
    # Label the door by geometry the method is given (the canonical points), not by ground truth.
    labels = (sample.canonical_object.points[:, 0] > 0).astype(np.int64)
    return HOIResult(
        sample_id=sample.id,
        method="dummy",
        ablation="default",
        n_frames=sample.n_frames,
        fps=sample.fps,
        object_motion=ObjectMotion(transforms, labels, (None, None)),
        diagnostics={
            "saw_ground_truth": sample.ground_truth is not None,
            "ground_truth_fields": sorted(
                f.name
                for f in dataclasses.fields(GroundTruth)
                if not f.name.startswith("_")
                and sample.ground_truth is not None
                and getattr(sample.ground_truth, f.name) is not None
            ),
        },
    )


DUMMY_METHOD = MethodSpec(
    name="dummy",
    description="Test method: rotates the toy door by a fixed fraction of its schedule",
    config_cls=DummyConfig,
    run=_run_dummy,
    ablations={
        "default": Ablation("half the schedule"),
        "exact": Ablation("the exact schedule", {"angle_scale": 1.0}),
    },
    kind="baseline",
)


def toy_human(n_frames: int, reach: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A box human standing before the toy door, the right wrist following its handle in the 2nd half.

    Returns:
        vertices (T, 8, 3), faces (12, 3) and joints (T, 28, 3) in CANONICAL_JOINTS order (world, z-up).
    """
    import trimesh

    from arthoi_bench.body import CANONICAL_JOINTS, JOINT_INDEX

    standing = np.array([STANDING_JOINTS[name] for name in CANONICAL_JOINTS])
    offset = np.array([0.75, -0.7, 0.0])  # pelvis 0.7 m in front of the closed door
    joints = np.broadcast_to(standing + offset, (n_frames, len(CANONICAL_JOINTS), 3)).copy()
    if reach:
        angles = toy_door_angles(n_frames)
        handle = np.stack(
            [0.95 * np.cos(angles), 0.95 * np.sin(angles) - 0.03, np.full(n_frames, 0.9)], axis=1
        )
        second_half = np.arange(n_frames) >= n_frames // 2
        for name in ("right_wrist", "right_middle1"):
            joints[second_half, JOINT_INDEX[name]] = handle[second_half]
    box = trimesh.creation.box(extents=(0.4, 0.3, 1.7))
    vertices = np.asarray(box.vertices) + offset + np.array([0.0, 0.0, 0.85])
    return np.broadcast_to(vertices, (n_frames, 8, 3)).copy(), np.asarray(box.faces), joints


def make_toy_hoi_sample(sample_id: str = "toy-hoi-0", n_frames: int = 8) -> Sample:
    """The toy door with a box human whose right hand holds the handle in the second half (GT contacts)."""
    sample = make_toy_sample(sample_id, n_frames=n_frames)
    vertices, faces, joints = toy_human(n_frames)
    human_mask = np.zeros_like(sample.masks.object)
    human_mask[:, 3:-3, 1:4] = True
    contact = np.arange(n_frames) >= n_frames // 2
    gt = dataclasses.replace(
        sample.ground_truth,
        contact_frames=contact,
        human_motion={
            "body_model": "mesh", "vertices": vertices, "joints": joints, "constants": {"faces": faces}
        },
    )
    return dataclasses.replace(
        sample,
        masks=Masks(object=sample.masks.object, human=human_mask),
        prompt="The person is opening the door.",
        pose_prior=PosePrior("mesh", {"vertices": vertices, "joints": joints}, constants={"faces": faces}),
        ground_truth=gt,
        provenance={"dataset": "toy-hoi"},
    )


@dataclass
class ToyHOIDataset(ToyDataset):
    """``n`` toy door samples with a box human (8 + i frames)."""

    name: str = "toy-hoi"

    def ids(self) -> list[str]:
        """Sample ids."""
        return [f"toy-hoi-{i}" for i in range(self.n)]

    def get(self, sample_id: str) -> Sample:
        """Build one sample."""
        return make_toy_hoi_sample(sample_id, n_frames=8 + int(sample_id.rsplit("-", 1)[1]))


def _run_dummy_hoi(sample: Sample, config: DummyConfig, ctx: Any) -> HOIResult:
    result = _run_dummy(sample, config, ctx)
    if sample.pose_prior is None:
        return result
    # The pose prior is an input; the dummy passes it through as its human motion.
    prior = sample.pose_prior
    human = HumanMotion(prior.body_model, dict(prior.params), dict(prior.constants))
    return dataclasses.replace(result, human_motion=human)


DUMMY_HOI_METHOD = dataclasses.replace(
    DUMMY_METHOD,
    name="dummy-hoi",
    description="Test method: the dummy door plus the pose prior's human, unchanged",
    run=_run_dummy_hoi,
)

DUMMY_DEPTH_METHOD = dataclasses.replace(
    DUMMY_METHOD,
    name="dummy-depth",
    description="Test method that declares it reads GT depth",
    uses_ground_truth=("depth",),
)


def _open_toy(root: Path, seed: int) -> ToyDataset:
    return ToyDataset(root=Path(root))


TOY_DATASET = DatasetSpec(name="toy", description="Analytic toy doors (tests)", version="1", open=_open_toy)


def _open_toy_hoi(root: Path, seed: int) -> ToyHOIDataset:
    return ToyHOIDataset(root=Path(root))


TOY_HOI_DATASET = DatasetSpec(
    name="toy-hoi", description="Analytic toy doors with a box human (tests)", version="1", open=_open_toy_hoi
)

PLUGINS = [DUMMY_METHOD, DUMMY_DEPTH_METHOD, DUMMY_HOI_METHOD, TOY_DATASET, TOY_HOI_DATASET]


# ------------------------------------------------------------------ interaction-metric fixtures
#: A standing skeleton (metres, z-up, facing −y, pelvis above the origin) in CANONICAL_JOINTS order.
STANDING_JOINTS = {
    "pelvis": (0.0, 0.0, 0.95), "left_hip": (0.09, 0.0, 0.9), "right_hip": (-0.09, 0.0, 0.9),
    "spine1": (0.0, 0.0, 1.05), "left_knee": (0.1, 0.0, 0.5), "right_knee": (-0.1, 0.0, 0.5),
    "spine2": (0.0, 0.0, 1.18), "left_ankle": (0.1, 0.02, 0.08), "right_ankle": (-0.1, 0.02, 0.08),
    "spine3": (0.0, 0.0, 1.3), "left_foot": (0.11, -0.1, 0.03), "right_foot": (-0.11, -0.1, 0.03),
    "neck": (0.0, 0.0, 1.5), "left_collar": (0.07, 0.0, 1.45), "right_collar": (-0.07, 0.0, 1.45),
    "head": (0.0, 0.0, 1.65), "left_shoulder": (0.18, 0.0, 1.42), "right_shoulder": (-0.18, 0.0, 1.42),
    "left_elbow": (0.22, 0.0, 1.15), "right_elbow": (-0.22, 0.0, 1.15),
    "left_wrist": (0.25, 0.0, 0.9), "right_wrist": (-0.25, 0.0, 0.9),
    "left_middle1": (0.26, 0.0, 0.82), "right_middle1": (-0.26, 0.0, 0.82),
    "left_heel": (0.1, 0.06, 0.02), "right_heel": (-0.1, 0.06, 0.02),
    "left_big_toe": (0.09, -0.14, 0.02), "right_big_toe": (-0.09, -0.14, 0.02),
}  # fmt: skip


def toy_sequence(
    n_frames: int = 10,
    joints: np.ndarray | None = None,
    human_mesh: tuple[np.ndarray, np.ndarray] | None = None,
    object_mesh: tuple[np.ndarray, np.ndarray] | None = None,
    fps: float = 30.0,
    gt_contact: np.ndarray | None = None,
):
    """An :class:`~arthoi_bench.metrics.sequence.InteractionSequence` with sensible defaults for tests.

    Args:
        n_frames: T (ignored where ``joints`` is given).
        joints: (T, 28, 3) canonical joints; default: the standing skeleton, still.
        human_mesh: (vertices (T, V, 3), faces (F, 3)); default: a 0.4 × 0.3 × 1.7 m box around the
            skeleton, following the pelvis.
        object_mesh: (vertices (T, Vo, 3), faces (Fo, 3)); default: a still 0.5 m cube centred 1 m in
            front (−y) of the person, on the floor.
        fps: frame rate.
        gt_contact: optional (T,) bool.
    """
    import trimesh

    from arthoi_bench.body import CANONICAL_JOINTS
    from arthoi_bench.metrics.sequence import InteractionSequence

    if joints is None:
        base = np.array([STANDING_JOINTS[name] for name in CANONICAL_JOINTS])
        joints = np.broadcast_to(base, (n_frames, *base.shape)).copy()
    n_frames = len(joints)
    if human_mesh is None:
        box = trimesh.creation.box(extents=(0.4, 0.3, 1.7))
        offset = joints[:, 0] - np.array(STANDING_JOINTS["pelvis"])
        verts = np.asarray(box.vertices) + np.array([0.0, 0.0, 0.85])
        human_mesh = (verts[None] + offset[:, None], np.asarray(box.faces))
    if object_mesh is None:
        cube = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
        verts = np.asarray(cube.vertices) + np.array([0.0, -1.0, 0.25])
        object_mesh = (np.broadcast_to(verts, (n_frames, *verts.shape)).copy(), np.asarray(cube.faces))
    obj_vertices, obj_faces = object_mesh
    normals = np.stack(
        [trimesh.Trimesh(v, obj_faces, process=False).vertex_normals for v in obj_vertices]
    ).astype(np.float64)
    return InteractionSequence(
        fps=fps,
        human_vertices=np.asarray(human_mesh[0], np.float64),
        human_faces=np.asarray(human_mesh[1]),
        joints=np.asarray(joints, np.float64),
        joint_names=CANONICAL_JOINTS,
        object_vertices=np.asarray(obj_vertices, np.float64),
        object_faces=np.asarray(obj_faces),
        object_normals=normals,
        object_vertex_parts=np.zeros(obj_vertices.shape[1], np.int64),
        gt_contact=gt_contact,
    )
