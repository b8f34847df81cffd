"""Body–object collision against the object's mesh (Stage II option ``collision_mesh``; beyond the paper).

The paper's L_c is a hinge on distances between hand vertices and object Gaussians, ``max(0, δ − ‖v − q‖)``:
it has no inside (a vertex that has passed through the surface is pushed further in), and on the 400
moving-part Gaussians it runs on (centimetres apart) a hand passes between them. On synth-hoi, with the
object placed right by Stage I, that is where Stage II's penetration came from: L_k pulls the hand joints
onto targets 1 cm in front of the surface and the hand's palm, a centimetre or two around the joints, goes
into the door (proc fridge: every one of 1112 penetrating vertex-frames a hand vertex, 1088 of them on
frames with contact targets; mean depth 5 mm).

This term uses the canonical mesh every sample comes with, split as the penetration metric splits it
(welded edge-connected shells, closed ones outward; :func:`~arthoi_bench.metrics.penetration.solid_shells`)
and posed per part by Stage I's transforms. For a body vertex v near a part, the exact signed distance to
each nearby shell is taken over the faces of v's nearest surface samples (dense, ``spacing_m`` apart) and
the faces touching the nearest one's (so the far side of an edge is never missed), and the solids' union
gives ``d(v) = min over shells``; with c the closest point and n its outward
pseudo-normal (both held fixed for the step)::

    L_c^mesh = Σ_t Σ_v max(0, ε − n · (v − c)),      over the vertices with d(v) < ε,

ε the clearance (``collision_clearance_m``). ``n · (v − c)`` is d(v) on a face and has its sign on an edge
or a corner, so the gradient pushes a vertex out of the solid, or off the surface to ε, along the normal.

An open shell (not closed) has an inside only within its bounds, as the metric counts it.

Limits: a vertex farther than ``reach_m`` from every surface sample is not tested (one deep inside a
thick solid is missed; hands start outside and move by millimetres per step); a point inside one shell
but nearer another shell's surface may be taken as outside.

Frames: the mesh and the samples in canonical (frame-0 world) coordinates, per part; transforms map
canonical to world at frame t; world z-up metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from torch import Tensor

    from arthoi_bench.metrics.penetration import TriangleSurface

__all__ = ["MeshCollider", "mesh_collision_loss"]


@dataclass(frozen=True)
class _Shell:
    """One solid shell of a part and its surface samples (canonical coordinates).

    Attributes:
        surface: the prepared shell.
        tree: k-d tree over its samples.
        sample_face: (S,) face of each sample in ``surface``.
        ring: (F, R) the faces sharing a vertex with each face (itself included; short rows repeat it).
        lower, upper: (3,) bounds of its faces, metres.
        closed: whether it has an inside; an open shell's inside is only within its bounds (the metric's
            rule).
    """

    surface: TriangleSurface
    tree: object
    sample_face: np.ndarray
    ring: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    closed: bool


def _face_rings(faces: np.ndarray) -> np.ndarray:
    """(F, R) faces sharing a vertex with each face, itself first; short rows repeat it."""
    from scipy.sparse import csr_matrix

    n_faces = len(faces)
    incidence = csr_matrix(
        (np.ones(3 * n_faces), (np.repeat(np.arange(n_faces), 3), faces.ravel())),
        shape=(n_faces, int(faces.max()) + 1),
    )
    shared = (incidence @ incidence.T).tocsr()
    lengths = np.diff(shared.indptr)
    ring = np.repeat(np.arange(n_faces)[:, None], lengths.max(), axis=1)
    for face in range(n_faces):
        ring[face, : lengths[face]] = shared.indices[shared.indptr[face] : shared.indptr[face + 1]]
    return ring


def _face_samples(surface: TriangleSurface, spacing_m: float, rng: np.random.Generator) -> np.ndarray:
    """(S,) faces and (S, 3) points: every face's centroid plus uniform points, about one per spacing²."""
    a, ab, ac = surface.corner_a.T, surface.edge_ab.T, surface.edge_ac.T
    area = 0.5 * np.linalg.norm(np.cross(ab, ac), axis=1)
    extra = np.floor(area / spacing_m**2).astype(np.int64)
    faces = np.concatenate([np.arange(len(area)), np.repeat(np.arange(len(area)), extra)])
    u, v = rng.random(len(faces)), rng.random(len(faces))
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    u[: len(area)], v[: len(area)] = 1.0 / 3.0, 1.0 / 3.0  # centroids first
    return faces, a[faces] + u[:, None] * ab[faces] + v[:, None] * ac[faces]


