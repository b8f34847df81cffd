"""The ``partnet`` loader on a tiny PartNet-Mobility-style ``mobility.urdf`` (and on real data if present)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from arthoi_bench.api import DatasetError, DatasetMissingError
from arthoi_bench.geometry.rotations import prismatic_transform, revolute_transform

pytest.importorskip("yourdfpy", reason="the partnet loader needs yourdfpy (pip install 'arthoi-bench[data]')")

# PartNet-Mobility's root joint turns the y-up object frame into the z-up world.
ROOT_RPY = (math.pi / 2, 0.0, -math.pi / 2)
ROOT = Rotation.from_euler("xyz", ROOT_RPY).as_matrix()  # URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)

URDF = """<?xml version="1.0"?>
<robot name="cabinet">
  <link name="base"/>
  <link name="link_body">
    <visual name="body"><origin xyz="0 0 0"/>
      <geometry><mesh filename="textured_objs/body.obj"/></geometry></visual>
  </link>
  <link name="link_door">
    <visual name="door"><origin xyz="0 0 0"/>
      <geometry><mesh filename="textured_objs/door.obj" scale="1 1 1"/></geometry></visual>
  </link>
  <link name="link_drawer">
    <visual name="drawer"><origin xyz="0 0 -0.09"/><geometry><box size="0.4 0.15 0.4"/></geometry></visual>
  </link>
  <joint name="joint_root" type="fixed">
    <origin rpy="{rpy}" xyz="0 0 0"/><parent link="base"/><child link="link_body"/>
  </joint>
  <joint name="joint_door" type="{door_type}">
    <origin xyz="0.3 0 0.2"/><axis xyz="0 1 0"/><parent link="link_body"/><child link="link_door"/>
    <limit lower="0" upper="1.5707963267948966"/>
  </joint>
  <joint name="joint_drawer" type="prismatic">
    <origin xyz="0 0.6 0.1"/><axis xyz="0 0 1"/><parent link="link_body"/><child link="link_drawer"/>
    <limit lower="0" upper="0.3"/>
  </joint>
