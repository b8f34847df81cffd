"""A small table model rendered to Markdown, LaTeX (booktabs) and CSV, deterministically.

Values in a :class:`Table` are already in display units (degrees, cm, %): builders convert SI values
with :func:`arthoi_bench.units.to_display`, the one place where that conversion happens, and the
paper's reference numbers are stored as printed. A table knows which rows were *measured* here and
which were *reported in a paper*; the best value of a column is bold among measured rows only, so a
number copied from a paper is never presented as the winner of a comparison it was not part of.

Cells without a value are either "n/a" with a reason (the reason becomes a lettered footnote, deduplicated
by text) or "–" (not reported, e.g. a column the paper does not have).
"""

from __future__ import annotations

import csv
import io
import re
import string
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

Direction = Literal["up", "down"]

#: Footnote markers on row labels: key → (Markdown / CSV text, LaTeX).
MARKER_SYMBOLS: dict[str, tuple[str, str]] = {"dag": ("†", r"\dag"), "ddag": ("‡", r"\ddag")}

_UNIT_MD = {"deg": "°", "%": "%"}
_UNIT_LATEX = {"deg": r"$^\circ$", "%": r"\%"}
_UNIT_CSV = {"%": "pct"}
_ARROW_MD = {"up": "↑", "down": "↓"}
_ARROW_LATEX = {"up": r"$\uparrow$", "down": r"$\downarrow$"}
_EMPTY_MD, _EMPTY_LATEX = "–", "--"
_LATEX_SPECIALS = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
    "†": r"\dag{}", "‡": r"\ddag{}", "–": "--", "—": "---", "°": r"$^\circ$", "±": r"$\pm$",
    "≥": r"$\geq$", "≤": r"$\leq$", "✓": r"\checkmark{}", "✗": r"$\times$",
}  # fmt: skip
#: Printed forms of a check column's values (1: has it, 0: has it not).
CHECK_MARKS = ("✗", "✓")


@dataclass(frozen=True)
class Column:
    r"""A value column.

    Attributes:
        key: machine name (CSV header stem, key of :attr:`Row.cells`).
        name: header text, e.g. ``"Rot mean"``.
        unit: display unit (``"deg"``, ``"cm"``, ``"%"`` or ``""``); shown in the header.
        direction: ``"down"`` (lower is better), ``"up"``, or None (no arrow, never bold).
        fmt: format of a value, e.g. ``"{:.2f}"``.
        check: a yes/no column (values 1 or 0, printed ✓ / ✗; LaTeX ``\checkmark`` needs amssymb).
    """

    key: str
    name: str
    unit: str = ""
    direction: Direction | None = None
    fmt: str = "{:.2f}"
    check: bool = False

    def format(self, value: float) -> str:
        """The value as printed (also what "best" is decided on, so ties print alike)."""
        if self.check:
            return CHECK_MARKS[int(value >= 0.5)]
        return self.fmt.format(value)


@dataclass(frozen=True)
class Cell:
    """One value, or why there is none.

    Attributes:
        value: the value in the column's display unit, or None.
        note: footnote text; with ``value`` None the cell prints "n/a" and this is the reason. A None
            value without a note prints "–" (not reported).
        std: spread printed as ``value ± std`` (same unit and format), e.g. the std over samples of a
            per-sample mean; None prints the value alone. Bold ("best") is decided on ``value`` only.
    """

    value: float | None = None
    note: str = ""
    std: float | None = None

    @classmethod
    def na(cls, reason: str) -> Cell:
        """A cell that prints "n/a" with ``reason`` as its footnote."""
        return cls(None, reason)


#: A cell for a number the source does not report.
NOT_REPORTED = Cell()


