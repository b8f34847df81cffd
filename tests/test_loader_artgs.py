"""The ``artgs`` loader on tiny scenes written in the real ArtGS layout (and on real data when present)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

from arthoi_bench.api import DatasetError, DatasetMissingError
from arthoi_bench.geometry.camera import opengl_cam2world_to_world2cam, project_points
from arthoi_bench.geometry.rotations import invert_transform, prismatic_transform, revolute_transform

W, H = 64, 48
FOV_X = 2 * math.atan(0.5)  # fx = W / (2 tan(fov/2)) = 64 px
HINGE = np.array([-0.3, -0.23, 0.0])
# Camera 3 m in front (−y) of the box at z = 0.4, looking along +y, z up: OpenGL axes (x right, y up, −z fwd).
FRONT_C2W_GL = np.array([[1.0, 0, 0, 0], [0, 0, -1, -3.0], [0, 1, 0, 0.4], [0, 0, 0, 1]])


def _box(extents, centre) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation(centre)
    return mesh


def _look_at_c2w_gl(eye, target) -> np.ndarray:
    """OpenGL camera-to-world of a camera at ``eye`` looking at ``target`` with z up (built by hand)."""
    forward = np.asarray(target, float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = right, up, -forward, eye
    return c2w


def _write_rgba(path: Path, alpha: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    bgra = np.zeros(alpha.shape + (4,), np.uint8)
    bgra[..., 1] = 200
    bgra[..., 3] = alpha
    assert cv2.imwrite(str(path), bgra)


def write_scene(
    folder: Path,
    joints: list[dict],
    dynamic: list[trimesh.Trimesh],
    end_transforms: list[np.ndarray],
    dynamic_names: list[str] | None = None,
) -> Path:
    """A scene in the ArtGS layout: a static cabinet, the given moving parts, 3 train and 1 test camera."""
    static = _box([0.6, 0.4, 0.8], [0.0, 0.0, 0.4])
    names = dynamic_names or (
        ["dynamic"] if len(dynamic) == 1 else [f"dynamic_{i}" for i in range(len(dynamic))]
    )
    for state in ("start", "end"):
        gt = folder / "gt" / state
        gt.mkdir(parents=True, exist_ok=True)
        static.export(gt / f"{state}_static_rotate.ply")
        for mesh, name, end in zip(dynamic, names, end_transforms, strict=True):
            moved = mesh.copy()
            if state == "end":
                moved.apply_transform(end)
            moved.export(gt / f"{state}_{name}_rotate.ply")
    info = joints[0] if len(joints) == 1 else joints
    (folder / "gt" / "trans.json").write_text(json.dumps({"input": {}, "trans_info": info}))
    cameras = {
        "train": [FRONT_C2W_GL, _look_at_c2w_gl(np.array([-1.5, -2.6, 1.2]), [0, 0, 0.4]),
                  _look_at_c2w_gl(np.array([1.5, -2.6, 1.2]), [0, 0, 0.4])],
        "test": [_look_at_c2w_gl(np.array([0.5, -2.9, 0.9]), [0, 0, 0.4])],
    }  # fmt: skip
    for state in ("start", "end"):
        for split, poses in cameras.items():
            frames = []
            for i, c2w in enumerate(poses):
                rel = f"{state}/{split}/rgba/{i:04d}"  # ArtGS writes file_path without the extension
                alpha = np.zeros((H, W), np.uint8)
                alpha[10:30, 20:40] = 255
                alpha[30, 20:40] = 128  # half covered: inside the mask
                alpha[31, 20:40] = 127  # below half: outside
                _write_rgba(folder / f"{rel}.png", alpha)
                depth = np.zeros((H, W), np.uint16)
                depth[10:30, 20:40] = 2750
                (folder / state / split / "depth").mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(folder / state / split / "depth" / f"{i:04d}.png"), depth)
                frames.append({"file_path": rel, "transform_matrix": c2w.tolist()})
            document = {"camera_angle_x": FOV_X, "frames": frames}
            (folder / f"transforms_{split}_{state}.json").write_text(json.dumps(document))
    return folder


DOOR = {
    "axis": {"o": HINGE.tolist(), "d": [0.0, 0.0, 1.0]},
    "type": "rotate",
    "rotate": {"l": 0.0, "r": -60.0},
}


def _door_open(degrees: float) -> np.ndarray:
    """(4, 4) the door rotated by ``degrees`` about its hinge (+z through HINGE)."""
    return revolute_transform([0, 0, 1], HINGE, math.radians(degrees))


def _door() -> trimesh.Trimesh:
    return _box([0.6, 0.03, 0.8], [0.0, -0.215, 0.4])


def door_scene(root: Path, name: str = "box_door", joint: dict = DOOR) -> Path:
    end = revolute_transform([0, 0, 1], HINGE, math.radians(-60.0))
    return write_scene(root / "artgs" / name, [joint], [_door()], [end])


def _config(**video):
    from arthoi_bench.datasets.artgs.loader import ArtGSConfig
    from arthoi_bench.datasets.artgs.video import VideoConfig

    defaults = {"n_frames": 5, "max_size": 64, "n_points": 2000, "supersample": 1}
    return ArtGSConfig(video=VideoConfig(**{**defaults, **video}), view=0)


def test_opengl_cam2world_to_world2cam_known_pixel():
    world2cam = opengl_cam2world_to_world2cam(FRONT_C2W_GL)
    K = np.array([[64.0, 0, 31.5], [0, 64.0, 23.5], [0, 0, 1]])
    uv, depth = project_points(np.array([[0.0, 0.0, 0.4], [0.5, 0.0, 0.65]]), K, world2cam)
    # 3 m ahead; +x world is image right, +z world is image up (smaller v).
    np.testing.assert_allclose(depth, [3.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(uv, [[31.5, 23.5], [31.5 + 64 * 0.5 / 3, 23.5 - 64 * 0.25 / 3]], atol=1e-9)
    np.testing.assert_allclose(invert_transform(world2cam)[:3, 3], [0.0, -3.0, 0.4], atol=1e-12)


def test_views_camera_and_images(tmp_path):
    from arthoi_bench.datasets.artgs.storage import read_view_images, read_views

    scene = door_scene(tmp_path)
    views = read_views(scene, "train", "start")
    assert len(views) == 3
    cam = views[0].camera
    np.testing.assert_allclose(cam.K, [[64.0, 0, 31.5], [0, 64.0, 23.5], [0, 0, 1]])
    uv, _ = project_points(np.array([[0.5, 0.0, 0.65]]), cam.K, cam.world2cam)
    np.testing.assert_allclose(uv[0], [31.5 + 64 / 6, 23.5 - 64 / 12], atol=1e-9)
    rgb, mask, depth = read_view_images(views[0])
    assert rgb.shape == (H, W, 3) and rgb[0, 0, 1] == 200 and rgb[0, 0, 0] == 0
    alpha = cv2.imread(str(views[0].rgba_path), cv2.IMREAD_UNCHANGED)[..., 3]
    np.testing.assert_array_equal(mask, alpha >= 128)
    assert mask[30, 25] and not mask[31, 25] and mask.sum() == 21 * 20
    assert depth is not None and depth[15, 25] == pytest.approx(2.75) and depth[0, 0] == 0


def test_door_sample_known_answers(tmp_path):
    from arthoi_bench.datasets.artgs.loader import ArtGSDataset

    door_scene(tmp_path)
    dataset = ArtGSDataset(tmp_path, _config())
    assert dataset.ids() == ["box_door"]
    sample = dataset.get("box_door")
    gt = sample.ground_truth
    assert sample.video.shape == (5, H, W, 3) and sample.fps == 30.0
    assert gt.joint_types == ("fixed", "revolute") and gt.part_names == ("static", "dynamic")
    # Mid frame: half of the −60° opening, about the hinge line.
    np.testing.assert_allclose(gt.part_transforms[1, 2], _door_open(-30), atol=1e-12)
    np.testing.assert_allclose(gt.part_transforms[1, 4], _door_open(-60), atol=1e-12)
    np.testing.assert_allclose(gt.part_transforms[0], np.broadcast_to(np.eye(4), (5, 4, 4)))
    np.testing.assert_allclose(
        gt.joint_states[1], np.radians([0, -8.7867966, -30, -51.2132034, -60]), atol=1e-6
    )
    np.testing.assert_allclose(gt.joint_axes[1], [0, 0, 1]) and np.testing.assert_allclose(
        gt.joint_pivots[1], HINGE
    )
    # The video camera is the scene's train view 0.
    uv, depth = project_points(np.array([[0.5, 0.0, 0.65]]), sample.camera.K, sample.camera.world2cam)
    np.testing.assert_allclose(uv[0], [31.5 + 64 / 6, 23.5 - 64 / 12], atol=1e-9)
    np.testing.assert_array_equal(sample.masks.object, gt.part_masks > 0)
    assert (gt.part_masks[0] == 2).sum() > 50  # the door faces the camera at t = 0
    # The door's canonical points are the start mesh: a door point sits on the door's front face.
    door_points = sample.canonical_object.points[gt.point_part_labels == 1]
    assert door_points[:, 1].min() == pytest.approx(-0.23, abs=1e-6)
    # Ground-truth depth at the door's centre pixel at t = 0 is the front face's distance 3 - 0.23.
    row, col = np.argwhere(gt.part_masks[0] == 2).mean(axis=0).round().astype(int)
    assert gt.depth[0, row, col] == pytest.approx(2.77, abs=1e-3)
    assert not np.array_equal(sample.video[0], sample.video[-1])
    # Deterministic: loading twice gives the same video.
    np.testing.assert_array_equal(dataset.get("box_door").video, sample.video)


def test_video_camera_matches_alpha_of_the_view(tmp_path):
    """Frame 0 rendered from the loaded camera covers what the view's camera, built by hand, covers."""
    from arthoi_bench.datasets.artgs.loader import load_scene
    from arthoi_bench.render.raycast import PinholeCamera, RenderPart, SceneRenderer
    from arthoi_bench.render.texture import ProceduralTexture

    scene = door_scene(tmp_path)
    c2w_gl = _look_at_c2w_gl(np.array([-1.5, -2.6, 1.2]), [0, 0, 0.4])
    c2w_cv = c2w_gl.copy()
    c2w_cv[:3, 1:3] *= -1
    camera = PinholeCamera([[64.0, 0, 31.5], [0, 64.0, 23.5], [0, 0, 1]], np.linalg.inv(c2w_cv), W, H)
    meshes = [_box([0.6, 0.4, 0.8], [0.0, 0.0, 0.4]), _door()]
    renderer = SceneRenderer(
        [RenderPart(m, ProceduralTexture(), k + 1) for k, m in enumerate(meshes)], camera, 1
    )
    expected = renderer.render([np.eye(4), np.eye(4)]).labels > 0
    config = _config()
    sample = load_scene(scene, "box_door", type(config)(video=config.video, view=1))
    np.testing.assert_array_equal(sample.masks.object[0], expected)


