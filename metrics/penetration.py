"""Penetration of the human into the object and the scene (paper §4.1, "Penetration%"), and CHOIS's variant.

A human vertex *penetrates* a surface when its exact signed distance to it is below ``−touch_tolerance``
(negative inside); its depth is ``−signed distance``. The signed distance is the distance to the closest
surface point with the sign of the surface's pseudo-normal there: the face normal inside a face, the
edge pseudo-normal (sum of the two face normals) on an edge and the angle-weighted vertex pseudo-normal
at a vertex (Bærentzen & Aanæs 2005), which gives the right inside/outside sign for any point of a
closed, consistently oriented mesh.

**Surfaces.** The object is split once per sequence into *shells*: within each *group* of parts (parts
joined by faces that straddle them form one group), the pieces of faces connected across edges that
exactly two faces share, after welding vertices by position (so panels welded along an edge stay
separate closed boxes). Closed shells are oriented outward; one of negative volume inside another is
a cavity and joins it. A vertex is inside the object when it is inside any shell, and its depth is the
largest over shells, so overlapping shells (a handle sunk into a door) are a union, not a sign flip. A
group whose frames are one rigid motion of frame 0 to within :data:`RIGID_TOLERANCE_M` keeps its
surfaces and FCL models in frame-0 coordinates and moves the human into them; another group is rebuilt
in the frames that need it.

**Broad phase (python-fcl) and its guarantee.** For a closed shell, per frame:

1. Only human vertices inside the shell's axis-aligned box can be inside it.
2. The human triangles overlapping that box are put in an FCL BVH and collided with the shell's BVH;
   the contacts name every human triangle that intersects the shell surface (the *contact region*).
3. An edge of a triangle outside the contact region does not cross the surface, so its two ends are on
   the same side. The in-box vertices, linked by those edges, fall into connected components (a flood
   fill); a component linked to any vertex outside the box is outside, and every other component is
   classified by the exact signed distance of one of its vertices (all of it is evaluated when that
   vertex lies within the tolerance of the surface).
4. Exact signed distances are computed for the contact region's vertices and for every vertex of an
   inside component, i.e. for every penetrating vertex.

So every vertex with signed distance below ``−touch_tolerance`` is found, including vertices of human
pieces lying wholly inside the object whose triangles never meet its surface (FCL reports no contact
there). The guarantee assumes FCL reports every intersecting triangle pair; when the contact count hits
its cap, all in-box vertices are evaluated instead. A shell that is not closed has no inside in the
volumetric sense: there, every in-box vertex is evaluated and a vertex counts only inside the shell's
box (the brute-force reference applies the same rule). FCL's own mesh "signed distance" is 0 under
overlap and its per-contact depth is a triangle-pair value, so neither is used as a depth.

**Scene.** The floor ``z = floor_height`` (depth ``floor − z``) and the optional static scene mesh
(handled like the object) are reported under separate keys. Records hold SI values: ratios in [0, 1]
(reports print %), depths in metres (reports print cm). See docs/metrics.md.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arthoi_bench.api import HOIResult, MetricRecord, MetricSpec, Sample
from arthoi_bench.metrics.sequence import InteractionSequence, build_sequence

#: A vertex closer than this to a surface (inside or out) is touching, not penetrating (m). It sits
#: above float32 round-off of coordinates of a few metres (~2e-7 m) and far below any visible overlap.
TOUCH_TOLERANCE_M = 1e-5
#: CHOIS's threshold: a frame penetrates when some vertex is deeper than this (m).
CHOIS_DEPTH_THRESHOLD_M = 0.04
#: A part group reproduced by one rigid motion of frame 0 to this accuracy is treated as rigid (m).
RIGID_TOLERANCE_M = 1e-6
#: Vertices closer than this are welded when the object's topology is read (m).
WELD_TOLERANCE_M = 1e-8
#: Cap on the triangle pairs FCL reports per collision; reaching it disables the flood fill there.
MAX_CONTACTS = 200_000
# Point–triangle (or point–box) pairs evaluated per chunk of the closest-point search (~60 MB).
_PAIR_BUDGET = 1 << 18
# Faces per cluster of the closest-point search (the leaves of its one-level hierarchy).
_CLUSTER_SIZE = 16
# Rounds of nearest-box-first evaluation before the remaining candidate boxes are taken all at once.
_NEAREST_ROUNDS = 4

# Closest-point features of a triangle (a, b, c): index into TriangleSurface.feature_normals' second axis.
_FACE, _VERT_A, _VERT_B, _VERT_C, _EDGE_AB, _EDGE_BC, _EDGE_CA = range(7)


# ------------------------------------------------------------------------------ exact signed distance
def _closest_coordinates(
    d1: np.ndarray, d2: np.ndarray, ab2: np.ndarray, ac2: np.ndarray, abac: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest point of a triangle as ``a + s·ab + t·ac``, by Ericson's Voronoi-region test.

    Real-Time Collision Detection, §5.1.5, written on the two dot products ``d1 = ab·ap`` and
    ``d2 = ac·ap`` and per-face constants (its other four dot products follow from them), vectorised.

    Args:
        d1: (N,) ``ab·(p − a)``.
        d2: (N,) ``ac·(p − a)``.
        ab2: (N,) ``|ab|²``.
        ac2: (N,) ``|ac|²``.
        abac: (N,) ``ab·ac``.

    Returns:
        s (N,), t (N,) and the feature (N,) int8: 0 face interior, 1–3 corner a/b/c, 4–6 edge ab/bc/ca.
    """
    d3, d4, d5, d6 = d1 - ab2, d2 - abac, d1 - abac, d2 - ac2  # ab·bp, ac·bp, ab·cp, ac·cp
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    regions = [
        (d1 <= 0) & (d2 <= 0),  # corner a
        (d3 >= 0) & (d4 <= d3),  # corner b
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),  # edge ab
        (d6 >= 0) & (d5 <= d6),  # corner c
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),  # edge ca
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),  # edge bc
    ]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab, t_ca = d1 / ab2, d2 / ac2
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = 1.0 / (va + vb + vc)
    zero, one = np.zeros_like(d1), np.ones_like(d1)
    # np.select keeps the first region that holds: Ericson's order of tests.
    s = np.select(regions, [zero, one, t_ab, zero, zero, 1.0 - t_bc], default=vb * denom)
    t = np.select(regions, [zero, zero, zero, one, t_ca, t_bc], default=vc * denom)
    codes = [_VERT_A, _VERT_B, _EDGE_AB, _VERT_C, _EDGE_CA, _EDGE_BC]
    feature = np.select(regions, codes, default=_FACE).astype(np.int8)
    return s, t, feature


