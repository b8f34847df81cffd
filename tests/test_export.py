"""Tests of arthoi_bench/render/export.py and `arthoi-bench export`: files, shapes, known answers, errors."""

from __future__ import annotations

import av
import numpy as np
import pytest
import trimesh

from arthoi_bench.api import HOIResult, HumanMotion, ObjectMotion, UserError
from arthoi_bench.cli.main import main
from arthoi_bench.geometry.rotations import make_transform
from arthoi_bench.render.export import FRAME_DESCRIPTION, export_sample, parse_frame_list, resolve_frames
from arthoi_bench.testing import make_toy_hoi_sample, make_toy_sample

N_FRAMES = 8


def _read_mp4(path) -> np.ndarray:
    with av.open(str(path)) as container:
        return np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])


def _object_motion(sample) -> ObjectMotion:
    """The toy door's true motion, with the base also sliding 1 cm per frame along +x (both parts move)."""
    transforms = np.array(sample.ground_truth.part_transforms, float)
    for t in range(sample.n_frames):
        transforms[0, t] = make_transform(np.eye(3), [0.01 * t, 0.0, 0.0])
    return ObjectMotion(transforms, np.asarray(sample.ground_truth.point_part_labels, np.int64), (None, None))


def _result(sample, human: bool) -> HOIResult:
    """A result answering a toy sample; with ``human`` it passes the sample's box-human prior through."""
    human_motion = None
    if human:
        prior = sample.pose_prior
        human_motion = HumanMotion(prior.body_model, dict(prior.params), dict(prior.constants))
    return HOIResult(
        sample_id=sample.id, method="test", ablation="default", n_frames=sample.n_frames, fps=sample.fps,
        object_motion=_object_motion(sample), human_motion=human_motion,
    )  # fmt: skip


@pytest.fixture
def hoi_sample():
    return make_toy_hoi_sample("toy-hoi-0", n_frames=N_FRAMES)  # 16 × 12 video, box human, door


