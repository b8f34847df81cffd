"""Stage II's mesh collision (methods/arthoi/mesh_collision.py): signed distances, posing, loss, effect."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
import trimesh

from arthoi_bench.geometry.rotations import revolute_transform
from arthoi_bench.methods.arthoi.mesh_collision import MeshCollider, mesh_collision_loss
from arthoi_bench.metrics.penetration import prepare_surface, signed_distance, solid_shells


def _two_part_object() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 0.6 × 0.04 × 0.8 m door (part 1) with a 4 cm handle box sunk 1 cm into it (also part 1), and a
    fixed 0.1 m box beside it (part 0): vertices, faces, vertex parts."""
    door = trimesh.creation.box((0.6, 0.04, 0.8))
    handle = trimesh.creation.box(
        (0.04, 0.04, 0.12), trimesh.transformations.translation_matrix([0.2, -0.04, 0])
    )
    base = trimesh.creation.box((0.1, 0.1, 0.1), trimesh.transformations.translation_matrix([-0.5, 0.0, 0.0]))
    meshes = [door.subdivide(), handle, base]
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    vertices = np.concatenate([m.vertices for m in meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=False)])
    parts = np.concatenate([np.ones(offsets[2], np.int64), np.zeros(len(meshes[2].vertices), np.int64)])
    return vertices, faces, parts


