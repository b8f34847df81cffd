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
    Masks,
    MethodSpec,
    ObjectMotion,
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
    canonical = CanonicalObject(
        vertices=points,
        faces=np.zeros((0, 3), np.int32),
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


DUMMY_DEPTH_METHOD = dataclasses.replace(
    DUMMY_METHOD,
    name="dummy-depth",
    description="Test method that declares it reads GT depth",
    uses_ground_truth=("depth",),
)


def _open_toy(root: Path, seed: int) -> ToyDataset:
    return ToyDataset(root=Path(root))


TOY_DATASET = DatasetSpec(name="toy", description="Analytic toy doors (tests)", version="1", open=_open_toy)

PLUGINS = [DUMMY_METHOD, DUMMY_DEPTH_METHOD, TOY_DATASET]
