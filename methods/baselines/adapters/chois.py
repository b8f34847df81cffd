"""CHOIS adapter: ``seq.npz`` joints and per-frame PLY meshes of the human and the object (docs/baselines.md).

Native layout of one sample folder (CHOIS writes z-up world coordinates in metres, 30 fps):

- ``seq.npz`` with ``global_jpos`` (T, 24, 3): the 22 SMPL-X body joints, then SMPL-X 28 and 43 (the
  left and right middle-finger bases);
- ``00000.ply`` … : the SMPL-X human mesh of each frame (10475 vertices, one topology);
- ``00000_object.ply`` … : the object mesh of each frame (one topology, rigidly moving).

Conversion: the human becomes a ``"mesh"`` body (vertices from the PLYs, joints mapped to the canonical
order; heels and big toes from the SMPL-X vertices smplx takes them from). The object becomes one rigid
part (K = 1, every canonical point): ``canonical2world[t]`` is the Kabsch fit of the frame-0 object
vertices onto frame t's, refused when the mesh deforms by more than ``rigid_tolerance_m``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample
from arthoi_bench.api.validation import check_array
from arthoi_bench.fileio import load_npz
from arthoi_bench.geometry.rotations import apply_transform, kabsch
from arthoi_bench.methods.baselines.adapters.base import (
    BaselineAdapter,
    adapter_spec,
    check_fps,
    check_frames,
    make_result,
    mesh_human,
    numbered_files,
    rigid_object_motion,
)

NAME = "chois"
VERSION = "1"


@dataclass(frozen=True)
class ChoisConfig:
    """Options of the CHOIS import."""

    fps: float = field(default=30.0, metadata={"help": "frame rate of the CHOIS output (it writes 30 fps)"})
    rigid_tolerance_m: float = field(
        default=0.005, metadata={"help": "largest object-vertex residual of the per-frame rigid fit, metres"}
    )


def read_meshes(paths: list[Path], what: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (T, V, 3) float64 and faces (F, 3) of a PLY sequence with one topology.

    Raises:
        ValidationError: an unreadable file or a topology change (naming the file).
    """
    import trimesh

    vertices, faces = [], None
    for path in paths:
        try:
            mesh = trimesh.load(path, process=False, force="mesh")
        except Exception as exc:  # trimesh raises many types for bad files
            raise ValidationError(f"{path}: not a readable PLY mesh ({type(exc).__name__}: {exc})") from None
        verts = np.asarray(mesh.vertices, dtype=np.float64)
        if faces is None:
            faces = np.asarray(mesh.faces, dtype=np.int64)
        elif len(verts) != len(vertices[0]) or not np.array_equal(mesh.faces, faces):
            raise ValidationError(f"{path}: the {what} mesh changes topology from {paths[0].name}")
        vertices.append(verts)
    assert faces is not None
    return np.stack(vertices), faces


def object_motion_from_meshes(
    vertices: np.ndarray, tolerance_m: float, source: Path
) -> tuple[np.ndarray, np.ndarray]:
    """Canonical → world (T, 4, 4) of a rigidly moving mesh: Kabsch of frame 0's vertices onto frame t's.

    Returns:
        The transforms and the (T,) largest vertex residual per frame, metres.

    Raises:
        ValidationError: a residual above ``tolerance_m`` (the mesh is not moving rigidly).
    """
    transforms = np.stack([kabsch(vertices[0], frame) for frame in vertices])
    transforms[0] = np.eye(4)
    residual = np.linalg.norm(apply_transform(transforms, vertices[0]) - vertices, axis=-1).max(axis=1)
    if residual.max() > tolerance_m:
        t = int(residual.argmax())
        raise ValidationError(
            f"{source}: object mesh of frame {t} is {residual[t]:.4f} m from a rigid motion of frame 0's "
            f"(more than rigid_tolerance_m={tolerance_m})"
        )
    return transforms, residual


def read_chois(folder: Path, sample: Sample, config: ChoisConfig) -> HOIResult:
    """Convert one CHOIS sample folder (module docstring)."""
    from arthoi_bench.body.conversion import smplx_joints_to_canonical

    check_fps(config.fps, sample, str(folder))
    seq = folder / "seq.npz"
    arrays = load_npz(seq)
    if "global_jpos" not in arrays:
        raise ValidationError(f"{seq}: field 'global_jpos' is missing (found {sorted(arrays)})")
    jpos = check_array(str(seq), "global_jpos", arrays["global_jpos"], (None, 24, 3), "f")
    check_frames(seq, "global_jpos", len(jpos), sample)
    human_files = numbered_files(folder, ".ply", "human mesh", sample.n_frames)
    object_files = numbered_files(folder, "_object.ply", "object mesh", sample.n_frames)
    human_vertices, human_faces = read_meshes(human_files, "human")
    object_vertices, _ = read_meshes(object_files, "object")
    transforms, residual = object_motion_from_meshes(object_vertices, config.rigid_tolerance_m, folder)
    human = mesh_human(folder, human_vertices, human_faces, smplx_joints_to_canonical(jpos, up_axis="z"))
    return make_result(
        sample, NAME, rigid_object_motion(sample, transforms), human,
        {"object_rigid_residual": residual},
    )  # fmt: skip


ADAPTER = BaselineAdapter(NAME, VERSION, read_chois, "seq.npz + %05d.ply + %05d_object.ply")
SPEC = adapter_spec(
    ADAPTER,
    "CHOIS outputs (joints npz + per-frame human/object PLY meshes, z-up, 30 fps), imported",
    ChoisConfig,
    capabilities=("HOI", "Phy"),
    reference="Li et al., Controllable Human-Object Interaction Synthesis (CHOIS), ECCV 2024",
)
