"""``synth-artic``: seeded monocular videos of articulated objects with ground truth.

Light to import (the registry imports it to list datasets): the generator and its heavy
dependencies (trimesh, embree, MuJoCo) load only when a set is generated.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from arthoi_bench.api import DatasetError, DatasetMissingError, DatasetSpec, Sample
from arthoi_bench.api.method import suggest
from arthoi_bench.datasets.synth_artic.storage import FORMAT_VERSION, read_sample, set_folder
from arthoi_bench.fileio import read_json

NAME = "synth-artic"


class SyntheticSet:
    """A generated set on disk: ``<root>/<name>/seed-<seed>/`` (format: docs/datasets.md).

    The synthetic datasets differ only in their name, sample reader and format version: a subclass sets
    the class attributes ``default_name``, ``read_sample_folder`` (folder → :class:`Sample`, errors
    naming the file and field) and ``format_version``.
    """

    default_name: str = NAME
    read_sample_folder = staticmethod(read_sample)
    format_version: int = FORMAT_VERSION

    def __init__(self, root: Path, seed: int, name: str | None = None) -> None:
        name = self.default_name if name is None else name
        self.name = name
        self.seed = seed
        self.root = set_folder(root, name, seed)
        manifest_path = self.root / "manifest.json"
        if not manifest_path.is_file():
            raise DatasetMissingError(
                f"no {name} set at {self.root} (missing manifest.json); generate it with "
                f"`arthoi-bench synth --dataset {name} --seed {seed} --out {root}`"
            )
        self.manifest = read_json(manifest_path)
        try:
            self._ids = [entry["id"] for entry in self.manifest["samples"]]
        except (KeyError, TypeError):
            raise DatasetError(f"{manifest_path}: field 'samples' is missing or malformed") from None

    def ids(self) -> list[str]:
        """Sample ids in manifest order."""
        return list(self._ids)

    def get(self, sample_id: str) -> Sample:
        """Load one sample (inputs and ground truth); errors name the file."""
        if sample_id not in self._ids:
            raise DatasetError(f"{self.name}: unknown sample '{sample_id}'{suggest(sample_id, self._ids)}")
        return self.read_sample_folder(self.root / sample_id)

    def fingerprint(self) -> dict[str, Any]:
        """Name, format and generator versions, seed and manifest digest."""
        return {
            "name": self.name,
            "version": str(self.format_version),
            "generator_version": self.manifest.get("generator_version"),
            "seed": self.seed,
            "digest": self.manifest.get("digest"),
        }


def _open(root: Path, seed: int) -> SyntheticSet:
    return SyntheticSet(root, seed)


def _generate(root: Path, seed: int, show_progress: bool = True, force: bool = False) -> Path:
    from arthoi_bench.datasets.synth_artic.generator import generate_set

    return generate_set(Path(root), seed, name=NAME, show_progress=show_progress, force=force)


def _is_current(root: Path, seed: int) -> bool:
    from arthoi_bench.datasets.synth_artic.generator import is_complete

    return is_complete(set_folder(root, NAME, seed))


SPEC = DatasetSpec(
    name=NAME,
    description="Videos of articulated objects opening (Meta-World, kitchen, procedural assets), with GT",
    version=str(FORMAT_VERSION),
    open=_open,
    generate=_generate,
    default_seed=0,
    is_current=_is_current,
)
