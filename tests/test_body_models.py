"""Body models: Anny and SMPL-X behind the BodyModel protocol, the y-up → z-up helpers, joint layouts.

SMPL-X tests run on a synthetic ``SMPLX_NEUTRAL.npz`` (right keys and shapes, made-up geometry whose
joints sit on known vertices), so they need no licensed files. Anny tests share one model per module; its
cache is ``$ANNY_CACHE_DIR`` or ``~/.cache/arthoi-bench/anny`` (the first build there takes about a
minute and writes ~830 MB; later runs load it in seconds).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from arthoi_bench.api.errors import BodyModelError, ValidationError
from arthoi_bench.body import CANONICAL_JOINTS, JOINT_INDEX, get_body_model
from arthoi_bench.body.conversion import (
    SMPLX_CANONICAL_INDEX,
    Y_UP_TO_Z_UP,
    smplx_joints_to_canonical,
    smplx_params_y_up_to_z_up,
    y_up_to_z_up,
)
from arthoi_bench.geometry.rotations import axis_angle_to_matrix

LEFT_RIGHT = [(name, "right_" + name[5:]) for name in CANONICAL_JOINTS if name.startswith("left_")]
BELOW_PELVIS = [name for name in CANONICAL_JOINTS
                if any(part in name for part in ("hip", "knee", "ankle", "foot", "heel", "toe"))]  # fmt: skip


def _rot(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    return axis_angle_to_matrix(np.array(axis, float), angle)


# ---------------------------------------------------------------------------------------------- helpers
def test_y_up_to_z_up_known_answer():
    np.testing.assert_allclose(y_up_to_z_up(np.array([0.0, 1.0, 0.0])), [0.0, 0.0, 1.0])  # up stays up
    np.testing.assert_allclose(y_up_to_z_up(np.array([0.0, 0.0, 1.0])), [0.0, -1.0, 0.0])  # faces −y
    np.testing.assert_allclose(y_up_to_z_up(np.array([1.0, 0.0, 0.0])), [1.0, 0.0, 0.0])  # left stays +x
    assert np.isclose(np.linalg.det(Y_UP_TO_Z_UP), 1.0)


def test_metrics_use_the_same_helper():
    from arthoi_bench.metrics import sequence

    assert sequence.y_up_to_z_up is y_up_to_z_up and sequence.Y_UP_TO_Z_UP is Y_UP_TO_Z_UP


def test_smplx_params_conversion_rotates_about_the_pelvis():
    rng = np.random.default_rng(1)
    orient, transl, pelvis = rng.normal(size=(4, 3)), rng.normal(size=(4, 3)), rng.normal(size=3)
    orient_z, transl_z = smplx_params_y_up_to_z_up(orient, transl, pelvis)
    point = rng.normal(size=3)  # any body point, in the model frame before the root transform
    for t in range(4):
        world_y = _rot(orient[t], np.linalg.norm(orient[t])) @ (point - pelvis) + pelvis + transl[t]
        world_z = _rot(orient_z[t], np.linalg.norm(orient_z[t])) @ (point - pelvis) + pelvis + transl_z[t]
        np.testing.assert_allclose(world_z, y_up_to_z_up(world_y), atol=1e-12)
    with pytest.raises(ValidationError, match="pelvis_rest"):
        smplx_params_y_up_to_z_up(orient, transl, np.zeros(2))


def test_smplx_joint_layouts():
    rng = np.random.default_rng(2)
    full = rng.normal(size=(3, 127, 3))
    canonical = smplx_joints_to_canonical(full)
    np.testing.assert_array_equal(canonical, full[:, list(SMPLX_CANONICAL_INDEX)])
    with_contour = np.concatenate([full, full[:, :17]], axis=1)  # 144 joints
    np.testing.assert_array_equal(smplx_joints_to_canonical(with_contour), canonical)
    j55 = smplx_joints_to_canonical(full[:, :55])
    np.testing.assert_array_equal(j55[:, :24], canonical[:, :24])
    assert np.isnan(j55[:, 24:]).all()
    chois = np.concatenate([full[:, :22], full[:, [28, 43]]], axis=1)  # CHOIS global_jpos
    np.testing.assert_array_equal(smplx_joints_to_canonical(chois), j55)
    j22 = smplx_joints_to_canonical(full[:, :22])
    assert np.isnan(j22[:, 22:]).all() and np.isfinite(j22[:, :22]).all()
    np.testing.assert_allclose(smplx_joints_to_canonical(full, up_axis="y"), y_up_to_z_up(canonical))
    with pytest.raises(ValidationError, match="30 joints"):
        smplx_joints_to_canonical(full[:, :30])
    with pytest.raises(ValidationError, match="up_axis"):
        smplx_joints_to_canonical(full, up_axis="x")


def test_smplx_indices_match_the_smplx_package():
    joint_names = pytest.importorskip("smplx.joint_names")
    assert [joint_names.JOINT_NAMES[i] for i in SMPLX_CANONICAL_INDEX] == list(CANONICAL_JOINTS)


# --------------------------------------------------------------------------------------------- registry
def test_importing_the_toolkit_imports_no_body_model_package():
    code = ("import sys, arthoi_bench, arthoi_bench.body, arthoi_bench.body.conversion, arthoi_bench.api;"
            "print([m for m in ('torch', 'anny', 'smplx', 'roma', 'warp') if m in sys.modules])")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_missing_packages_say_what_to_install(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name in ("anny", "smplx")
                        else real(name, *a))  # fmt: skip
    with pytest.raises(BodyModelError, match=r"pip install 'anny>=0\.6\.2'"):
        get_body_model("anny")
    with pytest.raises(BodyModelError, match=r"pip install 'smplx>=0\.1\.28'"):
        get_body_model("smplx")


def test_smplx_without_files_names_the_path(monkeypatch, tmp_path):
    pytest.importorskip("smplx")
    monkeypatch.delenv("SMPLX_MODEL_DIR", raising=False)
    with pytest.raises(BodyModelError, match="SMPLX_MODEL_DIR"):
        get_body_model("smplx")
    monkeypatch.setenv("SMPLX_MODEL_DIR", str(tmp_path / "nowhere"))
    with pytest.raises(BodyModelError, match=r"nowhere/SMPLX_MALE\.npz"):
        get_body_model("smplx-male")


# ---------------------------------------------------------------------------------- SMPL-X (synthetic)
SMPLX_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15]
for _wrist in (20, 21):  # 15 finger joints per hand: index, middle, pinky, ring, thumb × 3
    for _finger in range(5):
        _base = len(SMPLX_PARENTS)
        SMPLX_PARENTS += [_wrist, _base, _base + 1]
N_SMPLX_V = 10475


@pytest.fixture(scope="module")
def synthetic_smplx(tmp_path_factory) -> dict:
    """A synthetic SMPLX_NEUTRAL.npz whose joint j is vertex j; every vertex follows joint (index mod 55)."""
    pytest.importorskip("smplx")
    rng = np.random.default_rng(0)
    joints = np.zeros((55, 3))
    joints[0] = [0.003, -0.35, 0.012]  # a pelvis away from the origin, like the real model's
    for j in range(1, 55):
        joints[j] = joints[SMPLX_PARENTS[j]] + rng.normal(scale=0.1, size=3)
    owner = np.arange(N_SMPLX_V) % 55
    v_template = joints[owner] + np.where(np.arange(N_SMPLX_V)[:, None] < 55, 0.0,
                                          rng.normal(scale=0.02, size=(N_SMPLX_V, 3)))  # fmt: skip
    regressor = np.zeros((55, N_SMPLX_V))
    regressor[np.arange(55), np.arange(55)] = 1.0
    weights = np.zeros((N_SMPLX_V, 55))
    weights[np.arange(N_SMPLX_V), owner] = 1.0
    n_faces = 20908
    data = {
        "v_template": v_template,
        "f": rng.integers(0, N_SMPLX_V, size=(n_faces, 3)).astype(np.uint32),
        "shapedirs": (0.01 * rng.normal(size=(N_SMPLX_V, 3, 20))).astype(np.float32),  # 10 betas + 10 expr
        "posedirs": np.zeros((N_SMPLX_V, 3, 54 * 9), np.float32),
        "J_regressor": regressor,
        "weights": weights,
        "kintree_table": np.stack([np.array(SMPLX_PARENTS) % 2**32, np.arange(55)]).astype(np.int64),
        "hands_componentsl": np.eye(45),
        "hands_componentsr": np.eye(45),
        "hands_meanl": np.zeros(45),
        "hands_meanr": np.zeros(45),
        "lmk_faces_idx": rng.integers(0, n_faces, size=51),
        "lmk_bary_coords": np.full((51, 3), 1.0 / 3.0),
    }
    folder = tmp_path_factory.mktemp("smplx")
    np.savez_compressed(folder / "SMPLX_NEUTRAL.npz", **data)
    return {"dir": folder, **data}


@pytest.fixture
def smplx_body(synthetic_smplx, monkeypatch):
    monkeypatch.setenv("SMPLX_MODEL_DIR", str(synthetic_smplx["dir"]))
    return get_body_model("smplx")


def _smplx_params(n_frames: int, seed: int = 0, scale: float = 0.3) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "transl": rng.normal(size=(n_frames, 3)),
        "global_orient": scale * rng.normal(size=(n_frames, 3)),
        "body_pose": scale * rng.normal(size=(n_frames, 63)),
        "left_hand_pose": scale * rng.normal(size=(n_frames, 45)),
    }


def test_smplx_forward_shapes_and_rest_joints(smplx_body, synthetic_smplx):
    zero = {"transl": np.zeros((2, 3)), "global_orient": np.zeros((2, 3)), "body_pose": np.zeros((2, 63))}
    vertices, joints = smplx_body.forward(zero, {})
    assert vertices.shape == (2, N_SMPLX_V, 3) and joints.shape == (2, len(CANONICAL_JOINTS), 3)
    assert smplx_body.faces({}).shape == (20908, 3)
    v_template = synthetic_smplx["v_template"]
    np.testing.assert_allclose(joints[0, 0], smplx_body.rest_pelvis(), atol=1e-12)  # the pelvis at J0
    np.testing.assert_allclose(joints[0, 0], v_template[0], atol=1e-12)
    np.testing.assert_allclose(joints[0, :22], v_template[:22], atol=1e-12)
    np.testing.assert_allclose(joints[0, 22:24], v_template[[28, 43]], atol=1e-12)
    # heels and big toes: the vertices smplx's VertexJointSelector picks (LHeel 8846, RHeel 8635, ...)
    np.testing.assert_allclose(joints[0, 24:], v_template[[8846, 8635, 5770, 8463]], atol=1e-12)


def test_smplx_betas_move_the_rest_pelvis(smplx_body, synthetic_smplx):
    betas = np.linspace(-2.0, 2.0, 10)
    zero = {"transl": np.zeros((1, 3)), "global_orient": np.zeros((1, 3)), "body_pose": np.zeros((1, 63))}
    _, joints = smplx_body.forward(zero, {"betas": betas})
    expected = synthetic_smplx["v_template"][0] + synthetic_smplx["shapedirs"][0, :, :10] @ betas
    np.testing.assert_allclose(joints[0, 0], expected, atol=1e-6)
    np.testing.assert_allclose(smplx_body.rest_pelvis(betas), expected, atol=1e-6)


def test_smplx_known_root_rotation(smplx_body, synthetic_smplx):
    rest = synthetic_smplx["v_template"][:22]
    params = {"transl": np.array([[0.1, 0.2, 0.3]]), "global_orient": np.array([[0.0, np.pi / 2, 0.0]]),
              "body_pose": np.zeros((1, 63))}  # fmt: skip
    _, joints = smplx_body.forward(params, {})
    expected = (rest - rest[0]) @ _rot((0, 1, 0), np.pi / 2).T + rest[0] + params["transl"][0]
    np.testing.assert_allclose(joints[0, :22], expected, atol=1e-7)  # smplx adds 1e-8 to rotation vectors


def test_smplx_y_up_params_to_z_up(smplx_body):
    params, constants = _smplx_params(3), {"betas": np.linspace(-1.0, 1.0, 10)}
    vertices_y, joints_y = smplx_body.forward(params, constants)
    params_z = smplx_body.params_from_y_up(params, constants)
    np.testing.assert_array_equal(params_z["body_pose"], params["body_pose"])
    vertices_z, joints_z = smplx_body.forward(params_z, constants)
    np.testing.assert_allclose(vertices_z, y_up_to_z_up(vertices_y), atol=1e-9)
    np.testing.assert_allclose(joints_z, y_up_to_z_up(joints_y), atol=1e-9)


def test_smplx_bad_shapes_name_the_field(smplx_body):
    params = _smplx_params(2)
    with pytest.raises(ValidationError, match="params.body_pose"):
        smplx_body.forward({**params, "body_pose": np.zeros((2, 62))}, {})
    with pytest.raises(ValidationError, match="params.left_hand_pose"):
        smplx_body.forward({**params, "left_hand_pose": np.zeros((3, 45))}, {})
    with pytest.raises(ValidationError, match="needs 'transl'"):
        smplx_body.forward({k: v for k, v in params.items() if k != "transl"}, {})
    with pytest.raises(ValidationError, match="betas coefficients"):
        smplx_body.forward(params, {"betas": np.zeros(16)})


def test_smplx_torch_gradient_and_vertex_sets(smplx_body, synthetic_smplx):
    import torch

    params = {k: torch.tensor(v, requires_grad=True) for k, v in _smplx_params(2).items()}
    _, joints = smplx_body.forward_torch(params["transl"], params["global_orient"], params["body_pose"])
    joints[:, JOINT_INDEX["left_wrist"]].sum().backward()
    assert torch.isfinite(params["body_pose"].grad).all() and params["body_pose"].grad.abs().sum() > 0
    sets = smplx_body.vertex_sets()
    owner = np.arange(N_SMPLX_V) % 55
    assert set(owner[sets["left_hand"]]) == {20, *range(25, 40)}
    assert set(owner[sets["right_foot"]]) == {8, 11}


# ------------------------------------------------------------------------------------------------- Anny
@pytest.fixture(scope="module")
def anny_body():
    """The registry's Anny model, built (or loaded from the cache) once for the module."""
    pytest.importorskip("anny")
    body = get_body_model("anny")
    _ = body.assets
    return body