def test_export_writes_video_motion_and_meshes(tmp_path, hoi_sample):
    result = _result(hoi_sample, human=True)
    written = export_sample(result, hoi_sample, tmp_path / "toy-hoi-0", show_progress=True)
    # Default frames: first, middle, last.
    expected = ["interaction.mp4", "motion.npz"] + [
        f"frame_{t:05d}.{ext}" for t in (0, N_FRAMES // 2, N_FRAMES - 1) for ext in ("glb", "ply")
    ]
    assert list(written) == expected
    for name, path in written.items():
        assert path == tmp_path / "toy-hoi-0" / name and path.stat().st_size > 0
    assert not [p for p in (tmp_path / "toy-hoi-0").iterdir() if p.name.startswith(".")]  # no temp files

    # Side by side: T frames of H × 2W; the left half is the (flat grey) input video.
    height, width = hoi_sample.camera.height, hoi_sample.camera.width
    video = _read_mp4(written["interaction.mp4"])
    assert video.shape == (N_FRAMES, height, 2 * width, 3)
    assert np.abs(video[:, :, :width].astype(float) - 90).mean() < 3
    assert video[:, :, width:].std() > 5  # the render: floor, door and human, not a flat image

    with np.load(written["motion.npz"], allow_pickle=False) as data:
        motion = {key: data[key] for key in data.files}
    n_human = hoi_sample.pose_prior.params["vertices"].shape[1]
    assert motion["human_joints"].shape == (N_FRAMES, 28, 3) and motion["human_joints"].dtype == np.float32
    assert motion["human_vertices"].shape == (N_FRAMES, n_human, 3)
    assert motion["human_vertices"].dtype == np.float32
    assert motion["human_faces"].shape == (12, 3)
    assert motion["joint_names"].shape == (28,) and motion["joint_names"][0] == "pelvis"
    np.testing.assert_allclose(motion["human_vertices"], hoi_sample.pose_prior.params["vertices"], atol=1e-6)
    canonical = hoi_sample.canonical_object
    n_obj = len(canonical.vertices)
    assert motion["object_vertices"].shape == (N_FRAMES, n_obj, 3)
    assert motion["object_vertices"].dtype == np.float32
    np.testing.assert_array_equal(motion["object_faces"], canonical.faces)
    assert motion["part_transforms"].shape == (2, N_FRAMES, 4, 4)
    assert motion["part_transforms"].dtype == np.float64
    assert float(motion["fps"]) == pytest.approx(30.0) and str(motion["frame"]) == FRAME_DESCRIPTION
    # Known answer: each vertex is its canonical position moved by its part's transform. The toy's mesh
    # vertices are its labelled surface points, so the vertex parts are the point labels.
    labels = hoi_sample.ground_truth.point_part_labels
    np.testing.assert_array_equal(motion["object_vertex_parts"], labels)
    transforms = result.object_motion.part_transforms
    for t in (0, 3, N_FRAMES - 1):
        rotation, translation = transforms[labels, t, :3, :3], transforms[labels, t, :3, 3]
        expected_t = np.einsum("vij,vj->vi", rotation, canonical.vertices) + translation
        np.testing.assert_allclose(motion["object_vertices"][t], expected_t, atol=1e-6)
    assert not np.allclose(motion["object_vertices"][-1], canonical.vertices, atol=1e-3)  # it did move

    last = N_FRAMES - 1
    scene = trimesh.load(written[f"frame_{last:05d}.glb"], force="scene")
    assert set(scene.graph.nodes_geometry) == {"object", "human"}
    obj = scene.geometry[scene.graph["object"][1]]
    human = scene.geometry[scene.graph["human"][1]]
    assert len(obj.vertices) == n_obj and len(human.vertices) == n_human
    node_transform = scene.graph["object"][0]
    world_obj = np.asarray(obj.vertices) @ node_transform[:3, :3].T + node_transform[:3, 3]
    np.testing.assert_allclose(world_obj, motion["object_vertices"][last], atol=1e-5)
    ply = trimesh.load(written[f"frame_{last:05d}.ply"], process=False)
    assert len(ply.vertices) == n_obj + n_human
    colors = np.asarray(ply.visual.vertex_colors)
    assert not np.array_equal(colors[0], colors[-1])  # object and human coloured apart


def test_negative_frames_and_out_of_range(tmp_path, hoi_sample):
    result = _result(hoi_sample, human=True)
    written = export_sample(result, hoi_sample, tmp_path / "a", frames=[-1, 0, -3, 7])
    glbs = [name for name in written if name.endswith(".glb")]
    assert glbs == ["frame_00007.glb", "frame_00000.glb", "frame_00005.glb"]  # -1 and 7 are one frame
    with pytest.raises(UserError, match=r"frame 8 is out of range .* 0 … 7, or -8 … -1"):
        export_sample(result, hoi_sample, tmp_path / "b", frames=[0, 8])
    with pytest.raises(UserError, match="frame -9 is out of range"):
        resolve_frames([-9], N_FRAMES)
    assert not (tmp_path / "b").exists()  # nothing written for a bad request
    assert parse_frame_list("0, 30,-1") == [0, 30, -1]
    for bad in ("0,x", "", "1.5"):
        with pytest.raises(UserError, match="--frames"):
            parse_frame_list(bad)


def test_result_without_human_exports_the_object_only(tmp_path):
    sample = make_toy_sample("toy-0", n_frames=6, width=15, height=11)  # odd sizes: MP4 is padded
    result = _result(sample, human=False)
    written = export_sample(result, sample, tmp_path / "toy-0", frames=[2])
    assert list(written) == ["interaction.mp4", "motion.npz", "frame_00002.glb", "frame_00002.ply"]
    video = _read_mp4(written["interaction.mp4"])
    assert video.shape == (6, 12, 30, 3)  # H 11 → 12 (yuv420p), 2W = 30
    with np.load(written["motion.npz"], allow_pickle=False) as data:
        assert not [key for key in data.files if key.startswith("human") or key == "joint_names"]
        assert data["object_vertices"].shape == (6, len(sample.canonical_object.vertices), 3)
    scene = trimesh.load(written["frame_00002.glb"], force="scene")
    assert set(scene.graph.nodes_geometry) == {"object"}
    ply = trimesh.load(written["frame_00002.ply"], process=False)
    assert len(ply.vertices) == len(sample.canonical_object.vertices)


@pytest.fixture
def toy_hoi_run(tmp_path, monkeypatch):
    """A run folder of dummy-hoi on toy-hoi with stored results for toy-hoi-0 and toy-hoi-1."""
    monkeypatch.setenv("ARTHOI_BENCH_PLUGINS", "arthoi_bench.testing:PLUGINS")
    out = tmp_path / "runs"
    args = ["-q", "run", "-m", "dummy-hoi", "-a", "exact", "-d", "toy-hoi", "--out", str(out)]
    assert main([*args, "--no-eval", "--samples", "2"]) == 0
    (path,) = list((out / "toy-hoi" / "dummy-hoi" / "exact").iterdir())
    return path


def test_cli_export_writes_each_sample(toy_hoi_run, capsys):
    capsys.readouterr()
    assert main(["-q", "export", str(toy_hoi_run), "--frames=-1,0"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 and lines[0].startswith("toy-hoi-0: interaction.mp4, motion.npz")
    exports = toy_hoi_run / "exports"
    for sample_id, n_frames in (("toy-hoi-0", 8), ("toy-hoi-1", 9)):
        folder = exports / sample_id
        names = sorted(p.name for p in folder.iterdir())
        meshes = [f"frame_{t:05d}.{ext}" for t in (0, n_frames - 1) for ext in ("glb", "ply")]
        assert names == sorted(["interaction.mp4", "motion.npz", *meshes])
        assert all((folder / name).stat().st_size > 0 for name in names)
        assert len(_read_mp4(folder / "interaction.mp4")) == n_frames
    # Re-exporting one sample into its own folder replaces its files and leaves the other sample's alone.
    other = {p.name: p.read_bytes() for p in (exports / "toy-hoi-1").iterdir()}
    out = toy_hoi_run.parent / "elsewhere"
    assert main(["-q", "export", str(toy_hoi_run), "--samples", "toy-hoi-0", "--frames", "3"]) == 0
    assert main(["-q", "export", str(toy_hoi_run), "--samples", "1", "--frames", "3", "--out", str(out)]) == 0
    assert {p.name: p.read_bytes() for p in (exports / "toy-hoi-1").iterdir()} == other
    assert (exports / "toy-hoi-0" / "frame_00003.glb").is_file()
    assert not [p for p in (exports / "toy-hoi-0").iterdir() if p.name.startswith(".")]
    assert sorted(p.name for p in out.iterdir()) == ["toy-hoi-0"]


def test_cli_export_errors(toy_hoi_run, tmp_path, capsys):
    cases = [
        (["--samples", "toy-hoi-9"], "unknown sample 'toy-hoi-9'"),
        (["--samples", "toy-hoi-3"], "no stored result for sample 'toy-hoi-3'"),
        (["--frames", "0,x"], "'x' is not an integer frame index"),
        (["--frames", "8"], "frame 8 is out of range for sample 'toy-hoi-0' with 8 frames"),
    ]
    for extra, message in cases:
        capsys.readouterr()
        assert main(["-q", "export", str(toy_hoi_run), *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and err.count("\n") == 0
    assert not (toy_hoi_run / "exports").exists()  # no error wrote anything
    not_a_run = tmp_path / "not-a-run"
    not_a_run.mkdir()
    assert main(["-q", "export", str(not_a_run)]) == 2
    assert f"{not_a_run}: not a run folder" in capsys.readouterr().err


def test_chunked_render_matches_one_pass(monkeypatch, hoi_sample):
    from arthoi_bench.render import export
    from arthoi_bench.render.mesh_video import render_sequence

    monkeypatch.setattr(export, "_RENDER_CHUNK", 3)  # 8 frames: chunks of 3, 3, 2
    geometry = export._geometry(_result(hoi_sample, human=True), hoi_sample)
    video = export._render(geometry, hoi_sample, "render", show_progress=False)
    sequence = export._RenderSequence(
        geometry.human_vertices, geometry.human_faces, geometry.object_vertices, geometry.object_faces,
        geometry.floor_height, geometry.fps,
    )  # fmt: skip
    np.testing.assert_array_equal(video, render_sequence(sequence, hoi_sample.camera))
