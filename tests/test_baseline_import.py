"""Baseline adapters and `arthoi-bench import`: each native layout → the same scores as the HOIResult itself.

Every test writes a small folder in one method's native layout for a toy sample (the analytic door of
``arthoi_bench.testing``, with a box human), imports it, scores it with `arthoi-bench eval`, and compares
with scoring the equivalent HOIResult directly; transforms and joints are also checked against known
answers (a y-up walk becomes the same z-up walk, a camera-frame axis becomes the world's +z).
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml

from arthoi_bench import registry
from arthoi_bench.api import HOIResult, HumanMotion, JointEstimate, ObjectMotion, UserError, ValidationError
from arthoi_bench.body.conversion import Y_UP_TO_Z_UP, smplx_params_y_up_to_z_up, y_up_to_z_up
from arthoi_bench.cli.main import main
from arthoi_bench.fileio import load_npy_restricted, load_pickle_restricted
from arthoi_bench.geometry.rotations import axis_angle_to_matrix, invert_transform, make_transform
from arthoi_bench.methods.baselines.adapters import ADAPTER_SPECS
from arthoi_bench.methods.baselines.adapters.base import SMPLX_FOOT_VERTICES
from arthoi_bench.store import RunDir, open_run
from arthoi_bench.testing import ToyHOIDataset, toy_human

SAMPLE = "toy-hoi-0"  # 8 frames
OBJECT_METRICS = "rotation_error,translation_error,axis_error"
HUMAN_METRICS = "smoothness,foot_sliding,contact"


@pytest.fixture(autouse=True)
def _toy_plugins(monkeypatch):
    monkeypatch.setenv("ARTHOI_BENCH_PLUGINS", "arthoi_bench.testing:PLUGINS")


@pytest.fixture
def sample():
    return ToyHOIDataset().get(SAMPLE)


def _rigid_motion(sample) -> np.ndarray:
    """(T, 4, 4): the whole toy object turning and sliding (a rigid motion with a known answer)."""
    n = sample.n_frames
    angles = np.linspace(0.0, 0.6, n)
    return np.stack([make_transform(axis_angle_to_matrix([0.2, 0.1, 1.0], a), [0.1 * a, 0.05 * a, 0.0])
                     for a in angles])  # fmt: skip


def _direct_scores(result: HOIResult, tmp_path: Path, metrics: str) -> dict:
    from arthoi_bench.runner import evaluate_run

    dataset = ToyHOIDataset()
    identity = {"method": "direct", "ablation": "default", "config": {}, "seed": 0,
                "dataset": dataset.fingerprint()}  # fmt: skip
    run = open_run(tmp_path / "direct", identity, {})
    run.save_result(result)
    specs = [registry.get_metric(m) for m in metrics.split(",")]
    return evaluate_run(run, dataset, specs, [result.sample_id], show_progress=False)


def _import(tmp_path: Path, adapter: str, source: Path, *extra: str) -> RunDir:
    out = tmp_path / "runs"
    code = main(["import", "-q", "--from", adapter, str(source), "-d", "toy-hoi", "--out", str(out),
                 "--samples", SAMPLE, "--no-eval", *extra])  # fmt: skip
    assert code == 0
    (run_path,) = (out / "toy-hoi" / adapter / "imported").iterdir()
    return RunDir(run_path)


def _assert_same_scores(run: RunDir, direct: dict, metrics: str, rel: float = 1e-9) -> dict:
    """Same statuses and values (``rel``: PLY files store float32 vertices, npz/npy/pickle float64)."""
    assert main(["eval", "-q", str(run.path), "--metrics", metrics]) == 0
    imported = run.read_scores()
    for key in (registry.get_metric(name).key for name in metrics.split(",")):
        ours, theirs = imported["metrics"][key], direct["metrics"][key]
        assert (ours["status"], ours["reason"]) == (theirs["status"], theirs["reason"]), key
        assert ours["values"].keys() == theirs["values"].keys()
        for name, value in theirs["values"].items():
            if value is None:
                assert ours["values"][name] is None
            else:
                assert ours["values"][name] == pytest.approx(value, rel=rel, abs=1e-9), (key, name)
    assert any(entry["status"] == "ok" for entry in imported["metrics"].values())
    return imported


# ------------------------------------------------------------------------------ restricted unpickler
class _RunsCode:
    def __init__(self, target: Path) -> None:
        self.target = target

    def __reduce__(self):
        return (os.system, (f"touch {self.target}",))


def test_restricted_unpickler_refuses_code_and_reads_arrays(tmp_path):
    evil = tmp_path / "evil.pkl"
    evil.write_bytes(pickle.dumps({"transl": _RunsCode(tmp_path / "pwned")}))
    with pytest.raises(ValidationError, match=r"evil\.pkl: unsafe or corrupt pickle .*refused global"):
        load_pickle_restricted(evil)
    assert not (tmp_path / "pwned").exists()
    good = tmp_path / "good.pkl"
    doc = {"transl": np.arange(6.0).reshape(2, 3), "name": "scene", "n": [1, 2.5], "f32": np.float32(2)}
    good.write_bytes(pickle.dumps(doc, protocol=2))
    loaded = load_pickle_restricted(good)
    np.testing.assert_array_equal(loaded["transl"], doc["transl"])
    assert loaded["name"] == "scene" and loaded["n"] == [1, 2.5] and loaded["f32"] == 2
    # np.save of a dict (D3D-HOI's params.npy) is an object array: same rules
    np.save(tmp_path / "params.npy", {"part_motion": np.ones(3), "obj_dim": [1.0, 2.0, 3.0]})
    assert load_npy_restricted(tmp_path / "params.npy")["obj_dim"] == [1.0, 2.0, 3.0]
    np.save(tmp_path / "evil.npy", np.array([_RunsCode(tmp_path / "pwned")], dtype=object))
    with pytest.raises(ValidationError, match="refused global"):
        load_npy_restricted(tmp_path / "evil.npy")
    assert not (tmp_path / "pwned").exists()
    np.save(tmp_path / "plain.npy", np.eye(4))
    np.testing.assert_array_equal(load_npy_restricted(tmp_path / "plain.npy"), np.eye(4))


# ------------------------------------------------------------------------------------ specs
def test_adapter_specs_are_registered_adapters_that_refuse_to_run(sample):
    capabilities = {"chois": {"HOI", "Phy"}, "lingo": {"HOI", "Phy"}, "trumans": {"HOI", "Phy"},
                    "zerohsi": {"HOI", "ZS"}}  # fmt: skip
    for name in ADAPTER_SPECS:
        spec = registry.get_method(name)
        assert spec.kind == "adapter" and spec.default_ablation == "imported"
        if name in capabilities:
            assert spec.capabilities == capabilities[name]
        with pytest.raises(UserError, match=f"arthoi-bench import --from {name}"):
            spec.run(sample, spec.resolve_config(), None)


def test_import_refuses_a_method_that_is_no_adapter(tmp_path, capsys):
    assert main(["import", "--from", "dummy", str(tmp_path), "-d", "toy-hoi", "--out", str(tmp_path)]) == 2
    assert "is not an adapter" in capsys.readouterr().err


# ------------------------------------------------------------------------------------ CHOIS
def _smplx_topology_human(sample):
    """The toy box human padded to the SMPL-X vertex count, its feet vertices at the toy heels/toes."""
    box, faces, joints = toy_human(sample.n_frames)
    vertices = np.repeat(box[:, :1], 10475, axis=1)
    vertices[:, :8] = box
    vertices[:, list(SMPLX_FOOT_VERTICES)] = joints[:, 24:28]
    return vertices, faces, joints


def _write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    import trimesh

    trimesh.Trimesh(vertices, faces, process=False).export(path)


def _write_chois(folder: Path, sample, joints24, human_vertices, faces, object2world) -> None:
    folder.mkdir(parents=True)
    np.savez(folder / "seq.npz", global_jpos=joints24)
    canonical = sample.canonical_object
    for t in range(len(joints24)):
        _write_ply(folder / f"{t:05d}.ply", human_vertices[t], faces)
        posed = canonical.vertices @ object2world[t, :3, :3].T + object2world[t, :3, 3]
        _write_ply(folder / f"{t:05d}_object.ply", posed, canonical.faces)


def test_chois_import_scores_as_the_hoiresult(tmp_path, sample):
    vertices, faces, joints = _smplx_topology_human(sample)
    motion = _rigid_motion(sample)
    _write_chois(tmp_path / "chois" / SAMPLE, sample, joints[:, :24], vertices, faces, motion)
    run = _import(tmp_path, "chois", tmp_path / "chois")
    result = run.load_result(SAMPLE)
    np.testing.assert_allclose(result.object_motion.part_transforms[0], motion, atol=1e-6)
    np.testing.assert_allclose(result.human_motion.params["joints"], joints, atol=1e-6)
    assert result.human_motion.body_model == "mesh"
    direct = HOIResult(
        SAMPLE, "direct", "default", sample.n_frames, sample.fps,
        object_motion=ObjectMotion(motion[None], np.zeros(len(sample.canonical_object.points), np.int64)),
        human_motion=HumanMotion("mesh", {"vertices": vertices, "joints": joints}, {"faces": faces}),
    )  # fmt: skip
    metrics = f"{OBJECT_METRICS},{HUMAN_METRICS}"
    _assert_same_scores(run, _direct_scores(direct, tmp_path, metrics), metrics, rel=1e-6)


def test_chois_frame_count_mismatch_names_the_file_and_field(tmp_path, sample, capsys):
    vertices, faces, joints = _smplx_topology_human(sample)
    folder = tmp_path / "chois" / SAMPLE
    _write_chois(folder, sample, joints[:, :24], vertices, faces, _rigid_motion(sample))
    np.savez(folder / "seq.npz", global_jpos=joints[:-1, :24])
    argv = ["import", "--from", "chois", str(tmp_path / "chois"), "-d", "toy-hoi", "--out", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "seq.npz: field 'global_jpos' has 7 frames, sample 'toy-hoi-0' has 8" in err


# ------------------------------------------------------------------------------------ SMPL-X based
SMPLX_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15]
for _wrist in (20, 21):
    for _finger in range(5):
        SMPLX_PARENTS += [_wrist, len(SMPLX_PARENTS), len(SMPLX_PARENTS) + 1]


@pytest.fixture(scope="module")
def smplx_dir(tmp_path_factory) -> Path:
    """Synthetic SMPLX_{NEUTRAL,MALE}.npz (right keys and shapes; joint j is vertex j)."""
    pytest.importorskip("smplx")
    rng = np.random.default_rng(0)
    n_v, n_faces = 10475, 20908
    joints = np.zeros((55, 3))
    joints[0] = [0.003, -0.35, 0.012]
    for j in range(1, 55):
        joints[j] = joints[SMPLX_PARENTS[j]] + rng.normal(scale=0.1, size=3)
        if j in (3, 6, 9, 12, 15):  # the spine to the head goes up (+y): an upright rest body
            joints[j] = joints[SMPLX_PARENTS[j]] + [0.0, 0.15, 0.0] + rng.normal(scale=0.01, size=3)
    owner = np.arange(n_v) % 55
    v_template = joints[owner] + np.where(
        np.arange(n_v)[:, None] < 55, 0.0, rng.normal(scale=0.02, size=(n_v, 3))
    )
    regressor = np.zeros((55, n_v))
    regressor[np.arange(55), np.arange(55)] = 1.0
    weights = np.zeros((n_v, 55))
    weights[np.arange(n_v), owner] = 1.0
    data = {
        "v_template": v_template, "f": rng.integers(0, n_v, size=(n_faces, 3)).astype(np.uint32),
        "shapedirs": (0.01 * rng.normal(size=(n_v, 3, 20))).astype(np.float32),
        "posedirs": np.zeros((n_v, 3, 54 * 9), np.float32), "J_regressor": regressor, "weights": weights,
        "kintree_table": np.stack([np.array(SMPLX_PARENTS) % 2**32, np.arange(55)]).astype(np.int64),
        "hands_componentsl": np.eye(45), "hands_componentsr": np.eye(45),
        "hands_meanl": np.zeros(45), "hands_meanr": np.zeros(45),
        "lmk_faces_idx": rng.integers(0, n_faces, size=51), "lmk_bary_coords": np.full((51, 3), 1.0 / 3.0),
    }  # fmt: skip
    folder = tmp_path_factory.mktemp("smplx")
    for gender in ("NEUTRAL", "MALE"):
        np.savez_compressed(folder / f"SMPLX_{gender}.npz", **data)
    return folder


def _y_up_walk(n_frames: int) -> dict[str, np.ndarray]:
    """SMPL-X parameters of a y-up walk: forward along +z (y-up's forward), legs swinging."""
    rng = np.random.default_rng(1)
    body_pose = 0.05 * rng.normal(size=(n_frames, 63))
    body_pose[:, 0] = 0.4 * np.sin(np.linspace(0, 2 * np.pi, n_frames))  # left hip swings
    return {
        "transl": np.column_stack(
            [np.zeros(n_frames), np.full(n_frames, 0.9), np.linspace(0, 0.8, n_frames)]
        ),
        "global_orient": np.tile([0.0, 0.3, 0.0], (n_frames, 1)),
        "body_pose": body_pose,
    }


def test_trumans_y_up_walk_becomes_the_same_z_up_walk(tmp_path, sample, smplx_dir, monkeypatch):
    from arthoi_bench.body.smplx_model import SMPLXBody

    monkeypatch.setenv("SMPLX_MODEL_DIR", str(smplx_dir))
    n = sample.n_frames
    walk = _y_up_walk(n)
    hands = {"left_hand_pose": np.zeros((n, 45)), "right_hand_pose": 0.1 * np.ones((n, 45))}
    object_y = np.stack([make_transform(axis_angle_to_matrix([0, 1, 0], 0.1 * t), [0.05 * t, 0.0, 0.02 * t])
                         for t in range(n)])  # fmt: skip
    folder = tmp_path / "trumans" / SAMPLE
    folder.mkdir(parents=True)
    (folder / "seq.pkl").write_bytes(pickle.dumps({**walk, **hands, "betas": np.zeros(10)}))
    np.save(folder / "object_mat.npy", object_y)
    run = _import(tmp_path, "trumans", tmp_path / "trumans")
    result = run.load_result(SAMPLE)
    body = SMPLXBody()
    _, joints_y = body.forward({**walk, **hands}, {})
    _, joints_z = body.forward(result.human_motion.params, result.human_motion.constants)
    np.testing.assert_allclose(joints_z, y_up_to_z_up(joints_y), rtol=0, atol=1e-6)  # the same walk, z-up
    assert joints_z[-1, 0, 1] < joints_z[0, 0, 1] - 0.7  # y-up forward (+z) is z-up −y
    # the object: C M_t M_0⁻¹ C⁻¹, written out independently
    rotate = make_transform(Y_UP_TO_Z_UP, np.zeros(3))
    expected = np.stack([rotate @ m @ invert_transform(object_y[0]) @ rotate.T for m in object_y])
    np.testing.assert_allclose(result.object_motion.part_transforms[0], expected, atol=1e-12)
    orient, transl = smplx_params_y_up_to_z_up(
        walk["global_orient"], walk["transl"], body.rest_pelvis(np.zeros(10))
    )
    direct = HOIResult(
        SAMPLE, "direct", "default", n, sample.fps,
        object_motion=ObjectMotion(expected[None], np.zeros(len(sample.canonical_object.points), np.int64)),
        human_motion=HumanMotion("smplx", {**walk, **hands, "global_orient": orient, "transl": transl},
                                 {"betas": np.zeros(10)}),
    )  # fmt: skip
    metrics = f"{OBJECT_METRICS},{HUMAN_METRICS}"
    _assert_same_scores(run, _direct_scores(direct, tmp_path, metrics), metrics)


def test_lingo_pickle_is_the_male_model_in_z_up(tmp_path, sample, smplx_dir, monkeypatch):
    from arthoi_bench.body.smplx_model import SMPLXBody

    monkeypatch.setenv("SMPLX_MODEL_DIR", str(smplx_dir))
    walk = _y_up_walk(sample.n_frames)
    folder = tmp_path / "lingo" / SAMPLE
    folder.mkdir(parents=True)
    (folder / "motion.pkl").write_bytes(pickle.dumps({**walk, "scene_name": "room", "raw_text": "walk"}))
    run = _import(tmp_path, "lingo", tmp_path / "lingo")
    result = run.load_result(SAMPLE)
    assert result.human_motion.body_model == "smplx-male" and result.object_motion is None
    assert result.diagnostics["raw_text"] == "walk"
    body = SMPLXBody(gender="male")
    _, joints_y = body.forward(walk, {})
    _, joints_z = body.forward(result.human_motion.params, {})
    np.testing.assert_allclose(joints_z, y_up_to_z_up(joints_y), rtol=0, atol=1e-6)
    orient, transl = smplx_params_y_up_to_z_up(walk["global_orient"], walk["transl"], body.rest_pelvis())
    direct = HOIResult(
        SAMPLE,
        "direct",
        "default",
        sample.n_frames,
        sample.fps,
        human_motion=HumanMotion("smplx-male", {**walk, "global_orient": orient, "transl": transl}),
    )
    _assert_same_scores(
        run, _direct_scores(direct, tmp_path, "smoothness,foot_sliding"), "smoothness,foot_sliding"
    )


def test_zerohsi_reads_smplx_and_object_poses(tmp_path, sample, smplx_dir, monkeypatch):
    monkeypatch.setenv("SMPLX_MODEL_DIR", str(smplx_dir))
    walk = _y_up_walk(sample.n_frames)
    folder = tmp_path / "zerohsi" / SAMPLE
    folder.mkdir(parents=True)
    np.savez(folder / "smplx.npz", **walk, betas=np.zeros((sample.n_frames, 10)))
    motion_z = _rigid_motion(sample)
    rotate = make_transform(Y_UP_TO_Z_UP, np.zeros(3))
    np.savez(folder / "object_pose.npz", object2world=rotate.T @ motion_z)  # the same motion, written y-up
    result = _import(tmp_path, "zerohsi", tmp_path / "zerohsi").load_result(SAMPLE)
    np.testing.assert_allclose(result.object_motion.part_transforms[0], motion_z, atol=1e-12)
    assert result.human_motion.body_model == "smplx"
    np.testing.assert_array_equal(result.human_motion.constants["betas"], np.zeros(10))


# ------------------------------------------------------------------------------------ articulated
def _door_truth(sample):
    gt = sample.ground_truth
    return gt.part_transforms, gt.point_part_labels.astype(np.int64), gt.joint_states[1]


def _direct_articulated(sample, transforms, labels) -> HOIResult:
    """The door's own motion, labels and joint (what both articulated fixtures encode)."""
    gt = sample.ground_truth
    door = JointEstimate("revolute", gt.joint_axes[1], gt.joint_pivots[1], gt.joint_states[1])
    return HOIResult(SAMPLE, "direct", "default", sample.n_frames, sample.fps,
                     object_motion=ObjectMotion(transforms, labels, (None, door)))  # fmt: skip


def test_d3d_hoi_camera_frame_door_lands_on_the_world_door(tmp_path, sample):
    from arthoi_bench.methods.baselines.adapters.d3d_hoi import rotation_6d_to_matrix

    transforms, labels, angles = _door_truth(sample)
    rot6d = np.array([0.9, 0.1, -0.3, 0.2, 1.0, 0.4])
    obj2cam = rotation_6d_to_matrix(rot6d)
    offset_cm = np.array([10.0, -20.0, 250.0])
    # the world door (axis +z through the origin) in D3D-HOI's frames: PyTorch3D camera, object, cm
    p3d_from_world = np.diag([-1.0, -1.0, 1.0]) @ sample.camera.world2cam[:3]
    axis_obj = obj2cam.T @ (p3d_from_world[:, :3] @ [0.0, 0.0, 1.0])
    origin_obj = obj2cam.T @ (100.0 * p3d_from_world[:, 3] - offset_cm)
    folder = tmp_path / "d3d" / SAMPLE
    folder.mkdir(parents=True)
    params = {"obj_rot_angle": rot6d, "obj_offset": offset_cm / 2.0, "obj_dim": [50.0, 80.0, 4.0],
              "part_motion": angles + 0.2}  # fmt: skip
    np.save(folder / "params.npy", params)
    (folder / "joint.json").write_text(json.dumps({"type": "rotation", "axis": axis_obj.tolist(),
                                                   "origin": origin_obj.tolist()}))  # fmt: skip
    run = _import(tmp_path, "d3d-hoi", tmp_path / "d3d", "-o", "scale=2")
    result = run.load_result(SAMPLE)
    np.testing.assert_allclose(result.object_motion.part_transforms, transforms, atol=1e-9)
    joint = result.object_motion.joints[1]
    np.testing.assert_allclose(joint.axis, [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(joint.states, angles, atol=1e-12)
    config = run.read_config()
    assert config["identity"]["import"]["adapter_version"] == "1"
    assert config["identity"]["import"]["source"] == str((tmp_path / "d3d").resolve())
    assert config["identity"]["uses_ground_truth"] == ["part_labels"]
    direct = _direct_scores(_direct_articulated(sample, transforms, labels), tmp_path, OBJECT_METRICS)
    scores = _assert_same_scores(run, direct, OBJECT_METRICS)
    assert scores["metrics"]["rotation_error@v1"]["values"]["max"] == pytest.approx(0.0, abs=1e-7)


def test_3dadn_per_frame_axes_with_own_labels(tmp_path, sample):
    transforms, labels, angles = _door_truth(sample)
    world2cam = sample.camera.world2cam
    n = sample.n_frames
    folder = tmp_path / "3dadn" / SAMPLE
    folder.mkdir(parents=True)
    axis_cam = np.tile(world2cam[:3, :3] @ [0.0, 0.0, 2.0], (n, 1))  # unnormalised, per frame
    pivot_cam = world2cam[:3, :3] @ np.array([0.0, 0.0, 0.3]) + world2cam[:3, 3]  # any point on the axis
    np.savez(folder / "articulation.npz", joint_type="revolute", axis=axis_cam, pivot=pivot_cam, angle=angles)
    np.save(folder / "part_labels.npy", labels)
    run = _import(tmp_path, "3dadn", tmp_path / "3dadn")
    result = run.load_result(SAMPLE)
    np.testing.assert_allclose(result.object_motion.part_transforms, transforms, atol=1e-9)
    assert result.diagnostics["labels_source"] == "part_labels.npy"
    _assert_same_scores(run, _direct_scores(_direct_articulated(sample, transforms, labels), tmp_path,
                                            OBJECT_METRICS), OBJECT_METRICS)  # fmt: skip


# ------------------------------------------------------------------------------------ object poses
def test_foundationpose_ob_in_cam_files(tmp_path, sample):
    motion = _rigid_motion(sample)
    object2world = motion @ make_transform(np.eye(3), [0.3, 0.2, 0.1])  # any object origin
    folder = tmp_path / "fp" / SAMPLE / "ob_in_cam"
    folder.mkdir(parents=True)
    for t, pose in enumerate(sample.camera.world2cam @ object2world):
        np.savetxt(folder / f"{1000 + t:06d}.txt", pose)
    run = _import(tmp_path, "object-pose", tmp_path / "fp")
    np.testing.assert_allclose(run.load_result(SAMPLE).object_motion.part_transforms[0], motion, atol=1e-9)


def test_object_pose_parts_in_cm_y_up(tmp_path, sample):
    transforms, labels, _ = _door_truth(sample)
    rotate = make_transform(Y_UP_TO_Z_UP, np.zeros(3))
    native = rotate.T @ transforms  # part → y-up world poses (part frame = canonical world)
    native[..., :3, 3] *= 100.0
    folder = tmp_path / "op" / SAMPLE
    folder.mkdir(parents=True)
    np.savez(folder / "object_pose.npz", part2world=native, point_labels=labels)
    run = _import(tmp_path, "object-pose", tmp_path / "op", "-o", "up_axis=y", "-o", "unit_scale=0.01")
    np.testing.assert_allclose(run.load_result(SAMPLE).object_motion.part_transforms, transforms, atol=1e-9)
    np.savez(folder / "object_pose.npz", part2world=native[:, :-1], point_labels=labels)
    with pytest.raises(ValidationError, match=r"object_pose\.npz: field 'part2world\[0\]' has 7 frames"):
        from arthoi_bench.methods.baselines.adapters.object_pose import SPEC, ObjectPoseConfig

        SPEC.run.import_sample(folder, sample, ObjectPoseConfig(up_axis="y", unit_scale=0.01))


# ------------------------------------------------------------------------------------ store semantics
def test_reimport_resumes_and_changed_files_need_force(tmp_path, sample, capsys):
    motion = _rigid_motion(sample)
    folder = tmp_path / "op" / SAMPLE
    folder.mkdir(parents=True)
    np.savez(folder / "object_pose.npz", object2world=motion)
    run = _import(tmp_path, "object-pose", tmp_path / "op")
    first = run.result_digest(SAMPLE)
    _import(tmp_path, "object-pose", tmp_path / "op")
    assert "0 samples imported, 1 already there" in capsys.readouterr().out
    np.savez(folder / "object_pose.npz", object2world=motion[::-1] @ invert_transform(motion[-1]))
    argv = ["import", "--from", "object-pose", str(tmp_path / "op"), "-d", "toy-hoi", "--out",
            str(tmp_path / "runs"), "--no-eval"]  # fmt: skip
    assert main(argv) == 2
    assert "rerun with --force" in capsys.readouterr().err
    assert run.result_digest(SAMPLE) == first  # nothing was overwritten
    assert main([*argv, "--force"]) == 0
    assert run.result_digest(SAMPLE) != first
    doc = yaml.safe_load(run.config_path.read_text())
    assert doc["method_kind"] == "adapter" and doc["identity"]["method"] == "object-pose"


def test_import_without_sample_folders_says_what_it_expects(tmp_path, capsys):
    (tmp_path / "src" / "not-a-sample").mkdir(parents=True)
    argv = ["import", "--from", "object-pose", str(tmp_path / "src"), "-d", "toy-hoi", "--out", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "no folder named after a sample" in err and "not-a-sample" in err
