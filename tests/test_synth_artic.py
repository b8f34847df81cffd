import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from arthoi_bench.api import DatasetError
from arthoi_bench.datasets.synth_artic import SyntheticSet
from arthoi_bench.datasets.synth_artic.generator import SynthConfig, generate_set, opening_profile
from arthoi_bench.geometry.camera import backproject_pixels
from arthoi_bench.geometry.rotations import apply_transform, invert_transform

TINY = SynthConfig(
    width=64,
    height=48,
    min_frames=8,
    max_frames=10,
    n_points=800,
    supersample=1,
    assets=("proc-cabinet", "proc-drawer"),
)


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    generate_set(root, seed=3, config=TINY, show_progress=False, workers=1)
    return root


def _copy(tiny_set, tmp_path):
    shutil.copytree(tiny_set, tmp_path / "data")
    return tmp_path / "data"


def test_set_loads_with_consistent_ground_truth(tiny_set):
    dataset = SyntheticSet(tiny_set, 3)
    assert dataset.ids() == ["00-proc-cabinet", "01-proc-drawer"]
    for sample_id in dataset.ids():
        sample = dataset.get(sample_id)
        gt = sample.ground_truth
        assert 8 <= sample.n_frames <= 10 and sample.video.shape[1:] == (48, 64, 3)
        np.testing.assert_allclose(gt.part_transforms[:, 0], np.broadcast_to(np.eye(4), (2, 4, 4)), atol=1e-9)
        assert gt.joint_types[0] == "fixed" and gt.joint_types[1] in ("revolute", "prismatic")
        assert gt.joint_states[1, -1] > gt.joint_states[1, 0]  # it opens
        # Depth and labels agree with the geometry: every object pixel, lifted with its GT depth and
        # carried back by the inverse GT transform of its labelled part, lies on that part's canonical
        # mesh (up to the 1 mm depth quantisation).
        cam = sample.camera
        mesh = trimesh.Trimesh(sample.canonical_object.vertices, sample.canonical_object.faces, process=False)
        for t in (0, sample.n_frames - 1):
            rows, cols = np.nonzero(gt.part_masks[t])
            world = backproject_pixels(
                np.column_stack([cols, rows]).astype(float),
                gt.depth[t][rows, cols].astype(float),
                cam.K,
                cam.world2cam,
            )
            part = gt.part_masks[t][rows, cols].astype(int) - 1
            canonical = np.empty_like(world)
            for k in np.unique(part):
                canonical[part == k] = apply_transform(
                    invert_transform(gt.part_transforms[k, t]), world[part == k]
                )
            _, distance, face = trimesh.proximity.closest_point(mesh, canonical)
            assert np.percentile(distance, 95) < 0.003, (sample_id, t)
            assert (gt.vertex_part_labels[mesh.faces[face, 0]] == part).mean() > 0.97
        assert sample.masks.object.any(axis=(1, 2)).all()
        assert sample.provenance["seed"] == 3


def test_generation_is_deterministic_and_seeds_differ(tiny_set, tmp_path):
    again = generate_set(tmp_path / "again", seed=3, config=TINY, show_progress=False, workers=1)
    first = SyntheticSet(tiny_set, 3)
    second = SyntheticSet(tmp_path / "again", 3)
    assert first.fingerprint() == second.fingerprint()
    np.testing.assert_array_equal(first.get("00-proc-cabinet").video, second.get("00-proc-cabinet").video)
    other = generate_set(tmp_path / "other", seed=4, config=TINY, show_progress=False, workers=1)
    assert SyntheticSet(tmp_path / "other", 4).fingerprint()["digest"] != first.fingerprint()[
        "digest"
    ] or not np.array_equal(
        SyntheticSet(tmp_path / "other", 4).get("00-proc-cabinet").video[0],
        first.get("00-proc-cabinet").video[0],
    )
    assert again.name == "seed-3" and other.name == "seed-4"