def _anny_params(n_frames: int = 1) -> dict[str, np.ndarray]:
    return {"transl": np.zeros((n_frames, 3)), "global_orient": np.zeros((n_frames, 3)),
            "pose": np.zeros((n_frames, 21, 3))}  # fmt: skip


def test_anny_cache_dir(monkeypatch, tmp_path):
    from arthoi_bench.body.anny_model import anny_cache_dir

    monkeypatch.setenv("ANNY_CACHE_DIR", str(tmp_path))
    assert anny_cache_dir() == tmp_path
    monkeypatch.delenv("ANNY_CACHE_DIR")
    assert anny_cache_dir() == Path.home() / ".cache" / "arthoi-bench" / "anny"
    assert anny_cache_dir(tmp_path / "x") == tmp_path / "x"


def test_anny_rest_pose(anny_body):
    vertices, joints = anny_body.forward(_anny_params(), {})
    assert vertices.shape == (1, 13718, 3) and joints.shape == (1, len(CANONICAL_JOINTS), 3)
    faces = anny_body.faces({})
    assert faces.shape == (27420, 3) and faces.max() < 13718
    rest = joints[0]
    np.testing.assert_allclose(rest[JOINT_INDEX["pelvis"]], 0.0, atol=1e-12)
    for left, right in LEFT_RIGHT:  # mirror images in x
        np.testing.assert_allclose(rest[JOINT_INDEX[left]] * [-1, 1, 1], rest[JOINT_INDEX[right]], atol=1e-6)
        assert rest[JOINT_INDEX[left], 0] > 0.0  # the body's left is +x
    assert rest[JOINT_INDEX["head"], 2] > rest[JOINT_INDEX["neck"], 2] > rest[JOINT_INDEX["spine3"], 2] > 0
    assert rest[JOINT_INDEX["left_big_toe"], 1] < rest[JOINT_INDEX["left_heel"], 1]  # faces −y
    assert np.abs(vertices[0, :, 2].min() + 0.87) < 0.05  # soles about 0.87 m below the pelvis


