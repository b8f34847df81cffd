"""Shared pytest fixtures.

tests/ has no ``__init__`` and pytest runs with ``--import-mode=importlib``, so helpers shared between
test modules live here as fixtures that return factory functions.
"""

from __future__ import annotations

# ==================================================================================================
# Articulation toys (tests/test_metrics_articulation.py): multi-part articulated samples and results.
# Keep other fixtures outside this block.
# ==================================================================================================
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pytest

from arthoi_bench.api import (
    Camera,
    CanonicalObject,
    GroundTruth,
    HOIResult,
    JointEstimate,
    Masks,
    ObjectMotion,
    Sample,
)
from arthoi_bench.geometry.rotations import prismatic_transform, revolute_transform


@dataclass(frozen=True)
class ToyPart:
    """One part of a toy articulated object.

    Attributes:
        joint_type: "fixed", "revolute" or "prismatic".
        states: (T,) joint state per frame (radians or metres); ignored for "fixed".
        axis: (3,) unit joint axis, world.
        pivot: (3,) a point on the axis, world.
        center: (3,) centre of the part's canonical points, metres.
        n_points: number of canonical surface points of the part.
    """

    joint_type: str = "fixed"
    states: Sequence[float] = ()
    axis: Sequence[float] = (0.0, 0.0, 1.0)
    pivot: Sequence[float] = (0.0, 0.0, 0.0)
    center: Sequence[float] = (0.0, 0.0, 0.5)
    n_points: int = 8


def joint_transforms(joint_type: str, axis: Sequence[float], pivot: Sequence[float], states: Sequence[float],
                     n_frames: int) -> np.ndarray:
    """(T, 4, 4) canonical → world transforms of a joint at the given states."""
    if joint_type == "fixed":
        return np.broadcast_to(np.eye(4), (n_frames, 4, 4)).copy()
    if joint_type == "revolute":
        return np.stack([revolute_transform(np.asarray(axis), np.asarray(pivot), s) for s in states])
    return np.stack([prismatic_transform(np.asarray(axis), s) for s in states])


def _toy_articulated_sample(parts: Sequence[ToyPart], n_frames: int, sample_id: str = "toy-artic") -> Sample:
    """A Sample whose GT holds the given parts (part 0 should be the fixed base); 4×8×8-ish video."""
    rng = np.random.default_rng(0)
    points = np.concatenate([np.asarray(p.center) + 0.05 * rng.standard_normal((p.n_points, 3))
                             for p in parts])
    labels = np.repeat(np.arange(len(parts)), [p.n_points for p in parts])
    transforms = np.stack([joint_transforms(p.joint_type, p.axis, p.pivot, p.states, n_frames)
                           for p in parts])
    states = np.zeros((len(parts), n_frames))
    axes = np.zeros((len(parts), 3))
    for k, part in enumerate(parts):
        if part.joint_type != "fixed":  # fixed parts keep a zero state and axis, as datasets store them
            states[k], axes[k] = part.states, part.axis
    size = 8
    gt = GroundTruth(
        part_transforms=transforms,
        joint_types=tuple(p.joint_type for p in parts),
        joint_axes=axes,
        joint_pivots=np.array([p.pivot for p in parts], float),
        joint_states=states,
        point_part_labels=labels,
        vertex_part_labels=labels,
        part_names=tuple(f"part{k}" for k in range(len(parts))),
    )
    canonical = CanonicalObject(
        vertices=points, faces=np.zeros((0, 3), np.int64),
        vertex_colors=np.full((len(points), 3), 128, np.uint8),
        points=points, point_colors=np.full((len(points), 3), 128, np.uint8),
        point_normals=np.tile([0.0, -1.0, 0.0], (len(points), 1)),
    )
    K = np.array([[8.0, 0.0, 4.0], [0.0, 8.0, 4.0], [0.0, 0.0, 1.0]])
    return Sample(
        id=sample_id, video=np.zeros((n_frames, size, size, 3), np.uint8), fps=30.0,
        camera=Camera(K, np.eye(4), size, size), masks=Masks(object=np.ones((n_frames, size, size), bool)),
        canonical_object=canonical, ground_truth=gt,
    )


def _toy_result(sample: Sample, part_transforms: np.ndarray, point_labels: np.ndarray,
                joints: Sequence[JointEstimate | None] = ()) -> HOIResult:
    """An HOIResult answering ``sample`` with the given (K, T, 4, 4) transforms and (P,) labels."""
    return HOIResult(
        sample_id=sample.id, method="toy", ablation="default", n_frames=sample.n_frames, fps=sample.fps,
        object_motion=ObjectMotion(np.asarray(part_transforms, float), np.asarray(point_labels, np.int64),
                                   tuple(joints)),
    )


@pytest.fixture
def make_articulated_sample() -> Callable[..., Sample]:
    """Factory: ``make_articulated_sample(parts: Sequence[ToyPart], n_frames, sample_id=...) -> Sample``."""
    return _toy_articulated_sample


@pytest.fixture
def make_articulated_result() -> Callable[..., HOIResult]:
    """Factory: ``make_articulated_result(sample, part_transforms, point_labels, joints=()) -> HOIResult``."""
    return _toy_result


@pytest.fixture
def toy_part() -> type[ToyPart]:
    """The :class:`ToyPart` description class."""
    return ToyPart


@pytest.fixture
def make_joint_transforms() -> Callable[..., np.ndarray]:
    """Factory: ``make_joint_transforms(joint_type, axis, pivot, states, n_frames) -> (T, 4, 4)``."""
    return joint_transforms


# ==================================================================================================
# End of articulation toys.
# ==================================================================================================