def closest_points_on_triangles(
    points: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of each triangle to each point, and which feature of the triangle it lies on.

    Args:
        points: (N, 3) query points.
        a: (N, 3) first corner of each point's triangle.
        b: (N, 3) second corners.
        c: (N, 3) third corners.

    Returns:
        closest (N, 3) points and feature (N,) int8: 0 face interior, 1–3 corner a/b/c, 4–6 edge
        ab/bc/ca.
    """
    ab, ac, ap = b - a, c - a, points - a
    s, t, feature = _closest_coordinates(_dot(ab, ap), _dot(ac, ap), _dot(ab, ab), _dot(ac, ac), _dot(ab, ac))
    return a + s[:, None] * ab + t[:, None] * ac, feature


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", u, v)


def _in_box(columns: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(N,) whether each point of (3, N) coordinate rows lies in the closed box [lower, upper].

    Row by row on the (3, N) layout: numpy's axis reductions over a trailing axis of length 3 cost
    about 20× more.
    """
    inside = (columns[0] >= lower[0]) & (columns[0] <= upper[0])
    for k in (1, 2):
        inside &= columns[k] >= lower[k]
        inside &= columns[k] <= upper[k]
    return inside


@dataclass
class TriangleSurface:
    """A triangle surface prepared for exact signed-distance queries (one shell, fixed coordinates).

    Attributes:
        corner_a, edge_ab, edge_ac: (3, F) rows of corner a, b − a and c − a of its non-degenerate
            faces, metres (rows per axis: the per-pair arithmetic runs on contiguous rows).
        ab2, ac2, abac: (F,) ``|ab|²``, ``|ac|²`` and ``ab·ac``.
        feature_normals: (F, 7, 3) pseudo-normal of each closest-point feature (face, corners, edges).
        clusters: (C, S) faces of each cluster of nearby faces (short clusters repeat a face).
        cluster_lower, cluster_upper: (3, C) axis-aligned bounds of each cluster, as rows per axis.
        lower, upper: (3,) axis-aligned bounds of the faces.
        faces: (F, 3) vertex indices of its faces (those kept: degenerate ones are dropped).
    """

    corner_a: np.ndarray
    edge_ab: np.ndarray
    edge_ac: np.ndarray
    ab2: np.ndarray
    ac2: np.ndarray
    abac: np.ndarray
    feature_normals: np.ndarray
    clusters: np.ndarray
    cluster_lower: np.ndarray
    cluster_upper: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    faces: np.ndarray


def _cluster_faces(centroids: np.ndarray, size: int = _CLUSTER_SIZE) -> np.ndarray:
    """(C, size) faces grouped by median splits of their centroids along the widest axis.

    Args:
        centroids: (F, 3) face centroids, F > 0.
        size: most faces per cluster; clusters hold between size/2 and size faces, padded by
            repeating their own faces (a repeated face changes no minimum).
    """
    order = np.arange(len(centroids))
    stack, leaves = [(0, len(order))], []
    while stack:
        start, end = stack.pop()
        if end - start <= size:
            leaves.append(order[start:end].copy())
            continue
        segment = order[start:end]
        points = centroids[segment]
        axis = int(np.argmax(points.max(axis=0) - points.min(axis=0)))
        middle = (end - start) // 2
        order[start:end] = segment[np.argpartition(points[:, axis], middle)]
        stack += [(start, start + middle), (start + middle, end)]
    return np.stack([np.resize(leaf, size) for leaf in leaves])


def prepare_surface(vertices: np.ndarray, faces: np.ndarray) -> TriangleSurface:
    """Pseudo-normals, face clusters and bounds of a welded triangle mesh.

    Args:
        vertices: (V, 3) positions, metres.
        faces: (F, 3) indices sharing welded vertices (the edge and vertex pseudo-normals come from that
            sharing).
    """
    corners = vertices[faces]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    keep = area2 > 1e-14 * max(float(np.max(area2, initial=0.0)), 1e-300)
    # Degenerate faces have no normal and are covered by their neighbours' edges; drop them.
    faces, corners, cross, area2 = faces[keep], corners[keep], cross[keep], area2[keep]
    normals = cross / area2[:, None]
    n_vertices = len(vertices)
    # Angle-weighted vertex pseudo-normals.
    vertex_normals = np.zeros((n_vertices, 3))
    for k in range(3):
        u = corners[:, (k + 1) % 3] - corners[:, k]
        v = corners[:, (k + 2) % 3] - corners[:, k]
        cos = _dot(u, v) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-300)
        np.add.at(vertex_normals, faces[:, k], np.arccos(np.clip(cos, -1.0, 1.0))[:, None] * normals)
    # Edge pseudo-normals: the sum of the normals of all faces on the (undirected) edge.
    edge_keys = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1)  # (F, 3, 2): ab, bc, ca
    edge_keys = np.sort(edge_keys, axis=-1).reshape(-1, 2)
    _, edge_ids = np.unique(edge_keys[:, 0] * n_vertices + edge_keys[:, 1], return_inverse=True)
    edge_normals = np.zeros((int(edge_ids.max(initial=-1)) + 1, 3))
    np.add.at(edge_normals, edge_ids, np.repeat(normals, 3, axis=0))
    edge_normals = edge_normals[edge_ids].reshape(-1, 3, 3)
    feature_normals = np.concatenate([normals[:, None], vertex_normals[faces], edge_normals], axis=1)
    if len(faces):
        clusters = _cluster_faces(corners.mean(axis=1))
        cluster_corners = corners[clusters].reshape(len(clusters), -1, 3)
        cluster_lower = np.ascontiguousarray(cluster_corners.min(axis=1).T)
        cluster_upper = np.ascontiguousarray(cluster_corners.max(axis=1).T)
    else:
        clusters, cluster_lower, cluster_upper = (
            np.empty((0, _CLUSTER_SIZE), np.int64),
            np.empty((3, 0)),
            np.empty((3, 0)),
        )
    flat = corners.reshape(-1, 3)
    edge_ab, edge_ac = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    return TriangleSurface(
        corner_a=np.ascontiguousarray(corners[:, 0].T),
        edge_ab=np.ascontiguousarray(edge_ab.T),
        edge_ac=np.ascontiguousarray(edge_ac.T),
        ab2=_dot(edge_ab, edge_ab),
        ac2=_dot(edge_ac, edge_ac),
        abac=_dot(edge_ab, edge_ac),
        feature_normals=feature_normals,
        clusters=clusters,
        cluster_lower=cluster_lower,
        cluster_upper=cluster_upper,
        lower=flat.min(axis=0, initial=np.inf),
        upper=flat.max(axis=0, initial=-np.inf),
        faces=faces,
    )