def test_anny_root_rotation_and_translation(anny_body):
    vertices0, joints0 = anny_body.forward(_anny_params(), {})
    shift = np.array([[0.3, -1.2, 0.9]])
    params = {**_anny_params(), "global_orient": np.array([[0.0, 0.0, np.pi / 2]]), "transl": shift}
    vertices, joints = anny_body.forward(params, {})
    rz = _rot((0, 0, 1), np.pi / 2)
    np.testing.assert_allclose(joints[0], joints0[0] @ rz.T + shift, atol=1e-9)
    np.testing.assert_allclose(vertices[0], vertices0[0] @ rz.T + shift, atol=1e-9)
    moved, _ = anny_body.forward({**_anny_params(), "transl": shift}, {})
    np.testing.assert_allclose(moved[0], vertices0[0] + shift, atol=1e-12)


def test_anny_arm_rotation(anny_body):
    from arthoi_bench.body.anny_model import POSE_JOINTS

    _, rest = anny_body.forward(_anny_params(), {})
    params = _anny_params()
    axis, angle = np.array([0.0, 1.0, 0.0]), 0.6
    params["pose"][0, POSE_JOINTS.index("left_shoulder")] = angle * axis
    _, posed = anny_body.forward(params, {})
    moved = np.linalg.norm(posed[0] - rest[0], axis=1) > 1e-6
    assert {CANONICAL_JOINTS[i] for i in np.flatnonzero(moved)} == {
        "left_elbow", "left_wrist", "left_middle1"
    }  # fmt: skip
    for name in BELOW_PELVIS + ["pelvis", "right_wrist"]:
        np.testing.assert_allclose(posed[0, JOINT_INDEX[name]], rest[0, JOINT_INDEX[name]], atol=1e-12)
    # the rotation is in world-aligned axes about the shoulder (anny's "local-ref", like SMPL-X)
    shoulder = rest[0, JOINT_INDEX["left_shoulder"]]
    for name in ("left_elbow", "left_wrist"):
        expected = _rot(axis, angle) @ (rest[0, JOINT_INDEX[name]] - shoulder) + shoulder
        np.testing.assert_allclose(posed[0, JOINT_INDEX[name]], expected, atol=1e-9)


