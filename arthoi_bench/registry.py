"""Plugin registry over entry points, lazy, with "did you mean" for typos.

Groups: ``arthoi_bench.methods``, ``arthoi_bench.datasets``, ``arthoi_bench.metrics``. Built-ins are
registered the same way in ``pyproject.toml``. Code that is not installed can be added with the
environment variable ``ARTHOI_BENCH_PLUGINS``: a comma-separated list of ``module:attr`` specs, each
naming a :class:`MethodSpec`, :class:`DatasetSpec` or :class:`MetricSpec` (or a list of them).

Lookups are lazy: listing names reads entry-point metadata only; loading a spec imports its module,
which must keep heavy imports (torch, cv2) inside the functions that need them.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from arthoi_bench.api.dataset import DatasetSpec
from arthoi_bench.api.errors import RegistryError
from arthoi_bench.api.method import MethodSpec, suggest
from arthoi_bench.api.metric import MetricSpec

Kind = Literal["methods", "datasets", "metrics"]
KINDS: tuple[Kind, ...] = ("methods", "datasets", "metrics")
PLUGINS_ENV = "ARTHOI_BENCH_PLUGINS"
_SPEC_TYPES = {"methods": MethodSpec, "datasets": DatasetSpec, "metrics": MetricSpec}


@dataclass(frozen=True)
class _Entry:
    name: str
    target: str  # "module:attr"
    loader: Callable[[], object]


# Test seam: replaced by tests to fake installed entry points without installing anything.
def _entry_points(group: str) -> list[tuple[str, str, Callable[[], object]]]:
    return [(ep.name, ep.value, ep.load) for ep in importlib.metadata.entry_points(group=group)]


def _load_target(target: str) -> object:
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise RegistryError(f"{PLUGINS_ENV}: '{target}' is not of the form module:attr")
    try:
        obj: object = importlib.import_module(module_name)
    except ImportError as exc:
        raise RegistryError(f"plugin '{target}': cannot import '{module_name}' ({exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise RegistryError(f"plugin '{target}': module '{module_name}' has no attribute '{attr}'")
        obj = getattr(obj, part)
    return obj


def _env_specs() -> list[object]:
    specs: list[object] = []
    for target in filter(None, (t.strip() for t in os.environ.get(PLUGINS_ENV, "").split(","))):
        loaded = _load_target(target)
        specs.extend(loaded if isinstance(loaded, list | tuple) else [loaded])
    return specs


def _entries(kind: Kind) -> dict[str, _Entry]:
    entries = {name: _Entry(name, value, load) for name, value, load in _entry_points(f"arthoi_bench.{kind}")}
    for spec in _env_specs():
        if not isinstance(spec, tuple(_SPEC_TYPES.values())):
            raise RegistryError(f"{PLUGINS_ENV}: {spec!r} is not a MethodSpec, DatasetSpec or MetricSpec")
        if isinstance(spec, _SPEC_TYPES[kind]):
            entries[spec.name] = _Entry(spec.name, f"${PLUGINS_ENV}", lambda s=spec: s)
    return entries


def names(kind: Kind) -> list[str]:
    """Registered names of one kind, sorted (imports no plugin module except ``ARTHOI_BENCH_PLUGINS``)."""
    return sorted(_entries(kind))


def get(kind: Kind, name: str) -> MethodSpec | DatasetSpec | MetricSpec:
    """Load one spec by name.

    Raises:
        RegistryError: unknown name (with close matches), or a plugin that fails to load or has the
            wrong type.
    """
    entries = _entries(kind)
    if name not in entries:
        raise RegistryError(f"unknown {kind[:-1]} '{name}'{suggest(name, entries)}")
    entry = entries[name]
    try:
        spec = entry.loader()
    except RegistryError:
        raise
    except Exception as exc:  # a broken plugin must not look like an unknown name
        raise RegistryError(
            f"{kind[:-1]} '{name}' ({entry.target}) failed to load: {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(spec, _SPEC_TYPES[kind]):
        raise RegistryError(
            f"{kind[:-1]} '{name}' ({entry.target}) is a {type(spec).__name__}, "
            f"not a {_SPEC_TYPES[kind].__name__}"
        )
    if spec.name != name:
        raise RegistryError(f"{kind[:-1]} entry point '{name}' loads a spec named '{spec.name}'")
    return spec


def get_method(name: str) -> MethodSpec:
    """The :class:`MethodSpec` registered as ``name``."""
    return get("methods", name)  # type: ignore[return-value]


def get_dataset(name: str) -> DatasetSpec:
    """The :class:`DatasetSpec` registered as ``name``."""
    return get("datasets", name)  # type: ignore[return-value]


def get_metric(name: str) -> MetricSpec:
    """The :class:`MetricSpec` registered as ``name``."""
    return get("metrics", name)  # type: ignore[return-value]
