"""End to end: real tiny runs → `report --table all` → report.html checked in headless Chromium; study page.

Chromium is Debian's `chromium` package (`apt-get install -y chromium`); without /usr/bin/chromium the
browser checks skip.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest

from arthoi_bench.cli.main import main

CHROMIUM = Path("/usr/bin/chromium")
needs_chromium = pytest.mark.skipif(
    not CHROMIUM.is_file(), reason="headless Chromium not installed (apt-get install -y chromium)"
)
METRICS = "contact,penetration,smoothness,foot_sliding,rotation_error"


def dump_dom(url: str, profile: Path) -> str:
    """The DOM after the page's scripts ran (Chromium --dump-dom, 5 s of virtual time)."""
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
           "--virtual-time-budget=5000", "--dump-dom", url]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=True).stdout


@pytest.fixture(scope="module")
def exported_runs(tmp_path_factory, monkeypatch_module):
    """Two dummy-hoi runs (default, exact) on one toy-hoi sample, scored and exported."""
    root = tmp_path_factory.mktemp("e2e") / "runs"
    for ablation in ("default", "exact"):
        args = ["-q", "run", "-m", "dummy-hoi", "-a", ablation, "-d", "toy-hoi", "--samples", "1",
                "--out", str(root), "--metrics", METRICS]  # fmt: skip
        assert main(args) == 0
    runs = sorted(root.glob("toy-hoi/dummy-hoi/*/cfg-*"))
    for run in runs:
        assert main(["-q", "export", str(run), "--frames", "0"]) == 0
    return root, runs


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ARTHOI_BENCH_PLUGINS", "arthoi_bench.testing:PLUGINS")
        yield patch


def test_report_all_writes_tables_figures_and_page(exported_runs, capsys):
    root, _ = exported_runs
    out = root.parent / "report"
    assert main(["report", str(root), "--table", "all", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "**Interaction quality**" in printed and "**Comparison of capabilities**" in printed
    for name in ("capabilities", "interaction", "articulation", "rigid", "ablation", "human"):
        assert all((out / f"{name}.{ext}").is_file() for ext in ("md", "tex", "csv"))
    interaction = (out / "interaction.md").read_text(encoding="utf-8")
    assert "| dummy-hoi | exact | toy-hoi | 1 | ✗ |" in interaction
    assert (out / "videos" / "toy-hoi-0.input.mp4").is_file()
    page = (out / "report.html").read_text(encoding="utf-8")
    assert page.count("data:video/mp4;base64,") == 3 and "video missing" not in page
    assert "http://" not in page and "https://" not in page  # nothing fetched from the network
    # Legacy mode (no --table) still writes what it always did.
    legacy = root.parent / "legacy"
    assert main(["report", str(root), "--out", str(legacy)]) == 0
    names = sorted(p.name for p in legacy.iterdir())
    assert names[:3] == ["articulation.csv", "articulation.md", "articulation.tex"]


@needs_chromium
def test_report_page_in_headless_chromium(exported_runs, tmp_path):
    root, _ = exported_runs
    out = root.parent / "report-chromium"
    assert main(["-q", "report", str(root), "--table", "all", "--out", str(out)]) == 0
    dom = dump_dom((out / "report.html").as_uri(), tmp_path / "profile")
    assert dom.count("<table>") == 6
    assert re.search(r'<tr class="reported" data-source="reported in paper"', dom)
    assert dom.count("<video") == 3 and dom.count("<img") == 4
    assert 'data-videos-loaded="3"' in dom  # every embedded MP4 decoded far enough to know its size


@needs_chromium
def test_study_page_saves_answers_that_score(exported_runs, tmp_path):
    _, (run_default, run_exact) = exported_runs
    study = tmp_path / "study"
    assert main(["study", "make", str(run_exact), str(run_default), "--out", str(study)]) == 0
    dom = dump_dom((study / "study.html").as_uri() + "#selftest", tmp_path / "profile")
    saved = re.search(r'<pre id="selftest">(.*?)</pre>', dom, re.S).group(1)
    answers = json.loads(saved.replace("&quot;", '"'))
    assert answers["participant"] == "selftest" and set(answers["answers"]) == {"t01"}
    (study / "answers" / "selftest.json").write_text(json.dumps(answers))
    key = json.loads((study / "key.json").read_text())
    expected = "100.00" if key["trials"][0]["left"] == "A" else "0.00"  # the page answered "left" everywhere
    assert main(["study", "score", str(study), "--out", str(tmp_path / "table")]) == 0
    md = (tmp_path / "table" / "user_study.md").read_text(encoding="utf-8")
    assert f"| measured | 1 | 1 | {expected} | {expected} | {expected} | {expected} |" in md