def face_signed_distances(
    points: np.ndarray, surface: TriangleSurface, face_idx: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of each point to each of its candidate faces.

    Args:
        points: (M, 3) query points.
        surface: the prepared surface.
        face_idx: (M, K) candidate faces per point.

    Returns:
        (M, K) unsigned squared distances and (M, K) signs (+1 outside, −1 inside).
    """
    m, k = face_idx.shape
    flat = face_idx.ravel()
    query = np.repeat(np.ascontiguousarray(points.T), k, axis=1)  # (3, M·K)
    ap = query - surface.corner_a[:, flat]
    ab, ac = surface.edge_ab[:, flat], surface.edge_ac[:, flat]
    d1 = ab[0] * ap[0] + ab[1] * ap[1] + ab[2] * ap[2]
    d2 = ac[0] * ap[0] + ac[1] * ap[1] + ac[2] * ap[2]
    s, t, feature = _closest_coordinates(d1, d2, surface.ab2[flat], surface.ac2[flat], surface.abac[flat])
    offset = ap - s * ab - t * ac  # p − closest point
    normal = surface.feature_normals[flat, feature].T
    side = offset[0] * normal[0] + offset[1] * normal[1] + offset[2] * normal[2]
    sign = np.where(side < 0.0, -1.0, 1.0)
    dist2 = offset[0] * offset[0] + offset[1] * offset[1] + offset[2] * offset[2]
    return dist2.reshape(m, k), sign.reshape(m, k)


def nearest_on_faces(
    points: np.ndarray, surface: TriangleSurface, face_idx: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest of each point's candidate faces: signed distance, closest point and its pseudo-normal.

    Exact for the candidates given (the caller picks them, e.g. the faces of a point's nearest surface
    samples); :func:`signed_distance` searches all faces instead.

    Args:
        points: (M, 3) query points, in the surface's coordinates (metres).
        surface: the prepared surface.
        face_idx: (M, K) candidate faces per point (indices into the surface's faces).

    Returns:
        signed distances (M,) metres (negative inside), closest points (M, 3) and unit pseudo-normals
        (M, 3) of the closest feature (face, edge or corner), outward.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    face_idx = np.asarray(face_idx, dtype=np.int64).reshape(len(points), -1)
    d2, sign = face_signed_distances(points, surface, face_idx)
    best = np.argmin(d2, axis=1)
    rows = np.arange(len(points))
    face = face_idx[rows, best]
    a = surface.corner_a[:, face].T
    closest, feature = closest_points_on_triangles(
        points, a, a + surface.edge_ab[:, face].T, a + surface.edge_ac[:, face].T
    )
    normal = surface.feature_normals[face, feature]
    normal = normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    return sign[rows, best] * np.sqrt(d2[rows, best]), closest, normal


def _box_distance2(points: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(M, C) squared distance of each point (M, 3) to each box given as (3, C) bound rows."""
    total = np.zeros((len(points), lower.shape[1]))
    for k in range(3):
        p = points[:, k : k + 1]
        gap = np.maximum(np.maximum(lower[k] - p, p - upper[k]), 0.0)
        total += gap * gap
    return total


def _update_best(
    rows: np.ndarray, d2: np.ndarray, sign: np.ndarray, best_d2: np.ndarray, best_sign: np.ndarray
) -> None:
    """Lower ``best_d2[rows]`` (and take the sign) where a candidate row of (P, S) pairs is closer."""
    arg = np.argmin(d2, axis=1)
    pick = np.arange(len(rows))
    values, signs = d2[pick, arg], sign[pick, arg]
    order = np.lexsort((values, rows))  # by row, closest first
    rows, values, signs = rows[order], values[order], signs[order]
    first = np.ones(len(rows), bool)
    first[1:] = rows[1:] != rows[:-1]
    rows, values, signs = rows[first], values[first], signs[first]
    better = values < best_d2[rows]
    best_d2[rows[better]], best_sign[rows[better]] = values[better], signs[better]


def signed_distance(points: np.ndarray, surface: TriangleSurface, exhaustive: bool = False) -> np.ndarray:
    """Exact signed distance of points to a surface (negative inside), pseudo-normal sign.

    Branch and bound on the face clusters: the faces of the cluster with the nearest box give an upper
    bound on the distance, and only clusters whose box is nearer than it can hold a closer face.

    Args:
        points: (N, 3) query points, in the surface's coordinates (metres).
        surface: the prepared surface.
        exhaustive: test every face for every point (the slow reference of the search).

    Returns:
        (N,) signed distances in metres (+inf for an empty surface).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n_points, n_faces = len(points), len(surface.ab2)
    if n_faces == 0 or n_points == 0:
        return np.full(n_points, np.inf)
    best_d2, best_sign = np.full(n_points, np.inf), np.ones(n_points)
    if exhaustive:
        everything = np.arange(n_faces)
        for start in range(0, n_points, max(1, _PAIR_BUDGET // n_faces)):
            rows = np.arange(start, min(start + max(1, _PAIR_BUDGET // n_faces), n_points))
            d2, sign = face_signed_distances(
                points[rows], surface, np.broadcast_to(everything, (rows.size, n_faces))
            )
            _update_best(rows, d2, sign, best_d2, best_sign)
        return best_sign * np.sqrt(best_d2)
    n_clusters, size = surface.clusters.shape
    pair_chunk = max(1, _PAIR_BUDGET // size)
    for start in range(0, n_points, max(1, _PAIR_BUDGET // n_clusters)):
        rows = np.arange(start, min(start + max(1, _PAIR_BUDGET // n_clusters), n_points))
        bound = _box_distance2(points[rows], surface.cluster_lower, surface.cluster_upper)
        local = np.arange(rows.size)
        # Nearest boxes first, a few rounds: each closer face found prunes more of the later boxes.
        for _ in range(_NEAREST_ROUNDS):
            nearest = np.argmin(bound[local], axis=1)
            useful = bound[local, nearest] < best_d2[rows[local]]
            local, nearest = local[useful], nearest[useful]
            if local.size == 0:
                break
            d2, sign = face_signed_distances(points[rows[local]], surface, surface.clusters[nearest])
            _update_best(rows[local], d2, sign, best_d2, best_sign)
            bound[local, nearest] = np.inf  # evaluated
        # Then every box still nearer than the best face so far.
        cand_row, cand_cluster = np.nonzero(bound < best_d2[rows][:, None])
        for k in range(0, cand_row.size, pair_chunk):
            r, c = cand_row[k : k + pair_chunk], cand_cluster[k : k + pair_chunk]
            d2, sign = face_signed_distances(points[rows[r]], surface, surface.clusters[c])
            _update_best(rows[r], d2, sign, best_d2, best_sign)
    return best_sign * np.sqrt(best_d2)


# -------------------------------------------------------------------------------- surface topology
def _weld(vertices: np.ndarray, tolerance: float = WELD_TOLERANCE_M) -> np.ndarray:
    """(V,) index of the welded representative of each vertex (same position to ``tolerance``)."""
    keys = np.round(np.asarray(vertices) / tolerance).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return first[inverse.ravel()]


def _is_closed(faces: np.ndarray) -> bool:
    """Whether every directed edge appears exactly once and its reverse exactly once (closed 2-manifold)."""
    if len(faces) == 0:
        return False
    n = int(faces.max()) + 1
    heads, tails = faces.ravel(), np.roll(faces, -1, axis=1).ravel()
    keys = heads * n + tails
    unique, counts = np.unique(keys, return_counts=True)
    if np.any(counts != 1):
        return False
    return bool(np.isin(tails * n + heads, unique, assume_unique=False).all())


def _signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    corners = vertices[faces]
    return float(np.einsum("ij,ij->", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])) / 6.0)


def _components(n_nodes: int, edges: np.ndarray) -> np.ndarray:
    """(n_nodes,) connected-component label of each node of an undirected graph with (E, 2) edges."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(edges), np.int32), (edges[:, 0], edges[:, 1])), shape=(n_nodes, n_nodes))
    return connected_components(graph, directed=False)[1]


@dataclass
class _Shell:
    """One edge-connected, welded piece of a part group (with the cavities it encloses).

    Attributes:
        faces: (F, 3) indices into the group's vertex list (welded, outward when closed).
        closed: closed and consistently oriented (the flood fill's precondition).
        surface: its signed-distance structure for the geometry the group holds now.
        bvh: its FCL collision object for the same geometry (built on first use).
    """

    faces: np.ndarray
    closed: bool
    surface: TriangleSurface | None = None
    bvh: Any = None


@dataclass
class _Group:
    """Parts that move together (or are stitched by faces), with their shells.

    Attributes:
        vertex_ids: (n,) indices into the target's vertex array.
        local2world: (T, 4, 4) rigid motion of frame 0 per frame, or None when the group deforms
            (then the shells are rebuilt from the posed vertices in every frame that needs them).
        shells: the group's shells.
        world_lower, world_upper: (T, 3) bounds of the group's vertices per frame.
    """

    vertex_ids: np.ndarray
    local2world: np.ndarray | None
    shells: list[_Shell]
    world_lower: np.ndarray
    world_upper: np.ndarray
    frame: int = -1  # the frame whose geometry the shells of a deforming group hold


def _rigid_motions(reference: np.ndarray, posed: np.ndarray, tolerance: float) -> np.ndarray | None:
    """Best rigid motions (Kabsch) of ``reference`` onto every frame of ``posed``, None if one is off.

    Args:
        reference: (n, 3) frame-0 positions.
        posed: (T, n, 3) positions per frame.
        tolerance: largest allowed residual of any vertex, metres.

    Returns:
        (T, 4, 4) reference → frame transforms, or None when some frame is not a rigid motion.
    """
    ref_center = reference.mean(axis=0)
    centers = posed.mean(axis=1)
    cov = (reference - ref_center).T @ (posed - centers[:, None])  # (T, 3, 3)
    u, _, vt = np.linalg.svd(cov)
    v, ut = np.swapaxes(vt, 1, 2), np.swapaxes(u, 1, 2)
    fix = np.broadcast_to(np.eye(3), cov.shape).copy()
    fix[:, 2, 2] = np.sign(np.linalg.det(v @ ut))  # a reflection is not a motion
    rotations = v @ fix @ ut
    translations = centers - rotations @ ref_center
    predicted = reference @ np.swapaxes(rotations, 1, 2) + translations[:, None]
    if np.abs(predicted - posed).max(initial=0.0) > tolerance:
        return None
    motions = np.broadcast_to(np.eye(4), (len(posed), 4, 4)).copy()
    motions[:, :3, :3], motions[:, :3, 3] = rotations, translations
    return motions


def _bvh(vertices: np.ndarray, faces: np.ndarray) -> Any:
    import fcl

    model = fcl.BVHModel()
    model.beginModel(len(vertices), len(faces))
    model.addSubModel(np.ascontiguousarray(vertices, np.float64), np.ascontiguousarray(faces, np.int32))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform())