def test_anny_torch_gradient_matches_finite_differences(anny_body):
    import torch

    from arthoi_bench.body.anny_model import POSE_JOINTS

    slot = POSE_JOINTS.index("left_elbow")
    wrist = JOINT_INDEX["left_wrist"]
    hand = torch.from_numpy(anny_body.vertex_sets()["left_hand"])
    zeros = torch.zeros(1, 3, dtype=torch.float64)

    def wrist_and_hand_x(pose: torch.Tensor) -> torch.Tensor:  # a bone head; skinned vertices (warp)
        vertices, joints = anny_body.forward_torch(zeros, zeros, pose)
        return torch.stack([joints[0, wrist, 0], vertices[0, hand, 0].mean()])

    pose = torch.zeros(1, 21, 3, dtype=torch.float64)
    pose[0, POSE_JOINTS.index("left_shoulder")] = torch.tensor([0.2, -0.1, 0.3])
    pose[0, slot] = torch.tensor([0.1, 0.4, -0.2])
    pose.requires_grad_(True)
    values = wrist_and_hand_x(pose)
    grads = [torch.autograd.grad(values[k], pose, retain_graph=True)[0][0, slot, 1].item() for k in range(2)]
    eps = 1e-6
    with torch.no_grad():
        step = torch.zeros_like(pose)
        step[0, slot, 1] = eps
        finite = (wrist_and_hand_x(pose + step) - wrist_and_hand_x(pose - step)) / (2 * eps)
    for grad, fd in zip(grads, finite.tolist(), strict=True):
        assert np.isfinite(grad) and abs(grad) > 1e-3
        assert abs(grad - fd) < 1e-7


