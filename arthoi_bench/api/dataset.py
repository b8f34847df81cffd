"""Dataset plugins: a spec that opens a dataset from a root folder (and generates synthetic ones)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from arthoi_bench.api.sample import Sample


class Dataset(Protocol):
    """An opened dataset: sample ids and samples (with ground truth when the data has it)."""

    name: str
    root: Path

    def ids(self) -> list[str]:
        """Sample ids in a stable order."""

    def get(self, sample_id: str) -> Sample:
        """Load one sample; corrupt or missing files raise DatasetError naming the file."""

    def fingerprint(self) -> dict[str, Any]:
        """What identifies this data (name, version, seed, manifest hash): part of a run's config."""


@dataclass(frozen=True)
class DatasetSpec:
    """A dataset plugin.

    Attributes:
        name: registry name (``--dataset NAME``).
        description: one line for ``arthoi-bench ls datasets``.
        version: format/generator version.
        open: ``open(root, seed) -> Dataset``; ``root`` is the data root (the dataset picks its sub-folder).
        generate: for synthetic datasets, ``generate(root, seed, progress) -> Path`` writes a set;
            None for datasets that must be provided.
        default_seed: the seed of the default set of a synthetic dataset.
        is_current: for synthetic datasets, ``is_current(root, seed) -> bool``: whether the set cached
            there was written by the current generator and format versions (``run`` regenerates a
            stale one instead of running on it); None: never stale.
    """

    name: str
    description: str
    version: str
    open: Callable[[Path, int], Dataset]
    generate: Callable[..., Path] | None = None
    default_seed: int = 0
    is_current: Callable[[Path, int], bool] | None = None

    @property
    def synthetic(self) -> bool:
        """True when the toolkit can generate this dataset itself."""
        return self.generate is not None