def _split_shells(positions: np.ndarray, faces: np.ndarray) -> list[_Shell]:
    """Edge-connected pieces of a welded mesh, closed ones oriented outward, cavities kept with their solid.

    A closed piece of negative volume is either a cavity (it lies inside a positive piece: the two
    bound one solid, so they become one surface) or an inverted mesh (it is flipped).

    Args:
        positions: (V, 3) vertex positions, metres.
        faces: (F, 3) welded faces.
    """
    # Faces are neighbours across an edge that exactly two faces use: boxes welded along a shared
    # edge (four faces on it, as in panel-built cabinets) stay separate closed shells.
    n = len(positions)
    keys = np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1), axis=-1).reshape(-1, 2)
    keys = keys[:, 0] * n + keys[:, 1]
    order = np.argsort(keys, kind="stable")
    sorted_keys, owner = keys[order], order // 3
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    lengths = np.diff(np.r_[starts, len(sorted_keys)])
    pair_starts = starts[lengths == 2]
    pairs = np.stack([owner[pair_starts], owner[pair_starts + 1]], axis=1)
    face_shell = _components(len(faces), pairs)
    pieces = [faces[face_shell == s] for s in np.unique(face_shell)]
    shells = [_Shell(piece, _is_closed(piece)) for piece in pieces]
    solids = [sh for sh in shells if sh.closed and _signed_volume(positions, sh.faces) > 0]
    inverted = [sh for sh in shells if sh.closed and _signed_volume(positions, sh.faces) <= 0]
    merged: list[_Shell] = []
    for shell in inverted:
        probe = positions[shell.faces[:1, 0]]
        host = next(
            (s for s in solids if signed_distance(probe, prepare_surface(positions, s.faces))[0] < 0), None
        )
        if host is None:
            shell.faces = shell.faces[:, ::-1].copy()  # inward-facing: flip to outward
        else:
            host.faces = np.concatenate([host.faces, shell.faces])
            merged.append(shell)
    return [sh for sh in shells if not any(sh is m for m in merged)]


def solid_shells(positions: np.ndarray, faces: np.ndarray) -> list[_Shell]:
    """The shells the metric tests a mesh by: welded, edge-connected, closed ones outward, cavities joined.

    Args:
        positions: (V, 3) vertex positions, metres.
        faces: (F, 3) vertex indices (welded here; faces collapsed by welding are dropped).

    Returns:
        The shells; their ``faces`` index ``positions``, ``closed`` says whether each has an inside.
    """
    welded = _weld(positions)[np.asarray(faces, dtype=np.int64)]
    # Faces collapsed by welding have no area and no topology.
    welded = welded[(welded[:, 0] != welded[:, 1]) & (welded[:, 1] != welded[:, 2])
                    & (welded[:, 2] != welded[:, 0])]  # fmt: skip
    return _split_shells(positions, welded) if len(welded) else []


