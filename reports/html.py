"""A self-contained HTML report page: the tables, the figures and, per sample, the input beside each method.

The page needs no network and no other file: figures are PNG ``data:`` URIs and videos are base64 MP4
``data:`` URIs, so it opens offline in a browser and can be mailed as one file. Videos make it large:
embedding stops at a byte budget and every video left out (or missing) says so, with the command that
makes it. A small inline script counts the videos whose metadata loaded into ``<body data-videos-loaded>``
(what the headless-Chromium test checks).
"""

from __future__ import annotations

import base64
from collections.abc import Sequence
from dataclasses import dataclass, field
from html import escape
from pathlib import Path

from arthoi_bench.fileio import atomic_write_text
from arthoi_bench.reports.tables import Table, render_html

#: Default budget of embedded video bytes per page (base64 adds a third on top).
DEFAULT_MAX_VIDEO_BYTES = 40 * 1024 * 1024

_STYLE = """
body { font-family: sans-serif; margin: 2em; color: #222; max-width: 1400px; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
th, td { padding: 0.2em 0.6em; border-bottom: 1px solid #ddd; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.reported { color: #666; font-style: italic; }
figure { margin: 1.5em 0; }
figcaption { font-weight: bold; margin-bottom: 0.3em; }
p.notes { font-size: 0.8em; color: #555; }
.videos { display: flex; flex-wrap: wrap; gap: 1em; align-items: flex-start; }
.video { max-width: 640px; }
.video video { max-width: 100%; }
.missing { color: #a33; font-size: 0.9em; }
"""

_SCRIPT = """
(function () {
  var loaded = 0;
  document.body.dataset.videosLoaded = "0";
  document.querySelectorAll("video").forEach(function (video) {
    video.addEventListener("loadedmetadata", function () {
      loaded += 1;
      document.body.dataset.videosLoaded = String(loaded);
    });
  });
})();
"""


@dataclass(frozen=True)
class Video:
    """One video slot of a sample: an MP4 file, or why there is none.

    Attributes:
        label: caption (e.g. ``"input"`` or ``"arthoi / full (synth-hoi)"``).
        path: the MP4 file, or None.
        missing: why there is no video (shown instead of it) when ``path`` is None.
    """

    label: str
    path: Path | None = None
    missing: str = ""


@dataclass(frozen=True)
class SampleVideos:
    """The videos of one sample: its input, then each method's reconstruction."""

    sample_id: str
    videos: Sequence[Video] = field(default_factory=tuple)


def _data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def build_html(
    title: str,
    tables: Sequence[Table],
    figures: Sequence[tuple[str, Path]] = (),
    samples: Sequence[SampleVideos] = (),
    max_video_bytes: int = DEFAULT_MAX_VIDEO_BYTES,
    notes: Sequence[str] = (),
) -> str:
    """The report page as one HTML document.

    Args:
        title: page title.
        tables: the tables, in order.
        figures: (caption, PNG file) pairs.
        samples: per sample, the videos to show side by side.
        max_video_bytes: embed videos (in order) while their total stays within this many bytes.
        notes: paragraphs under the title (e.g. the run folders of the report).

    Returns:
        The HTML text.
    """
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>{escape(title)}</title>",
        f"<style>{_STYLE}</style>",
        "</head>",
        "<body>",
        f"<h1>{escape(title)}</h1>",
    ]
    parts += [f"<p>{escape(note)}</p>" for note in notes]
    parts.append('<section id="tables"><h2>Tables</h2>')
    parts += [render_html(table) for table in tables]
    parts.append("</section>")
    if figures:
        parts.append('<section id="figures"><h2>Figures</h2>')
        for caption, path in figures:
            uri = _data_uri(Path(path).read_bytes(), "image/png")
            parts.append(f'<figure class="plot"><figcaption>{escape(caption)}</figcaption>'
                         f'<img alt="{escape(caption, quote=True)}" src="{uri}"></figure>')  # fmt: skip
        parts.append("</section>")
    if samples:
        parts.append('<section id="samples"><h2>Samples</h2>')
        budget = max_video_bytes
        for sample in samples:
            parts.append(f'<div class="sample" data-sample="{escape(sample.sample_id, quote=True)}">')
            parts.append(f"<h3>{escape(sample.sample_id)}</h3>")
            parts.append('<div class="videos">')
            for video in sample.videos:
                body, budget = _video_html(video, budget, max_video_bytes)
                parts.append(f'<div class="video"><p>{escape(video.label)}</p>{body}</div>')
            parts += ["</div>", "</div>"]
        parts.append("</section>")
    parts += [f"<script>{_SCRIPT}</script>", "</body>", "</html>"]
    return "\n".join(parts) + "\n"


def _video_html(video: Video, budget: int, max_video_bytes: int) -> tuple[str, int]:
    """A ``<video>`` with the file as a data URI, or a note why not; and the budget left."""
    if video.path is None or not Path(video.path).is_file():
        reason = video.missing or f"{video.path}: no such file"
        return f'<p class="missing">video missing: {escape(reason)}</p>', budget
    size = Path(video.path).stat().st_size
    if size > budget:
        mb = max_video_bytes / 2**20
        text = f"video left out: {size / 2**20:.1f} MB would exceed the page's {mb:.0f} MB video budget"
        return f'<p class="missing">{escape(text)} ({escape(str(video.path))})</p>', budget
    uri = _data_uri(Path(video.path).read_bytes(), "video/mp4")
    return f'<video controls loop muted playsinline preload="metadata" src="{uri}"></video>', budget - size


def write_html(path: Path | str, html_text: str) -> Path:
    """Write the page atomically; returns ``path``."""
    path = Path(path)
    atomic_write_text(path, html_text)
    return path
