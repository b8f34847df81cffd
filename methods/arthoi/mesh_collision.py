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
class _PartMesh:
    """One part's solid shells as one surface (canonical coordinates), with samples that index it.

    Every shell has its own copy of its vertices, so no edge or corner pseudo-normal mixes two shells.

    Attributes:
        surface: the prepared faces of all the part's shells.
        face_shell: (F,) shell of each face of ``surface``.
        shell_lower, shell_upper: (S, 3) bounds of each shell, metres.
        shell_closed: (S,) whether each shell has an inside (an open one's is only within its bounds, the
            metric's rule).
        tree: k-d tree over the surface samples; sample_face: (N,) face of each sample.
        ring: (F, R) the faces sharing a vertex with each face (itself included; short rows repeat it).
    """

    surface: TriangleSurface
    face_shell: np.ndarray
    shell_lower: np.ndarray
    shell_upper: np.ndarray
    shell_closed: np.ndarray
    tree: object
    sample_face: np.ndarray
    ring: np.ndarray


def _part_mesh(
    vertices: np.ndarray, shells: list, spacing_m: float, rng: np.random.Generator
) -> _PartMesh | None:
    """The :class:`_PartMesh` of one part's shells (items of ``solid_shells``), None without any area."""
    from scipy.spatial import cKDTree

    from arthoi_bench.metrics.penetration import prepare_surface

    positions, shell_faces, vertex_shell, closed = [], [], [], []
    offset = 0
    for index, shell in enumerate(shells):
        used, local = np.unique(shell.faces, return_inverse=True)
        positions.append(vertices[used])
        shell_faces.append(local.reshape(-1, 3) + offset)
        vertex_shell.append(np.full(len(used), index))
        closed.append(shell.closed)
        offset += len(used)
    if not positions:
        return None
    positions, vertex_shell = np.concatenate(positions), np.concatenate(vertex_shell)
    surface = prepare_surface(positions, np.concatenate(shell_faces))
    if len(surface.ab2) == 0:
        return None
    face_shell = vertex_shell[surface.faces[:, 0]]
    n_shells = len(closed)
    lower, upper = np.full((n_shells, 3), np.inf), np.full((n_shells, 3), -np.inf)
    corners = positions[surface.faces]  # (F, 3, 3)
    np.minimum.at(lower, face_shell, corners.min(axis=1))
    np.maximum.at(upper, face_shell, corners.max(axis=1))
    sample_face, samples = _face_samples(surface, spacing_m, rng)
    return _PartMesh(
        surface, face_shell, lower, upper, np.asarray(closed), cKDTree(samples), sample_face,
        _face_rings(surface.faces),
    )  # fmt: skip


def _face_rings(faces: np.ndarray) -> np.ndarray:
    """(F, R) faces sharing a vertex with each face, itself included; short rows repeat it."""
    from scipy.sparse import csr_matrix

    n_faces = len(faces)
    incidence = csr_matrix(
        (np.ones(3 * n_faces), (np.repeat(np.arange(n_faces), 3), faces.ravel())),
        shape=(n_faces, int(faces.max()) + 1),
    )
    shared = (incidence @ incidence.T).tocsr()
    lengths = np.diff(shared.indptr)
    ring = np.repeat(np.arange(n_faces)[:, None], lengths.max(), axis=1)
    rows = np.repeat(np.arange(n_faces), lengths)
    ring[rows, np.arange(len(rows)) - shared.indptr[rows]] = shared.indices
    return ring


