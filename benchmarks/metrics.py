"""Speed of the interaction metrics on a 120-frame sequence (≈14k-vertex body, ≈5k-face object).

A capsule humanoid walks up to a cabinet whose door swings open, reaches into the cabinet body with its
right hand (penetrating it by up to a few centimetres) and withdraws; its feet dip slightly below the
floor while walking. Every registered interaction metric found in ``arthoi_bench.metrics.motion``,
``.contact`` and ``.penetration`` (X-CLIP excluded) is timed through its ``evaluate`` on this prebuilt
:class:`InteractionSequence` (the module's ``build_sequence`` is bypassed, so no body model runs), and
the FCL-based penetration path is compared with the brute-force signed-distance path in the same run.

    python benchmarks/metrics.py [--frames 120] [--brute-frames 12] [--repeat 3]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
import time
from collections.abc import Callable, Iterator
from types import SimpleNamespace
from typing import Any

import numpy as np
import trimesh

from arthoi_bench.api import MetricSpec
from arthoi_bench.body import CANONICAL_JOINTS
from arthoi_bench.metrics.sequence import InteractionSequence
from arthoi_bench.testing import STANDING_JOINTS

MODULES = ("motion", "contact", "penetration")
EXCLUDED = ("xclip",)


# ------------------------------------------------------------------------------------------ the scene
def grid_box(
    extents: tuple[float, float, float], cell: float, center: tuple[float, float, float]
) -> trimesh.Trimesh:
    """A closed box whose faces are regular grids of about ``cell`` metres (welded, outward normals)."""
    counts = [max(1, round(e / cell)) for e in extents]
    pieces = []
    for axis in range(3):
        for side in (-0.5, 0.5):
            u, v = [a for a in range(3) if a != axis]
            gu, gv = np.meshgrid(np.linspace(-0.5, 0.5, counts[u] + 1), np.linspace(-0.5, 0.5, counts[v] + 1))
            pts = np.zeros((gu.size, 3))
            pts[:, axis], pts[:, u], pts[:, v] = side, gu.ravel(), gv.ravel()
            nu = counts[u] + 1
            cells = np.array([[r * nu + c, r * nu + c + 1, (r + 1) * nu + c + 1, (r + 1) * nu + c]
                              for r in range(counts[v]) for c in range(counts[u])])  # fmt: skip
            faces = np.concatenate([cells[:, [0, 1, 2]], cells[:, [0, 2, 3]]])
            pieces.append(trimesh.Trimesh(pts, faces, process=False))
    mesh = trimesh.util.concatenate(pieces)
    mesh.merge_vertices()
    trimesh.repair.fix_normals(mesh)
    mesh.vertices = np.asarray(mesh.vertices) * np.asarray(extents) + np.asarray(center)
    return mesh


def cabinet(n_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 0.8 × 0.6 × 1.5 m cabinet (front face y = −0.2) with a door that opens 100° in frames 20–60.

    Returns:
        vertices (T, Vo, 3), faces (Fo, 3), vertex parts (Vo,) (0 body, 1 door with its handle).
    """
    body = grid_box((0.8, 0.6, 1.5), 0.055, (0.0, -0.5, 0.75))
    door = grid_box((0.8, 0.03, 1.5), 0.055, (0.0, -0.185, 0.75))
    handle = grid_box((0.03, 0.05, 0.2), 0.03, (0.3, -0.165, 0.9))  # sunk 2 cm into the door
    parts = [body, door, handle]
    vertices = np.concatenate([m.vertices for m in parts])
    offsets = np.cumsum([0] + [len(m.vertices) for m in parts])
    faces = np.concatenate([m.faces + o for m, o in zip(parts, offsets[:-1], strict=True)])
    labels = np.concatenate(
        [np.zeros(len(body.vertices), np.int64), np.ones(offsets[-1] - offsets[1], np.int64)]
    )
    t = np.arange(n_frames)
    opening = np.deg2rad(100.0) * np.clip((t - 20) / 40.0, 0.0, 1.0)
    hinge = np.array([-0.4, -0.17, 0.0])
    posed = np.repeat(vertices[None], n_frames, axis=0)
    for k, angle in enumerate(opening):
        rot = trimesh.transformations.rotation_matrix(-angle, [0, 0, 1])[:3, :3]  # swing towards −y, out
        posed[k, labels == 1] = (vertices[labels == 1] - hinge) @ rot.T + hinge
    return posed, faces, labels


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def humanoid_joints(n_frames: int) -> np.ndarray:
    """(T, 28, 3) canonical joints: walk along −y in frames 0–59, reach forward with the right arm after."""
    names = list(CANONICAL_JOINTS)
    base = np.array([STANDING_JOINTS[n] for n in names])
    idx = {n: i for i, n in enumerate(names)}
    chains = {
        side: {
            "hip": idx[f"{side}_hip"], "knee": idx[f"{side}_knee"],
            "below_hip": [idx[f"{side}_{j}"] for j in ("knee", "ankle", "foot", "heel", "big_toe")],
            "below_knee": [idx[f"{side}_{j}"] for j in ("ankle", "foot", "heel", "big_toe")],
        }
        for side in ("left", "right")
    }  # fmt: skip
    arm = [idx[n] for n in ("right_elbow", "right_wrist", "right_middle1")]
    out = np.empty((n_frames, len(names), 3))
    for t in range(n_frames):
        joints = base.copy()
        walk = min(t / 59.0, 1.0)
        phase = 2 * np.pi * 2.0 * walk
        swing = 0.35 * np.sin(phase) * (walk < 1.0)
        for sign, side in ((1.0, "left"), (-1.0, "right")):
            chain = chains[side]
            hip = joints[chain["hip"]]
            joints[chain["below_hip"]] = (joints[chain["below_hip"]] - hip) @ _rot_x(sign * swing).T + hip
            knee = joints[chain["knee"]]
            bend = 0.4 * max(0.0, np.sin(phase + sign * np.pi / 2)) * (walk < 1.0)
            joints[chain["below_knee"]] = (joints[chain["below_knee"]] - knee) @ _rot_x(bend).T + knee
        reach = np.clip((t - 60) / 25.0, 0.0, 1.0) * np.clip((119 - t) / 20.0, 0.0, 1.0)
        shoulder = joints[idx["right_shoulder"]]
        joints[arm] = (joints[arm] - shoulder) @ _rot_x(-np.pi / 2 * np.sin(np.pi / 2 * reach)).T + shoulder
        # Walk from y = 1.2 to y = 0.42 (pelvis); the feet dip up to 8 mm below the floor mid-stride.
        joints += np.array([0.0, 1.2 - 0.82 * walk, -0.008 * abs(np.sin(phase)) * (walk < 1.0)])
        out[t] = joints
    return out