@dataclass(frozen=True)
class Row:
    r"""One table row.

    Attributes:
        labels: one text per label column (empty text prints "–").
        cells: column key → cell; a missing key is :data:`NOT_REPORTED`.
        measured: True for rows measured by this toolkit, False for numbers reported elsewhere.
        source: CSV ``source`` text, e.g. ``"measured"`` or ``"reported in paper"``.
        markers: keys of :attr:`Table.markers` shown after the first label (e.g. ``"dag"``).
        group: rows of different groups are separated by a rule (LaTeX ``\midrule``).
        ranked: False for a measured row that competes for no best value (a reference such as the
            ground truth replayed): never bold, and left out when the best value is chosen.
    """

    labels: tuple[str, ...]
    cells: Mapping[str, Cell]
    measured: bool
    source: str = "measured"
    markers: tuple[str, ...] = ()
    group: int = 0
    ranked: bool = True

    def cell(self, key: str) -> Cell:
        """The cell of column ``key``."""
        return self.cells.get(key, NOT_REPORTED)


@dataclass(frozen=True)
class Table:
    r"""A table with label columns, value columns, rows and footnotes.

    Attributes:
        title: caption.
        label_names: header texts of the label columns.
        columns: value columns, in order.
        rows: rows, in order (builders sort them; renderers keep the order).
        markers: marker key (see :data:`MARKER_SYMBOLS`) → footnote text.
        notes: free-text notes printed under the footnotes.
        latex_label: ``\label`` of the LaTeX table.
    """

    title: str
    label_names: tuple[str, ...]
    columns: tuple[Column, ...]
    rows: tuple[Row, ...]
    markers: Mapping[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    latex_label: str = ""

    def best(self) -> dict[str, str]:
        """Best printed value of each directed column among measured, ranked rows (≥ 2 of them with values).

        Returns:
            column key → the printed best value; every measured cell printing it is bold (ties too).
        """
        best: dict[str, str] = {}
        for column in self.columns:
            if column.direction is None:
                continue
            values = [row.cell(column.key).value for row in self.rows if row.measured and row.ranked]
            values = [v for v in values if v is not None]
            if len(values) < 2:  # a single measured row "wins" nothing
                continue
            pick = max(values) if column.direction == "up" else min(values)
            best[column.key] = column.format(pick)
        return best

    def footnote_letters(self) -> dict[str, str]:
        """Cell notes → footnote letters a, b, …, in row-major order of first use."""
        letters: dict[str, str] = {}
        for row in self.rows:
            for column in self.columns:
                note = row.cell(column.key).note
                if note and note not in letters:
                    letters[note] = _letter(len(letters))
        return letters


def _letter(index: int) -> str:
    alphabet = string.ascii_lowercase
    return alphabet[index] if index < len(alphabet) else alphabet[index // 26 - 1] + alphabet[index % 26]


# ------------------------------------------------------------------------------------------- markdown
def render_markdown(table: Table) -> str:
    """Render as a GitHub-flavoured Markdown table with footnotes.

    Args:
        table: the table.

    Returns:
        Markdown text ending in a newline.
    """
    best, letters = table.best(), table.footnote_letters()
    headers = list(table.label_names) + [_header(c, _UNIT_MD, _ARROW_MD) for c in table.columns]
    lines = [f"**{table.title}**", "", _md_row(headers)]
    lines.append(_md_row([":--"] * len(table.label_names) + ["--:"] * len(table.columns)))
    for row in table.rows:
        labels = [label.replace("|", "\\|") or _EMPTY_MD for label in row.labels]
        labels[0] += "".join(MARKER_SYMBOLS[m][0] for m in row.markers)
        values = []
        for column in table.columns:
            text, note = _cell_text(row, column, best, _EMPTY_MD, bold="**{}**")
            values.append(text + (f"<sup>{letters[note]}</sup>" if note else ""))
        lines.append(_md_row(labels + values))
    footer = [f"{MARKER_SYMBOLS[m][0]} {text}" for m, text in table.markers.items()]
    footer += [f"<sup>{letter}</sup> {note}" for note, letter in letters.items()]
    footer += list(table.notes)
    if footer:
        lines.append("")
        # Two trailing spaces are a Markdown hard line break: one footnote per line.
        lines += [line + "  " if i < len(footer) - 1 else line for i, line in enumerate(footer)]
    return "\n".join(lines) + "\n"


def _md_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


# ---------------------------------------------------------------------------------------------- latex
def render_latex(table: Table) -> str:
    r"""Render as a booktabs LaTeX ``table`` (needs ``\usepackage{booktabs}``).

    Args:
        table: the table.

    Returns:
        LaTeX source ending in a newline.
    """
    best, letters = table.best(), table.footnote_letters()
    spec = "l" * len(table.label_names) + "r" * len(table.columns)
    headers = [latex_escape(n) for n in table.label_names] + [
        _header(c, _UNIT_LATEX, _ARROW_LATEX, escape=True) for c in table.columns
    ]
    lines = [
        "% Generated by arthoi-bench (arthoi_bench.reports); edit the run folders, not this file.",
        r"\begin{table}[t]",
        r"  \centering",
        rf"  \caption{{{latex_escape(table.title)}}}",
    ]
    if table.latex_label:
        lines.append(rf"  \label{{{table.latex_label}}}")
    lines += [rf"  \begin{{tabular}}{{{spec}}}", r"    \toprule"]
    lines += ["    " + " & ".join(headers) + r" \\", r"    \midrule"]
    previous_group = table.rows[0].group if table.rows else 0
    for row in table.rows:
        if row.group != previous_group:
            lines.append(r"    \midrule")
            previous_group = row.group
        labels = [latex_escape(label) or _EMPTY_LATEX for label in row.labels]
        labels[0] += "".join(rf"\textsuperscript{{{MARKER_SYMBOLS[m][1]}}}" for m in row.markers)
        values = []
        for column in table.columns:
            text, note = _cell_text(
                row, column, best, _EMPTY_LATEX, bold=r"\textbf{{{}}}", pm=r" $\pm$ ", escape=latex_escape
            )
            values.append(text + (rf"\textsuperscript{{{letters[note]}}}" if note else ""))
        lines.append("    " + " & ".join(labels + values) + r" \\")
    lines += [r"    \bottomrule", r"  \end{tabular}"]
    sup = r"\textsuperscript{{{}}}{}"
    footer = [sup.format(MARKER_SYMBOLS[m][1], latex_escape(t)) for m, t in table.markers.items()]
    footer += [rf"\textsuperscript{{{letter}}}{latex_escape(note)}" for note, letter in letters.items()]
    footer += [latex_escape(note) for note in table.notes]
    if footer:
        lines += [r"  \par\smallskip", r"  {\footnotesize"]
        lines += ["  " + line + (r" \\" if i < len(footer) - 1 else "") for i, line in enumerate(footer)]
        lines.append("  }")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


def latex_escape(text: str) -> str:
    """Escape LaTeX special characters (and map †, –, ° … to their LaTeX forms)."""
    return "".join(_LATEX_SPECIALS.get(char, char) for char in text)


# ------------------------------------------------------------------------------------------------ csv
def render_csv(table: Table) -> str:
    r"""Render as CSV: plain numbers (no bold, no markers), a ``source`` column and a ``notes`` column.

    Headers are snake-case; value columns carry their unit (``rot_mean_deg``, ``type_accuracy_pct``);
    a column with a spread in some row is followed by ``<header>_std``; check columns hold 1 / 0.
    Missing values are empty; their reasons are in ``notes``. Numbers use up to 6 significant digits.

    Args:
        table: the table.

    Returns:
        CSV text with ``\n`` line ends.
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    with_std = {c.key for c in table.columns if any(r.cell(c.key).std is not None for r in table.rows)}
    value_headers = []
    for column in table.columns:
        header = column.key + (f"_{_UNIT_CSV.get(column.unit, column.unit)}" if column.unit else "")
        value_headers += [header, f"{header}_std"] if column.key in with_std else [header]
    label_headers = [_snake(n) for n in table.label_names]
    writer.writerow(label_headers + ["source"] + value_headers + ["markers", "notes"])
    for row in table.rows:
        values, notes = [], []
        for column in table.columns:
            cell = row.cell(column.key)
            values.append("" if cell.value is None else f"{cell.value:.6g}")
            if column.key in with_std:
                values.append("" if cell.std is None else f"{cell.std:.6g}")
            if cell.note and cell.note not in notes:
                notes.append(cell.note)
        markers = "; ".join(table.markers.get(m, m) for m in row.markers)
        writer.writerow(list(row.labels) + [row.source] + values + [markers, "; ".join(notes)])
    return buffer.getvalue()


def _snake(name: str) -> str:
    return re.sub(r"[^0-9a-z]+", "_", name.lower()).strip("_")


# ----------------------------------------------------------------------------------------------- html
def render_html(table: Table) -> str:
    """Render as an HTML ``<table>`` fragment (with caption and footnotes) for the HTML report.

    Text is HTML-escaped; bold best values are ``<strong>``; measured and reported rows carry the
    classes ``measured`` / ``reported`` and the row's source in ``data-source``.

    Args:
        table: the table.

    Returns:
        An HTML fragment (a ``<figure class="table">``) ending in a newline.
    """
    from html import escape

    best, letters = table.best(), table.footnote_letters()
    slug = _snake(table.latex_label or table.title)
    headers = list(table.label_names) + [_header(c, _UNIT_MD, _ARROW_MD) for c in table.columns]
    lines = [f'<figure class="table" id="{escape(slug)}">', f"<figcaption>{escape(table.title)}</figcaption>",
             "<table>", "<thead><tr>" + "".join(f"<th>{escape(h)}</th>" for h in headers) + "</tr></thead>",
             "<tbody>"]  # fmt: skip
    previous_group = table.rows[0].group if table.rows else 0
    for row in table.rows:
        kind = "measured" if row.measured else "reported"
        rule = ' style="border-top: 2px solid #444"' if row.group != previous_group else ""
        previous_group = row.group
        labels = [escape(label) or _EMPTY_MD for label in row.labels]
        labels[0] += "".join(MARKER_SYMBOLS[m][0] for m in row.markers)
        cells = [f"<th scope=\"row\">{labels[0]}</th>"] + [f"<td>{text}</td>" for text in labels[1:]]
        for column in table.columns:
            text, note = _cell_text(row, column, best, _EMPTY_MD, bold="<strong>{}</strong>", escape=escape)
            sup = f"<sup>{letters[note]}</sup>" if note else ""
            cells.append(f'<td class="num">{text}{sup}</td>')
        source = escape(row.source, quote=True)
        lines.append(f'<tr class="{kind}" data-source="{source}"{rule}>' + "".join(cells) + "</tr>")
    lines += ["</tbody>", "</table>"]
    footer = [f"{MARKER_SYMBOLS[m][0]} {escape(text)}" for m, text in table.markers.items()]
    footer += [f"<sup>{letter}</sup> {escape(note)}" for note, letter in letters.items()]
    footer += [escape(note) for note in table.notes]
    if footer:
        lines.append('<p class="notes">' + "<br>".join(footer) + "</p>")
    lines.append("</figure>")
    return "\n".join(lines) + "\n"


# -------------------------------------------------------------------------------------------- helpers
def _header(column: Column, units: Mapping[str, str], arrows: Mapping[str, str], escape: bool = False) -> str:
    name = latex_escape(column.name) if escape else column.name
    if column.unit:
        unit = units.get(column.unit, column.unit)
        name += f" ({unit})"
    if column.direction is not None:
        name += f" {arrows[column.direction]}"
    return name


def _cell_text(
    row: Row, column: Column, best: Mapping[str, str], empty: str, bold: str, pm: str = " ± ",
    escape: Callable[[str], str] = str,
) -> tuple[str, str]:
    """Printed value (bold when best among measured rows, then ``± std``) and the note lettered after it."""
    cell = row.cell(column.key)
    if cell.value is None:
        return ("n/a", cell.note) if cell.note else (empty, "")
    text = escape(column.format(cell.value))
    if row.measured and row.ranked and best.get(column.key) == column.format(cell.value):
        text = bold.format(text)
    if cell.std is not None:
        text += pm + column.format(cell.std)
    return text, cell.note
