"""Where data and runs live by default."""

from __future__ import annotations

import os
from pathlib import Path

DATA_ENV = "ARTHOI_DATA"


def user_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/arthoi-bench`` (default ``~/.cache/arthoi-bench``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "arthoi-bench"


def resolve_data_root(cli_value: str | os.PathLike | None = None) -> Path:
    """Data root: ``--data-root``, else ``$ARTHOI_DATA``, else ``<user cache>/data``."""
    if cli_value:
        return Path(cli_value).expanduser()
    if os.environ.get(DATA_ENV):
        return Path(os.environ[DATA_ENV]).expanduser()
    return user_cache_dir() / "data"