class MeshCollider:
    """The object's mesh, split per part into solid shells, for signed-distance queries of body vertices.

    Args:
        vertices: (V, 3) canonical mesh vertices, metres.
        faces: (F, 3) vertex indices.
        vertex_parts: (V,) int part of each vertex (:meth:`CanonicalObject.vertex_parts`); a face goes to
            the part of its first vertex.
        part_transforms: (K + 1, T, 4, 4) canonical → world transform of each part per frame.
        spacing_m: surface-sample spacing, metres.
        reach_m: vertices farther than this from every sample of a part are not tested against it.
        k_samples: nearest samples whose faces are candidates for a vertex's closest face.
        seed: seeds the sample positions.
    """

    def __init__(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        vertex_parts: np.ndarray,
        part_transforms: np.ndarray,
        spacing_m: float = 0.005,
        reach_m: float = 0.03,
        k_samples: int = 8,
        seed: int = 0,
    ) -> None:
        from scipy.spatial import cKDTree

        from arthoi_bench.metrics.penetration import prepare_surface, solid_shells

        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        vertex_parts = np.asarray(vertex_parts, dtype=np.int64)
        self.transforms = np.asarray(part_transforms, dtype=np.float64)
        self.reach_m, self.k_samples = float(reach_m), int(k_samples)
        rng = np.random.default_rng(seed)
        face_part = vertex_parts[faces[:, 0]] if len(faces) else np.zeros(0, np.int64)
        self.parts: dict[int, list[_Shell]] = {}
        for part in np.unique(face_part):
            shells = []
            for shell in solid_shells(vertices, faces[face_part == part]):
                surface = prepare_surface(vertices, shell.faces)
                if len(surface.ab2) == 0:
                    continue
                face, point = _face_samples(surface, spacing_m, rng)
                rings = _face_rings(surface.faces)
                shells.append(
                    _Shell(surface, cKDTree(point), face, rings, surface.lower, surface.upper, shell.closed)
                )
            if shells:
                self.parts[int(part)] = shells
        if int(max(self.parts, default=0)) >= self.transforms.shape[0]:
            raise ValueError(
                f"MeshCollider: mesh part {max(self.parts)} has no transform "
                f"({self.transforms.shape[0]} parts)"
            )

    def query(
        self, points: np.ndarray, frames: np.ndarray, below_m: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Points whose signed distance to the posed object is below ``below_m``.

        Args:
            points: (B, N, 3) world points (body vertices of B frames), metres.
            frames: (B,) frame of each row.
            below_m: largest signed distance returned, metres (< ``reach_m``).

        Returns:
            ``(row, column, signed, closest, normal)``: (m,) indices into ``points``' first two axes, (m,)
            signed distances to the union of the object's solids (negative inside), (m, 3) closest points
            and (m, 3) outward unit normals there, world.
        """
        from arthoi_bench.metrics.penetration import nearest_on_faces

        points = np.asarray(points, dtype=np.float64)
        n_rows, n_points = points.shape[:2]
        best = np.full((n_rows, n_points), np.inf)
        closest = np.zeros((n_rows, n_points, 3))
        normal = np.zeros((n_rows, n_points, 3))
        for part, shells in self.parts.items():
            for row, frame in enumerate(np.asarray(frames, dtype=np.int64)):
                pose = self.transforms[part, frame]
                local = (points[row] - pose[:3, 3]) @ pose[:3, :3]  # Rᵀ (p − t)
                for shell in shells:
                    near_box = (local > shell.lower - self.reach_m) & (local < shell.upper + self.reach_m)
                    index = np.flatnonzero(near_box.all(axis=1))
                    if len(index) == 0:
                        continue
                    k = min(self.k_samples, shell.tree.n)
                    distance, sample = shell.tree.query(local[index], k=k, distance_upper_bound=self.reach_m)
                    distance, sample = distance.reshape(len(index), k), sample.reshape(len(index), k)
                    reached = np.isfinite(distance[:, 0])
                    index, sample, distance = index[reached], sample[reached], distance[reached]
                    if len(index) == 0:
                        continue
                    # Candidates: the faces of the nearest samples (misses repeat the nearest one's face)
                    # and every face touching the nearest one's (the far side of an edge it is near).
                    faces = shell.sample_face[np.where(np.isfinite(distance), sample, sample[:, :1])]
                    faces = np.concatenate([faces, shell.ring[faces[:, 0]]], axis=1)
                    signed, point, direction = nearest_on_faces(local[index], shell.surface, faces)
                    if not shell.closed:  # behind an open surface but outside its bounds is outside
                        within = (local[index] >= shell.lower) & (local[index] <= shell.upper)
                        flip = ~within.all(axis=1) & (signed < 0)
                        signed[flip], direction[flip] = -signed[flip], -direction[flip]
                    better = signed < best[row, index]
                    chosen = index[better]
                    best[row, chosen] = signed[better]
                    closest[row, chosen] = point[better] @ pose[:3, :3].T + pose[:3, 3]
                    normal[row, chosen] = direction[better] @ pose[:3, :3].T
        row, column = np.nonzero(best < below_m)
        return row, column, best[row, column], closest[row, column], normal[row, column]


def mesh_collision_loss(
    vertices: Tensor, frames: np.ndarray, collider: MeshCollider, clearance_m: float = 0.002
) -> Tensor:
    """``Σ max(0, ε − n · (v − c))`` over the vertices within ε of the object or inside it, metres.

    c and n (closest point and outward normal, :meth:`MeshCollider.query`) are found on a detached copy and
    held fixed, so the gradient of a vertex in the term is −n.

    Args:
        vertices: (B, N, 3) body vertices of the frames ``frames``, world metres.
        frames: (B,) frame indices.
        collider: the posed object.
        clearance_m: ε, metres.
    """
    import torch

    row, column, _, closest, normal = collider.query(vertices.detach().cpu().numpy(), frames, clearance_m)
    if len(row) == 0:
        return vertices.sum() * 0.0
    v = vertices[torch.as_tensor(row), torch.as_tensor(column)]
    c = torch.as_tensor(closest, dtype=v.dtype)
    n = torch.as_tensor(normal, dtype=v.dtype)
    return torch.clamp(clearance_m - ((v - c) * n).sum(dim=-1), min=0.0).sum()
