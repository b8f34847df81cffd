"""Penetration metrics: analytic cases, the broad phase's guarantee, and fast path vs brute force."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

pytest.importorskip("fcl")

from arthoi_bench.api import HOIResult, HumanMotion, MetricRecord  # noqa: E402
from arthoi_bench.metrics import penetration as pen  # noqa: E402
from arthoi_bench.metrics.penetration import (  # noqa: E402
    PENETRATION,
    PENETRATION_CHOIS,
    floor_penetrations,
    object_penetrations,
    penetration_chois_values,
    penetration_values,
    scene_penetrations,
    signed_distance,
)
from arthoi_bench.testing import make_toy_hoi_sample, toy_sequence  # noqa: E402

LIFT = np.array([0.0, 0.0, 1.0])  # keep the analytic meshes off the floor


def cube(size: float, subdivisions: int, center) -> tuple[np.ndarray, np.ndarray]:
    """A cube of side ``size`` whose faces are (2^s × 2^s) grids: 2 → 98 vertices (25 per face)."""
    mesh = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    for _ in range(subdivisions):
        mesh = mesh.subdivide()
    return np.asarray(mesh.vertices) * size + np.asarray(center, float), np.asarray(mesh.faces)


def still(vertices: np.ndarray, n_frames: int) -> np.ndarray:
    return np.repeat(np.asarray(vertices)[None], n_frames, axis=0)


def sequence_of(human, obj, n_frames: int = 1, **changes):
    """toy_sequence with still meshes (vertices (V, 3) or (T, V, 3), faces)."""
    hv, hf = human
    ov, of = obj
    hv = hv if hv.ndim == 3 else still(hv, n_frames)
    ov = ov if ov.ndim == 3 else still(ov, len(hv))
    seq = toy_sequence(n_frames=len(hv), human_mesh=(hv, hf), object_mesh=(ov, of))
    return dataclasses.replace(seq, **changes) if changes else seq


# ------------------------------------------------------------------------------------ signed distance
def test_closest_points_on_triangles_match_trimesh():
    rng = np.random.default_rng(3)
    triangles = rng.normal(size=(500, 3, 3))
    points = rng.normal(size=(500, 3)) * 2
    closest, feature = pen.closest_points_on_triangles(points, *triangles.transpose(1, 0, 2))
    np.testing.assert_allclose(closest, trimesh.triangles.closest_point(triangles, points), atol=1e-9)
    assert set(np.unique(feature)) == set(range(7))  # every Voronoi region is exercised


@pytest.mark.parametrize(
    "mesh",
    [trimesh.creation.box(extents=(1.0, 0.6, 0.4)), trimesh.creation.icosphere(3, 0.5),
     trimesh.creation.capsule(height=0.5, radius=0.2, count=[16, 16])],
    ids=["box", "sphere", "capsule"],
)  # fmt: skip
def test_signed_distance_is_exact(mesh):
    points = np.random.default_rng(0).uniform(-0.8, 0.8, (1500, 3))
    surface = pen.prepare_surface(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    fast = signed_distance(points, surface)
    exhaustive = signed_distance(points, surface, exhaustive=True)
    np.testing.assert_allclose(fast, exhaustive, rtol=0, atol=1e-12)  # ties between faces: rounding only
    np.testing.assert_array_equal(np.sign(fast), np.sign(exhaustive))
    # trimesh: positive inside, found through its own closest-point query.
    np.testing.assert_allclose(fast, -trimesh.proximity.signed_distance(mesh, points), atol=1e-7)
    np.testing.assert_array_equal(fast < 0, mesh.contains(points))


def test_pseudo_normal_sign_at_edges_and_corners():
    # Points whose closest feature is an edge or a corner of a box, inside and outside.
    vertices, faces = cube(1.0, 0, (0, 0, 0))
    surface = pen.prepare_surface(vertices, faces)
    points = np.array([[0.6, 0.6, 0.0], [0.6, 0.6, 0.6], [0.45, 0.45, 0.0], [0.49, 0.48, 0.47]])
    np.testing.assert_allclose(
        signed_distance(points, surface), [np.sqrt(0.02), np.sqrt(0.03), -0.05, -0.01], atol=1e-12
    )


# --------------------------------------------------------------------------------------- analytic
def test_separated_meshes_do_not_penetrate():
    seq = sequence_of(cube(0.2, 2, LIFT), cube(0.4, 2, LIFT + [0.5, 0, 0]), n_frames=2)
    values, _ = penetration_values(seq)
    assert values["ratio"] == 0.0 and values["frame_share"] == 0.0
    assert values["max_depth"] == 0.0 and values["mean_depth"] is None


def test_cube_pushed_2cm_into_a_cube():
    # Human cube x ∈ [-0.1, 0.1]; the object cube starts at x = 0.08: the 25 vertices of the human's
    # +x face (a 5 × 5 grid, all well inside the object's y/z extent) are inside, 2 cm deep.
    seq = sequence_of(cube(0.2, 2, LIFT), cube(0.4, 2, LIFT + [0.28, 0, 0]), n_frames=3)
    pens = object_penetrations(seq)
    assert pens.count_per_frame().tolist() == [25, 25, 25]
    np.testing.assert_allclose(pens.depth, 0.02, atol=1e-12)
    values, per_frame = penetration_values(seq)
    assert values["ratio"] == pytest.approx(25 / 98)
    assert values["mean_depth"] == pytest.approx(0.02) and values["max_depth"] == pytest.approx(0.02)
    assert values["frame_share"] == 1.0 and per_frame["n_inside"] == [25.0] * 3


def test_cube_flush_against_a_cube_only_touches():
    # The human's +x face lies on the object's −x face: distance 0, not inside (touch tolerance 1e-5 m).
    human = cube(0.2, 2, LIFT)
    for push, expected in ((0.0, 0), (0.5 * pen.TOUCH_TOLERANCE_M, 0), (2 * pen.TOUCH_TOLERANCE_M, 25)):
        seq = sequence_of(human, cube(0.4, 2, LIFT + [0.3 - push, 0, 0]))
        assert object_penetrations(seq).count_per_frame().tolist() == [expected], push
        assert object_penetrations(seq, reference=True).count_per_frame().tolist() == [expected], push


def test_sphere_fully_inside_a_box_counts_every_vertex():
    # No human triangle meets the box surface, so FCL reports no contact: the flood fill must find it.
    sphere = trimesh.creation.icosphere(2, 0.1)
    vertices = np.asarray(sphere.vertices) + LIFT + [0.1, 0.05, 0.0]
    box = cube(1.0, 3, LIFT)
    seq = sequence_of((vertices, np.asarray(sphere.faces)), box, n_frames=2)
    target = pen._Target(seq.object_vertices, seq.object_faces, seq.object_vertex_parts)
    shell = target.shells_at(target.groups[0], 0)[0]
    bvh = target.shell_bvh(target.groups[0], shell, 0)
    all_faces = np.arange(len(sphere.faces))
    assert pen._touching_faces(vertices, pen._HumanTopology.of(sphere.faces), all_faces, bvh).size == 0
    pens = object_penetrations(seq)
    assert pens.count_per_frame().tolist() == [len(vertices)] * 2
    expected = 0.5 - np.abs(vertices - LIFT).max(axis=1)  # distance to the nearest box face
    np.testing.assert_allclose(pens.dense()[0], expected, atol=1e-12)
    assert penetration_values(seq)[0]["ratio"] == 1.0


def test_partly_inside_component_and_inside_component_together():
    # A capsule poking 5 cm into the box, plus a separate small sphere wholly inside it.
    capsule = trimesh.creation.capsule(height=0.3, radius=0.05, count=[12, 12])
    cap_v = (
        np.asarray(capsule.vertices) @ trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])[:3, :3].T
    )
    cap_v = cap_v + LIFT + [-0.5 - 0.2 + 0.05, 0.0, 0.0]  # tip at x = −0.45: 5 cm inside the box
    sphere = trimesh.creation.icosphere(1, 0.05)
    human_v = np.concatenate([cap_v, np.asarray(sphere.vertices) + LIFT])
    human_f = np.concatenate([np.asarray(capsule.faces), np.asarray(sphere.faces) + len(cap_v)])
    seq = sequence_of((human_v, human_f), cube(1.0, 3, LIFT))
    fast, brute = object_penetrations(seq), object_penetrations(seq, reference=True)
    np.testing.assert_array_equal(fast.dense(), brute.dense())
    assert fast.count_per_frame()[0] == (cap_v[:, 0] > -0.5 + pen.TOUCH_TOLERANCE_M).sum() + len(
        sphere.vertices
    )
    depth = fast.dense()[0]
    assert depth[: len(cap_v)].max() == pytest.approx(0.05)
    np.testing.assert_allclose(depth[len(cap_v) :], 0.5 - np.abs(human_v[len(cap_v) :] - LIFT).max(axis=1))


def test_inward_facing_object_is_reoriented():
    vertices, faces = cube(0.4, 2, LIFT + [0.28, 0, 0])
    seq = sequence_of(cube(0.2, 2, LIFT), (vertices, faces[:, ::-1]))
    assert object_penetrations(seq).count_per_frame().tolist() == [25]


def test_closed_cavity_is_not_inside():
    # A hollow cube: outer shell outward, cavity shell facing in. The cavity is empty space.
    outer_v, outer_f = cube(0.6, 2, LIFT)
    inner_v, inner_f = cube(0.4, 2, LIFT)
    obj = (np.concatenate([outer_v, inner_v]), np.concatenate([outer_f, inner_f[:, ::-1] + len(outer_v)]))
    sphere = trimesh.creation.icosphere(1, 0.03)
    in_cavity = (np.asarray(sphere.vertices) + LIFT, np.asarray(sphere.faces))
    in_wall = (np.asarray(sphere.vertices) * 0.5 + LIFT + [0.25, 0, 0], np.asarray(sphere.faces))
    target = pen._Target(still(obj[0], 1), obj[1], np.zeros(len(obj[0]), np.int64))
    assert len(target.groups[0].shells) == 1  # the cavity joined its solid
    for human, expected in ((in_cavity, 0), (in_wall, len(sphere.vertices))):
        seq = sequence_of(human, obj)
        assert object_penetrations(seq).count_per_frame().tolist() == [expected]
        assert object_penetrations(seq, reference=True).count_per_frame().tolist() == [expected]


def test_boxes_welded_along_an_edge_stay_two_closed_shells():
    a_v, a_f = cube(1.0, 0, (0.5, 0.5, 0.5))
    b_v, b_f = cube(1.0, 0, (1.5, 1.5, 0.5))  # shares the edge x = y = 1 with the first
    vertices, faces = np.concatenate([a_v, b_v]), np.concatenate([a_f, b_f + len(a_v)])
    target = pen._Target(still(vertices, 1), faces, np.zeros(len(vertices), np.int64))
    assert [s.closed for s in target.groups[0].shells] == [True, True]


def test_floor_term():
    human_v, human_f = cube(0.2, 2, (0.0, 0.0, 0.07))  # bottom face at z = −0.03
    frames = np.stack([human_v, human_v + [0, 0, 0.04]])  # frame 1: 1 cm above the floor
    seq = sequence_of((frames, human_f), cube(0.4, 1, LIFT + [1.0, 0, 0]))
    floor = floor_penetrations(seq)
    assert floor.count_per_frame().tolist() == [25, 0]
    np.testing.assert_allclose(floor.depth, 0.03)
    values, _ = penetration_values(seq)
    assert values["floor_ratio"] == pytest.approx(25 / 98 / 2)
    assert values["floor_max_depth"] == pytest.approx(0.03) and values["floor_mean_depth"] == pytest.approx(
        0.03
    )
    assert values["floor_frame_share"] == 0.5 and values["ratio"] == 0.0
    raised = dataclasses.replace(seq, floor_height=-0.05)
    assert penetration_values(raised)[0]["floor_ratio"] == 0.0


def test_scene_mesh_term():
    seq = sequence_of(cube(0.2, 2, LIFT), cube(0.4, 2, LIFT + [2.0, 0, 0]))
    scene_v, scene_f = cube(0.4, 2, LIFT + [0.28, 0, 0])
    with_scene = dataclasses.replace(seq, scene_vertices=scene_v, scene_faces=scene_f)
    assert scene_penetrations(seq) is None and penetration_values(seq)[0]["scene_ratio"] is None
    values, _ = penetration_values(with_scene)
    assert values["ratio"] == 0.0
    assert values["scene_ratio"] == pytest.approx(25 / 98) and values["scene_max_depth"] == pytest.approx(
        0.02
    )


def test_chois_variant_at_its_4cm_threshold():
    # Frames push the human cube 0, 2, 3.9 and 4.1 cm into the object: only the last one is over 4 cm.
    human_v, human_f = cube(0.2, 2, LIFT)
    obj_v, obj_f = cube(0.4, 2, LIFT)
    pushes = [0.0, 0.02, 0.039, 0.041]
    objects = np.stack([obj_v + [0.3 - p, 0, 0] for p in pushes])
    seq = sequence_of((still(human_v, 4), human_f), (objects, obj_f))
    values, per_frame = penetration_chois_values(seq)
    assert values["frame_share"] == 0.25
    assert values["mean_depth"] == pytest.approx(np.mean(pushes))
    np.testing.assert_allclose(per_frame["max_depth"], pushes, atol=1e-12)
    assert penetration_chois_values(seq, depth_threshold=0.041)[0]["frame_share"] == 0.0  # strictly deeper


# ------------------------------------------------------------------------------ fast vs brute force
def _articulated_object(n_frames: int, rng: np.random.Generator, deform: bool):
    """A body box, a door swinging about a hinge with a handle sunk into it, and an open-topped tray."""
    body, body_f = cube(0.5, 3, LIFT)
    door, door_f = cube(1.0, 2, (0.0, 0.0, 0.0))
    door = door * [0.5, 0.04, 0.5] + LIFT + [0.0, -0.27, 0.0]
    handle, handle_f = cube(0.06, 1, LIFT + [0.15, -0.3, 0.0])
    tray = trimesh.creation.box(extents=(0.3, 0.3, 0.1))
    tray_f = np.asarray(tray.faces)[np.asarray(tray.face_normals)[:, 2] < 0.5]  # no lid: an open shell
    tray_v = np.asarray(tray.vertices) + LIFT + [0.0, 0.0, 0.31]
    vertices = np.concatenate([body, door, handle, tray_v])
    offsets = np.cumsum([0, len(body), len(door), len(handle)])
    faces = np.concatenate([body_f, door_f + offsets[1], handle_f + offsets[2], tray_f + offsets[3]])
    parts = np.concatenate([np.zeros(len(body)), np.ones(len(door) + len(handle)), np.full(len(tray_v), 2)])
    posed = np.repeat(vertices[None], n_frames, axis=0)
    hinge = LIFT + [-0.25, -0.25, 0.0]
    for t, angle in enumerate(np.linspace(0.0, 0.8, n_frames)):
        rot = trimesh.transformations.rotation_matrix(-angle, [0, 0, 1])[:3, :3]
        posed[t, parts == 1] = (vertices[parts == 1] - hinge) @ rot.T + hinge
        if deform:  # the body breathes: not a rigid motion, rebuilt per frame
            posed[t, parts == 0] = (vertices[parts == 0] - LIFT) * (1.0 + 0.05 * t) + LIFT
    return posed, faces, parts.astype(np.int64)


def _wandering_human(n_frames: int, rng: np.random.Generator):
    """Three closed pieces (sphere, capsule, box) moving on random paths through the object."""
    pieces = [
        trimesh.creation.icosphere(2, 0.08),
        trimesh.creation.capsule(height=0.3, radius=0.05, count=[14, 14]),
        trimesh.creation.box(extents=(0.2, 0.1, 0.15)).subdivide().subdivide(),
    ]
    frames, faces, offset = [], [], 0
    starts = rng.uniform(-0.45, 0.45, (len(pieces), 3)) + LIFT
    ends = rng.uniform(-0.45, 0.45, (len(pieces), 3)) + LIFT
    for k, piece in enumerate(pieces):
        v = np.asarray(piece.vertices)
        path = []
        for t, s in enumerate(np.linspace(0.0, 1.0, n_frames)):
            rot = trimesh.transformations.random_rotation_matrix(rng.random(3))[:3, :3]
            path.append(v @ rot.T + (1 - s) * starts[k] + s * ends[k] + 0.01 * t)
        frames.append(np.stack(path))
        faces.append(np.asarray(piece.faces) + offset)
        offset += len(v)
    return np.concatenate(frames, axis=1), np.concatenate(faces)


@pytest.mark.parametrize("seed, deform", [(0, False), (1, False), (2, True), (3, False)])
def test_fast_path_equals_brute_force(seed, deform):
    rng = np.random.default_rng(seed)
    n_frames = 5
    obj_v, obj_f, parts = _articulated_object(n_frames, rng, deform)
    seq = sequence_of(_wandering_human(n_frames, rng), (obj_v, obj_f), object_vertex_parts=parts)
    fast, brute = object_penetrations(seq), object_penetrations(seq, reference=True)
    assert brute.depth.size > 0, "the configuration should penetrate somewhere"
    np.testing.assert_array_equal(fast.count_per_frame(), brute.count_per_frame())
    np.testing.assert_allclose(fast.dense(), brute.dense(), atol=1e-6)
    fast_values, _ = penetration_values(seq)
    brute_values, _ = penetration_values(seq, reference=True)
    for key, value in brute_values.items():
        assert fast_values[key] == pytest.approx(value, abs=1e-6), key


def test_object_structure_rigid_groups_and_shells():
    rng = np.random.default_rng(0)
    obj_v, obj_f, parts = _articulated_object(4, rng, deform=False)
    target = pen._Target(obj_v, obj_f, parts)
    assert [g.local2world is not None for g in target.groups] == [True, True, True]
    assert [[s.closed for s in g.shells] for g in target.groups] == [[True], [True, True], [False]]
    obj_v, obj_f, parts = _articulated_object(4, rng, deform=True)
    assert pen._Target(obj_v, obj_f, parts).groups[0].local2world is None


def test_contact_cap_falls_back_to_the_whole_box(monkeypatch):
    rng = np.random.default_rng(1)
    obj_v, obj_f, parts = _articulated_object(3, rng, deform=False)
    seq = sequence_of(_wandering_human(3, rng), (obj_v, obj_f), object_vertex_parts=parts)
    expected = object_penetrations(seq).dense()
    monkeypatch.setattr(pen, "MAX_CONTACTS", 1)
    np.testing.assert_array_equal(object_penetrations(seq).dense(), expected)


# --------------------------------------------------------------------------------------- metric specs
def _toy_result(sample, human: bool = True) -> HOIResult:
    prior = sample.pose_prior
    motion = HumanMotion(prior.body_model, dict(prior.params), dict(prior.constants)) if human else None
    return HOIResult(sample.id, "toy", "default", sample.n_frames, sample.fps, human_motion=motion)


def test_specs_evaluate_and_aggregate():
    sample = make_toy_hoi_sample(n_frames=6)
    for spec in (PENETRATION, PENETRATION_CHOIS):
        assert spec.requires == ("result.human_motion",) and not spec.higher_is_better
        record = spec.evaluate(_toy_result(sample), sample, spec.params)
        assert record.status == "ok", record.reason
        assert all(k in record.values for k in spec.headline)
        none = spec.evaluate(_toy_result(sample, human=False), sample, spec.params)
        assert none.status == "not_applicable" and none.reason == "result has no human motion"
        aggregated = spec.aggregate([record, none])
        assert set(spec.headline) <= set(aggregated)
        assert spec.unit_of("mean_depth") == "m" and spec.unit == "ratio"
    assert PENETRATION.unit_of("floor_max_depth") == "m"


def test_aggregate_averages_samples():
    seq_a = sequence_of(cube(0.2, 2, LIFT), cube(0.4, 2, LIFT + [0.28, 0, 0]), n_frames=2)  # 25 @ 2 cm
    seq_b = sequence_of(cube(0.2, 2, LIFT), cube(0.4, 2, LIFT + [0.27, 0, 0]), n_frames=1)  # 25 @ 3 cm
    seq_c = sequence_of(cube(0.2, 2, LIFT), cube(0.4, 2, LIFT + [1.0, 0, 0]), n_frames=1)  # apart
    records = []
    for seq in (seq_a, seq_b, seq_c):
        values, per_frame = penetration_values(seq)
        records.append(MetricRecord("penetration", 1, "s", {}, values, per_frame))
    records.append(MetricRecord("penetration", 1, "x", {}, status="not_applicable", reason="no human"))
    out = PENETRATION.aggregate(records)
    assert out["ratio"] == pytest.approx(2 / 3 * 25 / 98) and out["frame_share"] == pytest.approx(2 / 3)
    assert out["mean_depth"] == pytest.approx(0.025)  # the sample without penetration has no mean depth
    assert out["max_depth"] == pytest.approx(0.03)
    assert out["scene_ratio"] is None and out["floor_ratio"] == 0.0
    assert PENETRATION.aggregate([])["ratio"] is None
    chois = [
        MetricRecord("penetration_chois", 1, "s", {}, penetration_chois_values(s)[0]) for s in (seq_a, seq_c)
    ]
    assert PENETRATION_CHOIS.aggregate(chois) == pytest.approx(
        {"frame_share": 0.0, "mean_depth": 0.01, "max_depth": 0.02}
    )
