"""Where data and runs live by default."""

from __future__ import annotations

import os
from pathlib import Path

DATA_ENV = "ARTHOI_DATA"


def user_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/arthoi-bench`` (default ``~/.cache/arthoi-bench``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "arthoi-bench"


def resolve_data_root(
    cli_value: str | os.PathLike | None = None, fallback: str | os.PathLike | None = None
) -> Path:
    """The data root.

    Order: ``--data-root``, else ``$ARTHOI_DATA``, else ``fallback`` (e.g. the root a run used), else
    ``<user cache>/data``.
    """
    for value in (cli_value, os.environ.get(DATA_ENV), fallback):
        if value:
            return Path(value).expanduser()
    return user_cache_dir() / "data"
