"""User-study kit: blinded page and key from two runs, answer checks, the preference table (golden)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from arthoi_bench.api import UserError, ValidationError
from arthoi_bench.reports.study import ANSWERS_SCHEMA, make_study, score_studies, study_preferences
from arthoi_bench.reports.tables import render_csv, render_latex, render_markdown

GOLDEN = Path(__file__).parent / "golden"


def check_golden(name: str, text: str) -> None:
    path = GOLDEN / name
    if os.environ.get("ARTHOI_UPDATE_GOLDEN") == "1":
        path.write_text(text, encoding="utf-8")
    assert path.is_file(), f"{path} is missing; create it with ARTHOI_UPDATE_GOLDEN=1 and review it"
    assert text == path.read_text(encoding="utf-8"), f"{name} differs from its golden file"


def _run(root: Path, method: str, samples, exported) -> Path:
    run_dir = root / "synth-hoi" / method / "full" / "cfg-1"
    run_dir.mkdir(parents=True)
    run = {"dataset": "synth-hoi", "method": method, "ablation": "full", "run_id": "cfg-1",
           "n_samples": len(samples), "samples": list(samples)}  # fmt: skip
    (run_dir / "scores.json").write_text(json.dumps({"run": run, "metrics": {}}))
    for sample_id in exported:  # stand-in bytes: the page embeds whatever the export wrote
        video = run_dir / "exports" / sample_id / "interaction.mp4"
        video.parent.mkdir(parents=True)
        video.write_bytes(f"{method}:{sample_id}".encode())
    return run_dir


@pytest.fixture
def study(tmp_path):
    samples = ["s0", "s1", "s2", "s3"]
    run_a = _run(tmp_path / "runs", "arthoi", samples, samples)
    run_b = _run(tmp_path / "runs", "static", samples, samples[:3])  # s3 not exported
    files = make_study(run_a, run_b, tmp_path / "study", seed=3)
    return files, json.loads(files.key.read_text())


def _answers(key, participant, pick):
    """pick(trial) → {criterion: 'A'|'B'}: the answer file a participant whose choices are ``pick`` saves."""
    answers = {}
    for trial in key["trials"]:
        side_of = {trial["left"]: "left", trial["right"]: "right"}
        answers[trial["id"]] = {c: side_of[s] for c, s in pick(trial).items()}
    return {"schema": ANSWERS_SCHEMA, "version": 1, "study_id": key["study_id"], "participant": participant,
            "answers": answers}  # fmt: skip


def test_page_is_blinded_and_randomised(study):
    files, key = study
    assert files.n_trials == 3 and files.skipped == ("s3",)
    page = files.page.read_text(encoding="utf-8")
    for system in key["systems"].values():  # no names, labels, run paths or ids
        assert system["label"] not in page and system["path"] not in page and "cfg-1" not in page
    assert "static" not in page and "arthoi /" not in page
    assert page.count("<video") == 6 and page.count('type="radio"') == 3 * 4 * 2
    assert sorted(t["sample"] for t in key["trials"]) == ["s0", "s1", "s2"]
    assert {t["left"] for t in key["trials"]} <= {"A", "B"}
    assert key["systems"]["A"]["method"] == "arthoi" and key["systems"]["B"]["method"] == "static"
    again = make_study(Path(key["systems"]["A"]["path"]), Path(key["systems"]["B"]["path"]),
                       files.page.parent / "again", seed=3)  # fmt: skip
    assert again.page.read_text(encoding="utf-8") == page  # the seed fixes order and sides
    lefts = set()
    for seed in range(8):
        other = make_study(Path(key["systems"]["A"]["path"]), Path(key["systems"]["B"]["path"]),
                           files.page.parent / f"s{seed}", seed=seed)  # fmt: skip
        lefts |= {t["left"] for t in json.loads(other.key.read_text())["trials"]}
    assert lefts == {"A", "B"}


def test_scores_known_answers_and_golden(study):
    files, key = study
    folder = files.page.parent / "answers"
    # p1 prefers A everywhere; p2 prefers A on realism only and B on the rest; p3 skips smoothness.
    everything_a = {c: "A" for c in ("realism", "contact_quality", "smoothness", "overall")}
    (folder / "p1.json").write_text(json.dumps(_answers(key, "p1", lambda t: everything_a)))
    mixed = {"realism": "A", "contact_quality": "B", "smoothness": "B", "overall": "B"}
    (folder / "p2.json").write_text(json.dumps(_answers(key, "p2", lambda t: mixed)))
    partial = {"realism": "B", "contact_quality": "A", "overall": "A"}
    (folder / "p3.json").write_text(json.dumps(_answers(key, "p3", lambda t: partial)))
    _, prefs = study_preferences(files.page.parent)
    assert prefs["realism"][0] == pytest.approx(6 / 9) and prefs["realism"][2] == 9
    assert prefs["smoothness"][0] == pytest.approx(0.5) and prefs["smoothness"][2] == 6
    assert prefs["smoothness"][1] == pytest.approx(0.5)  # shares 1 and 0 over two participants
    table = score_studies([files.page.parent])
    measured = table.rows[0]
    pair = "arthoi / full (synth-hoi) vs. static / full (synth-hoi)"
    assert measured.labels == (pair, "measured", "3", "3")
    assert measured.cell("overall").value == pytest.approx(200 / 3)
    assert [r.labels[0] for r in table.rows[1:]] == [
        "ArtHOI vs. TRUMANS", "ArtHOI vs. CHOIS", "ArtHOI vs. LINGO", "ArtHOI vs. ZeroHSI"]  # fmt: skip
    check_golden("report_user_study.md", render_markdown(table))
    check_golden("report_user_study.tex", render_latex(table))
    check_golden("report_user_study.csv", render_csv(table))


def test_bad_answer_files_are_named(study):
    files, key = study
    folder = files.page.parent / "answers"
    with pytest.raises(UserError, match="no answer files"):
        score_studies([files.page.parent])
    doc = _answers(key, "p", lambda t: {"overall": "A"})
    (folder / "p.json").write_text(json.dumps({**doc, "study_id": "other"}))
    with pytest.raises(ValidationError, match=r"p\.json: field 'study_id'"):
        score_studies([files.page.parent])
    doc["answers"]["t01"]["overall"] = "middle"
    (folder / "p.json").write_text(json.dumps(doc))
    with pytest.raises(ValidationError, match=r"field 'answers\.t01\.overall' is 'middle'"):
        score_studies([files.page.parent])
    doc["answers"] = {"t99": {}}
    (folder / "p.json").write_text(json.dumps(doc))
    with pytest.raises(ValidationError, match="no such trial"):
        score_studies([files.page.parent])


def test_make_refuses_runs_without_common_exports(tmp_path):
    run_a = _run(tmp_path / "runs", "arthoi", ["s0"], [])
    run_b = _run(tmp_path / "runs", "static", ["s0"], ["s0"])
    with pytest.raises(UserError, match="arthoi-bench export"):
        make_study(run_a, run_b, tmp_path / "study")
    with pytest.raises(UserError, match="not scored in both"):
        make_study(run_a, run_b, tmp_path / "study", samples=["s9"])