</robot>
"""


def write_object(root: Path, name: str = "101", door_type: str = "revolute", urdf: str | None = None) -> Path:
    """``<root>/partnet/<name>/mobility.urdf`` + textured_objs/: a cabinet, a door (revolute) and a drawer."""
    folder = root / "partnet" / name
    (folder / "textured_objs").mkdir(parents=True)
    # Object frame y-up, front +z: body 0.6 wide, 0.8 tall, 0.4 deep; the door covers the lower half.
    trimesh.creation.box(extents=[0.6, 0.8, 0.4], transform=_translation([0, 0.4, 0])).export(
        folder / "textured_objs" / "body.obj"
    )
    trimesh.creation.box(extents=[0.6, 0.4, 0.02], transform=_translation([-0.3, 0.2, 0.01])).export(
        folder / "textured_objs" / "door.obj"
    )
    text = urdf or URDF.format(rpy=" ".join(repr(v) for v in ROOT_RPY), door_type=door_type)
    (folder / "mobility.urdf").write_text(text)
    return folder / "mobility.urdf"


def _translation(offset) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = offset
    return out


def _config(**video):
    from arthoi_bench.datasets.artgs.video import VideoConfig
    from arthoi_bench.datasets.partnet.loader import PartNetConfig

    return PartNetConfig(video=VideoConfig(**{"n_frames": 5, "max_size": 48, "n_points": 2000, **video}))


def test_revolute_and_prismatic_known_answers(tmp_path):
    from arthoi_bench.datasets.partnet.loader import PartNetDataset

    write_object(tmp_path)
    dataset = PartNetDataset(tmp_path, _config())
    assert dataset.ids() == ["101"]
    sample = dataset.get("101")
    gt = sample.ground_truth
    assert gt.joint_types == ("fixed", "revolute", "prismatic")
    assert gt.part_names == ("base", "link_door", "link_drawer")
    door_axis, door_pivot = ROOT @ [0, 1, 0], ROOT @ [0.3, 0, 0.2]
    np.testing.assert_allclose(door_axis, [0, 0, 1], atol=1e-12)  # the object stands up: z-up world
    np.testing.assert_allclose(gt.joint_axes[1], door_axis, atol=1e-9)
    np.testing.assert_allclose(gt.joint_pivots[1], door_pivot, atol=1e-9)
    drawer_axis = ROOT @ [0, 0, 1]
    np.testing.assert_allclose(gt.joint_axes[2], drawer_axis, atol=1e-9)
    # Openings: door 0.8 · 90° = 72° (capped at 90°), drawer 0.8 · 0.3 m; half of each at the mid frame.
    door_open, drawer_open = 0.8 * math.pi / 2, 0.24
    door_mid = revolute_transform(door_axis, door_pivot, door_open / 2)
    np.testing.assert_allclose(gt.part_transforms[1, 2], door_mid, atol=1e-9)
    np.testing.assert_allclose(
        gt.part_transforms[2, 2], prismatic_transform(drawer_axis, drawer_open / 2), atol=1e-9
    )
    np.testing.assert_allclose(gt.part_transforms[1, 4], revolute_transform(door_axis, door_pivot, door_open),
                               atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(gt.joint_states[1:, 2], [door_open / 2, drawer_open / 2], atol=1e-12)
    np.testing.assert_allclose(gt.part_transforms[:, 0], np.broadcast_to(np.eye(4), (3, 4, 4)), atol=1e-12)
    # Canonical geometry is the posed URDF at frame 0: the body's world box is the object box turned up.
    base_vertices = sample.canonical_object.vertices[gt.vertex_part_labels == 0]
    expected = (
        trimesh.creation.box(extents=[0.6, 0.8, 0.4], transform=_translation([0, 0.4, 0])).vertices @ ROOT.T
    )
    np.testing.assert_allclose(np.sort(base_vertices, axis=0), np.sort(expected, axis=0), atol=1e-6)
    assert base_vertices[:, 2].min() == pytest.approx(
        0.0, abs=1e-6
    ) and sample.scene.floor_height == pytest.approx(0.0)
    np.testing.assert_array_equal(sample.masks.object, gt.part_masks > 0)
    assert (gt.part_masks[0] == 2).sum() > 10 and (gt.part_masks[-1] == 3).sum() > 10
    assert sample.video.shape == (5, 36, 48, 3)


def test_continuous_joint_turns_the_cap(tmp_path):
    from arthoi_bench.datasets.partnet.loader import PartNetDataset

    write_object(tmp_path, door_type="continuous")
    gt = PartNetDataset(tmp_path, _config(n_frames=3)).get("101").ground_truth
    assert gt.joint_types[1] == "revolute"
    np.testing.assert_allclose(gt.joint_states[1], [0.0, math.pi / 4, math.pi / 2], atol=1e-12)


def test_errors_name_file_and_field(tmp_path):
    from arthoi_bench.datasets.partnet.loader import PartNetDataset

    with pytest.raises(DatasetMissingError, match="partnet"):
        PartNetDataset(tmp_path)
    urdf = write_object(tmp_path)
    (urdf.parent / "textured_objs" / "door.obj").unlink()
    with pytest.raises(DatasetError, match=r"mobility\.urdf: link 'link_door' .*'mesh\.filename'"):
        PartNetDataset(tmp_path, _config()).get("101")
    urdf.write_text(URDF.format(rpy="0 0 0", door_type="floating"))
    with pytest.raises(DatasetError, match=r"unsupported joint types \['joint_door \(floating\)'\]"):
        PartNetDataset(tmp_path, _config()).get("101")
    urdf.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(DatasetError, match="not a readable URDF"):
        PartNetDataset(tmp_path, _config()).get("101")


def test_registered_and_not_synthetic():
    from arthoi_bench import registry

    spec = registry.get_dataset("partnet")
    assert spec.name == "partnet" and not spec.synthetic


@pytest.mark.needs_data
def test_real_partnet_data():
    from arthoi_bench.datasets.partnet.loader import PartNetDataset
    from arthoi_bench.paths import resolve_data_root

    root = resolve_data_root()
    if not (root / "partnet").is_dir():
        pytest.skip(f"no PartNet-Mobility data under {root / 'partnet'} (set ARTHOI_DATA)")
    dataset = PartNetDataset(root, _config(n_frames=9, max_size=96, n_points=5000))
    for sample_id in dataset.ids()[: int(os.environ.get("ARTHOI_TEST_SCENES", "3"))]:
        sample = dataset.get(sample_id)
        gt = sample.ground_truth
        assert sample.n_frames == 9 and gt.n_parts >= 2
        # PartNet-Mobility is z-up after its root joint: the object's height is along z.
        extent = np.ptp(sample.canonical_object.vertices, axis=0)
        assert extent[2] > 0.2 * extent.max(), f"{sample_id}: the object does not stand up"
        assert (gt.part_masks[0] > 1).any(), f"{sample_id}: no moving part visible in frame 0"