def _face_samples(
    surface: TriangleSurface, spacing_m: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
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
        vertex_parts: (V,) int part of each vertex (:meth:`CanonicalObject.vertex_parts`); the mesh is
            split into the metric's shells first, and a shell whose vertices are on one part moves with
            it; one the labels cut (the metric stretches its faces between the parts) is split by the
            majority label of each face into open pieces, each moving with its part.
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
        from arthoi_bench.metrics.penetration import solid_shells

        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        vertex_parts = np.asarray(vertex_parts, dtype=np.int64)
        self.transforms = np.asarray(part_transforms, dtype=np.float64)
        self.reach_m, self.k_samples = float(reach_m), int(k_samples)
        rng = np.random.default_rng(seed)
        by_part: dict[int, list] = {}
        for shell in solid_shells(vertices, faces) if len(faces) else []:
            labels = vertex_parts[shell.faces]  # (F, 3)
            if (labels == labels[0, 0]).all():  # the whole solid moves with its part
                by_part.setdefault(int(labels[0, 0]), []).append(shell)
                continue
            # Labels that cut a solid: the metric stretches its faces between the parts; here each part
            # takes the faces most of whose corners it holds, as open pieces (inside only within bounds).
            face_part = np.array([np.bincount(row).argmax() for row in labels])
            for part in np.unique(face_part):
                pieces = solid_shells(vertices, shell.faces[face_part == part])
                by_part.setdefault(int(part), []).extend(pieces)
        self.parts: dict[int, _PartMesh] = {}
        for part, shells in sorted(by_part.items()):
            mesh = _part_mesh(vertices, shells, spacing_m, rng)
            if mesh is not None:
                self.parts[part] = mesh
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
        points = np.asarray(points, dtype=np.float64)
        n_rows, n_points = points.shape[:2]
        best = np.full((n_rows, n_points), np.inf)
        closest = np.zeros((n_rows, n_points, 3))
        normal = np.zeros((n_rows, n_points, 3))
        for part, mesh in self.parts.items():
            for row, frame in enumerate(np.asarray(frames, dtype=np.int64)):
                pose = self.transforms[part, frame]
                local = (points[row] - pose[:3, 3]) @ pose[:3, :3]  # Rᵀ (p − t)
                index = self._near(mesh, local)
                if len(index) == 0:
                    continue
                signed, point, direction = self._signed(mesh, local[index], self.k_samples)
                better = signed < best[row, index]
                chosen = index[better]
                best[row, chosen] = signed[better]
                closest[row, chosen] = point[better] @ pose[:3, :3].T + pose[:3, 3]
                normal[row, chosen] = direction[better] @ pose[:3, :3].T
        row, column = np.nonzero(best < below_m)
        return row, column, best[row, column], closest[row, column], normal[row, column]

    def _near(self, mesh: _PartMesh, local: np.ndarray) -> np.ndarray:
        """Indices of the (N, 3) part-frame points within ``reach_m`` of the part's box."""
        lower, upper = mesh.surface.lower - self.reach_m, mesh.surface.upper + self.reach_m
        near = (local > lower) & (local < upper)
        return np.flatnonzero(near.all(axis=1))

    def _signed(
        self, mesh: _PartMesh, local: np.ndarray, k: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Signed distance to the union of the part's solids, closest point and normal, per (M, 3) point.

        Points farther than ``reach_m`` from every sample get +inf. Candidates: the faces of the k nearest
        samples and every face touching the nearest one's (the far side of an edge it is near); per shell
        the nearest candidate gives the shell's signed distance, and the union's is the least over shells.
        """
        from arthoi_bench.metrics.penetration import face_signed_distances, nearest_on_faces

        n = len(local)
        signed, closest, normal = np.full(n, np.inf), np.zeros((n, 3)), np.zeros((n, 3))
        k = min(k, mesh.tree.n)
        distance, sample = mesh.tree.query(local, k=k, distance_upper_bound=self.reach_m)
        distance, sample = distance.reshape(n, k), sample.reshape(n, k)
        reached = np.flatnonzero(np.isfinite(distance[:, 0]))
        if len(reached) == 0:
            return signed, closest, normal
        points, distance, sample = local[reached], distance[reached], sample[reached]
        faces = mesh.sample_face[np.where(np.isfinite(distance), sample, sample[:, :1])]
        faces = np.concatenate([faces, mesh.ring[faces[:, 0]]], axis=1)  # (M, C)
        d2, side = face_signed_distances(points, mesh.surface, faces)
        shell = mesh.face_shell[faces]
        # An open shell has an inside only within its bounds.
        query = points[:, None]
        within = ((query >= mesh.shell_lower[shell]) & (query <= mesh.shell_upper[shell])).all(axis=-1)
        side = np.where(~mesh.shell_closed[shell] & ~within & (side < 0), 1.0, side)
        rows = np.repeat(np.arange(len(points)), faces.shape[1])
        d2, side, shell, faces = d2.ravel(), side.ravel(), shell.ravel(), faces.ravel()
        # Per (point, shell) the nearest candidate; then per point the least signed distance over shells.
        order = np.lexsort((d2, shell, rows))
        first = np.ones(len(order), bool)
        first[1:] = (rows[order][1:] != rows[order][:-1]) | (shell[order][1:] != shell[order][:-1])
        pick = order[first]
        value = side[pick] * np.sqrt(d2[pick])
        order = np.lexsort((value, rows[pick]))
        lead = np.ones(len(order), bool)
        lead[1:] = rows[pick][order][1:] != rows[pick][order][:-1]
        pick, value = pick[order][lead], value[order][lead]
        _, point, direction = nearest_on_faces(points, mesh.surface, faces[pick][:, None])
        # Outside an open shell's bounds but behind it: the normal turns towards the point.
        away = (value > 0) & (np.einsum("ij,ij->i", points - point, direction) < 0)
        direction[away] = -direction[away]
        signed[reached], closest[reached], normal[reached] = value, point, direction
        return signed, closest, normal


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