def test_automatic_view_and_downscaling(tmp_path):
    from arthoi_bench.datasets.artgs.loader import ArtGSConfig, load_scene
    from arthoi_bench.datasets.artgs.video import VideoConfig

    scene = door_scene(tmp_path)
    sample = load_scene(scene, "box_door", ArtGSConfig(VideoConfig(n_frames=3, max_size=32, n_points=500)))
    assert sample.video.shape == (3, 24, 32, 3)
    np.testing.assert_allclose(sample.camera.K[0, 0], 32.0)  # 64 px scaled by 1/2
    np.testing.assert_allclose(sample.camera.K[:2, 2], [15.5, 11.5])  # (c + 0.5) / 2 - 0.5
    assert sample.provenance["view"]["index"] in (0, 1, 2)
    assert sample.provenance["motion_residual"][0] < 1e-6


def test_two_joints_list_in_file_order(tmp_path):
    from arthoi_bench.datasets.artgs.loader import ArtGSDataset

    drawer = _box([0.5, 0.3, 0.1], [0.0, -0.05, 0.7])
    slide = {
        "axis": {"o": [0, 0, 0], "d": [0.0, -2.0, 0.0]},
        "type": "translate",
        "translate": {"l": 0.0, "r": 0.1},
    }
    ends = [revolute_transform([0, 0, 1], HINGE, math.radians(-60.0)), prismatic_transform([0, -1, 0], 0.2)]
    write_scene(tmp_path / "artgs" / "sapien" / "two", [DOOR, slide], [_door(), drawer], ends,
                ["dynamic_0", "dynamic_3"])  # fmt: skip
    sample = ArtGSDataset(tmp_path, _config()).get("sapien-two")
    gt = sample.ground_truth
    assert gt.joint_types == ("fixed", "revolute", "prismatic")
    assert gt.part_names == ("static", "dynamic_0", "dynamic_1")
    # translate: (r − l) · d with |d| = 2 → 0.2 m along the unit axis; half of it at the mid frame.
    np.testing.assert_allclose(gt.part_transforms[2, 2], prismatic_transform([0, -1, 0], 0.1), atol=1e-12)
    np.testing.assert_allclose(gt.joint_axes[2], [0, -1, 0])
    assert gt.joint_states[2, -1] == pytest.approx(0.2)