#: Limbs: (from joint, to joint, radius m, capsule count) — about 14k vertices in all.
LIMBS = (
    ("pelvis", "neck", 0.15, (64, 50)), ("neck", "head", 0.1, (40, 40)),
    ("left_shoulder", "left_elbow", 0.045, (36, 25)), ("right_shoulder", "right_elbow", 0.045, (36, 25)),
    ("left_elbow", "left_wrist", 0.04, (36, 25)), ("right_elbow", "right_wrist", 0.04, (36, 25)),
    ("left_wrist", "left_middle1", 0.035, (20, 20)), ("right_wrist", "right_middle1", 0.035, (20, 20)),
    ("left_hip", "left_knee", 0.07, (40, 28)), ("right_hip", "right_knee", 0.07, (40, 28)),
    ("left_knee", "left_ankle", 0.055, (36, 25)), ("right_knee", "right_ankle", 0.055, (36, 25)),
    ("left_heel", "left_big_toe", 0.02, (18, 16)), ("right_heel", "right_big_toe", 0.02, (18, 16)),
)  # fmt: skip


def humanoid(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Capsule limbs between joints, moved rigidly with their segments.

    Returns:
        vertices (T, V, 3) and faces (F, 3) (one closed capsule per limb).
    """
    names = list(CANONICAL_JOINTS)
    all_vertices, all_faces, offset = [], [], 0
    for start, end, radius, count in LIMBS:
        a, b = joints[:, names.index(start)], joints[:, names.index(end)]
        length = float(np.linalg.norm(b[0] - a[0]))
        capsule = trimesh.creation.capsule(height=length, radius=radius, count=list(count))
        local = np.asarray(capsule.vertices) + np.array([0.0, 0.0, length / 2])  # from a (z=0) to b (z=L)
        frames = []
        for t in range(len(joints)):
            axis = (b[t] - a[t]) / np.linalg.norm(b[t] - a[t])
            helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            x = np.cross(helper, axis)
            x /= np.linalg.norm(x)
            rot = np.stack([x, np.cross(axis, x), axis], axis=1)
            frames.append(local @ rot.T + a[t])
        all_vertices.append(np.stack(frames))
        all_faces.append(np.asarray(capsule.faces) + offset)
        offset += len(local)
    return np.concatenate(all_vertices, axis=1), np.concatenate(all_faces)


def benchmark_sequence(n_frames: int = 120) -> InteractionSequence:
    """The benchmark's interaction sequence (world z-up metres, 30 fps)."""
    joints = humanoid_joints(n_frames)
    human_vertices, human_faces = humanoid(joints)
    object_vertices, object_faces, parts = cabinet(n_frames)
    normals = np.stack(
        [trimesh.Trimesh(v, object_faces, process=False).vertex_normals for v in object_vertices]
    )
    return InteractionSequence(
        fps=30.0, human_vertices=human_vertices, human_faces=human_faces, joints=joints,
        joint_names=CANONICAL_JOINTS, object_vertices=object_vertices, object_faces=object_faces,
        object_normals=normals, object_vertex_parts=parts,
        gt_contact=(np.arange(n_frames) >= 70) & (np.arange(n_frames) < 105),
    )  # fmt: skip


# ---------------------------------------------------------------------------------------- the timing
@contextlib.contextmanager
def prebuilt(module: Any, sequence: InteractionSequence) -> Iterator[None]:
    """Let the module's ``evaluate`` functions use ``sequence`` instead of building one."""
    original = module.build_sequence
    module.build_sequence = lambda result, sample: sequence
    try:
        yield
    finally:
        module.build_sequence = original


def best_of(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """Fastest wall time of ``repeat`` calls (seconds) and the last result."""
    best, out = np.inf, None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def time_metrics(sequence: InteractionSequence, repeat: int) -> None:
    """Time every interaction metric spec of the metric modules that exist."""
    result = SimpleNamespace(human_motion=object(), sample_id="bench", n_frames=sequence.n_frames, fps=30.0)
    sample = SimpleNamespace(id="bench", n_frames=sequence.n_frames)
    print(f"{'metric':<22} {'time (s)':>9}  headline")
    for name in MODULES:
        try:
            module = importlib.import_module(f"arthoi_bench.metrics.{name}")
        except ImportError as exc:
            print(f"# arthoi_bench.metrics.{name} not available ({exc}); skipped")
            continue
        specs = [v for v in vars(module).values() if isinstance(v, MetricSpec)]
        for spec in specs:
            if any(x in spec.name for x in EXCLUDED):
                continue
            with prebuilt(module, sequence):
                try:
                    seconds, record = best_of(lambda s=spec: s.evaluate(result, sample, s.params), repeat)
                except Exception as exc:  # a metric under construction must not stop the others
                    print(f"{spec.name:<22} {'error':>9}  {type(exc).__name__}: {exc}")
                    continue
            shown = ", ".join(
                f"{k}={record.values.get(k):.4g}" if record.values.get(k) is not None else f"{k}=None"
                for k in spec.headline
            )
            print(f"{spec.name:<22} {seconds:9.3f}  {record.status} {shown}")


def compare_penetration_paths(sequence: InteractionSequence, brute_frames: int, repeat: int) -> None:
    """FCL broad phase + exact candidates vs exact signed distance of every vertex, same frames."""
    from arthoi_bench.metrics.penetration import object_penetrations

    fast_all, full = best_of(lambda: object_penetrations(sequence), repeat)
    n_penetrating = int((full.count_per_frame() > 0).sum())
    print(f"\npenetration, FCL path, {sequence.n_frames} frames: {fast_all:.3f} s "
          f"({1e3 * fast_all / sequence.n_frames:.1f} ms/frame); penetrating frames {n_penetrating}, "
          f"max depth {full.depth.max(initial=0) * 100:.2f} cm")  # fmt: skip
    # The brute force takes about a second per frame: compare both paths on every k-th frame.
    frames = np.unique(np.linspace(0, sequence.n_frames - 1, brute_frames).round().astype(int))
    sub = _subsequence(sequence, frames)
    fast, fast_out = best_of(lambda: object_penetrations(sub), repeat)
    brute, brute_out = best_of(lambda: object_penetrations(sub, reference=True), 1)
    same = np.array_equal(fast_out.count_per_frame(), brute_out.count_per_frame())
    depth_err = float(np.abs(fast_out.dense() - brute_out.dense()).max(initial=0.0))
    print(f"same {len(frames)} frames ({int((fast_out.count_per_frame() > 0).sum())} penetrating): "
          f"FCL path {fast:.3f} s, brute force {brute:.3f} s -> brute/FCL = {brute / fast:.1f}x "
          f"(counts equal: {same}, max depth difference {depth_err:.2e} m)")  # fmt: skip


def _subsequence(sequence: InteractionSequence, frames: np.ndarray) -> InteractionSequence:
    return InteractionSequence(
        fps=sequence.fps, human_vertices=sequence.human_vertices[frames], human_faces=sequence.human_faces,
        joints=sequence.joints[frames], joint_names=sequence.joint_names,
        object_vertices=sequence.object_vertices[frames], object_faces=sequence.object_faces,
        object_normals=sequence.object_normals[frames], object_vertex_parts=sequence.object_vertex_parts,
    )  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--brute-frames", type=int, default=12, help="frames for the brute-force comparison")
    parser.add_argument("--repeat", type=int, default=3, help="best of N for each timing")
    args = parser.parse_args()
    start = time.perf_counter()
    sequence = benchmark_sequence(args.frames)
    print(f"sequence: {sequence.n_frames} frames, human {sequence.human_vertices.shape[1]} vertices / "
          f"{len(sequence.human_faces)} faces, object {sequence.object_vertices.shape[1]} vertices / "
          f"{len(sequence.object_faces)} faces (built in {time.perf_counter() - start:.1f} s)\n")  # fmt: skip
    time_metrics(sequence, args.repeat)
    compare_penetration_paths(sequence, args.brute_frames, args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
