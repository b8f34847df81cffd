"""Runs exactly the plugin example of docs/plugins.md through the CLI, installing nothing."""

import re
import subprocess
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "plugins.md"


def test_plugin_example_runs(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 1
    (tmp_path / "centroid_shift.py").write_text(blocks[0])
    env = {
        "ARTHOI_BENCH_PLUGINS": "centroid_shift:SPEC,arthoi_bench.testing:TOY_DATASET",
        "PYTHONPATH": str(tmp_path),
        "PATH": "/usr/bin:/bin",
    }
    base = [sys.executable, "-m", "arthoi_bench.cli.main", "-q"]
    out = subprocess.run(
        base + ["ls", "ablations", "--method", "centroid-shift"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "half" in out
    proc = subprocess.run(
        base
        + [
            "run",
            "--method",
            "centroid-shift",
            "--dataset",
            "toy",
            "--out",
            "runs",
            "--metrics",
            "rotation_error",
        ],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "4 samples run" in proc.stdout
    assert list((tmp_path / "runs" / "toy" / "centroid-shift" / "default").glob("*/scores.json"))
