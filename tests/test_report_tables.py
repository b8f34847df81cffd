"""Paper tables beyond articulation: capabilities, interaction, rigid, user study; ± std; all-table report.

Golden files live in tests/golden/report_*. After an intended change of the output, regenerate them with

    ARTHOI_UPDATE_GOLDEN=1 pytest tests/test_report_tables.py tests/test_report_study.py

and review the diff before committing it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from arthoi_bench import registry
from arthoi_bench.api import MetricRecord, UserError
from arthoi_bench.reports.capabilities import build_capability_table
from arthoi_bench.reports.interaction import build_interaction_table, build_rigid_table
from arthoi_bench.reports.paper_numbers import CAPABILITIES, INTERACTION, RIGID, USER_STUDY, paper_table
from arthoi_bench.reports.report import TABLES, build_tables_report, parse_tables, select_runs
from arthoi_bench.reports.tables import Cell, Column, Row, Table, render_csv, render_latex, render_markdown
from arthoi_bench.testing import DUMMY_DEPTH_METHOD, DUMMY_METHOD

GOLDEN = Path(__file__).parent / "golden"
PAPER_TEX = Path("/work/shared/paper/arthoi-paper.tex")
RENDER = {"md": render_markdown, "tex": render_latex, "csv": render_csv}


def check_golden(name: str, text: str) -> None:
    path = GOLDEN / name
    if os.environ.get("ARTHOI_UPDATE_GOLDEN") == "1":
        path.write_text(text, encoding="utf-8")
    assert path.is_file(), f"{path} is missing; create it with ARTHOI_UPDATE_GOLDEN=1 and review it"
    assert text == path.read_text(encoding="utf-8"), f"{name} differs from its golden file"


def _entry(metric, values, unit="ratio", status="ok", reason="", n_ok=None, n_total=3):
    return {"metric": metric, "version": 1, "unit": unit, "higher_is_better": False, "params": {},
            "n_ok": n_total if n_ok is None else n_ok, "n_total": n_total, "status": status,
            "reason": reason, "values": values if status == "ok" else {}}  # fmt: skip


def write_hoi_run(root: Path, method: str, ablation: str, dataset: str, per_sample: dict, run_id="cfg-1",
                  per_frame: dict | None = None) -> Path:  # fmt: skip
    """A run folder whose scores are the means of ``per_sample`` (metric → key → values per sample)."""
    samples = [f"s{i}" for i in range(len(next(iter(next(iter(per_sample.values())).values()))))]
    run_dir = root / dataset / method / ablation / run_id
    (run_dir / "metrics").mkdir(parents=True)
    entries = {}
    for metric, by_key in per_sample.items():
        lines = []
        for i, sample_id in enumerate(samples):
            values = {key: series[i] for key, series in by_key.items()}
            frames = (per_frame or {}).get(metric, {}).get(sample_id, {})
            record = MetricRecord(metric, 1, sample_id, {}, values, frames)
            lines.append(json.dumps({**record.to_json(), "result_digest": "x"}))
        # A record of a sample outside the run's list must not enter the std.
        stray = MetricRecord(metric, 1, "zz-other", {}, {k: 1e3 for k in by_key})
        lines.append(json.dumps({**stray.to_json(), "result_digest": "x"}))
        (run_dir / "metrics" / f"{metric}@v1.jsonl").write_text("\n".join(lines) + "\n")
        entries[f"{metric}@v1"] = _entry(metric, {k: float(np.mean(v)) for k, v in by_key.items()},
                                         n_total=len(samples))  # fmt: skip
    run = {"dataset": dataset, "data_seed": 0, "method": method, "ablation": ablation, "run_id": run_id,
           "n_samples": len(samples), "samples": samples, "uses_ground_truth": []}  # fmt: skip
    (run_dir / "scores.json").write_text(json.dumps({"run": run, "metrics": entries}))
    return run_dir


@pytest.fixture
def hoi_runs(tmp_path) -> Path:
    root = tmp_path / "runs"
    write_hoi_run(root, "arthoi", "full", "synth-hoi", {
        "smoothness": {"speed_std": [0.8, 1.0, 1.2]},
        "foot_sliding": {"foot_sliding": [0.002, 0.004, 0.003]},
        "contact": {"contact_ratio": [0.5, 0.7, 0.9]},
        "penetration": {"ratio": [0.001, 0.003, 0.002]},
        "human_joint_error": {"mpjpe": [0.08, 0.09, 0.10], "hand_jpe": [0.1, 0.1, 0.1],
                              "hand_jpe_contact": [0.12, 0.1, 0.08], "root_error": [0.05, 0.05, 0.05]},
    }, per_frame={"contact": {"s0": {"contact": [0.0, 1.0, 1.0, 0.0]}},
                  "penetration": {"s0": {"max_depth": [0.0, 0.01, 0.03, 0.0]},
                                  "s1": {"max_depth": [0.02, 0.0]}}})  # fmt: skip
    write_hoi_run(root, "static", "default", "synth-hoi", {
        "smoothness": {"speed_std": [0.0, 0.0, 0.0]},
        "foot_sliding": {"foot_sliding": [0.0, 0.0, 0.0]},
        "contact": {"contact_ratio": [0.1, 0.2, 0.3]},
        "penetration": {"ratio": [0.01, 0.02, 0.03]},
    })  # fmt: skip
    write_hoi_run(root, "arthoi", "full", "synth-rigid", {
        "foot_sliding": {"foot_sliding": [0.001, 0.003]},
        "contact": {"contact_ratio": [0.6, 0.8]},
        "penetration": {"ratio": [0.0005, 0.0015]},
    }, run_id="cfg-2")  # fmt: skip
    return root


CAPS = {"arthoi": frozenset({"HOI", "RGB", "Art", "Phy", "ZS"}), "static": frozenset()}


def _hoi_table(root: Path) -> Table:
    runs = [root / "synth-hoi" / m / a / "cfg-1" for m, a in (("arthoi", "full"), ("static", "default"))]
    return build_interaction_table(runs, capabilities=CAPS)


def test_interaction_table_known_values_and_std(hoi_runs):
    table = _hoi_table(hoi_runs)
    assert [c.key for c in table.columns] == [
        "zero_shot", "xclip", "smoothness", "foot_sliding", "contact", "penetration",
    ]  # the paper's column order  # fmt: skip
    arthoi = table.rows[0]
    assert arthoi.labels == ("arthoi", "full", "synth-hoi", "3")
    assert arthoi.cell("zero_shot").value == 1.0 and table.rows[1].cell("zero_shot").value == 0.0
    contact = arthoi.cell("contact")  # per-sample 50/70/90 %: mean 70, population std sqrt(800/3)
    assert contact.value == pytest.approx(70.0) and contact.std == pytest.approx(np.sqrt(800 / 3))
    assert arthoi.cell("foot_sliding").value == pytest.approx(0.3)  # m → cm once
    assert arthoi.cell("xclip").value is None and "not computed" in arthoi.cell("xclip").note
    paper = [r for r in table.rows if not r.measured]
    assert [r.labels[0] for r in paper] == ["TRUMANS", "LINGO", "CHOIS", "ZeroHSI", "ArtHOI"]
    assert all(r.source == "reported in paper" for r in paper)


@pytest.mark.parametrize("fmt", ["md", "tex", "csv"])
def test_interaction_table_golden(hoi_runs, fmt):
    check_golden(f"report_interaction.{fmt}", RENDER[fmt](_hoi_table(hoi_runs)))


def test_interaction_bold_is_measured_only_and_std_printed(hoi_runs):
    md = render_markdown(_hoi_table(hoi_runs))
    arthoi = next(line for line in md.splitlines() if line.startswith("| arthoi"))
    assert "**70.00** ± 16.33" in arthoi  # higher contact wins; ± std after the bold mean
    assert "**0.20** ± 0.08" in arthoi  # penetration: lower wins
    assert not any("**" in line for line in md.splitlines() if "reported in paper" in line)
    tex = render_latex(_hoi_table(hoi_runs))
    assert r"\textbf{70.00} $\pm$ 16.33" in tex and r"\checkmark{}" in tex and r"$\times$" in tex
    csv = render_csv(_hoi_table(hoi_runs)).splitlines()
    assert "contact_pct,contact_pct_std" in csv[0]
    assert csv[1].startswith("arthoi,full,synth-hoi,3,measured,1,,")


@pytest.mark.parametrize("fmt", ["md", "tex", "csv"])
def test_rigid_table_golden(hoi_runs, fmt):
    table = build_rigid_table([hoi_runs / "synth-rigid" / "arthoi" / "full" / "cfg-2"])
    assert [c.key for c in table.columns] == ["foot_sliding", "contact", "penetration"]
    assert [r.labels[0] for r in table.rows if not r.measured] == ["SAM3D+FP", "ZeroHSI", "ArtHOI"]
    check_golden(f"report_rigid.{fmt}", RENDER[fmt](table))


def _caps_table() -> Table:
    import dataclasses

    full = dataclasses.replace(DUMMY_METHOD, name="toy-full", capabilities=frozenset({"HOI", "Art", "ZS"}))
    return build_capability_table([DUMMY_METHOD, DUMMY_DEPTH_METHOD, full])


@pytest.mark.parametrize("fmt", ["md", "tex", "csv"])
def test_capability_table_golden(fmt):
    check_golden(f"report_capabilities.{fmt}", RENDER[fmt](_caps_table()))


def test_capability_table_from_specs_and_registry():
    table = _caps_table()
    full = next(r for r in table.rows if r.labels[0] == "toy-full")
    assert [full.cell(k).value for k in ("hoi", "rgb", "art", "phy", "zs")] == [1.0, 0.0, 1.0, 0.0, 1.0]
    depth = next(r for r in table.rows if r.labels[0] == "dummy-depth")
    assert depth.markers == ("dag",) and "depth" in table.markers["dag"]
    md = render_markdown(table)
    assert "| toy-full | baseline | registry (declared) | ✓ | ✗ | ✓ | ✗ | ✓ |" in md
    assert "| ArtHOI | – | reported in paper (the paper's Table 1) | ✓ | ✓ | ✓ | ✓ | ✓ |" in md
    # Default: every registered method, in name order, before the paper's ten rows.
    default = build_capability_table()
    names = [r.labels[0] for r in default.rows if r.measured]
    assert names == registry.names("methods") and "arthoi" in names
    arthoi = next(r for r in default.rows if r.labels[0] == "arthoi")
    assert all(arthoi.cell(k).value == 1.0 for k in ("hoi", "rgb", "art", "phy", "zs"))
    assert len([r for r in default.rows if not r.measured]) == 10


def test_paper_numbers_match_the_tex():
    keys = ("capabilities", "interaction", "rigid", "user_study")
    assert [paper_table(k).number for k in keys] == [1, 2, 4, 5]
    if not PAPER_TEX.is_file():
        pytest.skip("the paper's .tex is not at hand")
    text = PAPER_TEX.read_text(encoding="utf-8").replace(r"\textbf{", "").replace("}%", "")
    for table in (INTERACTION, RIGID, USER_STUDY, CAPABILITIES):
        assert rf"\label{{{table.tex_label}}}" in text
    for row in INTERACTION.rows:
        v = row.values
        printed = (f"{v['xclip']:.3f} & {v['smoothness']:.2f} & {v['foot_sliding']:.2f} & "
                   f"{v['contact']:.2f} & {v['penetration']:.2f}")  # fmt: skip
        assert printed in text.replace("}", ""), row.method
    for row in RIGID.rows:
        v = row.values
        printed = f"{v['foot_sliding']:.2f} & {v['contact']:.2f} & {v['penetration']:.2f}"
        assert printed in text.replace("}", ""), row.method
    for row in USER_STUDY.rows:
        v = row.values
        printed = f"{v['realism']:.2f}\\% & {v['contact_quality']:.2f}\\% & {v['smoothness']:.2f}\\% & "
        assert printed + f"{v['overall']:.2f}\\%" in text, row.method
    # Table 1: count the ✓ (2713) per row of the paper against ours.
    block = text[text.index(r"\label{tab:method-comparison}"):text.index(r"\end{tabular}")]
    marks = [m for m in block.split("usym{")[1:]]
    ours = [int(r.values[k]) for r in CAPABILITIES.rows for k in ("hoi", "rgb", "art", "phy", "zs")]
    assert [1 if m.startswith("2713") else 0 for m in marks] == ours


def test_human_table_has_the_joint_errors_in_cm_and_no_paper_rows(hoi_runs):
    from arthoi_bench.reports.interaction import build_human_table

    table = build_human_table([hoi_runs / "synth-hoi" / "arthoi" / "full" / "cfg-1"])
    keys = ["mpjpe", "hand_jpe", "hand_jpe_contact", "root_error", "contact"]
    assert [c.key for c in table.columns] == keys
    (row,) = table.rows
    assert row.measured and row.labels == ("arthoi", "full", "synth-hoi", "3")
    mpjpe = row.cell("mpjpe")  # 8 / 9 / 10 cm: mean 9, population std sqrt(2/3)
    assert mpjpe.value == pytest.approx(9.0) and mpjpe.std == pytest.approx((2 / 3) ** 0.5)
    assert row.cell("hand_jpe_contact").value == pytest.approx(10.0)
    assert row.cell("contact").value == pytest.approx(70.0)
    md = render_markdown(table)
    assert "MPJPE" in md and "reported in paper" not in md and "the paper reports no such table" in md


def test_cells_with_std_and_checks_render_in_every_format():
    table = Table("t", ("M",), (Column("a", "A", "%", "up"), Column("c", "C", check=True)),
                  (Row(("x",), {"a": Cell(1.0, std=0.5), "c": Cell(1.0)}, True),
                   Row(("y",), {"a": Cell(2.0), "c": Cell(0.0)}, True)))  # fmt: skip
    assert "| x | 1.00 ± 0.50 | ✓ |" in render_markdown(table)
    assert "| y | **2.00** | ✗ |" in render_markdown(table)
    assert render_csv(table).splitlines() == ["m,source,a_pct,a_pct_std,c,markers,notes",
                                              "x,measured,1,0.5,1,,", "y,measured,2,,0,,"]  # fmt: skip


def test_run_selection_and_table_names(hoi_runs):
    from arthoi_bench.reports.articulation import find_run_dirs, load_run_scores

    runs = [load_run_scores(p) for p in find_run_dirs([hoi_runs])]
    chosen = select_runs(runs)
    assert [r.run["dataset"] for r in chosen["rigid"]] == ["synth-rigid"]
    assert {r.run["method"] for r in chosen["interaction"]} == {"arthoi", "static"}
    assert chosen["articulation"] == [] and len(chosen["ablation"]) == 2
    assert [(r.run["method"], r.run["dataset"]) for r in chosen["human"]] == [("arthoi", "synth-hoi")]
    assert parse_tables(["all"]) == list(TABLES) and parse_tables(["rigid", "capabilities"]) == [
        "capabilities", "rigid"]  # fmt: skip
    with pytest.raises(UserError, match="unknown table 'nope'"):
        parse_tables(["nope"])
    # The CLI offers exactly these tables (its parser keeps a literal list so --help needs no report code).
    from arthoi_bench.cli.main import build_parser

    report = build_parser()._subparsers._group_actions[0].choices["report"]
    table = next(a for a in report._actions if a.dest == "table")
    assert list(table.choices) == [*TABLES, "all"]


def test_build_tables_report_writes_all_tables_figures_and_page(hoi_runs, tmp_path):
    out = tmp_path / "report"
    output = build_tables_report([hoi_runs], out)
    names = sorted(p.name for p in out.iterdir() if p.is_file())
    for table in TABLES:
        assert {f"{table}.md", f"{table}.tex", f"{table}.csv"} <= set(names)
    figures = ("rotation_error_per_frame", "contact_timelines", "ablation_bars", "penetration_depth_hist")
    for figure in figures:
        assert f"{figure}.png" in names
    assert "report.html" in names
    assert "No run among the report's run folders fits the articulation table." in output.texts["md"]
    assert (out / "rigid.md").read_text(encoding="utf-8") in output.texts["md"]
    assert any("not exported" in w for w in output.warnings)  # no exports in these fake runs
    page = (out / "report.html").read_text(encoding="utf-8")
    assert page.count("<table>") == 6 and page.count("data:image/png;base64,") == 4
    assert "video missing: input video unavailable (no dataset loader given)" in page
    with pytest.raises(UserError, match="unknown formats"):
        build_tables_report([hoi_runs], out, formats=("html",))
