import json
import os
import signal
import subprocess
import sys
import time

import pytest

from arthoi_bench.cli.main import main
from arthoi_bench.store import RunDir

PLUGINS = {"ARTHOI_BENCH_PLUGINS": "arthoi_bench.testing:PLUGINS"}


@pytest.fixture(autouse=True)
def toy_plugins(monkeypatch):
    monkeypatch.setenv("ARTHOI_BENCH_PLUGINS", PLUGINS["ARTHOI_BENCH_PLUGINS"])


def _run(tmp_path, *extra):
    return main(
        [
            "-q",
            "run",
            "--method",
            "dummy",
            "--dataset",
            "toy",
            "--out",
            str(tmp_path / "runs"),
            "--metrics",
            "rotation_error",
            *extra,
        ]
    )


def _only_run(tmp_path) -> RunDir:
    (path,) = list((tmp_path / "runs" / "toy" / "dummy" / "default").iterdir())
    return RunDir(path)


def test_run_writes_the_store_layout(tmp_path):
    assert _run(tmp_path) == 0
    run = _only_run(tmp_path)
    assert run.path.name.startswith("cfg-")
    for name in ("config.yaml", "env.json", "scores.json", "log.txt", "metrics/rotation_error@v1.jsonl"):
        assert (run.path / name).is_file(), name
    assert run.result_ids() == ["toy-0", "toy-1", "toy-2", "toy-3"]
    scores = run.read_scores()
    assert scores["run"]["n_samples"] == 4
    # dummy answers half the toy door's schedule: error = half the GT angle, at most 30°.
    rot = scores["metrics"]["rotation_error@v1"]["values"]
    assert rot["max"] == pytest.approx(0.5 * 60 * 3.141592653589793 / 180, rel=1e-6)
    result = run.load_result("toy-0")
    assert result.diagnostics["saw_ground_truth"] is False  # the runner withheld it


def test_declared_ground_truth_is_all_a_method_gets(tmp_path):
    assert (
        main(["-q", "run", "-m", "dummy-depth", "-d", "toy", "--out", str(tmp_path / "runs"), "--no-eval"])
        == 0
    )
    (path,) = list((tmp_path / "runs" / "toy" / "dummy-depth" / "default").iterdir())
    result = RunDir(path).load_result("toy-0")
    assert result.diagnostics["ground_truth_fields"] == ["depth"]  # no transforms, labels or joints
    config = RunDir(path).read_config()
    assert config["identity"]["uses_ground_truth"] == ["depth"]


def test_rerun_skips_finished_samples_and_other_configs_get_other_folders(tmp_path):
    assert _run(tmp_path, "--samples", "2") == 0
    run = _only_run(tmp_path)
    mtime = (run.result_stem("toy-0").with_suffix(".npz")).stat().st_mtime_ns
    assert _run(tmp_path) == 0
    assert (run.result_stem("toy-0").with_suffix(".npz")).stat().st_mtime_ns == mtime
    assert run.result_ids() == ["toy-0", "toy-1", "toy-2", "toy-3"]
    assert _run(tmp_path, "-o", "angle_scale=0.9") == 0
    assert len(list(run.path.parent.iterdir())) == 2


def test_explicit_run_id_with_another_config_is_refused(tmp_path, capsys):
    assert _run(tmp_path, "--run-id", "mine") == 0
    before = (tmp_path / "runs/toy/dummy/default/mine/scores.json").read_text()
    assert _run(tmp_path, "--run-id", "mine", "-o", "angle_scale=0.1") == 2
    assert "holds results of another config" in capsys.readouterr().err
    assert (tmp_path / "runs/toy/dummy/default/mine/scores.json").read_text() == before


def test_corrupt_result_is_recomputed_not_scored(tmp_path):
    assert _run(tmp_path) == 0
    run = _only_run(tmp_path)
    good = run.read_scores()
    npz = run.result_stem("toy-1").with_suffix(".npz")
    npz.write_bytes(npz.read_bytes()[:100])
    assert _run(tmp_path) == 0
    assert run.read_scores()["metrics"] == good["metrics"]
    assert "recomputing toy-1" in (run.path / "log.txt").read_text()


def test_eval_rescoring_is_cached_and_equal(tmp_path):
    assert _run(tmp_path) == 0
    run = _only_run(tmp_path)
    first = run.read_scores()
    assert main(["-q", "eval", str(run.path), "--metrics", "rotation_error"]) == 0
    assert run.read_scores() == first
    # Scoring another metric later keeps the first one's scores.
    assert main(["-q", "eval", str(run.path), "--metrics", "axis_error"]) == 0
    assert set(run.read_scores()["metrics"]) == {"rotation_error@v1", "axis_error@v1"}


def test_interrupted_run_resumes_to_the_same_scores(tmp_path):
    env = {**os.environ, **PLUGINS}
    cmd = [
        sys.executable,
        "-m",
        "arthoi_bench.cli.main",
        "-q",
        "run",
        "--method",
        "dummy",
        "--dataset",
        "toy",
        "--metrics",
        "rotation_error",
        "-o",
        "noise_deg=2",
        "-o",
        "sleep_s=0.4",
    ]
    # An uninterrupted reference run.
    subprocess.run(cmd + ["--out", str(tmp_path / "ref")], env=env, check=True, capture_output=True)
    # Kill a second run after two samples are stored, then resume it.
    proc = subprocess.Popen(
        cmd + ["--out", str(tmp_path / "cut")], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    results = tmp_path / "cut"
    deadline = time.time() + 60
    while time.time() < deadline and len(list(results.rglob("results/*.json"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = list(results.rglob("results/*.json"))
    assert 2 <= len(done) < 4, "the kill should land mid-run"
    assert not list(results.rglob("scores.json"))
    subprocess.run(cmd + ["--out", str(tmp_path / "cut")], env=env, check=True, capture_output=True)
    (ref,) = list((tmp_path / "ref").rglob("scores.json"))
    (cut,) = list((tmp_path / "cut").rglob("scores.json"))
    assert json.loads(ref.read_text())["metrics"] == json.loads(cut.read_text())["metrics"]
    log = (cut.parent / "log.txt").read_text()
    assert log.count("done toy-0") == 1  # the finished sample was not recomputed


def test_a_run_folder_in_use_by_another_process_is_refused(tmp_path, capsys):
    assert _run(tmp_path) == 0
    run = _only_run(tmp_path)
    before = run.scores_path.read_text()
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD_LOCK, str(run.path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert _run(tmp_path) == 2
        err = capsys.readouterr().err
        assert f"is in use by pid {holder.pid}" in err and str(run.path) in err
        assert main(["-q", "eval", str(run.path)]) == 2
    finally:
        holder.kill()
        holder.wait()
    assert run.scores_path.read_text() == before
    assert _run(tmp_path) == 0  # released when its holder ended


def test_run_lock_is_exclusive_and_released(tmp_path):
    from arthoi_bench.api.errors import StoreError

    run = RunDir(tmp_path / "r")
    with run.lock():
        with pytest.raises(StoreError, match="in use by pid"):
            with run.lock():
                pass
    with run.lock():
        pass


_HOLD_LOCK = """
import sys, time
from pathlib import Path
from arthoi_bench.store import RunDir
with RunDir(Path(sys.argv[1])).lock():
    print("locked", flush=True)
    time.sleep(60)
"""