def test_anny_vertex_sets_near_their_joints(anny_body):
    vertices, joints = anny_body.forward(_anny_params(), {})
    sets = anny_body.vertex_sets()
    assert set(sets) == {"left_hand", "right_hand", "left_foot", "right_foot"}
    assert len(set().union(*map(set, sets.values()))) == sum(map(len, sets.values()))  # disjoint
    for name, joint, other, radius in (("left_hand", "left_wrist", "right_wrist", 0.25),
                                       ("right_hand", "right_wrist", "left_wrist", 0.25),
                                       ("left_foot", "left_ankle", "right_ankle", 0.3),
                                       ("right_foot", "right_ankle", "left_ankle", 0.3)):  # fmt: skip
        points = vertices[0, sets[name]]
        assert len(points) > 500
        assert np.linalg.norm(points - joints[0, JOINT_INDEX[joint]], axis=1).max() < radius
        assert (np.linalg.norm(points - joints[0, JOINT_INDEX[other]], axis=1) > radius).all()


def test_anny_phenotype_and_errors(anny_body):
    from arthoi_bench.body.anny_model import PHENOTYPE_LABELS

    height = PHENOTYPE_LABELS.index("height")
    short, tall = np.full(6, 0.5), np.full(6, 0.5)
    short[height], tall[height] = 0.0, 1.0
    heads = [anny_body.forward(_anny_params(), {"phenotype": p})[1][0, JOINT_INDEX["head"], 2]
             for p in (short, tall)]  # fmt: skip
    assert heads[1] > heads[0] + 0.05
    with pytest.raises(ValidationError, match="params.pose"):
        anny_body.forward({**_anny_params(), "pose": np.zeros((1, 20, 3))}, {})
    with pytest.raises(ValidationError, match="mismatched frame counts"):
        anny_body.forward({**_anny_params(), "transl": np.zeros((2, 3))}, {})
    with pytest.raises(ValidationError, match=r"constants.phenotype' must lie in \[0, 1\]"):
        anny_body.forward(_anny_params(), {"phenotype": np.full(6, 1.5)})
    with pytest.raises(ValidationError, match="needs 'global_orient'"):
        anny_body.forward({"transl": np.zeros((1, 3)), "pose": np.zeros((1, 21, 3))}, {})


