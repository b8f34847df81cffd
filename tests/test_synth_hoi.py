"""synth-hoi: a tiny set (one cabinet, 38 frames, 64×48) generated once per module, and its contracts.

Needs anny (its cache as in tests/test_body_models.py). About 25 s on two cores.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from arthoi_bench.api import DatasetError
from arthoi_bench.body import FOOT_JOINTS, JOINT_INDEX

pytest.importorskip("anny")

from arthoi_bench.datasets.synth_hoi import SyntheticHOISet  # noqa: E402
from arthoi_bench.datasets.synth_hoi.generator import SynthHOIConfig, draw_setup, generate_set  # noqa: E402
from arthoi_bench.datasets.synth_hoi.ik import IKConfig  # noqa: E402
from arthoi_bench.datasets.synth_hoi.motion import ScenarioConfig  # noqa: E402
from arthoi_bench.datasets.synth_hoi.prior import PriorErrorConfig, smooth_noise  # noqa: E402

TINY = SynthHOIConfig(
    width=64,
    height=48,
    min_frames=36,
    max_frames=36,
    supersample=1,
    n_points=500,
    assets=("proc-cabinet",),
    scenario=ScenarioConfig(
        idle_frames=(2, 2),
        reach_frames=(12, 12),
        hold_frames=(2, 2),
        min_open_frames=10,
        release_frames=(8, 8),
        ik=IKConfig(iterations=12, refine_iterations=200),
    ),
    prior=PriorErrorConfig(hand_miss_iterations=60),
)
SAMPLE = "00-proc-cabinet"


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data")
    generate_set(root, seed=3, config=TINY, show_progress=False, workers=1)
    return root


@pytest.fixture(scope="module")
def sample(tiny_set):
    return SyntheticHOISet(tiny_set, 3).get(SAMPLE)


@pytest.fixture(scope="module")
def body():
    from arthoi_bench.body import get_body_model

    return get_body_model("anny")


def _gt_forward(body, sample):
    motion = sample.ground_truth.human_motion
    params = {k: motion[k] for k in ("transl", "global_orient", "pose")}
    return body.forward(params, motion["constants"])


def _gt_arrays(tiny_set) -> dict[str, np.ndarray]:
    with np.load(tiny_set / "synth-hoi" / "seed-3" / SAMPLE / "ground_truth.npz") as data:
        return {k: data[k] for k in data.files}


def test_sample_has_inputs_prior_and_ground_truth(sample):
    gt, prior = sample.ground_truth, sample.pose_prior
    n_frames = sample.n_frames
    assert n_frames == 38 and sample.video.shape == (n_frames, 48, 64, 3)
    assert sample.prompt == "The person is opening the cabinet."
    assert gt.human_motion["body_model"] == "anny" and prior.body_model == "anny"
    assert gt.human_motion["pose"].shape == (n_frames, 21, 3)
    assert gt.human_motion["transl"].shape == (n_frames, 3)
    assert gt.human_motion["constants"]["phenotype"].shape == (6,)
    assert set(prior.params) == {"transl", "global_orient", "pose"}
    assert prior.foot_contacts.shape == (n_frames, 4)
    assert gt.contact_frames.dtype == bool and 5 < gt.contact_frames.sum() < n_frames
    np.testing.assert_allclose(gt.part_transforms[:, 0], np.broadcast_to(np.eye(4), (2, 4, 4)), atol=1e-12)
    assert gt.joint_types == ("fixed", "revolute") and gt.joint_states[1, -1] > np.deg2rad(20)
    # The part is closed until the hand holds it and keeps its opening after the release.
    first_contact = int(np.flatnonzero(gt.contact_frames)[0])
    assert np.all(gt.joint_states[1, :first_contact] == 0)
    assert gt.joint_states[1, -1] == gt.joint_states[1, -4]
    # A method sees the prior but no ground truth.
    assert sample.for_method().ground_truth is None and sample.for_method().pose_prior is prior


def test_ik_reaches_the_handle_and_feet_stay_planted(body, sample, tiny_set):
    gt = _gt_arrays(tiny_set)
    hand = json.loads((tiny_set / "synth-hoi" / "seed-3" / SAMPLE / "meta.json").read_text())["human"]["hand"]
    _, joints = _gt_forward(body, sample)
    contact = sample.ground_truth.contact_frames
    middle1, wrist = joints[:, JOINT_INDEX[f"{hand}_middle1"]], joints[:, JOINT_INDEX[f"{hand}_wrist"]]
    held = np.isfinite(gt["middle1_targets"][:, 0]) & contact
    assert held.sum() >= 5
    middle1_error = np.linalg.norm(middle1 - gt["middle1_targets"], axis=1)[held]
    wrist_error = np.linalg.norm(wrist - gt["wrist_targets"], axis=1)[held]
    assert middle1_error.max() < 0.02 and middle1_error.mean() < 0.01, middle1_error
    assert wrist_error.max() < 0.02 and wrist_error.mean() < 0.01, wrist_error
    threshold = TINY.scenario.contact_threshold_m  # contact frames are those within it
    assert np.linalg.norm(middle1 - gt["grasp_points"], axis=1)[contact].max() < threshold
    # Feet: while a foot joint is in contact its position does not drift (< 1 cm over the interval).
    feet = joints[:, [JOINT_INDEX[name] for name in FOOT_JOINTS]]
    planted = gt["foot_contacts"]
    assert planted.mean() > 0.5
    for k in range(4):
        starts = np.flatnonzero(np.diff(np.concatenate([[0], planted[:, k].astype(int)])) == 1)
        for start in starts:
            stop = start + int(np.argmin(np.concatenate([planted[start:, k], [False]])))
            drift = np.linalg.norm(feet[start:stop, k, :2] - feet[start, k, :2], axis=1).max()
            assert drift < 0.01, (FOOT_JOINTS[k], start, drift)


def test_masks_are_consistent(sample):
    human, obj = sample.masks.human, sample.masks.object
    assert not (human & obj).any()
    parts = sample.ground_truth.part_masks
    np.testing.assert_array_equal(parts > 0, obj)  # part mask ⊂ object mask (and covers it)
    assert human.any(axis=(1, 2)).all() and (parts == 2).any(axis=(1, 2)).all()


def test_depth_equals_ray_cast_depth(body, sample):
    import trimesh

    from arthoi_bench.geometry.rotations import apply_transform

    gt, canonical, cam = sample.ground_truth, sample.canonical_object, sample.camera
    vertices, _ = _gt_forward(body, sample)
    rng = np.random.default_rng(0)
    for t in (0, sample.n_frames // 2, sample.n_frames - 1):
        posed = canonical.vertices.astype(np.float64).copy()
        for k in range(gt.n_parts):
            sel = gt.vertex_part_labels == k
            posed[sel] = apply_transform(gt.part_transforms[k, t], posed[sel])
        human = trimesh.Trimesh(vertices[t], body.faces(), process=False)
        mesh = trimesh.util.concatenate([trimesh.Trimesh(posed, canonical.faces, process=False), human])
        rows, cols = np.nonzero((gt.part_masks[t] > 0) | sample.masks.human[t])
        pick = rng.choice(len(rows), size=min(150, len(rows)), replace=False)
        pix = np.stack([cols[pick], rows[pick], np.ones(len(pick))], axis=1).astype(float)
        rays_cam = np.linalg.solve(cam.K, pix.T).T
        rotation, translation = cam.world2cam[:3, :3], cam.world2cam[:3, 3]
        directions = rays_cam @ rotation / np.linalg.norm(rays_cam, axis=1, keepdims=True)
        eye = -rotation.T @ translation
        hits, index, _ = mesh.ray.intersects_location(
            np.broadcast_to(eye, directions.shape), directions, multiple_hits=False
        )
        assert len(index) > 0.95 * len(pick)
        depth_cast = (hits - eye) @ rotation[2]
        depth_stored = gt.depth[t][rows[pick][index], cols[pick][index]]
        close = np.abs(depth_cast - depth_stored) < 0.002  # millimetre PNGs; edge pixels may differ
        assert close.mean() > 0.95, (t, close.mean())


def test_pose_prior_error_magnitudes(body, sample, tiny_set):
    import torch
    from scipy.spatial.transform import Rotation

    from arthoi_bench.datasets.synth_hoi.skeleton import AnnySkeleton

    gt = _gt_arrays(tiny_set)
    meta = json.loads((tiny_set / "synth-hoi" / "seed-3" / SAMPLE / "meta.json").read_text())
    hand = meta["human"]["hand"]
    truth, prior = sample.ground_truth.human_motion, sample.pose_prior.params
    contact = sample.ground_truth.contact_frames
    # Hand miss: with the true root, the prior's wrist is |o| (2–6 cm) off during contact.
    skeleton = AnnySkeleton(body, truth["constants"]["phenotype"])
    root = (torch.as_tensor(truth["transl"]), torch.as_tensor(truth["global_orient"]))
    wrist = JOINT_INDEX[f"{hand}_wrist"]
    with torch.no_grad():
        true_wrist = skeleton.joints(*root, torch.as_tensor(truth["pose"]))[:, wrist].numpy()
        prior_wrist = skeleton.joints(*root, torch.as_tensor(prior["pose"]))[:, wrist].numpy()
    miss = np.linalg.norm(prior_wrist - true_wrist, axis=1)[contact]
    offset = float(np.linalg.norm(gt["prior_hand_offset"]))
    assert 0.02 <= offset <= 0.06 and 0.02 - 0.003 <= miss.mean() <= 0.06 + 0.003
    assert abs(miss.mean() - offset) < 0.005
    # Rotation noise on the joints the hand-miss IK leaves alone: per-component std ≈ the setting.
    arm = {f"{hand}_{name}" for name in ("shoulder", "elbow", "wrist")}
    from arthoi_bench.body.anny_model import POSE_JOINTS

    rows = [k for k, name in enumerate(POSE_JOINTS) if name not in arm]
    relative = (
        Rotation.from_rotvec(prior["pose"][:, rows].reshape(-1, 3))
        * Rotation.from_rotvec(truth["pose"][:, rows].reshape(-1, 3)).inv()
    )
    std = np.degrees(relative.as_rotvec().std())
    config = TINY.prior
    expected = np.hypot(config.rotation_noise_deg, config.jitter_rotation_deg)
    assert 0.6 * expected < std < 1.4 * expected, std
    # Depth error along the camera ray: the pelvis's camera distance scales by 1 + s, |s| in [1 %, 4 %].
    world2cam = sample.camera.world2cam
    to_cam = lambda p: p @ world2cam[:3, :3].T + world2cam[:3, 3]  # noqa: E731
    ratio = np.linalg.norm(to_cam(prior["transl"]), axis=1) / np.linalg.norm(to_cam(truth["transl"]), axis=1)
    s = float(gt["prior_depth_error"])
    assert 0.01 <= abs(s) <= 0.04 and abs(np.median(ratio) - 1 - s) < 0.006
    # Foot contacts: the ground truth with a few flipped entries.
    flipped = (sample.pose_prior.foot_contacts != gt["foot_contacts"]).mean()
    assert flipped < 0.15


def test_smooth_noise_has_unit_variance_and_is_smooth():
    noise = smooth_noise(np.random.default_rng(0), (20000, 3), 6.0)
    assert abs(noise.std() - 1.0) < 0.05
    assert np.abs(np.diff(noise, axis=0)).mean() < 0.3  # white noise would give about 1.13


def test_generation_is_deterministic_and_seeds_differ(tiny_set, tmp_path, sample):
    again = generate_set(tmp_path / "again", seed=3, config=TINY, show_progress=False, workers=1)
    manifest = lambda folder: json.loads((folder / "manifest.json").read_text())  # noqa: E731
    assert manifest(again)["digest"] == manifest(tiny_set / "synth-hoi" / "seed-3")["digest"]
    for name in ("human_motion.npz", "pose_prior.npz", "ground_truth.npz"):
        a = np.load(again / SAMPLE / name)
        b = np.load(tiny_set / "synth-hoi" / "seed-3" / SAMPLE / name)
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key])
    np.testing.assert_array_equal(SyntheticHOISet(tmp_path / "again", 3).get(SAMPLE).video, sample.video)
    # Another seed draws another person and another cabinet (the rest of the sample follows from these).
    same, other = draw_setup(0, "proc-cabinet", 3, TINY), draw_setup(0, "proc-cabinet", 4, TINY)
    np.testing.assert_array_equal(same.phenotype, sample.ground_truth.human_motion["constants"]["phenotype"])
    assert not np.array_equal(other.phenotype, same.phenotype)
    assert not np.array_equal(other.obj.part.mesh.vertices, same.obj.part.mesh.vertices)


@pytest.mark.parametrize(
    ("file", "field", "corrupt"),
    [
        ("human_motion.npz", "pose", lambda a: np.full_like(a, np.nan)),
        ("human_motion.npz", "transl", lambda a: a[:-1]),
        ("pose_prior.npz", "foot_contacts", lambda a: a.astype(np.float32)),
        ("ground_truth.npz", "contact_frames", lambda a: a[:5]),
    ],
)
def test_loader_names_file_and_field(tiny_set, tmp_path, file, field, corrupt):
    root = tmp_path / "data"
    shutil.copytree(tiny_set, root)
    path = root / "synth-hoi" / "seed-3" / SAMPLE / file
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays[field] = corrupt(arrays[field])
    np.savez(path, **arrays)
    with pytest.raises(DatasetError, match=rf"{file}.*{field}"):
        SyntheticHOISet(root, 3).get(SAMPLE)


def test_loader_rejects_a_missing_frame(tiny_set, tmp_path):
    root = tmp_path / "data"
    shutil.copytree(tiny_set, root)
    (root / "synth-hoi" / "seed-3" / SAMPLE / "labels" / "00031.png").unlink()
    with pytest.raises(DatasetError, match=r"labels/00031\.png: missing frame"):
        SyntheticHOISet(root, 3).get(SAMPLE)


def test_registered_dataset_opens_the_set(tiny_set):
    from arthoi_bench.registry import get_dataset

    spec = get_dataset("synth-hoi")
    assert spec.synthetic and spec.default_seed == 0
    dataset = spec.open(tiny_set, 3)
    assert dataset.ids() == [SAMPLE] and dataset.fingerprint()["name"] == "synth-hoi"
    with pytest.raises(DatasetError, match="synth-hoi"):
        spec.open(tiny_set, 99)


def test_skeleton_matches_the_full_body_model(body):
    import torch

    from arthoi_bench.datasets.synth_hoi.skeleton import N_BONE_JOINTS, AnnySkeleton

    phenotype = np.array([0.3, 0.55, 0.4, 0.6, 0.45, 0.5])
    skeleton = AnnySkeleton(body, phenotype)
    rng = np.random.default_rng(1)
    transl, orient = torch.tensor(rng.normal(0, 0.3, (3, 3))), torch.tensor(rng.normal(0, 0.5, (3, 3)))
    pose = torch.tensor(rng.normal(0, 0.4, (3, 21, 3)))
    _, joints = body.forward_torch(transl, orient, pose, torch.tensor(phenotype))
    bone_joints = skeleton.joints(transl, orient, pose)[:, :N_BONE_JOINTS]
    torch.testing.assert_close(bone_joints, joints[:, :N_BONE_JOINTS])


def test_leg_ik_puts_the_feet_on_their_targets(body):
    import torch

    from arthoi_bench.datasets.synth_hoi.ik import leg_ik, slot
    from arthoi_bench.datasets.synth_hoi.skeleton import AnnySkeleton

    skeleton = AnnySkeleton(body, np.full(6, 0.5))
    zero = torch.zeros(1, 3, dtype=torch.float64)
    rest = skeleton.joints(zero, zero, torch.zeros(1, 21, 3, dtype=torch.float64))[0].numpy()
    rng = np.random.default_rng(2)
    transl = np.array([0.0, 0.0, 0.80]) + rng.normal(0, 0.03, (4, 3))
    transl[:, 2] = np.minimum(transl[:, 2], 0.83)  # the feet stay within the legs' reach
    orient = np.zeros((4, 3))
    orient[:, 2] = np.pi + rng.normal(0, 0.2, 4)
    pose = np.zeros((4, 21, 3))
    targets = {}
    for side in ("left", "right"):
        turn = np.diag([-1.0, -1.0, 1.0])  # the feet of a body standing at the origin, heading π
        ankle = np.tile(turn @ rest[JOINT_INDEX[f"{side}_ankle"]] + [0, 0, 0.86], (4, 1))
        toe = np.tile(turn @ rest[JOINT_INDEX[f"{side}_foot"]] + [0, 0, 0.86], (4, 1))
        rotations, miss = leg_ik(rest, transl, orient, side, ankle, toe)
        assert miss.max() < 1e-9
        for k, joint in enumerate(("hip", "knee", "ankle")):
            pose[:, slot(f"{side}_{joint}")] = rotations[:, k]
        targets[side] = (ankle, toe)
    joints = skeleton.joints(torch.tensor(transl), torch.tensor(orient), torch.tensor(pose)).numpy()
    for side, (ankle, toe) in targets.items():
        np.testing.assert_allclose(joints[:, JOINT_INDEX[f"{side}_ankle"]], ankle, atol=1e-9)
        np.testing.assert_allclose(joints[:, JOINT_INDEX[f"{side}_foot"]], toe, atol=1e-9)
        knee = joints[:, JOINT_INDEX[f"{side}_knee"]] - joints[:, JOINT_INDEX[f"{side}_hip"]]
        forward = np.stack([np.sin(orient[:, 2]), -np.cos(orient[:, 2])], axis=1)
        assert ((knee[:, :2] * forward).sum(1) > 0).all()  # knees bend forwards


def test_arthoi_runs_stage_two_on_a_synth_hoi_sample(sample):
    """End to end on the tiny sample: Stage I, contact targets, Stage II through Anny (few iterations)."""
    from arthoi_bench.body import get_body_model
    from arthoi_bench.methods.arthoi.method import SPEC
    from arthoi_bench.runner import Context

    inputs = sample.for_method(())
    assert inputs.ground_truth is None and inputs.pose_prior is not None
    overrides = {"write_outputs": "false", "iterations": "30", "human_iterations": "25",
                 "human_batch_frames": "8", "human_gaussians": "300"}  # fmt: skip
    config = SPEC.resolve_config(None, overrides)
    result = SPEC.run(inputs, config, Context(seed=0, show_progress=False))
    result.validate(n_points=len(sample.canonical_object.points))
    motion = result.human_motion
    assert motion is not None and motion.body_model == "anny"
    prior = inputs.pose_prior.params
    for name in ("transl", "global_orient", "pose"):
        assert motion.params[name].shape == prior[name].shape and np.isfinite(motion.params[name]).all()
    assert not np.allclose(motion.params["pose"], prior["pose"])  # Stage II moved the body
    assert result.timings["stage2"] > 0 and np.isfinite(result.diagnostics["stage2_loss_curve"]).all()
    vertices, joints = get_body_model("anny").forward(motion.params, motion.constants)
    assert np.isfinite(vertices).all() and joints.shape[:2] == (sample.n_frames, 28)
    # Off: no human motion, said in the log (not a silent prior pass-through).
    off = SPEC.run(inputs, SPEC.resolve_config(None, {**overrides, "human_stage": "false"}),
                   Context(seed=0, show_progress=False))  # fmt: skip
    assert off.human_motion is None


def test_joint_stage_moves_object_and_human_together(sample):
    """The joint_opt stage on the tiny sample, given its true moving part (a test of the stage, not of the
    segmentation, which on this 64×48 video may find nothing moving): object and body both change."""
    from arthoi_bench.methods.arthoi.flow_segmentation import render_canonical
    from arthoi_bench.methods.arthoi.joint_stage import run_joint_stage
    from arthoi_bench.methods.arthoi.method import SPEC, build_cloud, track_object
    from arthoi_bench.runner import Context

    inputs = sample.for_method(())
    overrides = {"write_outputs": "false", "joint_iterations": "12", "joint_target_every": "6",
                 "human_batch_frames": "8", "human_gaussians": "300",
                 "appearance_iterations": "0"}  # fmt: skip
    config = SPEC.resolve_config("joint_opt", overrides)
    ctx = Context(seed=0, show_progress=False)
    render = render_canonical(inputs)
    cloud, _ = build_cloud(inputs, config, ctx, render)
    part = (sample.ground_truth.point_part_labels[cloud.point_index] > 0).astype(np.int64)
    assert 0 < part.sum() < len(part)
    binding = track_object(inputs, cloud, render.point_visible, config)
    out = run_joint_stage(inputs, cloud, part, binding, None, config, ctx)
    assert out.part_transforms.shape == (2, sample.n_frames, 4, 4)
    assert not np.allclose(out.part_transforms[1, 1:], np.eye(4))  # the door moved
    assert out.loss_curve.shape == (12,) and np.isfinite(out.loss_curve).all()
    assert out.targets is not None and out.motion is not None
    prior = inputs.pose_prior.params
    assert out.motion.params["pose"].shape == prior["pose"].shape
    assert not np.allclose(out.motion.params["pose"], prior["pose"])  # the body moved in the same stage
    assert np.isfinite(out.motion.params["transl"]).all()