def _reference(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Signed distance to the union of the mesh's solids: the minimum over its shells, every face tested."""
    shells = solid_shells(vertices, faces)
    distances = [signed_distance(points, prepare_surface(vertices, s.faces), exhaustive=True) for s in shells]
    return np.min(distances, axis=0)


def test_query_gives_the_exact_signed_distance_to_the_union_of_solids() -> None:
    vertices, faces, parts = _two_part_object()
    collider = MeshCollider(vertices, faces, parts, np.tile(np.eye(4), (2, 1, 1, 1)), reach_m=0.03)
    rng = np.random.default_rng(0)
    surface = trimesh.Trimesh(vertices, faces).sample(3000, seed=1)
    points = surface + rng.normal(scale=0.008, size=surface.shape)
    row, column, signed, closest, normal = collider.query(points[None], np.array([0]), below_m=0.02)
    expected = _reference(points, vertices, faces)
    near = np.abs(expected) < 0.015
    assert np.isin(np.flatnonzero(near), column).all()  # every point within 1.5 cm is found
    assert (row == 0).all() and np.all(signed < 0.02)
    np.testing.assert_allclose(signed, expected[column], atol=1e-9)
    # The closest point is at that distance, and the normal points from it to the point outside.
    np.testing.assert_allclose(np.linalg.norm(points[column] - closest, axis=1), np.abs(signed), atol=1e-9)
    outside = signed > 1e-4
    along = np.einsum("ij,ij->i", points[column][outside] - closest[outside], normal[outside])
    assert (along > 0).all()
    assert (signed < 0).sum() > 500  # about half the points are inside a solid
    # The handle sunk into the door: a point inside both is inside the union, at the deeper of the two.
    inside_both = np.array([[0.2, -0.015, 0.0]])
    _, _, depth, _, _ = collider.query(inside_both[None], np.array([0]), below_m=0.0)
    np.testing.assert_allclose(depth, _reference(inside_both, vertices, faces), atol=1e-12)
    assert depth[0] < -0.005


def test_an_open_shell_has_an_inside_only_within_its_bounds() -> None:
    """A box without its top (an open shell, as the metric treats it): a point in the box is inside it, one
    behind its bottom (outside the bounds) is outside, at its distance."""
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    keep = box.face_normals[:, 2] < 0.5  # drop the two top triangles
    vertices, faces = np.asarray(box.vertices), np.asarray(box.faces)[keep]
    assert not solid_shells(vertices, faces)[0].closed
    collider = MeshCollider(vertices, faces, np.zeros(len(vertices), np.int64), np.eye(4)[None, None])
    points = np.array([[0.0, 0.0, -0.09], [0.0, 0.0, -0.11]])
    _, column, signed, _, normal = collider.query(points[None], np.array([0]), below_m=0.02)
    np.testing.assert_array_equal(column, [0, 1])
    np.testing.assert_allclose(signed, [-0.01, 0.01], atol=1e-12)
    np.testing.assert_allclose(normal[1], [0.0, 0.0, -1.0], atol=1e-12)  # pushes it further away


def test_a_solid_the_labels_cut_is_split_into_open_pieces_that_move_with_their_parts() -> None:
    """Labels need not follow the mesh: a door with the corners of one end labelled static becomes an open
    piece on each part (the metric would stretch the faces between them); the rest of the door still moves
    with part 1, and a point inside it, within that piece's bounds, is inside."""
    vertices, faces, parts = _two_part_object()
    parts = parts.copy()
    door = np.flatnonzero(parts == 1)[: len(trimesh.creation.box().subdivide().vertices)]
    parts[door[vertices[door, 0] < -0.29]] = 0  # the door's left end
    transforms = np.tile(np.eye(4), (2, 2, 1, 1))
    transforms[1, 1, :3, 3] = [0.0, 0.5, 0.0]  # frame 1: the door moves 0.5 m along y
    collider = MeshCollider(vertices, faces, parts, transforms)
    assert not collider.parts[1].shell_closed.all() and not collider.parts[0].shell_closed.all()
    centre = np.array([[[0.0, 0.5, 0.0]]])  # inside the moved door
    _, column, signed, _, _ = collider.query(centre, np.array([1]), below_m=0.0)
    np.testing.assert_array_equal(column, [0])
    np.testing.assert_allclose(signed, [-0.02], atol=1e-12)


def test_query_follows_the_part_transforms() -> None:
    """Frame 1 turns the door 60° about a vertical hinge at its edge: a point carried with it keeps its
    signed distance, the closest point and the normal turn with it; the fixed box stays."""
    vertices, faces, parts = _two_part_object()
    transforms = np.tile(np.eye(4), (2, 2, 1, 1))
    transforms[1, 1] = revolute_transform(np.array([0.0, 0.0, 1.0]), np.array([-0.3, 0.02, 0.0]), np.pi / 3)
    collider = MeshCollider(vertices, faces, parts, transforms)
    points = np.array([[0.1, 0.025, 0.2], [0.0, 0.0, 0.0], [-0.5, 0.0, 0.045]])  # door front, inside, box
    carried = points.copy()
    carried[:2] = points[:2] @ transforms[1, 1, :3, :3].T + transforms[1, 1, :3, 3]
    first = collider.query(points[None], np.array([0]), 0.02)
    second = collider.query(carried[None], np.array([1]), 0.02)
    np.testing.assert_array_equal(first[1], second[1])
    np.testing.assert_allclose(first[2], second[2], atol=1e-12)
    rotation = transforms[1, 1, :3, :3]
    np.testing.assert_allclose(second[3][:2], first[3][:2] @ rotation.T + transforms[1, 1, :3, 3], atol=1e-12)
    np.testing.assert_allclose(second[4][:2], first[4][:2] @ rotation.T, atol=1e-12)
    np.testing.assert_allclose(second[3][2], first[3][2], atol=1e-12)


def test_mesh_collision_loss_value_and_gradient() -> None:
    """A vertex 5 mm inside a face costs ε + 5 mm and is pushed along the face normal; one 1 cm outside
    costs nothing."""
    box = trimesh.creation.box((0.4, 0.4, 0.4))
    collider = MeshCollider(
        box.vertices, box.faces, np.zeros(len(box.vertices), np.int64), np.eye(4)[None, None]
    )
    vertices = torch.tensor([[[0.0, 0.0, 0.195], [0.0, 0.0, 0.21]]], dtype=torch.float64, requires_grad=True)
    loss = mesh_collision_loss(vertices, np.array([0]), collider, clearance_m=0.002)
    assert float(loss.detach()) == pytest.approx(0.002 + 0.005, abs=1e-12)
    loss.backward()
    np.testing.assert_allclose(vertices.grad.numpy(), [[[0.0, 0.0, -1.0], [0.0, 0.0, 0.0]]], atol=1e-12)
    far = torch.tensor([[[1.0, 1.0, 1.0]]], dtype=torch.float64, requires_grad=True)
    assert float(mesh_collision_loss(far, np.array([0]), collider).detach()) == 0.0


def test_object_collider_labels_the_mesh_as_the_metrics_do_and_needs_faces() -> None:
    """The collider's parts come from the point labels (or, without them, the nearest Gaussian's part);
    an object without faces is an error that names the field."""
    from arthoi_bench.api.errors import ValidationError
    from arthoi_bench.api.sample import CanonicalObject
    from arthoi_bench.methods.arthoi.human_stage import object_collider

    vertices, faces, parts = _two_part_object()
    colours = np.zeros((len(vertices), 3), np.uint8)
    up = np.tile([0.0, 0.0, 1.0], (len(vertices), 1))
    canonical = CanonicalObject(vertices, faces, colours, vertices + 1e-4, colours, up)
    sample = SimpleNamespace(id="toy", canonical_object=canonical)
    cloud = SimpleNamespace(means=vertices[::2] + 1e-4)
    identity = np.tile(np.eye(4), (2, 1, 1, 1))
    for labels in (parts, None):  # the result's labels, then the Gaussians' parts
        collider = object_collider(sample, cloud, parts[::2], identity, point_labels=labels)
        assert sorted(collider.parts) == [0, 1]
        np.testing.assert_array_equal(canonical.vertex_parts(parts), parts)
    sample.canonical_object = CanonicalObject(vertices, faces[:0], colours, vertices, colours, up)
    with pytest.raises(ValidationError, match="canonical_object.faces"):
        object_collider(sample, cloud, parts[::2], identity)
