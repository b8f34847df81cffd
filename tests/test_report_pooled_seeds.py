"""`report --pool-seeds`: runs that differ only in the method seed become one row, mean ± std over seeds."""

from __future__ import annotations

import numpy as np
import pytest

from arthoi_bench.cli.main import main
from arthoi_bench.reports.articulation import build_articulation_table, load_run_scores, seed_groups
from arthoi_bench.reports.tables import render_markdown


@pytest.fixture(autouse=True)
def toy_plugins(monkeypatch):
    monkeypatch.setenv("ARTHOI_BENCH_PLUGINS", "arthoi_bench.testing:PLUGINS")


def _runs(out, seeds=(0, 1, 2)):
    for seed in seeds:  # seeded noise on the door's angle: each seed scores differently
        noisy = ["-m", "dummy", "-d", "toy", "--seed", str(seed), "-o", "noise_deg=3", "--out", str(out)]
        assert main(["-q", "run", *noisy]) == 0
    assert main(["-q", "run", "-m", "dummy", "-a", "exact", "-d", "toy", "--out", str(out)]) == 0


def _rot_mean(path) -> float:
    return np.degrees(load_run_scores(path).metrics["rotation_error@v1"]["values"]["mean"])


def test_seeds_pool_into_one_row_with_the_std_over_seeds(tmp_path):
    out = tmp_path / "runs"
    _runs(out)
    separate = build_articulation_table([out], paper=None)
    assert len(separate.rows) == 4
    pooled = build_articulation_table([out], paper=None, pool_seeds=True)
    labels = [row.labels[1] for row in pooled.rows]
    assert labels == ["default (seeds 0, 1, 2)", "exact"]
    noisy = sorted((out / "toy" / "dummy" / "default").iterdir())
    means = [_rot_mean(path) for path in noisy]
    assert len(set(np.round(means, 6))) == 3  # the seeds differ, so the pool has a spread
    cell = pooled.rows[0].cell("rot_mean")
    assert cell.value == pytest.approx(np.mean(means)) and cell.std == pytest.approx(np.std(means))
    text = render_markdown(pooled)
    assert "± the population std over the seeds" in text
    assert "default (seeds 0, 1, 2)" in text


def test_a_single_seed_or_another_config_is_left_as_it_is(tmp_path):
    out = tmp_path / "runs"
    _runs(out, seeds=(4,))
    runs = [load_run_scores(path.parent) for path in sorted(out.rglob("scores.json"))]
    groups = seed_groups(runs)
    assert [len(group) for group in groups] == [1, 1]
    pooled = build_articulation_table([out], paper=None, pool_seeds=True)
    plain = build_articulation_table([out], paper=None)
    assert render_markdown(pooled) == render_markdown(plain)


def test_cli_flag_reaches_the_tables(tmp_path, capsys):
    out = tmp_path / "runs"
    _runs(out, seeds=(0, 1))
    assert main(["-q", "report", str(out), "--table", "articulation", "--no-html", "--pool-seeds",
                 "--out", str(tmp_path / "report")]) == 0  # fmt: skip
    assert "default (seeds 0, 1)" in capsys.readouterr().out
