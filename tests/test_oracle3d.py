"""The oracle-3d and static baselines on a ray-cast door whose answer is known."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import TypeVar

import numpy as np
import pytest
import trimesh

from arthoi_bench.api.errors import UserError
from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Camera, CanonicalObject, GroundTruth, Masks, Sample
from arthoi_bench.geometry.rotations import (
    axis_angle_to_matrix,
    geodesic_angle,
    make_transform,
    revolute_transform,
)
from arthoi_bench.methods.baselines.oracle3d import SPEC as ORACLE
from arthoi_bench.methods.baselines.oracle3d import ransac_kabsch
from arthoi_bench.methods.baselines.static import SPEC as STATIC
from arthoi_bench.render.raycast import PinholeCamera, RenderPart, SceneRenderer, intrinsics_from_fov, look_at
from arthoi_bench.render.texture import ProceduralTexture

T = TypeVar("T")

# The door hangs on its front-left edge and swings towards the camera: a rotation about −z.
HINGE_AXIS = np.array([0.0, 0.0, -1.0])
HINGE_PIVOT = np.array([-0.25, -0.22, 0.0])
N_FRAMES, WIDTH, HEIGHT, MAX_ANGLE_DEG = 20, 128, 96, 40.0


class FakeRunContext:
    """Stand-in for the runner's RunContext: seeded rng, collected log lines, no progress bar."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.messages: list[str] = []

    def log(self, message: str) -> None:
        self.messages.append(message)

    def track(self, iterable: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
        yield from iterable


def make_door_sample(occluder: bool = False) -> Sample:
    """A textured cabinet (part 0) and its door (part 1) opening 0 → 40° over 20 frames at 128×96.

    With ``occluder`` a textured pole (standing in for a person; label 0 in the part masks, the human
    mask in ``masks``) sweeps between camera and object, so every frame-0 track is covered at some point.
    """
    base = trimesh.creation.box(extents=(0.5, 0.4, 0.6))
    base.apply_translation((0.0, 0.0, 0.3))
    door = trimesh.creation.box(extents=(0.48, 0.02, 0.56))
    door.apply_translation((-0.01, -0.21, 0.3))  # 5 mm in front of the cabinet
    meshes = (base, door)
    # About 1 cm per pixel here; a 4 cm feature scale keeps the finest waves above 2 pixels (no aliasing).
    textures = (
        ProceduralTexture(seed=1, base_color=(0.55, 0.45, 0.35), feature_scale=0.04),
        ProceduralTexture(seed=2, base_color=(0.35, 0.5, 0.6), feature_scale=0.04),
    )
    K = intrinsics_from_fov(WIDTH, HEIGHT, np.deg2rad(45.0))
    world2cam = look_at((-0.6, -1.6, 1.0), (0.0, 0.0, 0.3))
    pairs = zip(meshes, textures, strict=True)
    parts = [RenderPart(mesh, texture, label=k + 1) for k, (mesh, texture) in enumerate(pairs)]
    if occluder:
        pole = trimesh.creation.box(extents=(0.12, 0.04, 0.9))
        pole.apply_translation((0.0, -0.6, 0.45))
        parts.append(
            RenderPart(pole, ProceduralTexture(seed=3, base_color=(0.6, 0.6, 0.3), feature_scale=0.04), 3)
        )
    renderer = SceneRenderer(
        parts,
        PinholeCamera(K, world2cam, WIDTH, HEIGHT),
        supersample=2,
    )
    angles = np.deg2rad(np.linspace(0.0, MAX_ANGLE_DEG, N_FRAMES))
    part_transforms = np.zeros((2, N_FRAMES, 4, 4))
    part_transforms[0] = np.eye(4)
    part_transforms[1] = [revolute_transform(HINGE_AXIS, HINGE_PIVOT, a) for a in angles]
    pole_x = np.linspace(-0.45, 0.25, N_FRAMES)  # metres; left of the cabinet to past the door's middle
    pole_transforms = [make_transform(np.eye(3), (x, 0.0, 0.0)) for x in pole_x] if occluder else []
    frames = [
        renderer.render(list(part_transforms[:, t]) + pole_transforms[t : t + 1]) for t in range(N_FRAMES)
    ]
    labels = np.stack([f.labels for f in frames])
    human = labels == 3
    labels[human] = 0

    points, normals, colours, point_labels = [], [], [], []
    for k, (mesh, texture) in enumerate(zip(meshes, textures, strict=True)):
        surface, face = trimesh.sample.sample_surface(mesh, 1500, seed=k)
        points.append(surface)
        normals.append(mesh.face_normals[face])
        colours.append((texture(surface) * 255).astype(np.uint8))
        point_labels.append(np.full(len(surface), k))
    merged = trimesh.util.concatenate(list(meshes))
    texture_at_vertices = np.concatenate([tx(m.vertices) for m, tx in zip(meshes, textures, strict=True)])
    canonical = CanonicalObject(
        vertices=np.asarray(merged.vertices, dtype=np.float64),
        faces=np.asarray(merged.faces),
        vertex_colors=(texture_at_vertices * 255).astype(np.uint8),
        points=np.concatenate(points),
        point_colors=np.concatenate(colours),
        point_normals=np.concatenate(normals),
    )
    ground_truth = GroundTruth(
        depth=np.stack([f.depth for f in frames]),
        part_masks=labels,
        part_transforms=part_transforms,
        joint_types=("fixed", "revolute"),
        joint_axes=np.stack([np.zeros(3), HINGE_AXIS]),
        joint_pivots=np.stack([np.zeros(3), HINGE_PIVOT]),
        joint_states=np.stack([np.zeros(N_FRAMES), angles]),
        point_part_labels=np.concatenate(point_labels),
        part_names=("cabinet", "door"),
    )
    return Sample(
        id="door-test",
        video=np.stack([f.rgb for f in frames]),
        fps=30.0,
        camera=Camera(K, world2cam, WIDTH, HEIGHT),
        masks=Masks(object=labels > 0, human=human if occluder else None),
        canonical_object=canonical,
        ground_truth=ground_truth,
    )


@pytest.fixture(scope="module")
def door_sample() -> Sample:
    return make_door_sample()


@pytest.fixture(scope="module")
def occluded_door_sample() -> Sample:
    return make_door_sample(occluder=True)


def _rotation_errors_deg(result: HOIResult, sample: Sample) -> np.ndarray:
    """(K, T) geodesic errors of the estimated part rotations, degrees."""
    estimate = result.object_motion.part_transforms[..., :3, :3]
    return np.rad2deg(geodesic_angle(estimate, sample.ground_truth.part_transforms[..., :3, :3]))


@pytest.fixture(scope="module")
def oracle_result(door_sample) -> tuple[HOIResult, FakeRunContext]:
    ctx = FakeRunContext(seed=0)
    # What the runner hands the method: inputs plus only the GT fields the spec declares.
    restricted = door_sample.for_method(ORACLE.uses_ground_truth)
    assert restricted.ground_truth.part_transforms is None and restricted.ground_truth.joint_axes is None
    return ORACLE.run(restricted, ORACLE.resolve_config(), ctx), ctx


def test_oracle_recovers_door_rotation(door_sample, oracle_result):
    result, _ = oracle_result
    gt = door_sample.ground_truth
    estimate = result.object_motion.part_transforms
    assert estimate.shape == (2, N_FRAMES, 4, 4)
    np.testing.assert_allclose(estimate[:, 0], np.broadcast_to(np.eye(4), (2, 4, 4)))
    error_deg = _rotation_errors_deg(result, door_sample)
    assert error_deg.mean() < 2.0, error_deg.mean(axis=1)
    assert error_deg[1].max() < 2.0  # the door in every frame
    assert error_deg[0].max() < 2.0  # the cabinet stays put
    door_points = door_sample.canonical_object.points[gt.point_part_labels == 1]
    moved = door_points @ estimate[1, -1, :3, :3].T + estimate[1, -1, :3, 3]
    moved_gt = door_points @ gt.part_transforms[1, -1, :3, :3].T + gt.part_transforms[1, -1, :3, 3]
    assert np.linalg.norm(moved - moved_gt, axis=1).mean() < 0.01  # metres, at 40°


def test_oracle_joint_labels_and_diagnostics(door_sample, oracle_result):
    result, ctx = oracle_result
    motion = result.object_motion
    assert motion.joints[0] is None
    door = motion.joints[1]
    assert door.joint_type == "revolute"
    assert np.rad2deg(np.arccos(abs(door.axis @ HINGE_AXIS))) < 3.0
    offset = door.pivot - HINGE_PIVOT
    assert np.linalg.norm(offset - HINGE_AXIS * (offset @ HINGE_AXIS)) < 0.02  # axis-line distance, metres
    assert abs(np.rad2deg(door.states[-1]) - MAX_ANGLE_DEG) < 2.0
    # Surfaces hidden in every frame (the cabinet front behind the door, the bottom) can only be guessed.
    accuracy = (motion.point_labels == door_sample.ground_truth.point_part_labels).mean()
    assert accuracy > 0.75
    diagnostics = result.diagnostics
    assert diagnostics["inliers"].shape == (2, N_FRAMES)
    assert (diagnostics["inliers"][:, 1:] >= ORACLE.resolve_config().min_inliers).all()
    assert diagnostics["n_fallback"] == 0 and not diagnostics["fallback_frames"].any()
    assert all(0.5 < s <= 1.0 for s in diagnostics["track_survival"])
    assert any("survival" in m for m in ctx.messages)
    assert result.method == "oracle-3d" and result.ablation == "default"


def test_oracle_reseeds_when_an_occluder_sweeps_over_every_track(occluded_door_sample):
    sample = occluded_door_sample.for_method(ORACLE.uses_ground_truth)
    result = ORACLE.run(sample, ORACLE.resolve_config(), FakeRunContext(seed=1))
    diagnostics = result.diagnostics
    assert max(diagnostics["track_survival"]) < 0.2  # (almost) no frame-0 track made it to the end…
    assert (diagnostics["reseeded"].sum(axis=1) > 0).all()  # …so both parts were re-seeded
    error_deg = _rotation_errors_deg(result, occluded_door_sample)
    assert error_deg.mean() < 2.0, error_deg.mean(axis=1)
    assert error_deg[1].max() < 2.5


def test_oracle_result_round_trips(tmp_path, door_sample, oracle_result):
    result, _ = oracle_result
    result.save(tmp_path / "door")
    loaded = HOIResult.load(tmp_path / "door", n_points=len(door_sample.canonical_object.points))
    np.testing.assert_array_equal(loaded.object_motion.point_labels, result.object_motion.point_labels)
    np.testing.assert_array_equal(loaded.diagnostics["inliers"], result.diagnostics["inliers"])


def test_oracle_needs_its_ground_truth(door_sample):
    with pytest.raises(UserError, match="ground-truth depth"):
        ORACLE.run(door_sample.for_method(()), ORACLE.resolve_config(), FakeRunContext())


def test_oracle_spec_declares_supervision():
    assert ORACLE.supervised_3d and set(ORACLE.uses_ground_truth) == {"depth", "part_masks"}
    assert ORACLE.default_ablation == "default"
    assert all(help_text for _, _, help_text in ORACLE.options_help())


def test_ransac_kabsch_rejects_outliers():
    rng = np.random.default_rng(5)
    src = rng.uniform(-0.3, 0.3, (200, 3))
    truth = make_transform(axis_angle_to_matrix([0.3, -1.0, 0.4], 0.7), [0.1, -0.2, 0.05])
    dst = src @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.001, src.shape)
    outliers = rng.random(200) < 0.4
    dst[outliers] += rng.uniform(-0.3, 0.3, (outliers.sum(), 3))
    estimate, inliers = ransac_kabsch(src, dst, np.random.default_rng(0), 200, 0.01)
    assert np.rad2deg(geodesic_angle(estimate[:3, :3], truth[:3, :3])) < 0.3
    assert np.abs(estimate[:3, 3] - truth[:3, 3]).max() < 0.003
    assert inliers[~outliers].mean() > 0.98 and inliers[outliers].mean() < 0.05
    assert ransac_kabsch(src[:2], dst[:2], np.random.default_rng(0), 10, 0.01)[0] is None


def test_static_returns_identities(door_sample):
    sample = door_sample.for_method(STATIC.uses_ground_truth)
    result = STATIC.run(sample, STATIC.resolve_config(), FakeRunContext())
    motion = result.object_motion
    assert motion.part_transforms.shape == (1, N_FRAMES, 4, 4)
    np.testing.assert_array_equal(motion.part_transforms, np.broadcast_to(np.eye(4), (1, N_FRAMES, 4, 4)))
    assert motion.point_labels.shape == (len(door_sample.canonical_object.points),)
    assert not motion.point_labels.any()
    assert motion.joints == (None,)
    assert result.method == "static" and result.ablation == "default" and not STATIC.supervised_3d