class _Target:
    """An object (or scene) split into part groups and shells, with lazily built surfaces.

    Args:
        vertices: (T, Vo, 3) posed vertices per frame, world metres.
        faces: (Fo, 3) vertex indices.
        parts: (Vo,) part of each vertex.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, parts: np.ndarray) -> None:
        self.vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        parts = np.asarray(parts, dtype=np.int64)
        # Parts stitched together by a face cannot move apart rigidly: merge them into one group.
        labels = np.unique(parts)
        part_pos = np.searchsorted(labels, parts)
        face_parts = part_pos[faces]
        links = np.concatenate([face_parts[:, [0, 1]], face_parts[:, [1, 2]]])
        group_of_part = _components(len(labels), links) if len(labels) > 1 else np.zeros(1, np.int64)
        vertex_group = group_of_part[part_pos]
        self.groups: list[_Group] = []
        for g in np.unique(vertex_group):
            self.groups.append(self._make_group(np.flatnonzero(vertex_group == g), faces))

    def _make_group(self, vertex_ids: np.ndarray, faces: np.ndarray) -> _Group:
        local = np.full(len(self.vertices[0]), -1, np.int64)
        local[vertex_ids] = np.arange(len(vertex_ids))
        group_faces = local[faces]
        group_faces = group_faces[(group_faces >= 0).all(axis=1)]
        reference = self.vertices[0, vertex_ids]
        shells = solid_shells(reference, group_faces)
        posed = self.vertices[:, vertex_ids]
        motions = _rigid_motions(reference, posed, RIGID_TOLERANCE_M) if len(vertex_ids) >= 3 else None
        return _Group(vertex_ids, motions, shells, posed.min(axis=1), posed.max(axis=1))

    def shells_at(self, group: _Group, frame: int) -> list[_Shell]:
        """The group's shells with surfaces and FCL models valid in its local coordinates at ``frame``."""
        if group.local2world is not None:
            frame = 0  # rigid: built once in frame-0 coordinates
        if group.frame != frame:
            positions = self.vertices[frame, group.vertex_ids]
            for shell in group.shells:
                shell.surface = prepare_surface(positions, shell.faces)
                shell.bvh = None
            group.frame = frame
        return group.shells

    def shell_bvh(self, group: _Group, shell: _Shell, frame: int) -> Any:
        """FCL model of a shell (built on first use for the geometry :meth:`shells_at` holds)."""
        if shell.bvh is None:
            source = 0 if group.local2world is not None else frame
            shell.bvh = _bvh(self.vertices[source, group.vertex_ids], shell.faces)
        return shell.bvh

    def columns_to_local(self, group: _Group, frame: int, columns: np.ndarray) -> np.ndarray:
        """World points as (3, N) rows at ``frame``, in the coordinates the group's surfaces use."""
        if group.local2world is None:
            return columns
        motion = group.local2world[frame]
        return motion[:3, :3].T @ (columns - motion[:3, 3:4])  # Rᵀ (p − t)


