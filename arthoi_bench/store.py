"""Run folders: ``runs/<dataset>/<method>/<ablation>/<run-id>/`` (DESIGN.md §3).

Contents: ``config.yaml`` (resolved config and its hash), ``env.json`` (versions, git sha, device),
``results/<sample>.npz|json``, ``metrics/<metric>@v<N>.jsonl``, ``scores.json``, ``log.txt``. Every
write is atomic. The run id defaults to ``cfg-<hash of the config>``, so a different config lands in
a different folder; an explicit ``--run-id`` that already holds another config is refused.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from arthoi_bench.api.errors import StoreError, ValidationError
from arthoi_bench.api.metric import MetricRecord
from arthoi_bench.api.result import HOIResult
from arthoi_bench.fileio import atomic_write_json, atomic_write_text, read_json

_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")
_ENV_PACKAGES = (
    "numpy",
    "scipy",
    "trimesh",
    "embreex",
    "mujoco",
    "opencv-python-headless",
    "torch",
    "anny",
    "smplx",
)


def config_hash(config_doc: Mapping[str, Any]) -> str:
    """Stable 8-hex-digit hash of the identity part of a run config."""
    return hashlib.sha256(json.dumps(config_doc, sort_keys=True, default=str).encode()).hexdigest()[:8]


def check_name(kind: str, name: str) -> str:
    """Refuse names that are unsafe as folder names (sample ids, run ids)."""
    if not _SAFE_NAME.match(name):
        raise StoreError(f"{kind} '{name}' is not a safe file name (letters, digits, . _ + - only)")
    return name


@dataclass(frozen=True)
class RunDir:
    """One run folder."""

    path: Path

    @property
    def config_path(self) -> Path:
        """``config.yaml``."""
        return self.path / "config.yaml"

    @property
    def scores_path(self) -> Path:
        """``scores.json``."""
        return self.path / "scores.json"

    def read_config(self) -> dict[str, Any]:
        """The stored resolved config (raises StoreError when missing/corrupt)."""
        try:
            doc = yaml.safe_load(self.config_path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise StoreError(f"{self.path}: not a run folder (no config.yaml)") from None
        except yaml.YAMLError as exc:
            raise StoreError(f"{self.config_path}: corrupt YAML ({exc})") from None
        if not isinstance(doc, dict) or "identity" not in doc:
            raise StoreError(f"{self.config_path}: field 'identity' is missing")
        return doc

    # ------------------------------------------------------------- results
    def result_stem(self, sample_id: str) -> Path:
        """Path stem of one sample's result pair."""
        return self.path / "results" / check_name("sample id", sample_id)

    def artifact_dir(self, sample_id: str) -> Path:
        """``artifacts/<sample id>/``: a method's extra files for people (videos, meshes, plots)."""
        return self.path / "artifacts" / check_name("sample id", sample_id)

    def has_result(self, sample_id: str) -> bool:
        """Whether a complete result pair exists (the json is written last, so it marks completion)."""
        stem = self.result_stem(sample_id)
        return stem.with_suffix(".json").is_file() and stem.with_suffix(".npz").is_file()

    def result_ids(self) -> list[str]:
        """Sample ids with a complete result, sorted."""
        folder = self.path / "results"
        return sorted(p.stem for p in folder.glob("*.json") if p.with_suffix(".npz").is_file())

    def save_result(self, result: HOIResult) -> None:
        """Store a result atomically."""
        result.save(self.result_stem(result.sample_id))

    def load_result(self, sample_id: str, n_points: int | None = None) -> HOIResult:
        """Load and validate a result."""
        return HOIResult.load(self.result_stem(sample_id), n_points=n_points)

    def result_digest(self, sample_id: str) -> str:
        """Content hash of a result pair (metric records are cached against it)."""
        stem = self.result_stem(sample_id)
        digest = hashlib.sha256()
        for suffix in (".json", ".npz"):
            digest.update(stem.with_suffix(suffix).read_bytes())
        return digest.hexdigest()[:16]

    # ------------------------------------------------------------- metrics
    def metric_path(self, key: str) -> Path:
        """``metrics/<name>@v<N>.jsonl``."""
        return self.path / "metrics" / f"{key}.jsonl"

    def read_metric_records(self, key: str) -> dict[str, tuple[MetricRecord, str]]:
        """Records of one metric by sample id, with the result digest each was computed from."""
        path = self.metric_path(key)
        if not path.is_file():
            return {}
        out = {}
        for line_no, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if not line.strip():
                continue
            try:
                data = json.loads(line)
                out[data["sample_id"]] = (MetricRecord.from_json(data), data.get("result_digest", ""))
            except (json.JSONDecodeError, KeyError, TypeError) as exc:
                raise ValidationError(f"{path}:{line_no}: corrupt metric record ({exc})") from None
        return out

    def write_metric_records(self, key: str, records: Iterable[tuple[MetricRecord, str]]) -> None:
        """Rewrite one metric's records (atomic), sorted by sample id."""
        lines = [
            json.dumps({**record.to_json(), "result_digest": digest}, sort_keys=True, allow_nan=False)
            for record, digest in sorted(records, key=lambda rd: rd[0].sample_id)
        ]
        atomic_write_text(self.metric_path(key), "".join(line + "\n" for line in lines))

    def write_scores(self, scores: Mapping[str, Any]) -> None:
        """Write ``scores.json`` atomically."""
        atomic_write_json(self.scores_path, scores)

    def read_scores(self) -> dict[str, Any]:
        """Read ``scores.json``."""
        return read_json(self.scores_path)

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the folder for this process (``run`` and ``eval`` write results and records).

        Two processes writing one run folder would race on the metric records and the scores (each
        writes back what it read); the second is refused instead. The lock is an advisory ``flock`` on
        ``.lock``, released when the process ends, however it ends.

        Raises:
            StoreError: another process holds the folder.
        """
        import fcntl

        self.path.mkdir(parents=True, exist_ok=True)
        with open(self.path / ".lock", "a+", encoding="utf-8") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.seek(0)
                holder = handle.read().strip() or "another process"
                raise StoreError(
                    f"{self.path} is in use by {holder}; wait for it, or run with another --out or --run-id"
                ) from None
            handle.seek(0)
            handle.truncate()
            handle.write(f"pid {os.getpid()}")
            handle.flush()
            try:
                yield
            finally:
                handle.seek(0)
                handle.truncate()
                fcntl.flock(handle, fcntl.LOCK_UN)

    def log(self, message: str) -> None:
        """Append a timestamped line to ``log.txt``."""
        self.path.mkdir(parents=True, exist_ok=True)
        with open(self.path / "log.txt", "a", encoding="utf-8") as handle:
            handle.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {message}\n")


def open_run(
    out_root: Path, identity: Mapping[str, Any], extra: Mapping[str, Any], run_id: str | None = None
) -> RunDir:
    """Create or reopen the run folder of a config.

    Args:
        out_root: the runs root (``--out``, default ``runs``).
        identity: what defines the run (method, ablation, resolved config, seed, dataset fingerprint);
            hashed into the run id and compared on reopen.
        extra: stored but not hashed (e.g. the data root path).
        run_id: explicit run id; default ``cfg-<hash>``.

    Raises:
        StoreError: the folder exists with another config.
    """
    digest = config_hash(identity)
    run_id = check_name("run id", run_id or f"cfg-{digest}")
    parts = [identity["dataset"]["name"], identity["method"], identity["ablation"], run_id]
    run = RunDir(Path(out_root).joinpath(*(check_name("name", p) for p in parts)))
    if run.config_path.exists():
        stored = run.read_config()
        if stored.get("config_hash") != digest:
            raise StoreError(
                f"{run.path} holds results of another config (hash {stored.get('config_hash')}, requested "
                f"{digest}); choose another --run-id or --out"
            )
    else:
        run.path.mkdir(parents=True, exist_ok=True)
        doc = {"config_hash": digest, "identity": json.loads(json.dumps(identity, default=str)), **extra}
        atomic_write_text(run.config_path, yaml.safe_dump(doc, sort_keys=False))
    atomic_write_json(run.path / "env.json", environment_info())
    return run


def environment_info() -> dict[str, Any]:
    """Versions, git sha and device of this process (written to ``env.json``)."""
    import importlib.metadata

    versions = {}
    for name in _ENV_PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    try:
        versions["arthoi-bench"] = importlib.metadata.version("arthoi-bench")
    except importlib.metadata.PackageNotFoundError:
        versions["arthoi-bench"] = "not installed"
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=5
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        sha = ""
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "machine": platform.machine(),
        "device": "cpu",
        "git_sha": sha or None,
        "packages": versions,
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def find_runs(paths: Sequence[Path]) -> list[RunDir]:
    """Run folders (those with a ``scores.json``) at or below the given paths, sorted, de-duplicated."""
    found: dict[Path, RunDir] = {}
    for path in map(Path, paths):
        if not path.exists():
            raise StoreError(f"{path}: no such run folder")
        candidates = (
            [path]
            if (path / "scores.json").is_file()
            else sorted(p.parent for p in path.rglob("scores.json"))
        )
        for candidate in candidates:
            found[candidate.resolve()] = RunDir(candidate)
    return [found[key] for key in sorted(found)]