def test_anny_model_is_built_once_per_process(anny_body):
    assert get_body_model("anny").assets is anny_body.assets


# ------------------------------------------------------------------------------------------------- GVHMR
def _gvhmr_file(path, incam: dict, global_: dict, batch_axis: bool = False) -> None:
    import torch

    def group(params: dict) -> dict:
        out = {k: torch.tensor(v, dtype=torch.float32) for k, v in params.items()}
        if batch_axis:
            out["body_pose"] = out["body_pose"][None]
        return out

    torch.save({"smpl_params_incam": group(incam), "smpl_params_global": group(global_),
                "K_fullimg": torch.eye(3).repeat(len(incam["transl"]), 1, 1)}, path)  # fmt: skip


def _gvhmr_params(n_frames: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    params = _smplx_params(n_frames, seed)
    params.pop("left_hand_pose")
    params["betas"] = np.tile(rng.normal(size=10) * 0.5, (n_frames, 1))
    return params


def test_gvhmr_incam_prior_lands_where_the_camera_sees_it(smplx_body, synthetic_smplx, tmp_path):
    from arthoi_bench.body.gvhmr import load_gvhmr_prior
    from arthoi_bench.geometry.rotations import apply_transform
    from arthoi_bench.render.raycast import look_at

    incam, global_ = _gvhmr_params(4, 1), _gvhmr_params(4, 2)
    _gvhmr_file(tmp_path / "hmr4d_results.pt", incam, global_, batch_axis=True)
    world2cam = look_at(eye=(2.0, -3.0, 1.5), target=(0.0, 0.0, 0.9), up=(0.0, 0.0, 1.0))
    path, model_dir = tmp_path / "hmr4d_results.pt", synthetic_smplx["dir"]
    prior = load_gvhmr_prior(path, world2cam, n_frames=4, model_dir=model_dir)
    assert prior.body_model == "smplx" and prior.foot_contacts is None
    betas = {"betas": incam["betas"][0]}
    params32 = {k: np.asarray(v, np.float32).astype(np.float64) for k, v in incam.items() if k != "betas"}
    vertices_cam, joints_cam = smplx_body.forward(params32, betas)
    vertices_world, joints_world = smplx_body.forward(dict(prior.params), dict(prior.constants))
    cam2world = np.linalg.inv(world2cam)
    expected = apply_transform(cam2world, joints_cam.reshape(-1, 3)).reshape(joints_cam.shape)
    np.testing.assert_allclose(joints_world, expected, atol=1e-5)
    np.testing.assert_allclose(prior.constants["betas"], np.float32(incam["betas"][0]), atol=1e-6)
    # The global parameters: y-up -> z-up only.
    prior_g = load_gvhmr_prior(tmp_path / "hmr4d_results.pt", model_dir=synthetic_smplx["dir"])
    params_g = {k: np.asarray(v, np.float32).astype(np.float64) for k, v in global_.items() if k != "betas"}
    _, joints_y = smplx_body.forward(params_g, {"betas": global_["betas"][0]})
    _, joints_z = smplx_body.forward(dict(prior_g.params), dict(prior_g.constants))
    np.testing.assert_allclose(joints_z, y_up_to_z_up(joints_y), atol=1e-5)


def test_gvhmr_bad_files_name_the_file_and_field(synthetic_smplx, tmp_path):
    import torch

    from arthoi_bench.body.gvhmr import load_gvhmr_prior

    def load(doc, **kwargs):
        path = tmp_path / "r.pt"
        torch.save(doc, path)
        return load_gvhmr_prior(path, model_dir=synthetic_smplx["dir"], **kwargs)

    good = _gvhmr_params(3, 0)
    tensors = {k: torch.tensor(v) for k, v in good.items()}
    with pytest.raises(ValidationError, match="no such GVHMR result"):
        load_gvhmr_prior(tmp_path / "missing.pt")
    with pytest.raises(ValidationError, match="no 'smpl_params_global'"):
        load({"smpl_params_incam": tensors})
    with pytest.raises(ValidationError, match="smpl_params_global.transl' is missing"):
        load({"smpl_params_global": {k: v for k, v in tensors.items() if k != "transl"}})
    with pytest.raises(ValidationError, match="smpl_params_global.body_pose"):
        load({"smpl_params_global": {**tensors, "body_pose": torch.zeros(3, 62)}})
    with pytest.raises(ValidationError, match="smpl_params_global.betas"):
        load({"smpl_params_global": {**tensors, "betas": torch.full((3, 10), float("nan"))}})
    with pytest.raises(ValidationError, match="3 frames, the video 5"):
        load({"smpl_params_global": tensors}, n_frames=5)
    with pytest.raises(ValidationError, match="need the sample's camera"):
        load({"smpl_params_global": tensors}, frame="incam")
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValidationError, match="junk.pt: not a readable GVHMR result"):
        load_gvhmr_prior(tmp_path / "junk.pt")
    # Objects that would run code on unpickling are refused (weights_only).
    torch.save({"smpl_params_global": tensors, "evil": _Unsafe()}, tmp_path / "evil.pt")
    with pytest.raises(ValidationError, match="evil.pt: not a readable GVHMR result"):
        load_gvhmr_prior(tmp_path / "evil.pt")


class _Unsafe:
    def __reduce__(self):
        return (print, ("this must never run",))
