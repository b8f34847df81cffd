"""A blinded A/B user-study kit (the paper's Table 5): build the page from two runs, score the answers.

``make_study(run_a, run_b, out)`` writes ``out/study.html`` (self-contained: the videos are embedded)
and ``out/key.json``. Each trial is a sample both runs exported (``exports/<sample>/interaction.mp4``);
trial order and which run is shown on the left are drawn from a seeded generator, and the page names
neither run ("left" / "right" only). A participant answers, for every trial, which side is better on
each criterion and presses "Save answers", which downloads ``answers-<participant>.json``. Put those
files in ``out/answers/``; ``score_studies([out, ...])`` maps each answer back through the key and
builds the preference table: the share of answers preferring run A over run B per criterion (the
paper's "percentage of participants who preferred our method"), beside the paper's Table 5 rows.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from html import escape
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api.errors import UserError, ValidationError
from arthoi_bench.fileio import atomic_write_json, atomic_write_text, read_json
from arthoi_bench.reports.articulation import load_run_scores
from arthoi_bench.reports.html import _data_uri
from arthoi_bench.reports.paper_numbers import USER_STUDY, PaperTable
from arthoi_bench.reports.tables import Cell, Column, Row, Table
from arthoi_bench.store import check_name

KEY_SCHEMA = "arthoi-bench/study-key"
ANSWERS_SCHEMA = "arthoi-bench/study-answers"
#: The paper's four criteria (§4 "User Study"): key → (column name, question shown to participants).
CRITERIA: dict[str, tuple[str, str]] = {
    "realism": ("Realism", "Which interaction looks more natural and physically plausible?"),
    "contact_quality": ("Contact quality", "Where is the hand-object contact more accurate and consistent?"),
    "smoothness": ("Motion smoothness", "Which human and object motion is smoother over time?"),
    "overall": ("Overall preference", "Which do you prefer overall?"),
}
SIDES = ("left", "right")


@dataclass(frozen=True)
class StudyFiles:
    """What :func:`make_study` wrote: the page, the key, the number of trials and skipped samples."""

    page: Path
    key: Path
    n_trials: int
    skipped: tuple[str, ...]


def _label(run_dir: Path) -> dict[str, Any]:
    run = load_run_scores(run_dir).run
    return {
        "path": str(run_dir),
        "label": f"{run['method']} / {run['ablation']} ({run['dataset']})",
        "method": run["method"], "ablation": run["ablation"], "dataset": run["dataset"],
        "run_id": run["run_id"], "samples": list(run.get("samples") or []),
    }  # fmt: skip


def _video(run_dir: Path, sample_id: str) -> Path:
    return Path(run_dir) / "exports" / check_name("sample id", sample_id) / "interaction.mp4"


def make_study(
    run_a: Path | str,
    run_b: Path | str,
    out_dir: Path | str,
    seed: int = 0,
    samples: Sequence[str] | None = None,
    title: str = "Which video is better?",
) -> StudyFiles:
    """Build the blinded side-by-side page and its key.

    Args:
        run_a: run folder of system A (e.g. the method), with ``exports/<sample>/interaction.mp4``
            (``arthoi-bench export RUN``).
        run_b: run folder of system B (e.g. a baseline), likewise.
        out_dir: the study folder (created): ``study.html``, ``key.json``, ``answers/``.
        seed: seed of the trial order and of the left/right draw.
        samples: sample ids to use (default: every sample both runs scored).
        title: the page's heading.

    Returns:
        The :class:`StudyFiles`.

    Raises:
        UserError: a run folder without scores, a chosen sample one run lacks, or no sample with both
            videos.
    """
    run_a, run_b, out_dir = Path(run_a), Path(run_b), Path(out_dir)
    systems = {"A": _label(run_a), "B": _label(run_b)}
    common = [s for s in systems["A"]["samples"] if s in set(systems["B"]["samples"])]
    if samples is not None:
        for sample_id in samples:
            if sample_id not in common:
                raise UserError(f"sample '{sample_id}' is not scored in both {run_a} and {run_b}")
        common = list(samples)
    usable = [s for s in common if _video(run_a, s).is_file() and _video(run_b, s).is_file()]
    skipped = tuple(s for s in common if s not in usable)
    if not usable:
        raise UserError(
            f"no sample has exports/<sample>/interaction.mp4 in both {run_a} and {run_b}; "
            f"run `arthoi-bench export RUN` on both first"
        )
    rng = np.random.default_rng(seed)
    order = [usable[i] for i in rng.permutation(len(usable))]
    trials = []
    for k, sample_id in enumerate(order):
        left = "A" if rng.random() < 0.5 else "B"
        trials.append({"id": f"t{k + 1:02d}", "sample": sample_id, "left": left,
                       "right": "B" if left == "A" else "A"})  # fmt: skip
    identity = json.dumps({"systems": systems, "seed": seed, "trials": trials}, sort_keys=True)
    study_id = hashlib.sha256(identity.encode()).hexdigest()[:12]
    key = {"schema": KEY_SCHEMA, "version": 1, "study_id": study_id, "seed": seed,
           "criteria": list(CRITERIA), "systems": systems, "trials": trials}  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "answers").mkdir(exist_ok=True)
    key_path = out_dir / "key.json"
    atomic_write_json(key_path, key)
    page = out_dir / "study.html"
    videos = {(t["id"], side): _video(run_a if t[side] == "A" else run_b, t["sample"])
              for t in trials for side in SIDES}  # fmt: skip
    atomic_write_text(page, study_html(study_id, trials, videos, title))
    return StudyFiles(page, key_path, len(trials), skipped)


_STUDY_SCRIPT = """
function collectAnswers() {
  var answers = {};
  document.querySelectorAll("input[type=radio]:checked").forEach(function (input) {
    var trial = input.dataset.trial;
    answers[trial] = answers[trial] || {};
    answers[trial][input.dataset.criterion] = input.value;
  });
  var participant = document.getElementById("participant").value.trim() || "anonymous";
  return JSON.stringify({schema: "%(schema)s", version: 1, study_id: "%(study_id)s",
                         participant: participant, answers: answers}, null, 1);
}
function saveAnswers() {
  var text = collectAnswers();
  var participant = JSON.parse(text).participant.replace(/[^A-Za-z0-9._-]/g, "_");
  var link = document.createElement("a");
  link.href = URL.createObjectURL(new Blob([text], {type: "application/json"}));
  link.download = "answers-" + participant + ".json";
  document.body.appendChild(link);
  link.click();
  link.remove();
}
document.getElementById("save").addEventListener("click", saveAnswers);
if (location.hash === "#selftest") {  // fills every answer with "left" and prints the JSON (tests)
  document.querySelectorAll("input[type=radio][value=left]").forEach(function (i) { i.checked = true; });
  document.getElementById("participant").value = "selftest";
  document.getElementById("selftest").textContent = collectAnswers();
}
"""


def study_html(
    study_id: str, trials: Sequence[Mapping[str, str]], videos: Mapping[tuple[str, str], Path], title: str
) -> str:
    """The blinded study page: per trial, two embedded videos and a left/right choice per criterion.

    Args:
        study_id: the key's id (stored in every answer file).
        trials: the key's trials (only ``id`` is shown; samples and systems are not).
        videos: (trial id, side) → MP4 file.
        title: heading.
    """
    parts = ["<!DOCTYPE html>", '<html lang="en">', '<head><meta charset="utf-8">',
             f"<title>{escape(title)}</title>",
             "<style>body{font-family:sans-serif;margin:2em;max-width:1400px} .pair{display:flex;gap:1em}"
             " .pair video{max-width:100%} .trial{margin:2em 0;border-top:1px solid #ccc}"
             " fieldset{border:none;padding:0.2em 0}</style></head>", "<body>",
             f"<h1>{escape(title)}</h1>",
             "<p>For each trial, watch both videos and choose the better side for every question. "
             "Then press <b>Save answers</b> and send the downloaded file back.</p>",
             '<p><label>Participant id: <input id="participant" type="text"></label></p>']  # fmt: skip
    for trial in trials:
        tid = escape(trial["id"], quote=True)
        parts.append(f'<div class="trial" data-trial="{tid}"><h2>Trial {escape(trial["id"])}</h2>')
        parts.append('<div class="pair">')
        for side in SIDES:
            uri = _data_uri(Path(videos[(trial["id"], side)]).read_bytes(), "video/mp4")
            video = f'<video controls loop muted playsinline src="{uri}"></video>'
            parts.append(f"<div><p>{side}</p>{video}</div>")
        parts.append("</div>")
        for criterion, (_, question) in CRITERIA.items():
            name = f"{tid}-{criterion}"
            choices = " ".join(
                f'<label><input type="radio" name="{name}" value="{side}" data-trial="{tid}" '
                f'data-criterion="{criterion}"> {side}</label>'
                for side in SIDES
            )
            parts.append(f"<fieldset><legend>{escape(question)}</legend>{choices}</fieldset>")
        parts.append("</div>")
    script = _STUDY_SCRIPT % {"schema": ANSWERS_SCHEMA, "study_id": study_id}
    parts += ['<p><button id="save" type="button">Save answers</button></p>', '<pre id="selftest"></pre>',
              f"<script>{script}</script>", "</body>", "</html>"]  # fmt: skip
    return "\n".join(parts) + "\n"


# ---------------------------------------------------------------------------------------------- scoring
def read_key(path: Path | str) -> dict[str, Any]:
    """Read and check a study's ``key.json``.

    Raises:
        ValidationError: not a study key, or a field is missing (named in the message).
    """
    path = Path(path)
    try:
        key = read_json(path)
    except FileNotFoundError:
        raise UserError(f"{path}: no study key (make one with `arthoi-bench study make`)") from None
    if not isinstance(key, dict) or key.get("schema") != KEY_SCHEMA:
        raise ValidationError(f"{path}: not a study key (field 'schema' is not '{KEY_SCHEMA}')")
    for name in ("study_id", "criteria", "systems", "trials"):
        if name not in key:
            raise ValidationError(f"{path}: field '{name}' is missing")
    return key


def read_answers(path: Path | str, key: Mapping[str, Any]) -> dict[str, dict[str, str]]:
    """Read one participant's answer file and check it against the key.

    Returns:
        trial id → criterion → ``"left"`` / ``"right"`` (unanswered questions are absent).

    Raises:
        ValidationError: another study's answers, or an unknown trial, criterion or side (named).
    """
    path = Path(path)
    doc = read_json(path)
    if not isinstance(doc, dict) or doc.get("schema") != ANSWERS_SCHEMA:
        raise ValidationError(f"{path}: not a study answer file (field 'schema' is not '{ANSWERS_SCHEMA}')")
    if doc.get("study_id") != key["study_id"]:
        raise ValidationError(
            f"{path}: field 'study_id' is {doc.get('study_id')!r}, the key's is {key['study_id']!r} "
            f"(answers of another study)"
        )
    answers = doc.get("answers")
    if not isinstance(answers, dict):
        raise ValidationError(f"{path}: field 'answers' must be an object")
    trials = {t["id"] for t in key["trials"]}
    for trial, by_criterion in answers.items():
        if trial not in trials:
            raise ValidationError(f"{path}: field 'answers.{trial}': no such trial in the key")
        if not isinstance(by_criterion, dict):
            raise ValidationError(f"{path}: field 'answers.{trial}' must be an object")
        for criterion, side in by_criterion.items():
            if criterion not in key["criteria"]:
                raise ValidationError(f"{path}: field 'answers.{trial}.{criterion}': unknown criterion")
            if side not in SIDES:
                raise ValidationError(
                    f"{path}: field 'answers.{trial}.{criterion}' is {side!r}, not left or right"
                )
    return answers


Preferences = dict[str, tuple[float, float | None, int]]


def study_preferences(study_dir: Path | str) -> tuple[dict[str, Any], Preferences]:
    """Preference of system A over B in one study folder (answers in ``<study>/answers/*.json``).

    Returns:
        (the key, criterion → (share of answers preferring A, population std over participants of
        their own share or None with one participant, number of answers)).

    Raises:
        UserError: no answer files.
    """
    study_dir = Path(study_dir)
    key = read_key(study_dir / "key.json")
    files = sorted((study_dir / "answers").glob("*.json"))
    if not files:
        raise UserError(f"{study_dir / 'answers'}: no answer files (*.json) to score")
    sides = {t["id"]: {"left": t["left"], "right": t["right"]} for t in key["trials"]}
    per_participant: dict[str, list[list[bool]]] = {c: [] for c in key["criteria"]}
    for path in files:
        answers = read_answers(path, key)
        for criterion in key["criteria"]:
            picks = [sides[t][a[criterion]] == "A" for t, a in answers.items() if criterion in a]
            if picks:
                per_participant[criterion].append(picks)
    out: Preferences = {}
    for criterion, lists in per_participant.items():
        pooled = [p for picks in lists for p in picks]
        if not pooled:
            continue
        shares = [float(np.mean(picks)) for picks in lists]
        std = float(np.std(shares)) if len(shares) >= 2 else None
        out[criterion] = (float(np.mean(pooled)), std, len(pooled))
    return key, out


def score_studies(study_dirs: Sequence[Path | str], paper: PaperTable | None = USER_STUDY) -> Table:
    """The preference table of one or more study folders, then the paper's Table 5.

    Args:
        study_dirs: folders made by :func:`make_study`, each with answer files in ``answers/``.
        paper: the paper table whose rows follow (None: measured rows only).

    Returns:
        One row per study, "A vs. B": % of answers preferring A per criterion (± std over participants).
    """
    columns = tuple(Column(key, name, "%", "up") for key, (name, _) in CRITERIA.items())
    rows = []
    for study_dir in study_dirs:
        key, prefs = study_preferences(study_dir)
        n_participants = len(list((Path(study_dir) / "answers").glob("*.json")))
        cells = {}
        for criterion in CRITERIA:
            if criterion not in prefs:
                cells[criterion] = Cell.na(f"{criterion}: no answers")
                continue
            share, std, n = prefs[criterion]
            cells[criterion] = Cell(100.0 * share, "", None if std is None else 100.0 * std)
        systems = key["systems"]
        label = f"{systems['A']['label']} vs. {systems['B']['label']}"
        labels = (label, "measured", str(n_participants), str(len(key["trials"])))
        rows.append(Row(labels, cells, measured=True))
    if paper is not None:
        for paper_row in paper.rows:
            cells = {k: Cell(v) for k, v in paper_row.values.items()}
            rows.append(Row((paper_row.method, paper.source, "", ""), cells, measured=False,
                            source="reported in paper", group=1))  # fmt: skip
    notes = ["Measured: share of answers (all participants and trials pooled) preferring the first system "
             "of the pair, ± population std over participants of their own share."]  # fmt: skip
    if paper is not None:
        notes.append(f"Paper rows: {paper.citation}; copied, not re-measured, never bold.")
    return Table(
        title="User study: preference for the first system of each pair",
        label_names=("Comparison", "Source", "Participants", "Trials"),
        columns=columns,
        rows=tuple(rows),
        notes=tuple(notes),
        latex_label="tab:user_study",
    )