def test_cached_set_is_reused(tiny_set):
    manifest = (tiny_set / "synth-artic" / "seed-3" / "manifest.json").stat().st_mtime_ns
    generate_set(tiny_set, seed=3, config=TINY, show_progress=False, workers=1)
    assert (tiny_set / "synth-artic" / "seed-3" / "manifest.json").stat().st_mtime_ns == manifest


def test_missing_frame_is_a_clear_error(tiny_set, tmp_path):
    root = _copy(tiny_set, tmp_path)
    folder = root / "synth-artic" / "seed-3" / "01-proc-drawer"
    (folder / "rgb" / "00004.png").unlink()
    with pytest.raises(DatasetError, match=r"01-proc-drawer/rgb/00004\.png: missing frame"):
        SyntheticSet(root, 3).get("01-proc-drawer")
    assert (folder / "rgb" / "00003.png").is_file()  # nothing else was touched


def test_corrupt_and_mismatched_files(tiny_set, tmp_path):
    root = _copy(tiny_set, tmp_path)
    folder = root / "synth-artic" / "seed-3" / "00-proc-cabinet"
    (folder / "depth" / "00002.png").write_bytes(b"not a png")
    with pytest.raises(DatasetError, match=r"depth/00002\.png: unreadable"):
        SyntheticSet(root, 3).get("00-proc-cabinet")
    meta = json.loads((folder / "meta.json").read_text())
    meta["n_frames"] -= 1
    (folder / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(DatasetError, match="meta.json says n_frames"):
        SyntheticSet(root, 3).get("00-proc-cabinet")
    (root / "synth-artic" / "seed-3" / "01-proc-drawer" / "ground_truth.npz").write_bytes(b"PK\x03\x04trunc")
    with pytest.raises(DatasetError, match="ground_truth.npz: corrupt or truncated"):
        SyntheticSet(root, 3).get("01-proc-drawer")


def test_missing_set_and_unknown_sample(tiny_set, tmp_path):
    with pytest.raises(DatasetError, match="arthoi-bench synth --dataset synth-artic --seed 9"):
        SyntheticSet(tmp_path, 9)
    with pytest.raises(DatasetError, match="did you mean '00-proc-cabinet'"):
        SyntheticSet(tiny_set, 3).get("00-proc-cabinte")


@pytest.mark.parametrize("seed", range(6))
def test_opening_profile_is_eased_and_monotone(seed):
    profile = opening_profile(90, np.random.default_rng(seed))
    assert profile[0] == 0 and profile[-1] == pytest.approx(1.0)
    assert (np.diff(profile) >= -1e-12).all()
    speed = np.diff(profile)
    assert speed[0] == 0 and speed[-1] == pytest.approx(0, abs=1e-9)  # still at both ends


def test_cli_reports_a_missing_frame_in_one_line_and_keeps_results(tiny_set, tmp_path, capsys):
    from arthoi_bench.cli.main import main

    root = _copy(tiny_set, tmp_path)
    args = ["-q", "run", "-m", "static", "-d", "synth-artic", "--data-root", str(root), "--data-seed", "3",
            "--out", str(tmp_path / "runs")]
    assert main(args) == 0
    (stored,) = list((tmp_path / "runs").rglob("results/01-proc-drawer.json"))
    before = stored.read_bytes()
    (root / "synth-artic" / "seed-3" / "01-proc-drawer" / "labels" / "00001.png").unlink()
    assert main(args + ["--run-id", "other"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "labels/00001.png: missing frame" in err
    assert stored.read_bytes() == before


def test_a_cached_set_of_another_generator_version_is_not_complete(tmp_path: Path) -> None:
    from arthoi_bench.datasets.synth_artic.generator import GENERATOR_VERSION, is_complete
    from arthoi_bench.datasets.synth_artic.storage import FORMAT_VERSION

    folder = tmp_path / "seed-0"
    folder.mkdir()
    manifest = {"generator_version": GENERATOR_VERSION, "format_version": FORMAT_VERSION}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert is_complete(folder)
    (folder / "manifest.json").write_text(json.dumps({**manifest, "generator_version": "1"}))
    assert not is_complete(folder)
