"""Report figures: fixed size, a few pixel statistics, deterministic bytes, PDF beside PNG."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from arthoi_bench.api import UserError
from arthoi_bench.reports.articulation import find_run_dirs, load_run_scores
from arthoi_bench.reports.figures import (
    _intervals,
    contact_series,
    penetration_depths,
    plot_ablation_bars,
    plot_contact_timelines,
    plot_penetration_histogram,
    save_figure,
)
from arthoi_bench.reports.tables import Cell, Column, Row, Table

# tests/ is no package: borrow the fake-run fixture of test_report_tables.py by loading that file.
_spec = importlib.util.spec_from_file_location(
    "report_tables_test", Path(__file__).with_name("test_report_tables.py")
)
_tables_test = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_tables_test)
hoi_runs = _tables_test.hoi_runs  # the same fake run folders


def _runs(root):
    return [load_run_scores(p) for p in find_run_dirs([root])]


def _image(path):
    from matplotlib.image import imread

    return imread(path)[..., :3]


def test_series_read_from_records(hoi_runs):
    runs = _runs(hoi_runs)
    arthoi = next(r for r in runs if r.run["method"] == "arthoi" and r.run["dataset"] == "synth-hoi")
    assert {k: v.tolist() for k, v in contact_series(arthoi, 1).items()} == {"s0": [False, True, True, False]}
    depths, n_frames = penetration_depths(arthoi, 1)
    assert sorted(depths.tolist()) == [0.01, 0.02, 0.03] and n_frames == 6  # stray sample left out
    assert _intervals(np.array([1, 1, 0, 1, 0, 0, 1], bool)) == [(0, 2), (3, 1), (6, 1)]


def test_contact_timeline_size_pixels_and_determinism(hoi_runs, tmp_path):
    runs = _runs(hoi_runs)
    gt = {"s0": np.array([False, False, True, True])}
    path = plot_contact_timelines(runs, tmp_path / "c.png", 1, gt)
    image = _image(path)
    assert image.shape[1] == 800 and 250 <= image.shape[0] <= 1200
    # Bars: black GT (frames 2-3) and the C0 blue of the first run (frames 1-2).
    assert (image.sum(axis=2) < 0.05).mean() > 0.005
    blue = (np.abs(image - np.array([0x1F, 0x77, 0xB4]) / 255).sum(axis=2) < 0.05).mean()
    assert blue > 0.005
    again = plot_contact_timelines(runs, tmp_path / "c2.png", 1, gt)
    assert path.read_bytes() == again.read_bytes() and b"Software" not in path.read_bytes()


def test_penetration_histogram_and_pdf(hoi_runs, tmp_path):
    runs = _runs(hoi_runs)
    path = plot_penetration_histogram(runs, tmp_path / "p.png", also=("pdf",))
    image = _image(path)
    assert image.shape[:2] == (450, 800) and image.std() > 0.05
    pdf = tmp_path / "p.pdf"
    assert pdf.read_bytes().startswith(b"%PDF") and b"CreationDate" not in pdf.read_bytes()
    plot_penetration_histogram(runs, tmp_path / "q.png", also=("pdf",))
    assert (tmp_path / "q.pdf").read_bytes() == pdf.read_bytes()


def test_ablation_bars_from_the_table(tmp_path):
    table = Table("ab", ("Method", "Ablation", "Dataset", "N"),
                  (Column("contact", "Contact", "%", "up"), Column("rot", "Rot", "deg", "down")),
                  (Row(("arthoi", "full", "d", "2"), {"contact": Cell(70.0, std=5.0), "rot": Cell(3.0)},
                       True),
                   Row(("arthoi", "no_Lk", "d", "2"), {"contact": Cell(35.0), "rot": Cell(None, "x")}, True),
                   Row(("Full", "", "paper", ""), {"contact": Cell(75.0)}, False)))  # fmt: skip
    path = plot_ablation_bars(table, tmp_path / "a.png")
    image = _image(path)
    assert image.shape[1] == 800 and (image < 0.9).mean() > 0.01
    empty = plot_ablation_bars(Table("e", ("M",), (), ()), tmp_path / "e.png")
    assert _image(empty).mean() > 0.97  # a nearly white "no measured values" page


def test_unknown_figure_format_is_refused(tmp_path):
    from matplotlib.figure import Figure

    with pytest.raises(UserError, match="figures are written as png, pdf"):
        save_figure(Figure(), tmp_path / "x.svg")
