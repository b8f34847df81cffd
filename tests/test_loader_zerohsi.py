"""The ``zerohsi`` loader on a tiny manifest (a floor, a table and a vase; and on real data when present)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from arthoi_bench.api import DatasetError, DatasetMissingError
from arthoi_bench.geometry.camera import project_points
from arthoi_bench.render.raycast import look_at

K = [[80.0, 0.0, 31.5], [0.0, 80.0, 23.5], [0.0, 0.0, 1.0]]
WORLD2CAM = look_at([0.0, -3.0, 1.5], [0.0, 0.5, 0.8])
VASE_AT = [0.0, 0.5, 0.8]  # the vase's base centre, on the table top


def _entry(**changes) -> dict:
    entry = {
        "id": "room-vase",
        "prompt": "The person is lifting a vase.",
        "scene": {"mesh": "scenes/room.ply", "up": "z", "floor_height": 0.0},
        "object": {"mesh": "objects/vase.obj", "up": "y", "object2world": _translation(VASE_AT).tolist()},
        "human": {"position": [0.0, -1.0], "heading_deg": 90.0},
        "n_frames": 7,
        "fps": 30,
        "camera": {"K": K, "world2cam": WORLD2CAM.tolist(), "width": 64, "height": 48},
    }
    entry.update(changes)
    return entry


def _translation(offset) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = offset
    return out


def write_manifest(root: Path, entries: list[dict]) -> Path:
    folder = root / "zerohsi"
    (folder / "scenes").mkdir(parents=True, exist_ok=True)
    (folder / "objects").mkdir(exist_ok=True)
    floor = trimesh.creation.box(extents=[6, 6, 0.02], transform=_translation([0, 0, -0.01]))
    table = trimesh.creation.box(extents=[0.8, 0.6, 0.8], transform=_translation([0, 0.5, 0.4]))
    room = trimesh.util.concatenate([floor, table])
    room.visual.vertex_colors = np.tile([200, 180, 150, 255], (len(room.vertices), 1)).astype(np.uint8)
    room.export(folder / "scenes" / "room.ply")
    # The vase file is y-up: 0.2 wide, 0.3 tall (along y), base at y = 0.
    trimesh.creation.box(extents=[0.2, 0.3, 0.2], transform=_translation([0, 0.15, 0])).export(
        folder / "objects" / "vase.obj"
    )
    document = {"format": "arthoi-bench/zerohsi-manifest", "format_version": 1, "samples": entries}
    (folder / "manifest.json").write_text(json.dumps(document))
    return folder / "manifest.json"


def test_task_sample_known_answers(tmp_path):
    from arthoi_bench.datasets.zerohsi.loader import ZeroHSIConfig, ZeroHSIDataset

    write_manifest(tmp_path, [_entry()])
    dataset = ZeroHSIDataset(tmp_path, ZeroHSIConfig(n_points=2000))
    assert dataset.ids() == ["room-vase"]
    sample = dataset.get("room-vase")
    assert sample.n_frames == 7 and sample.fps == 30.0 and sample.prompt == "The person is lifting a vase."
    assert sample.ground_truth is None and sample.pose_prior is None and sample.masks.human is None
    assert (sample.video == sample.video[0]).all()  # a still observation, T = the output length
    # y-up → z-up, then placed on the table: the vase stands 0.3 m tall from z = 0.8.
    low, high = sample.canonical_object.vertices.min(axis=0), sample.canonical_object.vertices.max(axis=0)
    np.testing.assert_allclose(low, [-0.1, 0.4, 0.8], atol=1e-6)
    np.testing.assert_allclose(high, [0.1, 0.6, 1.1], atol=1e-6)
    task = sample.provenance["task"]
    np.testing.assert_allclose(task["initial_position"], [0.0, -1.0, 0.0])
    assert task["initial_heading"] == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(task["forward"], [0.0, 1.0, 0.0], atol=1e-12)
    # The manifest's camera is used as given: the vase's centre projects onto a vase pixel.
    np.testing.assert_allclose(sample.camera.K, K) and np.testing.assert_allclose(
        sample.camera.world2cam, WORLD2CAM
    )
    uv, _ = project_points(np.array([[0.0, 0.5, 0.95]]), sample.camera.K, sample.camera.world2cam)
    col, row = np.round(uv[0]).astype(int)
    assert sample.masks.object[0, row, col] and not sample.masks.object[0, 2, 2]
    assert sample.scene.mesh_vertices is not None and len(sample.scene.mesh_faces) == 24
    assert sample.scene.floor_height == 0.0


def test_automatic_camera_sees_object_and_start(tmp_path):
    from arthoi_bench.datasets.zerohsi.loader import ZeroHSIConfig, ZeroHSIDataset

    write_manifest(tmp_path, [_entry(camera=None)])
    sample = ZeroHSIDataset(tmp_path, ZeroHSIConfig(width=64, height=48, n_points=500)).get("room-vase")
    assert sample.video.shape == (7, 48, 64, 3) and sample.provenance["camera"] == "automatic"
    assert sample.masks.object[0].sum() > 5
    uv, depth = project_points(np.array([[0.0, -1.0, 0.0]]), sample.camera.K, sample.camera.world2cam)
    assert depth[0] > 0 and 0 <= uv[0, 0] <= 63 and 0 <= uv[0, 1] <= 47


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"prompt": None}, r"samples\[0\]: field 'prompt' must be a str"),
        ({"human": {"position": [1.0], "heading_deg": 0}}, r"samples\[0\]\.human: field 'position'"),
        ({"human": {"position": [1.0, 2.0]}}, r"samples\[0\]\.human: field 'heading_deg'"),
        ({"n_frames": 1}, r"field 'n_frames' must be in 2\.\.10000"),
        ({"object": {"mesh": "objects/no.obj"}}, r"samples\[0\]\.object: field 'object\.mesh' names a miss"),
        ({"scene": {"mesh": "scenes/room.ply", "up": "x"}}, r"field 'scene\.up' must be 'z' or 'y'"),
        ({"object": {"mesh": "objects/vase.obj", "object2world": np.diag([2.0, 1, 1, 1]).tolist()}},
         "field 'object2world' is not a rigid transform"),
    ],
)  # fmt: skip
def test_malformed_entries_name_the_field(tmp_path, change, message):
    from arthoi_bench.datasets.zerohsi.loader import ZeroHSIDataset

    manifest = write_manifest(tmp_path, [_entry(**change)])
    with pytest.raises(DatasetError, match=message) as info:
        ZeroHSIDataset(tmp_path).get("room-vase")
    assert str(manifest) in str(info.value)


def test_manifest_errors(tmp_path):
    from arthoi_bench.datasets.zerohsi.loader import ZeroHSIDataset

    with pytest.raises(DatasetMissingError, match="manifest.json"):
        ZeroHSIDataset(tmp_path)
    manifest = write_manifest(tmp_path, [_entry(), _entry()])
    with pytest.raises(DatasetError, match=r"field 'samples\[1\]\.id' repeats 'room-vase'"):
        ZeroHSIDataset(tmp_path)
    manifest.write_text(json.dumps({"format": "other", "samples": []}))
    with pytest.raises(DatasetError, match="field 'format'"):
        ZeroHSIDataset(tmp_path)
    manifest.write_text("{")
    with pytest.raises(DatasetError, match="not valid JSON"):
        ZeroHSIDataset(tmp_path)


def test_registered_and_not_synthetic():
    from arthoi_bench import registry

    spec = registry.get_dataset("zerohsi")
    assert spec.name == "zerohsi" and not spec.synthetic


@pytest.mark.needs_data
def test_real_zerohsi_manifest():
    from arthoi_bench.datasets.zerohsi.loader import ZeroHSIDataset
    from arthoi_bench.paths import resolve_data_root

    root = resolve_data_root()
    if not (root / "zerohsi" / "manifest.json").is_file():
        pytest.skip(f"no ZeroHSI manifest under {root / 'zerohsi'} (set ARTHOI_DATA)")
    dataset = ZeroHSIDataset(root)
    for sample_id in dataset.ids():
        sample = dataset.get(sample_id)
        assert sample.prompt and sample.n_frames >= 2 and sample.masks.object[0].any()
        assert sample.scene.mesh_vertices is not None
