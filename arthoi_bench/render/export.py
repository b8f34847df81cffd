"""Visual outputs of one stored result: a side-by-side video, the motion as arrays, and per-frame meshes.

:func:`export_sample` writes, into one folder per sample:

* ``interaction.mp4``: the input video (left) beside a render of the reconstruction from the sample's
  camera (right): the human mesh (when the result has human motion), the posed object and the floor,
  drawn by :func:`arthoi_bench.render.mesh_video.render_sequence` with its flat default colours.
* ``motion.npz`` (compressed): the human and posed-object geometry per frame (see
  :func:`export_sample` for the arrays and their shapes).
* ``frame_XXXXX.glb``: a glTF scene of one frame with the nodes ``"object"`` (grey-blue) and
  ``"human"`` (skin colour), and ``frame_XXXXX.ply``: the same two meshes combined into one, with
  per-vertex colours, for tools that do not read glTF.

Frames: everything is in the world frame of the sample, **z-up, metres** (docs/conventions.md); the
floor is the plane ``z = sample.scene.floor_height``. The human is computed through the body model
the result names (:func:`arthoi_bench.metrics.sequence.build_sequence`), the object is the sample's
canonical mesh moved by the result's part transforms (:func:`arthoi_bench.metrics.sequence.pose_object`).

Every file is written to a temporary file in its destination folder, then renamed over the old one, so
a reader sees a previous export or the whole new one, never a part.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arthoi_bench.api.errors import UserError, ValidationError
from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample
from arthoi_bench.fileio import atomic_save_npz, atomic_write_bytes, atomic_write_with

__all__ = [
    "FRAME_DESCRIPTION",
    "GLB_HUMAN_COLOR",
    "GLB_OBJECT_COLOR",
    "export_sample",
    "frame_file_stem",
    "parse_frame_list",
    "resolve_frames",
]

#: RGB in [0, 1] of the meshes in the GLB/PLY files: a grey-blue object and a skin-coloured human.
GLB_OBJECT_COLOR: tuple[float, float, float] = (0.50, 0.58, 0.70)
GLB_HUMAN_COLOR: tuple[float, float, float] = (0.85, 0.62, 0.45)
#: The ``frame`` entry of ``motion.npz``.
FRAME_DESCRIPTION = "world frame of the sample, z-up, metres"
#: Frames the render is cut into: one renderer set-up (rays, floor) per chunk instead of per frame.
_RENDER_CHUNK = 32


@dataclass(frozen=True)
class _Geometry:
    """The posed geometry of one result, world z-up metres.

    Attributes:
        human_vertices: (T, V, 3) float64, or None without human motion.
        human_faces: (F, 3) int64, or None.
        human_joints: (T, J, 3) float64, or None.
        joint_names: J names, or ().
        object_vertices: (T, Vo, 3) float64, the canonical mesh posed per frame.
        object_faces: (Fo, 3) int64.
        object_vertex_parts: (Vo,) int64 part of each object vertex.
        part_transforms: (K, T, 4, 4) float64 canonical (frame 0) → world at frame t.
        floor_height: z of the floor plane, metres.
        fps: frames per second.
    """

    human_vertices: np.ndarray | None
    human_faces: np.ndarray | None
    human_joints: np.ndarray | None
    joint_names: tuple[str, ...]
    object_vertices: np.ndarray
    object_faces: np.ndarray
    object_vertex_parts: np.ndarray
    part_transforms: np.ndarray
    floor_height: float
    fps: float

    @property
    def n_frames(self) -> int:
        """T."""
        return int(self.object_vertices.shape[0])


@dataclass(frozen=True)
class _RenderSequence:
    """What :func:`~arthoi_bench.render.mesh_video.render_sequence` reads (its ``SequenceLike``)."""

    human_vertices: np.ndarray
    human_faces: np.ndarray
    object_vertices: np.ndarray
    object_faces: np.ndarray
    floor_height: float
    fps: float


def frame_file_stem(frame: int) -> str:
    """``frame_XXXXX``: the name (without suffix) of a frame's GLB/PLY files; ``frame`` is 0-based."""
    return f"frame_{int(frame):05d}"


def parse_frame_list(text: str) -> list[int]:
    """Parse a ``--frames`` value such as ``"0,30,-1"`` into integer frame indices.

    Raises:
        UserError: an entry is not an integer, or the list is empty.
    """
    entries = [part.strip() for part in str(text).split(",")]
    if not any(entries):
        raise UserError(f"--frames '{text}' is empty; give comma-separated frame indices such as 0,30,-1")
    frames = []
    for entry in entries:
        try:
            frames.append(int(entry))
        except ValueError:
            raise UserError(
                f"--frames '{text}': '{entry}' is not an integer frame index (e.g. 0,30,-1)"
            ) from None
    return frames


