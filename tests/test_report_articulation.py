"""The articulation report from fake run folders: golden Markdown / LaTeX / CSV, bold, versions, plot.

Golden files live in tests/golden/. After an intended change of the output, regenerate them with

    ARTHOI_UPDATE_GOLDEN=1 pytest tests/test_report_articulation.py

and review the diff before committing it.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from arthoi_bench.api import MetricRecord, UserError
from arthoi_bench.reports.articulation import build_articulation_table, build_report, find_run_dirs
from arthoi_bench.reports.paper_numbers import ARTICULATION, paper_table
from arthoi_bench.reports.plots import per_frame_rotation_error, plot_rotation_error_per_frame
from arthoi_bench.reports.tables import render_csv, render_latex, render_markdown

GOLDEN = Path(__file__).parent / "golden"
DEG = math.pi / 180.0


def _entry(metric, values, status="ok", reason="", n_ok=2, n_total=2, version=1, unit="rad"):
    return {
        "metric": metric,
        "version": version,
        "unit": unit,
        "higher_is_better": False,
        "params": {},
        "n_ok": n_ok if status == "ok" else 0,
        "n_total": n_total,
        "status": status,
        "reason": reason,
        "values": values if status == "ok" else {},
    }


def _rot(mean, max_, min_, median, std, **kw):
    values = {
        "mean": mean * DEG,
        "std": std * DEG,
        "max": max_ * DEG,
        "min": min_ * DEG,
        "median": median * DEG,
        "sample_mean": mean * DEG,
    }
    return _entry("rotation_error", values, **kw)


def _write_run(
    root: Path, method, ablation, run_id, metrics, uses=(), data_seed=0, n_samples=2, per_frame=None
) -> Path:
    run_dir = root / "synth-artic" / method / ablation / run_id
    (run_dir / "metrics").mkdir(parents=True)
    run = {
        "dataset": "synth-artic",
        "dataset_version": "1",
        "data_seed": data_seed,
        "method": method,
        "ablation": ablation,
        "run_id": run_id,
        "n_samples": n_samples,
        "samples": [f"s{i}" for i in range(n_samples)],
        "uses_ground_truth": list(uses),
        "method_kind": "baseline" if uses else "method",
    }
    scores = {"run": run, "metrics": {f"{e['metric']}@v{e['version']}": e for e in metrics}}
    (run_dir / "scores.json").write_text(json.dumps(scores, indent=2))
    if per_frame is not None:  # sample id → (T-1,) errors in degrees of one part
        lines = []
        for sample_id, errors in per_frame.items():
            rad = [e * DEG for e in errors]
            record = MetricRecord(
                "rotation_error",
                1,
                sample_id,
                {},
                {"mean": float(np.mean(rad))},
                {"rot_err": rad, "frame": list(range(1, len(rad) + 1)), "part": [1] * len(rad)},
            )
            lines.append(json.dumps({**record.to_json(), "result_digest": "x"}))
        (run_dir / "metrics" / "rotation_error@v1.jsonl").write_text("\n".join(lines) + "\n")
    return run_dir


@pytest.fixture
def runs(tmp_path) -> Path:
    """Three fake runs: an oracle baseline (3D GT), ArtHOI, and a static baseline on another data seed."""
    root = tmp_path / "runs"
    axis = {"axis_angle": 1.5 * DEG, "axis_distance": 0.012, "type_accuracy": 1.0}
    _write_run(
        root,
        "oracle-3d",
        "default",
        "cfg-0a0a0a0a",
        uses=("depth", "part_masks"),
        metrics=[
            _rot(2.0, 6.5, 0.7, 1.5, 1.2),
            _entry("axis_error", axis, unit="mixed"),
            _entry(
                "translation_error",
                {"mean": 0.004, "std": 0.001, "max": 0.01, "min": 0.0, "median": 0.003, "sample_mean": 0.004},
                n_ok=1,
                unit="m",
            ),
        ],
        per_frame={"s0": [1.0, 2.0, 3.0], "s1": [3.0, 4.0, 5.0]},
    )
    _write_run(
        root,
        "arthoi",
        "full",
        "cfg-1b1b1b1b",
        metrics=[
            _rot(4.25, 12.0, 0.9, 3.0, 2.5),
            _entry(
                "axis_error",
                {"axis_angle": 3.0 * DEG, "axis_distance": None, "type_accuracy": 0.5},
                unit="mixed",
            ),
            _entry(
                "translation_error",
                {},
                status="not_applicable",
                reason="sample has no prismatic part",
                unit="m",
            ),
        ],
        per_frame={"s0": [2.0, 6.0], "s1": [4.0, 8.0, 12.0]},
    )
    _write_run(
        root,
        "static",
        "default",
        "cfg-2c2c2c2c",
        data_seed=7,
        n_samples=3,
        metrics=[
            _rot(40.0, 90.0, 0.9, 45.0, 25.0, n_total=3, n_ok=3),
            _entry(
                "axis_error",
                {},
                status="not_applicable",
                reason="method gives no joint estimate",
                n_total=3,
                unit="mixed",
            ),
        ],
    )
    return root


def _check_golden(name: str, text: str) -> None:
    path = GOLDEN / name
    if os.environ.get("ARTHOI_UPDATE_GOLDEN") == "1":
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        return
    assert path.is_file(), f"{path} is missing; create it with ARTHOI_UPDATE_GOLDEN=1 and review it"
    assert text == path.read_text(encoding="utf-8"), f"{name} differs from its golden file"


@pytest.mark.parametrize(
    ("name", "render"),
    [
        ("articulation.md", render_markdown),
        ("articulation.tex", render_latex),
        ("articulation.csv", render_csv),
    ],
)
def test_renderings_match_golden_files(runs, name, render):
    _check_golden(name, render(build_articulation_table([runs])))


def test_rows_are_sorted_and_labelled(runs):
    table = build_articulation_table([runs])
    labels = [row.labels for row in table.rows]
    assert labels[:3] == [
        ("arthoi", "full", "synth-artic", "2"),
        ("oracle-3d", "default", "synth-artic", "2"),
        ("static", "default", "synth-artic (seed 7)", "3"),
    ]
    assert [row.labels[0] for row in table.rows[3:]] == ["D3D-HOI", "3DADN", "ArtHOI"]
    assert all(
        row.labels[2] == "reported in paper (ArtGS renders)" and not row.measured for row in table.rows[3:]
    )
    assert (
        table.rows[1].markers == ("dag",)
        and table.markers["dag"] == "uses 3D ground truth: depth, part_masks"
    )
    assert [c.key for c in table.columns] == [
        "rot_mean",
        "rot_max",
        "rot_min",
        "rot_median",
        "rot_std",
        "axis_angle",
        "axis_distance",
        "type_accuracy",
        "trans_mean",
    ]
    # SI → display happened once: 0.012 m → 1.2 cm, ratio 0.5 → 50 %.
    assert table.rows[1].cell("axis_distance").value == pytest.approx(1.2)
    assert table.rows[0].cell("type_accuracy").value == pytest.approx(50.0)


def test_bold_goes_to_the_best_measured_value_only(runs):
    md = render_markdown(build_articulation_table([runs]))
    lines = md.splitlines()
    oracle = next(line for line in lines if line.startswith("| oracle-3d"))
    assert "**2.00**" in oracle and "**6.50**" in oracle
    # Rot min: the paper's 0.58 is lower than every measured value, yet the measured best (0.70) is bold.
    assert "**0.70**" in oracle and "**0.58**" not in md and "0.58" in md
    assert not any("**" in line for line in lines if "reported in paper" in line)
    assert "**4.25**" not in md and "**0.90**" not in md  # worse (and tied worse) values stay plain
    assert "**100.0**" in oracle and "**50.0**" not in md  # Type acc. is higher-is-better
    assert "**1.20**" not in md  # Axis dist. has one measured value: no comparison, no bold
    latex = render_latex(build_articulation_table([runs]))
    assert r"\textbf{2.00}" in latex and r"\textbf{0.58}" not in latex


def test_not_applicable_prints_na_with_the_reason(runs):
    md = render_markdown(build_articulation_table([runs]))
    static = next(line for line in md.splitlines() if line.startswith("| static"))
    assert "n/a<sup>" in static
    assert "axis_error: method gives no joint estimate" in md
    assert "translation_error: not computed for this run" in md
    assert "translation_error: scored on 1 of 2 samples" in md


def test_mixed_versions_are_refused_and_can_be_pinned(runs):
    _write_run(runs, "arthoi", "no_La", "cfg-3d3d3d3d", metrics=[_rot(5.0, 9.0, 1.0, 4.0, 2.0, version=2)])
    with pytest.raises(UserError, match="mix versions of metric 'rotation_error'"):
        build_articulation_table([runs])
    table = build_articulation_table([runs], metric_versions={"rotation_error": 1})
    no_la = next(row for row in table.rows if row.labels[1] == "no_La")
    assert no_la.cell("rot_mean").value is None and "run has v2 only" in no_la.cell("rot_mean").note


def test_run_discovery_and_errors(runs, tmp_path):
    assert len(find_run_dirs([runs])) == 3
    one = runs / "synth-artic" / "arthoi" / "full" / "cfg-1b1b1b1b"
    assert find_run_dirs([one, one, runs / "synth-artic" / "arthoi"]) == [one.resolve()]
    with pytest.raises(UserError, match="no scores.json"):
        find_run_dirs(
            [tmp_path / "runs" / "synth-artic" / "oracle-3d" / "default" / "cfg-0a0a0a0a" / "metrics"]
        )
    with pytest.raises(UserError, match="no such run folder"):
        find_run_dirs([tmp_path / "missing"])
    (one / "scores.json").write_text('{"run": {"dataset": "d"}, "metrics": {}}')
    with pytest.raises(UserError, match="run.method"):
        build_articulation_table([one])


def test_paper_numbers_are_the_papers_table_3():
    assert paper_table("articulation") is ARTICULATION
    assert ARTICULATION.tex_label == "tab:articulation_metrics" and ARTICULATION.number == 3
    assert [
        (r.method, r.values["rot_mean"], r.values["rot_max"], r.values["rot_min"]) for r in ARTICULATION.rows
    ] == [("D3D-HOI", 25.13, 57.29, 8.21), ("3DADN", 21.17, 55.21, 5.62), ("ArtHOI", 6.71, 21.41, 0.58)]
    tex = Path("/work/shared/paper/arthoi-paper.tex")
    if tex.is_file():  # cross-check against the source when it is at hand
        text = tex.read_text(encoding="utf-8")
        assert r"\label{tab:articulation_metrics}" in text and "25.13 & 57.29 & 8.21" in text
    with pytest.raises(UserError, match="known"):
        paper_table("nope")


def test_ablation_table_lists_the_methods_ablations_and_the_papers_table_6(runs):
    from arthoi_bench.reports.articulation import build_ablation_table
    from arthoi_bench.reports.paper_numbers import ABLATION

    table = build_ablation_table([runs])
    measured = [r for r in table.rows if r.measured]
    assert measured and all(r.labels[0] == "arthoi" for r in measured)
    keys = ["xclip", "foot_sliding", "contact", "rot_mean", "rot_max", "rot_min"]
    assert [c.key for c in table.columns] == keys
    paper_rows = [r for r in table.rows if not r.measured]
    assert [r.labels[0] for r in paper_rows] == ["Joint Opt.", "w/o L_a", "w/o L_k", "w/o L_s", "Full Model"]
    assert all(r.source == "reported in paper" for r in paper_rows)
    _check_golden("ablation.md", render_markdown(table))
    assert ABLATION.number == 6 and paper_table("ablation") is ABLATION
    tex = Path("/work/shared/paper/arthoi-paper.tex")
    if tex.is_file():
        text = tex.read_text(encoding="utf-8")
        for row in ABLATION.rows:
            v = row.values
            printed = f"{v['xclip']:.3f} & {v['foot_sliding']:.2f} & {v['contact']:.2f}"
            assert printed in text.replace(r"\bf ", ""), row.method
    with pytest.raises(UserError, match="no runs of method 'nope'"):
        build_ablation_table([runs], method="nope")


def test_per_frame_curve_averages_samples_at_each_frame(runs):
    frames, mean, std = per_frame_rotation_error(runs / "synth-artic" / "arthoi" / "full" / "cfg-1b1b1b1b", 1)
    assert frames.tolist() == [1, 2, 3]
    np.testing.assert_allclose(mean / DEG, [3.0, 7.0, 12.0])
    np.testing.assert_allclose(std / DEG, [1.0, 1.0, 0.0])


def test_plot_is_written_with_fixed_size_and_content(runs, tmp_path):
    from matplotlib.image import imread

    path = plot_rotation_error_per_frame([runs], tmp_path / "plot.png")
    image = imread(path)
    assert image.shape[:2] == (450, 800)
    assert image[..., :3].std() > 0.05 and (image[..., :3] < 0.9).mean() > 0.01  # not blank
    again = plot_rotation_error_per_frame([runs], tmp_path / "plot2.png")
    assert path.read_bytes() == again.read_bytes()  # deterministic bytes
    assert b"Software" not in path.read_bytes()


def test_build_report_writes_every_format(runs, tmp_path):
    out = tmp_path / "report"
    texts = build_report([runs], out)
    assert sorted(p.name for p in out.iterdir()) == [
        "ablation.csv",
        "ablation.md",
        "ablation.tex",
        "articulation.csv",
        "articulation.md",
        "articulation.tex",
        "rotation_error_per_frame.png",
    ]
    for fmt, suffix in (("md", "md"), ("latex", "tex"), ("csv", "csv")):
        both = (out / f"articulation.{suffix}").read_text(encoding="utf-8") + "\n"
        both += (out / f"ablation.{suffix}").read_text(encoding="utf-8")
        assert both == texts[fmt]
    with pytest.raises(UserError, match="unknown report formats"):
        build_report([runs], out, formats=("html",))


def test_real_metric_records_flow_into_table_and_plot(
    tmp_path, toy_part, make_articulated_sample, make_articulated_result
):
    """Records made by the metric itself (not hand-written JSON) feed the table and the per-frame curve."""
    from arthoi_bench.metrics.articulation import ROTATION_ERROR
    from arthoi_bench.store import RunDir

    angles = np.linspace(0.0, 90.0, 4) * DEG
    samples = [
        make_articulated_sample(
            [toy_part(), toy_part("revolute", angles * s, (0.0, 0.0, 1.0))], 4, sample_id=f"door-{i}"
        )
        for i, s in enumerate((1.0, 0.5))
    ]
    records = [
        ROTATION_ERROR.evaluate(
            make_articulated_result(s, np.broadcast_to(np.eye(4), (1, 4, 4, 4)), np.zeros(16)), s, {}
        )
        for s in samples
    ]
    run_dir = _write_run(
        tmp_path / "runs",
        "static",
        "default",
        "cfg-0",
        metrics=[_entry("rotation_error", ROTATION_ERROR.aggregate(records))],
    )
    RunDir(run_dir).write_metric_records(ROTATION_ERROR.key, [(r, "digest") for r in records])
    table = build_articulation_table([run_dir], paper=None)
    # The static result errs by the GT angles: door-0 30/60/90°, door-1 15/30/45°, pooled mean 45°.
    assert table.rows[0].cell("rot_mean").value == pytest.approx(45.0)
    assert table.rows[0].cell("rot_max").value == pytest.approx(90.0)
    frames, mean, _ = per_frame_rotation_error(run_dir, 1)
    assert frames.tolist() == [1, 2, 3]
    np.testing.assert_allclose(mean / DEG, [22.5, 45.0, 67.5])
