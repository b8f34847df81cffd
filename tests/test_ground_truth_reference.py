"""The ``ground-truth`` reference: the toy door's truth replayed scores exactly what the truth scores."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.cli.main import main
from arthoi_bench.methods.baselines.ground_truth import SPEC, GroundTruthConfig
from arthoi_bench.reports.articulation import build_articulation_table
from arthoi_bench.reports.interaction import build_interaction_table
from arthoi_bench.reports.tables import render_markdown
from arthoi_bench.store import RunDir
from arthoi_bench.testing import make_toy_hoi_sample, make_toy_sample, toy_door_angles


class _Context:
    seed = 0
    rng = np.random.default_rng(0)
    artifacts = None

    def log(self, message: str) -> None:
        pass


@pytest.fixture(autouse=True)
def toy_plugins(monkeypatch):
    monkeypatch.setenv("ARTHOI_BENCH_PLUGINS", "arthoi_bench.testing:PLUGINS")


def test_replays_the_object_and_the_human_it_is_given():
    sample = make_toy_hoi_sample(n_frames=8)
    result = SPEC.run(sample.for_method(SPEC.uses_ground_truth), GroundTruthConfig(), _Context())
    gt = sample.ground_truth
    np.testing.assert_array_equal(result.object_motion.part_transforms, gt.part_transforms)
    np.testing.assert_array_equal(result.object_motion.point_labels, gt.point_part_labels)
    base, door = result.object_motion.joints
    assert base is None and door.joint_type == "revolute"
    np.testing.assert_allclose(door.axis, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(door.states, toy_door_angles(8))
    assert result.human_motion.body_model == "mesh"
    np.testing.assert_array_equal(result.human_motion.params["joints"], gt.human_motion["joints"])
    assert "faces" in result.human_motion.constants
    seen = sample.for_method(SPEC.uses_ground_truth)
    without_human = SPEC.run(seen, GroundTruthConfig(human=False), _Context())
    assert without_human.human_motion is None


def test_a_sample_without_ground_truth_is_an_error_naming_the_field():
    sample = make_toy_sample()
    with pytest.raises(ValidationError, match=r"toy-0.*ground_truth\.part_transforms"):
        SPEC.run(sample.for_method(()), GroundTruthConfig(), _Context())
    no_labels = dataclasses.replace(
        sample, ground_truth=dataclasses.replace(sample.ground_truth, point_part_labels=None)
    )
    with pytest.raises(ValidationError, match=r"ground_truth\.point_part_labels"):
        SPEC.run(no_labels.for_method(SPEC.uses_ground_truth), GroundTruthConfig(), _Context())


def test_run_scores_the_truth_and_the_tables_mark_it(tmp_path):
    out = tmp_path / "runs"
    assert main(["-q", "run", "-m", "ground-truth", "-d", "toy-hoi", "--out", str(out)]) == 0
    (path,) = list((out / "toy-hoi" / "ground-truth" / "default").iterdir())
    metrics = RunDir(path).read_scores()["metrics"]
    assert metrics["rotation_error@v1"]["values"]["max"] == pytest.approx(0.0, abs=1e-6)  # rad, rounding
    # The true right wrist holds the handle (3 cm off the door) from frame T // 2 on, T = 8 … 11.
    expected = sum((t - t // 2) / t for t in (8, 9, 10, 11)) / 4
    contact = metrics["contact@v1"]["values"]
    assert contact["contact_ratio"] == pytest.approx(expected)
    assert contact["precision"] == pytest.approx(1.0) and contact["recall"] == pytest.approx(1.0)
    table = render_markdown(build_interaction_table([path], capabilities={"ground-truth": frozenset()}))
    row = next(line for line in table.splitlines() if line.startswith("| ground-truth"))
    assert "†" in row and "uses 3D ground truth" in table


def test_reference_rows_come_last_and_are_never_bold(tmp_path):
    out = tmp_path / "runs"
    for method, ablation in (("ground-truth", "default"), ("dummy-hoi", "exact"), ("dummy-hoi", "default")):
        assert main(["-q", "run", "-m", method, "-a", ablation, "-d", "toy-hoi", "--out", str(out)]) == 0
    table = build_articulation_table([out], paper=None)
    measured = [row for row in table.rows if row.measured]
    assert [row.labels[:2] for row in measured] == [
        ("dummy-hoi", "default"), ("dummy-hoi", "exact"), ("ground-truth", "default")
    ]  # fmt: skip
    assert not measured[-1].ranked and measured[-1].source.startswith("reference")
    text = render_markdown(table)
    lines = {line.split("|")[2].strip(): line for line in text.splitlines() if line.startswith("| ")}
    truth = next(line for line in text.splitlines() if line.startswith("| ground-truth"))
    # The exact dummy and the truth both score 0°: only the method's row is bold.
    assert "**" not in truth and "**" in lines["exact"] and "a reference, not a method" in text
