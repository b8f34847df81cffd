"""Our top-level `datasets/` folder must never shadow Hugging Face's `datasets` (transformers probes it)."""

import importlib.util
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_datasets_is_not_ours_in_this_process():
    spec = importlib.util.find_spec("datasets")
    if spec is not None and spec.origin:
        assert not Path(spec.origin).resolve().is_relative_to(REPO), spec.origin


def test_datasets_is_not_ours_from_another_folder(tmp_path):
    code = "import importlib.util as u; s = u.find_spec('datasets'); print(s.origin if s else None)"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    ).stdout
    assert str(REPO) not in out


def test_our_datasets_live_in_the_namespace():
    import arthoi_bench.datasets

    assert Path(arthoi_bench.datasets.__file__).resolve().parent == REPO / "datasets"
    for top in ("methods", "metrics", "reports"):
        assert importlib.util.find_spec(f"arthoi_bench.{top}") is not None