# --------------------------------------------------------------------------------- human topology
@dataclass(frozen=True)
class _HumanTopology:
    """Topology of the human mesh: (F, 3) faces, (E, 2) unique undirected edges, (F, 3) edges of each face."""

    faces: np.ndarray
    edges: np.ndarray
    face_edges: np.ndarray
    face_columns: np.ndarray  # (3, F) contiguous copy of faces, for fast per-corner gathers

    @classmethod
    def of(cls, faces: np.ndarray) -> _HumanTopology:
        faces = np.asarray(faces, dtype=np.int64)
        n = int(faces.max(initial=0)) + 1
        pairs = np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1), axis=-1).reshape(-1, 2)
        unique, inverse = np.unique(pairs[:, 0] * n + pairs[:, 1], return_inverse=True)
        edges = np.stack([unique // n, unique % n], axis=1)
        return cls(faces, edges, inverse.reshape(-1, 3), np.ascontiguousarray(faces.T))


# ------------------------------------------------------------------------------ per-shell penetration
def _touching_faces(
    human_local: np.ndarray, topo: _HumanTopology, candidate_faces: np.ndarray, shell_bvh: Any
) -> np.ndarray | None:
    """Human faces (global ids) that intersect the shell surface, per FCL; None when the cap was hit."""
    import fcl

    if candidate_faces.size == 0:
        return candidate_faces
    sub_faces = topo.faces[candidate_faces]
    used, inverse = np.unique(sub_faces, return_inverse=True)
    human_bvh = _bvh(human_local[used], inverse.reshape(-1, 3))
    request = fcl.CollisionRequest(num_max_contacts=MAX_CONTACTS, enable_contact=True)
    result = fcl.CollisionResult()
    n_contacts = fcl.collide(human_bvh, shell_bvh, request, result)
    if n_contacts >= MAX_CONTACTS:
        return None
    hit = np.fromiter((contact.b1 for contact in result.contacts), np.int64, count=len(result.contacts))
    return candidate_faces[np.unique(hit)]


def _shell_penetration_fcl(
    human_local: np.ndarray,
    human_columns: np.ndarray,
    topo: _HumanTopology,
    max_edge: float,
    shell: _Shell,
    shell_bvh: Any,
    inbox_ids: np.ndarray,
    tolerance: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Penetrating human vertices of one shell, via the broad phase and flood fill (module docstring).

    Args:
        human_local: (V, 3) human vertices in the shell's coordinates.
        human_columns: the same as (3, V) rows.
        topo: human edges.
        max_edge: longest human edge in this frame (m): a face overlapping the shell's box has all
            its corners within that of the box.
        shell: the shell (its surface prepared).
        shell_bvh: FCL model of the shell (None for an open shell).
        inbox_ids: (B,) human vertices inside the shell's box, B > 0.
        tolerance: touch tolerance, metres.

    Returns:
        (P,) vertex indices with signed distance < −tolerance and their (P,) depths in metres.
    """
    surface = shell.surface
    assert surface is not None
    touching = None
    if shell.closed:
        near = _in_box(human_columns, surface.lower - max_edge, surface.upper + max_edge)
        f0, f1, f2 = topo.face_columns
        faces = np.flatnonzero(near[f0] & near[f1] & near[f2])
        corners = human_local[topo.faces[faces]]
        overlap = np.all(
            (corners.max(axis=1) >= surface.lower) & (corners.min(axis=1) <= surface.upper), axis=1
        )
        touching = _touching_faces(human_local, topo, faces[overlap], shell_bvh)
    if touching is None:  # open shell, or FCL's contact cap reached: evaluate the whole box
        exact = inbox_ids
    else:
        exact = _flood_fill(human_local, topo, surface, inbox_ids, touching, tolerance)
    sd = signed_distance(human_local[exact], surface)
    inside = sd < -tolerance
    return exact[inside], -sd[inside]


def _flood_fill(
    human_local: np.ndarray,
    topo: _HumanTopology,
    surface: TriangleSurface,
    inbox_ids: np.ndarray,
    touching: np.ndarray,
    tolerance: float,
) -> np.ndarray:
    """The in-box vertices that can be inside: contact-region vertices and inside components.

    Args:
        human_local: (V, 3) human vertices in the shell's coordinates.
        topo: human edges.
        surface: the shell's surface.
        inbox_ids: (B,) human vertices inside the shell's box.
        touching: (K,) human faces that intersect the shell surface.
        tolerance: touch tolerance, metres.

    Returns:
        Vertex ids needing an exact signed distance; all penetrating vertices are among them.
    """
    n_vertices = len(human_local)
    in_box = np.zeros(n_vertices, bool)
    in_box[inbox_ids] = True
    in_contact = np.zeros(n_vertices, bool)
    in_contact[topo.faces[touching].ravel()] = True
    contact_ids = np.flatnonzero(in_contact & in_box)  # contact vertices outside the box are outside
    free = in_box & ~in_contact
    free_ids = np.flatnonzero(free)
    if free_ids.size == 0:
        return contact_ids
    # Nodes: free vertices 0 … m−1 and one node m for "outside the box" (outside the closed shell);
    # contact vertices in the box get none.
    node = np.full(n_vertices, -1, np.int64)
    node[free_ids] = np.arange(free_ids.size)
    node[~in_box] = free_ids.size
    blocked = np.zeros(len(topo.edges), bool)
    blocked[topo.face_edges[touching].ravel()] = True  # these edges may cross the surface
    ends = node[topo.edges[~blocked]]
    # Edges at contact vertices are dropped: that only splits components, never merges wrong ones.
    ends = ends[(ends >= 0).all(axis=1) & (ends < free_ids.size).any(axis=1)]
    labels = _components(free_ids.size + 1, ends)
    outside_label = labels[-1]
    free_labels = labels[:-1]
    open_labels, first = np.unique(free_labels, return_index=True)
    keep = open_labels != outside_label
    open_labels, representatives = open_labels[keep], free_ids[first[keep]]
    if open_labels.size == 0:
        return contact_ids
    rep_sd = signed_distance(human_local[representatives], surface)
    needed = open_labels[rep_sd < tolerance]  # inside, or too close to the surface to tell
    members = free_ids[np.isin(free_labels, needed)]
    return np.concatenate([contact_ids, members])


# ---------------------------------------------------------------------------------- penetration sets
@dataclass(frozen=True)
class Penetrations:
    """Penetrating human vertices of a sequence, sparse: one entry per (frame, vertex) inside.

    Attributes:
        n_frames: T; n_vertices: V human vertices per frame.
        frame: (N,) int frame of each entry; vertex: (N,) int human vertex.
        depth: (N,) float depth in metres (> the touch tolerance).
    """

    n_frames: int
    n_vertices: int
    frame: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    vertex: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    depth: np.ndarray = field(default_factory=lambda: np.empty(0))

    def count_per_frame(self) -> np.ndarray:
        """(T,) number of penetrating vertices per frame."""
        return np.bincount(self.frame, minlength=self.n_frames)

    def depth_sum_per_frame(self) -> np.ndarray:
        """(T,) sum of depths per frame, metres."""
        return np.bincount(self.frame, weights=self.depth, minlength=self.n_frames)

    def max_depth_per_frame(self) -> np.ndarray:
        """(T,) deepest vertex per frame, metres (0 without penetration)."""
        out = np.zeros(self.n_frames)
        np.maximum.at(out, self.frame, self.depth)
        return out

    def dense(self) -> np.ndarray:
        """(T, V) depth per frame and vertex, 0 where not penetrating."""
        out = np.zeros((self.n_frames, self.n_vertices))
        out[self.frame, self.vertex] = self.depth
        return out


def _from_lists(
    n_frames: int, n_vertices: int, per_frame: list[tuple[np.ndarray, np.ndarray]]
) -> Penetrations:
    frames = [np.full(len(ids), t, np.int64) for t, (ids, _) in enumerate(per_frame)]
    return Penetrations(
        n_frames,
        n_vertices,
        np.concatenate(frames) if frames else np.empty(0, np.int64),
        np.concatenate([ids for ids, _ in per_frame]).astype(np.int64)
        if per_frame
        else np.empty(0, np.int64),
        np.concatenate([d for _, d in per_frame]) if per_frame else np.empty(0),
    )


def _frame_penetration(
    world: np.ndarray, topo: _HumanTopology, target: _Target, frame: int, tolerance: float
) -> np.ndarray:
    """(V,) depth of each human vertex inside the target at one frame (0 outside): the fast path."""
    depth = np.zeros(len(world))
    world_columns = np.ascontiguousarray(world.T)
    h_lower, h_upper = world_columns.min(axis=1), world_columns.max(axis=1)
    max_edge = None  # computed on first need
    for group in target.groups:
        if np.any(group.world_lower[frame] > h_upper) or np.any(group.world_upper[frame] < h_lower):
            continue  # the boxes of the human and the group are apart: nothing can be inside
        shells = target.shells_at(group, frame)
        columns = target.columns_to_local(group, frame, world_columns)
        local = columns.T
        lowers = np.array([sh.surface.lower for sh in shells if sh.surface is not None])
        uppers = np.array([sh.surface.upper for sh in shells if sh.surface is not None])
        if lowers.size == 0:
            continue
        near_group = np.flatnonzero(_in_box(columns, lowers.min(axis=0), uppers.max(axis=0)))
        if near_group.size == 0:
            continue
        for shell in shells:
            assert shell.surface is not None
            inside_box = _in_box(columns[:, near_group], shell.surface.lower, shell.surface.upper)
            inbox_ids = near_group[inside_box]
            if inbox_ids.size == 0:
                continue  # a point inside a closed shell lies inside its box
            if max_edge is None:
                e0, e1 = topo.edges.T
                max_edge = float(np.sqrt(((world_columns[:, e0] - world_columns[:, e1]) ** 2).sum(0).max()))
            bvh = target.shell_bvh(group, shell, frame) if shell.closed else None
            ids, d = _shell_penetration_fcl(local, columns, topo, max_edge, shell, bvh, inbox_ids, tolerance)
            np.maximum.at(depth, ids, d)
    return depth


def _frame_penetration_reference(
    world: np.ndarray, target: _Target, frame: int, tolerance: float
) -> np.ndarray:
    """(V,) depths at one frame by brute force: every vertex against every shell, posed in world.

    Independent of the broad phase and of rigid-motion detection: the shells are rebuilt from the
    frame's posed vertices. Open shells count a vertex only inside their box (the metric's definition).
    """
    depth = np.zeros(len(world))
    for group in target.groups:
        positions = target.vertices[min(frame, len(target.vertices) - 1), group.vertex_ids]
        for shell in group.shells:
            surface = prepare_surface(positions, shell.faces)
            sd = signed_distance(world, surface)
            inside = sd < -tolerance
            if not shell.closed:
                inside &= np.all((world >= surface.lower) & (world <= surface.upper), axis=1)
            np.maximum.at(depth, np.flatnonzero(inside), -sd[inside])
    return depth


def _target_penetrations(
    human_vertices: np.ndarray, human_faces: np.ndarray, target: _Target, tolerance: float, reference: bool
) -> Penetrations:
    """Penetrating human vertices of every frame for one target (object or scene).

    Args:
        human_vertices: (T, V, 3) world metres.
        human_faces: (F, 3) vertex indices.
        target: the object or scene.
        tolerance: touch tolerance (m).
        reference: brute force (every vertex, every shell, no FCL) instead of the broad phase.
    """
    n_frames, n_vertices = human_vertices.shape[:2]
    topo = _HumanTopology.of(human_faces)
    per_frame = []
    for t in range(n_frames):
        if reference:
            depth = _frame_penetration_reference(human_vertices[t], target, t, tolerance)
        else:
            depth = _frame_penetration(human_vertices[t], topo, target, t, tolerance)
        ids = np.flatnonzero(depth > 0)
        per_frame.append((ids, depth[ids]))
    return _from_lists(n_frames, n_vertices, per_frame)


def object_penetrations(
    sequence: InteractionSequence, tolerance: float = TOUCH_TOLERANCE_M, reference: bool = False
) -> Penetrations:
    """Human vertices inside the object, per frame, with their depths (module docstring).

    Args:
        sequence: the interaction sequence (world z-up metres).
        tolerance: a vertex counts when its signed distance is below ``−tolerance`` (m).
        reference: use the brute-force path (exact signed distance of every vertex, no FCL) instead.

    Returns:
        The penetrating (frame, vertex, depth) entries.
    """
    target = _Target(sequence.object_vertices, sequence.object_faces, sequence.object_vertex_parts)
    return _target_penetrations(sequence.human_vertices, sequence.human_faces, target, tolerance, reference)


def scene_penetrations(
    sequence: InteractionSequence, tolerance: float = TOUCH_TOLERANCE_M, reference: bool = False
) -> Penetrations | None:
    """Human vertices inside the static scene mesh (as :func:`object_penetrations`); None without one."""
    if sequence.scene_vertices is None or sequence.scene_faces is None or len(sequence.scene_faces) == 0:
        return None
    vertices = np.asarray(sequence.scene_vertices, dtype=np.float64)
    target = _Target(vertices[None], sequence.scene_faces, np.zeros(len(vertices), np.int64))
    # A static target: frame 0 stands for every frame (its motion is the identity).
    for group in target.groups:
        group.local2world = np.broadcast_to(np.eye(4), (sequence.n_frames, 4, 4))
        group.world_lower = np.broadcast_to(group.world_lower[0], (sequence.n_frames, 3))
        group.world_upper = np.broadcast_to(group.world_upper[0], (sequence.n_frames, 3))
    return _target_penetrations(sequence.human_vertices, sequence.human_faces, target, tolerance, reference)


def floor_penetrations(sequence: InteractionSequence, tolerance: float = TOUCH_TOLERANCE_M) -> Penetrations:
    """Human vertices below the floor ``z = floor_height`` by more than ``tolerance``; depth ``floor − z``."""
    below = sequence.floor_height - sequence.human_vertices[..., 2]
    frame, vertex = np.nonzero(below > tolerance)
    return Penetrations(
        sequence.n_frames, sequence.human_vertices.shape[1], frame, vertex, below[frame, vertex]
    )


# ------------------------------------------------------------------------------------------ summaries
def summarize(penetrations: Penetrations | None, prefix: str = "") -> dict[str, float | None]:
    """Per-sequence values of one penetration set.

    Args:
        penetrations: the set (None: the target is absent, every value None).
        prefix: key prefix (``"scene_"``, ``"floor_"``).

    Returns:
        {ratio: mean over frames of the share of human vertices inside (ratio), mean_depth: mean over
        penetrating vertex-frames (m, None without any), max_depth (m, 0 without any), frame_share: share
        of frames with any penetration (ratio)}, keys prefixed.
    """
    keys = ("ratio", "mean_depth", "max_depth", "frame_share")
    if penetrations is None:
        return {prefix + k: None for k in keys}
    counts = penetrations.count_per_frame()
    n = penetrations.depth.size
    return {
        prefix + "ratio": float(counts.mean() / penetrations.n_vertices) if penetrations.n_frames else None,
        prefix + "mean_depth": float(penetrations.depth.mean()) if n else None,
        prefix + "max_depth": float(penetrations.depth.max()) if n else 0.0,
        prefix + "frame_share": float(np.mean(counts > 0)) if penetrations.n_frames else None,
    }


def _series(penetrations: Penetrations | None, prefix: str) -> dict[str, list[float]]:
    """Per-frame series, for plots and frame-pooled statistics (empty when the target is absent)."""
    if penetrations is None:
        return {}
    counts = penetrations.count_per_frame()
    return {
        prefix + "ratio": (counts / penetrations.n_vertices).tolist(),
        prefix + "n_inside": counts.astype(float).tolist(),
        prefix + "depth_sum": penetrations.depth_sum_per_frame().tolist(),
        prefix + "max_depth": penetrations.max_depth_per_frame().tolist(),
    }


def _sample_means(
    records: Sequence[MetricRecord],
    prefix: str,
    keys: Sequence[str] = ("ratio", "mean_depth", "max_depth", "frame_share"),
) -> dict[str, float | None]:
    """One target's values over the ``"ok"`` records: means over samples, max of the maxima.

    Each sequence counts once, whatever its length (as the paper's table and the other interaction
    metrics average); a sample without penetration has no mean depth and is left out of that mean.
    """
    out: dict[str, float | None] = {}
    for key in keys:
        values = [r.values[prefix + key] for r in records if r.values.get(prefix + key) is not None]
        if not values:
            out[prefix + key] = None
        else:
            out[prefix + key] = float(np.max(values) if key == "max_depth" else np.mean(values))
    return out


def _not_applicable(spec: MetricSpec, sample: Sample, params: Mapping[str, Any], reason: str) -> MetricRecord:
    return MetricRecord(
        spec.name, spec.version, sample.id, dict(params), status="not_applicable", reason=reason
    )


# ------------------------------------------------------------------------------------ penetration (v1)
def penetration_values(
    sequence: InteractionSequence, tolerance: float = TOUCH_TOLERANCE_M, reference: bool = False
) -> tuple[dict[str, float | None], dict[str, list[float]]]:
    """The ``penetration`` metric on a sequence: object, scene mesh and floor.

    Args:
        sequence: the interaction sequence.
        tolerance: touch tolerance (m).
        reference: brute-force object and scene paths (for tests and the benchmark).

    Returns:
        values ({ratio, mean_depth, max_depth, frame_share} for the object, the same with ``scene_`` and
        ``floor_`` prefixes, n_frames, n_vertices) and per-frame series (ratio, n_inside, depth_sum,
        max_depth, prefixed likewise).
    """
    sets = {
        "": object_penetrations(sequence, tolerance, reference),
        "scene_": scene_penetrations(sequence, tolerance, reference),
        "floor_": floor_penetrations(sequence, tolerance),
    }
    values: dict[str, float | None] = {}
    per_frame: dict[str, list[float]] = {}
    for prefix, penetrations in sets.items():
        values.update(summarize(penetrations, prefix))
        per_frame.update(_series(penetrations, prefix))
    values["n_frames"] = float(sequence.n_frames)
    values["n_vertices"] = float(sequence.human_vertices.shape[1])
    return values, per_frame


def evaluate_penetration(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """Penetration of the result's human into the object, the scene mesh and the floor.

    Args:
        result: the method's output (needs ``human_motion``).
        sample: the sample (object mesh, scene).
        params: {touch_tolerance_m}.

    Returns:
        A record with the values and series of :func:`penetration_values` (ratios, metres).
    """
    if result.human_motion is None:
        return _not_applicable(PENETRATION, sample, params, "result has no human motion")
    sequence = build_sequence(result, sample)
    values, per_frame = penetration_values(sequence, float(params["touch_tolerance_m"]))
    return MetricRecord(PENETRATION.name, PENETRATION.version, sample.id, dict(params), values, per_frame)


def aggregate_penetration(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Means over the ``"ok"`` samples of a run (max_depth: the largest); see :func:`_sample_means`.

    Args:
        records: the run's records (any status).

    Returns:
        {ratio, mean_depth, max_depth, frame_share} and their ``scene_`` / ``floor_`` versions; None where
        no record defines them.
    """
    ok = [r for r in records if r.status == "ok"]
    out: dict[str, float | None] = {}
    for prefix in ("", "scene_", "floor_"):
        out.update(_sample_means(ok, prefix))
    return out


_DEPTH_UNITS = {f"{p}{k}": "m" for p in ("", "scene_", "floor_") for k in ("mean_depth", "max_depth")}

PENETRATION = MetricSpec(
    name="penetration",
    version=1,
    description=(
        "Share of human vertices inside the object (exact signed distance < −1e-5 m, sign from the surface "
        "pseudo-normal at the closest point; python-fcl finds the contact region), averaged over frames; "
        "mean and max depth over penetrating vertices (m), share of frames with any penetration; the same "
        "against the scene mesh (scene_*) and the floor (floor_*). Mean over samples."
    ),
    unit="ratio",
    higher_is_better=False,
    requires=("result.human_motion",),
    params={"touch_tolerance_m": TOUCH_TOLERANCE_M},
    evaluate=evaluate_penetration,
    aggregate=aggregate_penetration,
    headline=("ratio", "mean_depth", "max_depth"),
    value_units={**_DEPTH_UNITS, "n_frames": "count", "n_vertices": "count"},
)


# ------------------------------------------------------------------------------ penetration_chois (v1)
def penetration_chois_values(
    sequence: InteractionSequence,
    depth_threshold: float = CHOIS_DEPTH_THRESHOLD_M,
    tolerance: float = TOUCH_TOLERANCE_M,
    reference: bool = False,
) -> tuple[dict[str, float | None], dict[str, list[float]]]:
    """CHOIS-style object penetration: frames with a vertex deeper than ``depth_threshold``.

    Args:
        sequence: the interaction sequence.
        depth_threshold: a frame penetrates when its deepest vertex is deeper than this (m), strictly.
        tolerance: touch tolerance (m).
        reference: brute-force path.

    Returns:
        values {frame_share (ratio): share of frames over the threshold; mean_depth (m): mean over frames
        of the frame's deepest vertex (0 without penetration); max_depth (m)} and the per-frame series
        ``max_depth``.
    """
    deepest = object_penetrations(sequence, tolerance, reference).max_depth_per_frame()
    values: dict[str, float | None] = {
        "frame_share": float(np.mean(deepest > depth_threshold)) if deepest.size else None,
        "mean_depth": float(deepest.mean()) if deepest.size else None,
        "max_depth": float(deepest.max(initial=0.0)),
        "n_frames": float(sequence.n_frames),
    }
    return values, {"max_depth": deepest.tolist()}


def evaluate_penetration_chois(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """CHOIS-style penetration of the result's human into the object.

    Args:
        result: the method's output (needs ``human_motion``).
        sample: the sample.
        params: {depth_threshold_m, touch_tolerance_m}.

    Returns:
        A record with the values and series of :func:`penetration_chois_values`.
    """
    if result.human_motion is None:
        return _not_applicable(PENETRATION_CHOIS, sample, params, "result has no human motion")
    sequence = build_sequence(result, sample)
    values, per_frame = penetration_chois_values(
        sequence, float(params["depth_threshold_m"]), float(params["touch_tolerance_m"])
    )
    return MetricRecord(
        PENETRATION_CHOIS.name, PENETRATION_CHOIS.version, sample.id, dict(params), values, per_frame
    )


def aggregate_penetration_chois(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Means over the ``"ok"`` samples of a run (max_depth: the largest).

    Args:
        records: the run's records (any status).

    Returns:
        {frame_share (ratio), mean_depth (m), max_depth (m)}, None when no record is ok.
    """
    ok = [r for r in records if r.status == "ok"]
    return _sample_means(ok, "", ("frame_share", "mean_depth", "max_depth"))


PENETRATION_CHOIS = MetricSpec(
    name="penetration_chois",
    version=1,
    description=(
        "CHOIS-style: share of frames in which some human vertex is deeper than 0.04 m inside the object "
        "(exact signed distance, as penetration), and the mean over frames of the deepest vertex's depth "
        "(m). Mean over samples."
    ),
    unit="ratio",
    higher_is_better=False,
    requires=("result.human_motion",),
    params={"depth_threshold_m": CHOIS_DEPTH_THRESHOLD_M, "touch_tolerance_m": TOUCH_TOLERANCE_M},
    evaluate=evaluate_penetration_chois,
    aggregate=aggregate_penetration_chois,
    headline=("frame_share", "mean_depth"),
    value_units={"mean_depth": "m", "max_depth": "m", "n_frames": "count"},
)

__all__ = [
    "CHOIS_DEPTH_THRESHOLD_M",
    "PENETRATION",
    "PENETRATION_CHOIS",
    "TOUCH_TOLERANCE_M",
    "Penetrations",
    "TriangleSurface",
    "closest_points_on_triangles",
    "face_signed_distances",
    "floor_penetrations",
    "nearest_on_faces",
    "object_penetrations",
    "penetration_chois_values",
    "prepare_surface",
    "penetration_values",
    "scene_penetrations",
    "signed_distance",
    "solid_shells",
    "summarize",
]