def resolve_frames(frames: Sequence[int] | None, n_frames: int, where: str = "the sample") -> list[int]:
    """Turn requested frame indices into distinct indices in ``[0, n_frames)``, in the order given.

    Args:
        frames: indices; a negative index counts from the end (``-1`` is the last frame). None: the
            first, middle (``n_frames // 2``) and last frame.
        n_frames: T.
        where: what has the frames, for the error message.

    Raises:
        UserError: an index outside ``[-T, T)``; the message names it and the valid range.
    """
    if frames is None:
        frames = [0, n_frames // 2, n_frames - 1]
    chosen: list[int] = []
    for value in frames:
        index = int(value)
        if not -n_frames <= index < n_frames:
            raise UserError(
                f"frame {index} is out of range for {where} with {n_frames} frames: valid indices are "
                f"0 … {n_frames - 1}, or -{n_frames} … -1 from the end"
            )
        index %= n_frames
        if index not in chosen:
            chosen.append(index)
    return chosen


def _geometry(result: HOIResult, sample: Sample) -> _Geometry:
    """Pose the human (through its body model) and the object for every frame of the result."""
    from arthoi_bench.metrics.sequence import build_sequence, pose_object

    if result.sample_id != sample.id or result.n_frames != sample.n_frames:
        raise ValidationError(
            f"result for sample '{result.sample_id}' with {result.n_frames} frames does not answer sample "
            f"'{sample.id}' with {sample.n_frames} frames"
        )
    if result.object_motion is None:  # pose_object leaves the object where it stands in frame 0
        transforms = np.broadcast_to(np.eye(4), (1, result.n_frames, 4, 4)).copy()
    else:
        transforms = np.asarray(result.object_motion.part_transforms, np.float64)
    human_vertices = human_faces = human_joints = None
    joint_names: tuple[str, ...] = ()
    if result.human_motion is not None:
        sequence = build_sequence(result, sample)
        object_vertices, parts = sequence.object_vertices, sequence.object_vertex_parts
        human_vertices, human_faces = sequence.human_vertices, sequence.human_faces
        human_joints, joint_names = sequence.joints, tuple(sequence.joint_names)
    else:
        object_vertices, _, parts = pose_object(sample, result)
    return _Geometry(
        human_vertices=None if human_vertices is None else np.asarray(human_vertices, np.float64),
        human_faces=None if human_faces is None else np.asarray(human_faces, np.int64),
        human_joints=None if human_joints is None else np.asarray(human_joints, np.float64),
        joint_names=joint_names,
        object_vertices=np.asarray(object_vertices, np.float64),
        object_faces=np.asarray(sample.canonical_object.faces, np.int64),
        object_vertex_parts=np.asarray(parts, np.int64),
        part_transforms=transforms,
        floor_height=float(sample.scene.floor_height),
        fps=float(result.fps),
    )


def _render(geometry: _Geometry, sample: Sample, description: str, show_progress: bool) -> np.ndarray:
    """(T, H, W, 3) uint8 render of the geometry from the sample's camera, with the floor."""
    from arthoi_bench.render.mesh_video import render_sequence
    from arthoi_bench.runner import progress_bar

    n_frames = geometry.n_frames
    if geometry.human_vertices is None:  # a mesh without faces is skipped by the renderer
        human_vertices = np.zeros((n_frames, 0, 3))
        human_faces = np.zeros((0, 3), np.int64)
    else:
        human_vertices, human_faces = geometry.human_vertices, geometry.human_faces
    sequence = _RenderSequence(
        human_vertices, human_faces, geometry.object_vertices, geometry.object_faces,
        geometry.floor_height, geometry.fps,
    )  # fmt: skip
    camera = sample.camera
    video = np.empty((n_frames, camera.height, camera.width, 3), np.uint8)
    # The bar counts frames; each chunk is rendered when the bar reaches its first frame.
    for t in progress_bar(range(n_frames), description, n_frames, show_progress, leave=False):
        if t % _RENDER_CHUNK == 0:
            chunk = range(t, min(t + _RENDER_CHUNK, n_frames))
            video[chunk.start : chunk.stop] = render_sequence(sequence, camera, frames=chunk)
    return video


def _rgba(color: Sequence[float], n: int) -> np.ndarray:
    """(n, 4) uint8 RGBA rows of one RGB colour in [0, 1]."""
    rgba = np.round(np.append(np.asarray(color, float), 1.0) * 255.0).astype(np.uint8)
    return np.tile(rgba, (n, 1))


def _frame_meshes(geometry: _Geometry, t: int) -> list[tuple[str, object]]:
    """The named trimesh meshes of frame t: ``("object", mesh)`` and, with a human, ``("human", mesh)``."""
    import trimesh

    vertices = geometry.object_vertices[t]
    obj = trimesh.Trimesh(vertices, geometry.object_faces, process=False)
    obj.visual.vertex_colors = _rgba(GLB_OBJECT_COLOR, len(vertices))
    meshes: list[tuple[str, object]] = [("object", obj)]
    if geometry.human_vertices is not None:
        vertices = geometry.human_vertices[t]
        human = trimesh.Trimesh(vertices, geometry.human_faces, process=False)
        human.visual.vertex_colors = _rgba(GLB_HUMAN_COLOR, len(vertices))
        meshes.append(("human", human))
    return meshes


def _motion_arrays(geometry: _Geometry) -> dict[str, np.ndarray]:
    """The arrays of ``motion.npz`` (see :func:`export_sample`)."""
    arrays: dict[str, np.ndarray] = {}
    if geometry.human_vertices is not None:
        arrays["human_joints"] = geometry.human_joints.astype(np.float32)
        arrays["human_vertices"] = geometry.human_vertices.astype(np.float32)
        arrays["human_faces"] = geometry.human_faces
        arrays["joint_names"] = np.array(geometry.joint_names, dtype=str)
    arrays["object_vertices"] = geometry.object_vertices.astype(np.float32)
    arrays["object_faces"] = geometry.object_faces
    arrays["object_vertex_parts"] = geometry.object_vertex_parts
    arrays["part_transforms"] = geometry.part_transforms
    arrays["fps"] = np.asarray(geometry.fps, np.float64)
    arrays["frame"] = np.asarray(FRAME_DESCRIPTION)
    return arrays


def export_sample(
    result: HOIResult,
    sample: Sample,
    folder: str | os.PathLike,
    frames: Sequence[int] | None = None,
    show_progress: bool = False,
) -> dict[str, Path]:
    """Write the visual outputs of one result into ``folder`` (created; the sample's own files replaced).

    Files (world frame, z-up, metres throughout):

    * ``interaction.mp4``: T frames of size H × 2W (padded to even sizes by
      :func:`~arthoi_bench.render.mesh_video.write_mp4`): the input video on the left, the render of
      the human (when there is one), the posed object and the floor on the right, at the result's fps.
    * ``motion.npz`` (compressed, no pickles). With a human: ``human_joints`` (T, J, 3) float32 in
      ``joint_names`` order, ``human_vertices`` (T, V, 3) float32, ``human_faces`` (F, 3) int64,
      ``joint_names`` (J,) str. Always: ``object_vertices`` (T, Vo, 3) float32 (the canonical mesh posed
      per frame), ``object_faces`` (Fo, 3) int64, ``object_vertex_parts`` (Vo,) int64 (part k of each
      vertex, so ``object_vertices[t, v] = part_transforms[k, t] · canonical vertex v``),
      ``part_transforms`` (K, T, 4, 4) float64 canonical (frame 0) → world at frame t (K = 1 identity
      without object motion), ``fps`` () float64 and ``frame`` () str (:data:`FRAME_DESCRIPTION`).
    * ``frame_XXXXX.glb`` per chosen frame: a scene with the nodes ``"object"`` (grey-blue vertex
      colours) and, with a human, ``"human"`` (skin colour); ``frame_XXXXX.ply``: both meshes as one,
      with per-vertex RGBA colours.

    Args:
        result: the stored result (its human through its body model; its object motion on the
            sample's canonical object).
        sample: the sample it answers (video, camera, canonical object mesh, floor).
        folder: output folder of this sample, e.g. ``<run>/exports/<sample id>``.
        frames: frame indices of the GLB/PLY files (negative ones count from the end); default the
            first, middle and last frame.
        show_progress: show a progress bar (stderr) over the rendered frames.

    Returns:
        The written paths by file name, in the order written.

    Raises:
        UserError: a frame index out of range (checked before anything is written).
        ValidationError: the result does not answer the sample (id or frame count), or its human
            motion cannot be evaluated by its body model.
    """
    import trimesh

    from arthoi_bench.render.mesh_video import write_mp4

    chosen = resolve_frames(frames, result.n_frames, f"sample '{sample.id}'")
    geometry = _geometry(result, sample)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}

    render = _render(geometry, sample, f"render {sample.id}", show_progress)
    side_by_side = np.concatenate([np.asarray(sample.video, np.uint8), render], axis=2)
    path = folder / "interaction.mp4"
    atomic_write_with(path, lambda tmp: write_mp4(side_by_side, tmp, fps=geometry.fps))
    written[path.name] = path

    path = folder / "motion.npz"
    atomic_save_npz(path, _motion_arrays(geometry))
    written[path.name] = path

    for t in chosen:
        meshes = _frame_meshes(geometry, t)
        scene = trimesh.Scene()
        for name, mesh in meshes:
            scene.add_geometry(mesh, node_name=name, geom_name=name)
        path = folder / f"{frame_file_stem(t)}.glb"
        atomic_write_bytes(path, scene.export(file_type="glb"))
        written[path.name] = path
        combined = trimesh.util.concatenate([mesh for _, mesh in meshes])
        path = folder / f"{frame_file_stem(t)}.ply"
        atomic_write_bytes(path, combined.export(file_type="ply"))
        written[path.name] = path
    return written