def test_reversed_sign_is_recognised_from_the_end_meshes(tmp_path):
    from arthoi_bench.datasets.artgs.loader import ArtGSDataset

    flipped = {**DOOR, "rotate": {"l": 0.0, "r": 60.0}}  # +60° about +z would swing the door into the box
    door_scene(tmp_path, joint=flipped)
    gt = ArtGSDataset(tmp_path, _config()).get("box_door").ground_truth
    np.testing.assert_allclose(gt.joint_axes[1], [0, 0, -1])
    np.testing.assert_allclose(gt.part_transforms[1, 2], _door_open(-30), atol=1e-12)


def test_errors_name_file_and_field(tmp_path):
    from arthoi_bench.datasets.artgs.loader import ArtGSDataset

    with pytest.raises(DatasetMissingError, match="artgs"):
        ArtGSDataset(tmp_path)
    (tmp_path / "artgs").mkdir()
    with pytest.raises(DatasetError, match="no scene folder"):
        ArtGSDataset(tmp_path)
    scene = door_scene(tmp_path)
    trans = scene / "gt" / "trans.json"
    trans.write_text(json.dumps({"trans_info": {**DOOR, "type": "hinge"}}))
    with pytest.raises(DatasetError, match=r"trans\.json: field 'trans_info\.type'"):
        ArtGSDataset(tmp_path, _config()).get("box_door")
    trans.write_text(json.dumps({"trans_info": {**DOOR, "axis": {"o": [0, 0], "d": [0, 0, 1]}}}))
    with pytest.raises(DatasetError, match=r"field 'trans_info\.axis\.o'"):
        ArtGSDataset(tmp_path, _config()).get("box_door")
    wrong = {**DOOR, "axis": {"o": [0.3, -0.23, 0.0], "d": [0, 0, 1]}}  # the other edge of the door
    trans.write_text(json.dumps({"trans_info": wrong}))
    with pytest.raises(DatasetError, match="does not move the start-state part mesh"):
        ArtGSDataset(tmp_path, _config()).get("box_door")
    trans.write_text(json.dumps({"trans_info": [DOOR, DOOR]}))
    with pytest.raises(DatasetError, match=r"1 dynamic part meshes .* field 'trans_info' has 2 joints"):
        ArtGSDataset(tmp_path, _config()).get("box_door")
    trans.write_text(json.dumps({"trans_info": DOOR}))
    views = scene / "transforms_train_start.json"
    document = json.loads(views.read_text())
    document["frames"][0]["transform_matrix"] = np.diag([1.0, 1.0, 2.0, 1.0]).tolist()
    views.write_text(json.dumps(document))
    with pytest.raises(DatasetError, match=r"field 'frames\[0\]\.transform_matrix'"):
        ArtGSDataset(tmp_path, _config()).get("box_door")
    with pytest.raises(DatasetError, match="unknown sample"):
        ArtGSDataset(tmp_path, _config()).get("box-door")


