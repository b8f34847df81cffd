"""synth-rigid: a tiny set (a chair push, a box lift; 64×48, ~40 frames) generated once, and its contracts.

Needs anny (its cache as in tests/test_body_models.py). About 40 s on one core.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from arthoi_bench.api import DatasetError
from arthoi_bench.body import FOOT_JOINTS, JOINT_INDEX

pytest.importorskip("anny")

from arthoi_bench.datasets.synth_hoi.ik import IKConfig  # noqa: E402
from arthoi_bench.datasets.synth_hoi.motion import ScenarioConfig  # noqa: E402
from arthoi_bench.datasets.synth_hoi.prior import PriorErrorConfig  # noqa: E402
from arthoi_bench.datasets.synth_rigid import SyntheticRigidSet  # noqa: E402
from arthoi_bench.datasets.synth_rigid.generator import (  # noqa: E402
    OBJECT_LABEL,
    SynthRigidConfig,
    draw_setup,
    generate_set,
)
from arthoi_bench.datasets.synth_rigid.motion import RigidScenarioConfig  # noqa: E402

TINY = SynthRigidConfig(
    width=64,
    height=48,
    min_frames=36,
    max_frames=36,
    supersample=1,
    n_points=600,
    samples=("push-chair", "lift-box"),
    scenario=ScenarioConfig(
        idle_frames=(2, 2),
        reach_frames=(12, 12),
        hold_frames=(2, 2),
        min_open_frames=10,
        release_frames=(8, 8),
        ik=IKConfig(iterations=12, refine_iterations=150),
    ),
    rigid=RigidScenarioConfig(
        lift_reach_frames=(12, 12), lift_release_frames=(8, 8), top_hold_frames=(2, 2), min_lift_frames=6
    ),
    prior=PriorErrorConfig(hand_miss_iterations=60),
)
SEED = 3
PUSH, LIFT = "00-push-chair", "01-lift-box"
HANDS = ("left", "right")


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data")
    generate_set(root, seed=SEED, config=TINY, show_progress=False, workers=1)
    return root


def _folder(root: Path) -> Path:
    return root / "synth-rigid" / f"seed-{SEED}"


@pytest.fixture(scope="module")
def samples(tiny_set):
    dataset = SyntheticRigidSet(tiny_set, SEED)
    return {sample_id: dataset.get(sample_id) for sample_id in (PUSH, LIFT)}


@pytest.fixture(scope="module")
def body():
    from arthoi_bench.body import get_body_model

    return get_body_model("anny")


def _gt_arrays(root: Path, sample_id: str) -> dict[str, np.ndarray]:
    with np.load(_folder(root) / sample_id / "ground_truth.npz") as data:
        return {k: data[k] for k in data.files}


def _meta(root: Path, sample_id: str) -> dict:
    return json.loads((_folder(root) / sample_id / "meta.json").read_text())


def _gt_result(sample):
    from arthoi_bench.api.result import HOIResult, HumanMotion, ObjectMotion

    gt = sample.ground_truth
    motion = gt.human_motion
    return HOIResult(
        sample_id=sample.id, method="ground-truth", ablation="default", n_frames=sample.n_frames,
        fps=sample.fps, object_motion=ObjectMotion(gt.part_transforms, gt.point_part_labels),
        human_motion=HumanMotion("anny", {k: motion[k] for k in ("transl", "global_orient", "pose")},
                                 motion["constants"]),
    )  # fmt: skip


def test_registered_dataset_opens_the_set(tiny_set):
    from arthoi_bench.registry import get_dataset

    spec = get_dataset("synth-rigid")
    assert spec.synthetic and spec.default_seed == 0
    dataset = spec.open(tiny_set, SEED)
    assert dataset.ids() == [PUSH, LIFT] and dataset.fingerprint()["name"] == "synth-rigid"
    assert (
        dataset.fingerprint()["digest"]
        == json.loads((_folder(tiny_set) / "manifest.json").read_text())["digest"]
    )
    with pytest.raises(DatasetError, match="synth-rigid"):
        spec.open(tiny_set, 99)
    with pytest.raises(DatasetError, match="unknown sample"):
        dataset.get("00-push-chiar")


def test_samples_have_consistent_shapes(samples, tiny_set):
    for sample in samples.values():
        gt, prior, n_frames = sample.ground_truth, sample.pose_prior, sample.n_frames
        assert 36 <= n_frames <= 48
        assert sample.video.shape == (n_frames, 48, 64, 3) and sample.video.dtype == np.uint8
        assert sample.masks.object.shape == sample.masks.human.shape == (n_frames, 48, 64)
        assert gt.depth.shape == (n_frames, 48, 64) and gt.part_masks.shape == (n_frames, 48, 64)
        assert sample.camera.K.shape == (3, 3) and (sample.camera.width, sample.camera.height) == (64, 48)
        assert set(prior.params) == {"transl", "global_orient", "pose"} and prior.body_model == "anny"
        assert prior.params["pose"].shape == gt.human_motion["pose"].shape == (n_frames, 21, 3)
        assert prior.foot_contacts.shape == (n_frames, 4)
        assert gt.human_motion["constants"]["phenotype"].shape == (6,)
        assert gt.part_transforms.shape == (2, n_frames, 4, 4) and gt.joint_states.shape == (2, n_frames)
        assert len(sample.canonical_object.points) == 600
        assert gt.contact_frames.dtype == bool and 5 < gt.contact_frames.sum() < n_frames
        assert not (sample.masks.human & sample.masks.object).any()
        np.testing.assert_array_equal(gt.part_masks > 0, sample.masks.object)
        assert set(np.unique(gt.part_masks)) <= {0, OBJECT_LABEL}
        assert sample.for_method().ground_truth is None and sample.for_method().pose_prior is prior
    assert samples[PUSH].prompt == "The person is pushing the chair."
    assert samples[LIFT].prompt == "The person is lifting the box."
    # The lifted box stands on a table: static scene geometry, neither object nor part.
    assert samples[PUSH].scene.mesh_vertices is None
    table = samples[LIFT].scene
    assert table.mesh_vertices.shape[1] == 3 and table.mesh_faces.max() < len(table.mesh_vertices)
    box_bottom = samples[LIFT].canonical_object.vertices[:, 2].min()
    assert abs(table.mesh_vertices[:, 2].max() - box_bottom) < 1e-5
    assert _meta(tiny_set, LIFT)["human"]["hands"] == ["left", "right"]
    assert len(_meta(tiny_set, PUSH)["human"]["hands"]) == 1


def test_object_motion_is_one_rigid_translation(samples):
    for sample in samples.values():
        gt = sample.ground_truth
        assert gt.joint_types == ("fixed", "prismatic") and gt.part_names[0] == "static base (empty)"
        # Part 0 is an empty static base: no points, no vertices, identity; part 1 is the whole object.
        assert (gt.point_part_labels == 1).all() and (gt.vertex_part_labels == 1).all()
        np.testing.assert_array_equal(
            gt.part_transforms[0], np.broadcast_to(np.eye(4), gt.part_transforms[0].shape)
        )
        moving = gt.part_transforms[1]
        np.testing.assert_allclose(
            moving[:, :3, :3], np.broadcast_to(np.eye(3), (sample.n_frames, 3, 3)), atol=1e-12
        )
        np.testing.assert_allclose(
            moving[:, :3, 3], gt.joint_states[1][:, None] * gt.joint_axes[1], atol=1e-12
        )
        assert np.linalg.norm(gt.joint_axes[1]) == pytest.approx(1.0)
        assert moving[0, :3, 3] == pytest.approx(np.zeros(3)) and gt.joint_states[1].max() > 0.1
    push, lift = samples[PUSH].ground_truth, samples[LIFT].ground_truth
    assert push.joint_axes[1] == pytest.approx([0, 1, 0]) and lift.joint_axes[1] == pytest.approx([0, 0, 1])
    # A push keeps its end position, a lift puts the box back.
    assert push.joint_states[1, -1] == push.joint_states[1].max() and lift.joint_states[
        1, -1
    ] == pytest.approx(0)


def test_posed_object_points_land_in_the_object_mask(samples):
    from scipy.ndimage import binary_dilation

    for sample in samples.values():
        gt, camera = sample.ground_truth, sample.camera
        points = sample.canonical_object.points.astype(np.float64)
        rotation, translation = camera.world2cam[:3, :3], camera.world2cam[:3, 3]
        for t in np.linspace(0, sample.n_frames - 1, 5).round().astype(int):
            posed = points @ gt.part_transforms[1, t, :3, :3].T + gt.part_transforms[1, t, :3, 3]
            cam = posed @ rotation.T + translation
            uv = cam[:, :2] / cam[:, 2:] @ camera.K[:2, :2].T + camera.K[:2, 2]
            col, row = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
            inside = (col >= 0) & (col < camera.width) & (row >= 0) & (row < camera.height)
            assert inside.all()
            # Points the depth map sees lie on the mask (where fingers touch the object, the depth agrees
            # but the pixel is the human's); at 64×48 a point by the box's base sees the floor's depth too,
            # so allow a pixel there.
            visible = (np.abs(gt.depth[t, row, col] - cam[:, 2]) < 0.005) & ~sample.masks.human[t, row, col]
            assert visible.sum() > 30, (sample.id, t, visible.sum())
            mask = sample.masks.object[t]
            assert mask[row[visible], col[visible]].mean() > 0.9
            assert binary_dilation(mask)[row[visible], col[visible]].all()


def test_hands_hold_the_object_and_feet_stay_planted(body, samples, tiny_set):
    from arthoi_bench.geometry.rotations import apply_transform
    from arthoi_bench.metrics.contact import point_mesh_distances

    threshold = TINY.scenario.contact_threshold_m
    for sample_id, sample in samples.items():
        gt, arrays, meta = sample.ground_truth, _gt_arrays(tiny_set, sample_id), _meta(tiny_set, sample_id)
        motion = gt.human_motion
        _, joints = body.forward(
            {k: motion[k] for k in ("transl", "global_orient", "pose")}, motion["constants"]
        )
        canonical = sample.canonical_object
        held = np.flatnonzero(gt.contact_frames)
        for k, hand in enumerate(HANDS):
            if hand not in meta["human"]["hands"]:
                assert np.isnan(arrays["hand_grasp_points"][:, k]).all()
                continue
            contact = arrays["hand_contact_frames"][:, k]
            middle1 = joints[:, JOINT_INDEX[f"{hand}_middle1"]]
            # IK accuracy (synth-hoi's measure): the middle-finger base on its target, in cm.
            error = np.linalg.norm(middle1 - arrays["hand_middle1_targets"][:, k], axis=1)[contact]
            assert error.mean() < 0.012 and error.max() < 0.025, (sample_id, hand, error)
            assert (
                np.linalg.norm(middle1 - arrays["hand_grasp_points"][:, k], axis=1)[contact].max() < threshold
            )
            # … and on the posed object surface.
            posed = apply_transform(gt.part_transforms[1, held], canonical.vertices.astype(np.float64)[None])
            distance = point_mesh_distances(middle1[held][:, None], posed, canonical.faces)[:, 0]
            assert distance.max() < threshold, (sample_id, hand, distance.max())
        # Planted feet stay where they are: a foot joint in GT contact drifts < 1 cm over its interval.
        feet = joints[:, [JOINT_INDEX[name] for name in FOOT_JOINTS]]
        planted = arrays["foot_contacts"]
        assert planted.mean() > 0.5
        for k in range(4):
            starts = np.flatnonzero(np.diff(np.concatenate([[0], planted[:, k].astype(int)])) == 1)
            for start in starts:
                stop = start + int(np.argmin(np.concatenate([planted[start:, k], [False]])))
                drift = np.linalg.norm(feet[start:stop, k, :2] - feet[start, k, :2], axis=1).max()
                assert drift < 0.01, (sample_id, FOOT_JOINTS[k], start, drift)
        # The object moves only while the hands hold it.
        moving = np.flatnonzero(np.abs(np.diff(gt.joint_states[1])) > 1e-9) + 1
        assert set(moving) <= set(held), sample_id


def test_ground_truth_is_clean_by_the_toolkit_metrics(samples):
    """Penetration and foot sliding of the GT motion, measured with the metrics the benchmark reports."""
    from arthoi_bench.registry import get_metric

    for sample in samples.values():
        result = _gt_result(sample)
        values = {}
        for name in ("penetration", "foot_sliding", "contact_fingers", "rotation_error", "translation_error"):
            spec = get_metric(name)
            record = spec.evaluate(result, sample, spec.params)
            assert record.status == "ok", (name, record.reason)
            values[name] = record.values
        assert values["penetration"]["ratio"] < 0.01 and values["penetration"]["max_depth"] < 0.025, values
        assert values["penetration"]["floor_ratio"] < 1e-4
        if sample.scene.mesh_vertices is not None:
            assert values["penetration"]["scene_max_depth"] < 0.01
        # Pushing, each foot steps once (about 4 frames in this tiny set): lift-off and landing count.
        assert values["foot_sliding"]["foot_sliding"] < 0.005
        assert values["contact_fingers"]["recall"] == pytest.approx(1.0)
        # The articulation metrics treat part 1 (the object) as the moving part: the GT scores 0.
        assert values["rotation_error"]["max"] == pytest.approx(0.0, abs=1e-9)
        assert values["translation_error"]["max"] == pytest.approx(0.0, abs=1e-9)


def test_generation_is_deterministic_and_seeds_differ(tiny_set, tmp_path):
    # The push sample alone, same seed: the same bytes (its data do not depend on the other samples).
    again = generate_set(
        tmp_path / "again", seed=SEED, config=dataclasses.replace(TINY, samples=TINY.samples[:1]),
        show_progress=False, workers=1,
    )  # fmt: skip
    first, second = _folder(tiny_set) / PUSH, again / PUSH
    names = sorted(p.relative_to(first).as_posix() for p in first.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(second).as_posix() for p in second.rglob("*") if p.is_file())
    for name in names:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name
    manifest = lambda folder: json.loads((folder / "manifest.json").read_text())  # noqa: E731
    assert manifest(again)["samples"][0]["digest"] == manifest(_folder(tiny_set))["samples"][0]["digest"]
    # Another seed: another person and another object.
    same, other = draw_setup(1, "lift-box", SEED, TINY), draw_setup(1, "lift-box", SEED + 1, TINY)
    assert not np.array_equal(same.phenotype, other.phenotype)
    assert not np.array_equal(same.obj.mesh.vertices, other.obj.mesh.vertices)


def _copy(tiny_set: Path, tmp_path: Path) -> Path:
    root = tmp_path / "data"
    shutil.copytree(tiny_set, root)
    return root


@pytest.mark.parametrize(
    ("file", "field", "corrupt"),
    [
        ("human_motion.npz", "pose", lambda a: np.full_like(a, np.nan)),
        ("pose_prior.npz", "foot_contacts", lambda a: a.astype(np.float32)),
        ("ground_truth.npz", "hand_grasp_points", lambda a: a[:5]),
        ("ground_truth.npz", "hand_contact_frames", lambda a: a.astype(np.int8)),
        ("scene_mesh.npz", "faces", lambda a: a + 10**6),
    ],
)
def test_loader_names_file_and_field(tiny_set, tmp_path, file, field, corrupt):
    root = _copy(tiny_set, tmp_path)
    path = _folder(root) / LIFT / file
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays[field] = corrupt(arrays[field])
    np.savez(path, **arrays)
    with pytest.raises(DatasetError, match=rf"{file}.*{field}"):
        SyntheticRigidSet(root, SEED).get(LIFT)


@pytest.mark.parametrize(
    ("path", "message"),
    [
        ("scene_mesh.npz", r"scene_mesh\.npz: missing"),
        ("rgb/00007.png", r"rgb/00007\.png: missing frame"),
        ("meta.json", r"meta\.json: missing"),
    ],
)
def test_loader_rejects_missing_files(tiny_set, tmp_path, path, message):
    root = _copy(tiny_set, tmp_path)
    (_folder(root) / LIFT / path).unlink()
    with pytest.raises(DatasetError, match=message):
        SyntheticRigidSet(root, SEED).get(LIFT)


def test_loader_rejects_a_corrupt_frame_and_manifest(tiny_set, tmp_path):
    root = _copy(tiny_set, tmp_path)
    (_folder(root) / PUSH / "labels" / "00003.png").write_bytes(b"not a png")
    with pytest.raises(DatasetError, match=r"labels/00003\.png: unreadable"):
        SyntheticRigidSet(root, SEED).get(PUSH)
    (_folder(root) / "manifest.json").unlink()
    with pytest.raises(DatasetError, match="manifest.json"):
        SyntheticRigidSet(root, SEED)
