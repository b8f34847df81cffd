"""Tests for synth-artic's articulated assets (MuJoCo loaders and procedural builders)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import trimesh

from arthoi_bench.api.errors import DatasetError
from arthoi_bench.datasets.synth_artic import assets as assets_module
from arthoi_bench.datasets.synth_artic.assets import (
    INSTALL_HINT,
    MAX_EDGE_M,
    MUJOCO_ASSET_NAMES,
    PROCEDURAL_KINDS,
    ArticulatedAsset,
    AssetPackageMissingError,
    base_overlap_fraction,
    grid_box,
    list_assets,
    load_asset,
    load_mujoco_asset,
    make_procedural_asset,
)

PACKAGE_OF = {
    name: "metaworld" if name.startswith("metaworld") else "gymnasium_robotics" for name in MUJOCO_ASSET_NAMES
}
OPENS_TOWARDS_FRONT = {"door", "drawer", "microwave", "fridge", "cabinet", "two_door_cabinet"}


def _get(name: str) -> ArticulatedAsset:
    if name in PACKAGE_OF and importlib.util.find_spec(PACKAGE_OF[name]) is None:
        pytest.skip(f"{PACKAGE_OF[name]} is not installed ({INSTALL_HINT})")
    return load_asset(name, np.random.default_rng(7))


@pytest.fixture(params=list_assets())
def asset(request: pytest.FixtureRequest) -> ArticulatedAsset:
    return _get(request.param)


def test_list_assets_names() -> None:
    names = list_assets()
    assert names[:6] == list(MUJOCO_ASSET_NAMES)
    assert names[6:] == [f"proc-{kind}" for kind in PROCEDURAL_KINDS]
    assert len(set(names)) == 12


def test_asset_contract(asset: ArticulatedAsset) -> None:
    base, moving = asset.parts[0], asset.parts[1:]
    assert base.joint_type == "fixed" and base.open_range == 0.0
    np.testing.assert_array_equal(base.axis, np.zeros(3))
    assert len(moving) >= 1
    for part in moving:
        assert part.joint_type in ("revolute", "prismatic")
        assert abs(np.linalg.norm(part.axis) - 1.0) < 1e-9
        assert part.open_range > 0.0
    for part in asset.parts:
        assert part.base_color.shape == (3,) and np.all((part.base_color >= 0) & (part.base_color <= 1))
        assert len(part.mesh.faces) > 0
        # The renderer colours vertices: no long triangle edges.
        assert part.mesh.edges_unique_length.max() <= MAX_EDGE_M + 1e-6
    verts = np.concatenate([part.mesh.vertices for part in asset.parts])
    low, high = verts.min(axis=0), verts.max(axis=0)
    assert abs(low[2]) < 1e-9
    np.testing.assert_allclose((low[:2] + high[:2]) / 2.0, 0.0, atol=1e-9)
    np.testing.assert_allclose(asset.front, [0.0, -1.0, 0.0], atol=1e-12)
    assert asset.handle_points.shape == (asset.num_moving, 3)
    # Handle points lie on (or next to) their part.
    for index, part in enumerate(moving, start=1):
        gap = np.linalg.norm(part.mesh.vertices - asset.handle_points[index - 1], axis=1).min()
        assert gap < 0.03, (asset.name, part.name, gap)
    assert 0.1 < (high - low).max() < 2.5  # true metres
    assert sum(len(part.mesh.faces) for part in asset.parts) < 40_000


def test_part_transform_identity_when_closed(asset: ArticulatedAsset) -> None:
    for index in range(len(asset.parts)):
        np.testing.assert_allclose(asset.part_transform(index, 0.0), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(asset.part_transform(0, 1.0), np.eye(4))


def test_joint_transforms(asset: ArticulatedAsset) -> None:
    for index, part in enumerate(asset.parts[1:], start=1):
        opening = 0.7 * part.open_range
        transform = asset.part_transform(index, opening)
        rot, trans = transform[:3, :3], transform[:3, 3]
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
        if part.joint_type == "revolute":
            angle = np.arccos(np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0))
            assert abs(angle - opening) < 1e-9
            # Right-hand rotation by +opening about +axis: the skew part is sin(angle) * [axis]x.
            skew = 0.5 * np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
            np.testing.assert_allclose(skew, np.sin(opening) * part.axis, atol=1e-9)
            np.testing.assert_allclose(rot @ part.pivot + trans, part.pivot, atol=1e-12)
            moved = rot @ (part.pivot + 0.3 * part.axis) + trans
            np.testing.assert_allclose(moved, part.pivot + 0.3 * part.axis, atol=1e-12)
        else:
            np.testing.assert_allclose(rot, np.eye(3), atol=1e-12)
            np.testing.assert_allclose(trans, opening * part.axis, atol=1e-12)
            assert abs(np.linalg.norm(trans) - opening) < 1e-12


def test_opening_direction(asset: ArticulatedAsset) -> None:
    diag = np.linalg.norm(np.ptp(np.concatenate([p.mesh.vertices for p in asset.parts]), axis=0))
    for index, part in enumerate(asset.parts[1:], start=1):
        start = asset.handle_points[index - 1]
        full = asset.handle_point(index, part.open_range) - start
        small = asset.handle_point(index, 0.1 * part.open_range) - start
        assert 0.05 < np.linalg.norm(full) < 1.5 * diag, (asset.name, part.name, full)
        if asset.category in OPENS_TOWARDS_FRONT:
            assert full @ asset.front > 0.05, (asset.name, part.name, full)
            assert small @ asset.front > 0.0, (asset.name, part.name, small)
        elif asset.category == "slide_cabinet":
            # A sliding door moves sideways, parallel to the front face.
            assert abs(full @ asset.front) < 1e-9 and abs(full[2]) < 1e-9
            assert abs(np.linalg.norm(full) - part.open_range) < 1e-9
        else:  # laptop lid: the front edge rises and swings back
            assert asset.category == "laptop"
            assert full[2] > 0.1 and full @ asset.front < 0.0
        # Opening the valid way must not drive the part into the base's volume more than the
        # opposite (invalid) way does.
        plus = base_overlap_fraction(asset, index, 0.5 * part.open_range)
        minus = base_overlap_fraction(asset, index, -0.5 * part.open_range)
        assert plus <= minus, (asset.name, part.name, plus, minus)
        if part.joint_type == "revolute" and asset.category in OPENS_TOWARDS_FRONT:
            assert plus < 0.1 and minus > plus + 0.1, (asset.name, part.name, plus, minus)


@pytest.mark.parametrize("name", ["kitchen-hingecabinet", "proc-two_door_cabinet"])
def test_two_door_cabinets(name: str) -> None:
    asset = _get(name)
    assert asset.num_moving == 2 and asset.category == "two_door_cabinet"
    left = asset.handle_point(1, asset.parts[1].open_range) - asset.handle_points[0]
    right = asset.handle_point(2, asset.parts[2].open_range) - asset.handle_points[1]
    # Doors hinged at the outer edges swing out to opposite sides.
    assert left[0] < -0.05 and right[0] > 0.05
    assert asset.parts[1].pivot[0] < 0.0 < asset.parts[2].pivot[0]


@pytest.mark.parametrize("kind", ["cabinet", "fridge", "microwave", "two_door_cabinet"])
def test_procedural_carcass_is_hollow(kind: str) -> None:
    asset = make_procedural_asset(kind, np.random.default_rng(1))
    base = asset.parts[0].mesh
    front_y = base.bounds[0, 1]
    for index, part in enumerate(asset.parts[1:], start=1):
        door = part.mesh.vertices
        target = np.array([door[:, 0].mean(), 0.0, door[:, 2].mean()])
        meshes = [base] + [asset.posed_mesh(i, p.open_range) for i, p in enumerate(asset.parts) if i > 0]
        scene = trimesh.util.concatenate(meshes)
        origin = np.array([[target[0], front_y - 1.0, target[2]]])
        hits, _, _ = scene.ray.intersects_location(origin, np.array([[0.0, 1.0, 0.0]]), multiple_hits=False)
        assert len(hits) == 1
        # With the door open, a ray into the middle of the opening reaches deep inside (back panel or a
        # shelf edge), not a solid front face.
        assert hits[0, 1] > front_y + 0.015, (kind, index, hits[0], front_y)


@pytest.mark.parametrize("kind", PROCEDURAL_KINDS)
def test_procedural_deterministic_and_seed_dependent(kind: str) -> None:
    first = make_procedural_asset(kind, np.random.default_rng(11))
    again = make_procedural_asset(kind, np.random.default_rng(11))
    other = make_procedural_asset(kind, np.random.default_rng(12))
    assert first.name == f"proc-{kind}" and first.source == "procedural"
    for part_a, part_b in zip(first.parts, again.parts, strict=True):
        np.testing.assert_array_equal(part_a.mesh.vertices, part_b.mesh.vertices)
        np.testing.assert_array_equal(part_a.mesh.faces, part_b.mesh.faces)
        np.testing.assert_array_equal(part_a.axis, part_b.axis)
        assert part_a.open_range == part_b.open_range
    np.testing.assert_array_equal(first.handle_points, again.handle_points)
    assert not np.allclose(first.parts[0].mesh.bounds, other.parts[0].mesh.bounds)


def test_load_asset_default_rng_is_deterministic() -> None:
    a, b = load_asset("proc-fridge"), load_asset("proc-fridge")
    np.testing.assert_array_equal(a.parts[1].mesh.vertices, b.parts[1].mesh.vertices)


def test_posed_mesh_leaves_asset_untouched() -> None:
    asset = make_procedural_asset("cabinet", np.random.default_rng(0))
    before = asset.parts[1].mesh.vertices.copy()
    posed = asset.posed_mesh(1, asset.parts[1].open_range)
    assert not np.allclose(posed.vertices, before)
    np.testing.assert_array_equal(asset.parts[1].mesh.vertices, before)
    with pytest.raises(ValueError):
        asset.parts[1].axis[0] = 1.0  # read-only arrays


def test_grid_box_is_a_closed_box_with_short_edges() -> None:
    box = grid_box(np.array([0.6, 0.02, 1.5]), np.array([1.0, 2.0, 3.0]), np.array([0.2, 0.4, 0.6]))
    assert box.is_watertight and box.is_winding_consistent
    assert abs(box.volume - 0.6 * 0.02 * 1.5) < 1e-9  # positive: outward normals
    np.testing.assert_allclose(box.bounds, [[0.7, 1.99, 2.25], [1.3, 2.01, 3.75]], atol=1e-12)
    assert box.edges_unique_length.max() <= MAX_EDGE_M + 1e-9
    np.testing.assert_array_equal(np.unique(box.visual.face_colors, axis=0), [[51, 102, 153, 255]])


def test_unknown_names() -> None:
    with pytest.raises(DatasetError, match="did you mean 'proc-fridge'"):
        load_asset("proc-fridg")
    with pytest.raises(ValueError):
        make_procedural_asset("sofa", np.random.default_rng(0))  # type: ignore[arg-type]


def test_mujoco_assets_are_cached() -> None:
    if importlib.util.find_spec("metaworld") is None:
        pytest.skip(f"metaworld is not installed ({INSTALL_HINT})")
    assert load_mujoco_asset("metaworld-drawer") is load_asset("metaworld-drawer")


def test_missing_package_names_the_install_command(monkeypatch: pytest.MonkeyPatch) -> None:
    real_find_spec = importlib.util.find_spec

    def fake_find_spec(name: str, *args: object):
        return None if name == "gymnasium_robotics" else real_find_spec(name, *args)

    monkeypatch.setattr(assets_module.importlib.util, "find_spec", fake_find_spec)
    with pytest.raises(AssetPackageMissingError) as info:
        load_mujoco_asset.__wrapped__("kitchen-microwave")  # bypass the cache
    assert isinstance(info.value, FileNotFoundError)
    assert "gymnasium_robotics" in str(info.value) and INSTALL_HINT in str(info.value)