def test_registered_and_not_synthetic():
    from arthoi_bench import registry

    spec = registry.get_dataset("artgs")
    assert spec.name == "artgs" and not spec.synthetic


@pytest.mark.needs_data
def test_real_artgs_data():
    from arthoi_bench.datasets.artgs.loader import ArtGSDataset, VideoConfig, alignment_iou
    from arthoi_bench.paths import resolve_data_root

    root = resolve_data_root()
    if not (root / "artgs").is_dir():
        pytest.skip(f"no ArtGS data under {root / 'artgs'} (set ARTHOI_DATA)")
    from arthoi_bench.datasets.artgs.loader import ArtGSConfig

    dataset = ArtGSDataset(root, ArtGSConfig(VideoConfig(n_frames=9)))
    for sample_id in dataset.ids()[: int(os.environ.get("ARTHOI_TEST_SCENES", "3"))]:
        scene = dataset.scenes[sample_id]
        assert alignment_iou(scene, 0) > 0.85, f"{scene}: GT meshes and view 0's alpha disagree"
        sample = dataset.get(sample_id)
        gt = sample.ground_truth
        assert sample.n_frames == 9 and gt.n_parts >= 2
        assert all(r is None or r < 0.02 for r in sample.provenance["motion_residual"])
        for k in range(1, gt.n_parts):
            assert (gt.part_masks == k + 1).any(axis=(1, 2)).all(), f"{sample_id}: part {k} leaves the view"
