"""`arthoi-bench eval` fills the interaction metrics for a run on a dataset with humans (toy fixture)."""

import pytest

from arthoi_bench.cli.main import main
from arthoi_bench.store import RunDir


@pytest.fixture(autouse=True)
def toy_plugins(monkeypatch):
    monkeypatch.setenv("ARTHOI_BENCH_PLUGINS", "arthoi_bench.testing:PLUGINS")


def test_eval_scores_a_human_run(tmp_path):
    out = tmp_path / "runs"
    assert (
        main(["-q", "run", "-m", "dummy-hoi", "-a", "exact", "-d", "toy-hoi", "--out", str(out), "--no-eval"])
        == 0
    )
    (path,) = list((out / "toy-hoi" / "dummy-hoi" / "exact").iterdir())
    assert main(["-q", "eval", str(path)]) == 0
    metrics = RunDir(path).read_scores()["metrics"]
    # The right wrist holds the handle (3 cm off the door) from frame T//2 on: T - T//2 of T frames.
    expected = sum((t - t // 2) / t for t in (8, 9, 10, 11)) / 4
    contact = metrics["contact@v1"]
    assert contact["status"] == "ok"
    assert contact["values"]["contact_ratio"] == pytest.approx(expected)
    assert contact["values"]["precision"] == pytest.approx(1.0) and contact["values"][
        "recall"
    ] == pytest.approx(1.0)
    assert metrics["rotation_error@v1"]["values"]["max"] == pytest.approx(0.0, abs=1e-6)
    assert metrics["foot_sliding@v1"]["values"]["foot_sliding"] == pytest.approx(0.0)  # feet never move
    if "penetration@v1" in metrics:
        assert metrics["penetration@v1"]["values"]["ratio"] == pytest.approx(0.0)


def test_interaction_metrics_are_not_applicable_without_a_human(tmp_path):
    out = tmp_path / "runs"
    assert main(["-q", "run", "-m", "dummy", "-d", "toy", "--out", str(out)]) == 0
    (path,) = list((out / "toy" / "dummy" / "default").iterdir())
    metrics = RunDir(path).read_scores()["metrics"]
    assert metrics["contact@v1"]["status"] == "not_applicable"
    assert "no human motion" in metrics["contact@v1"]["reason"]
