"""Method plugins: a spec (config dataclass + named ablations) and a ``run`` function.

Config fields carry their ``--help`` text in ``field(metadata={"help": ...})``. Ablations are data: a
name, a description and a set of config overrides, so ``arthoi-bench ls ablations`` can list them.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from arthoi_bench.api.errors import UserError
from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import GT_FIELDS, Sample

#: Capability columns of the paper's Table 1.
CAPABILITIES: tuple[str, ...] = ("HOI", "RGB", "Art", "Phy", "ZS")

T = TypeVar("T")


@dataclass(frozen=True)
class Ablation:
    """A named variant of a method: config overrides plus a one-line description."""

    description: str
    overrides: Mapping[str, Any] = field(default_factory=dict)


class RunContext(Protocol):
    """What the runner hands a method besides the sample and config."""

    seed: int
    rng: np.random.Generator
    #: Folder for the sample's extra files (videos, meshes, plots), created by whoever writes there; None
    #: (or absent, for contexts written before it existed): write none.
    artifacts: Path | None

    def log(self, message: str) -> None:
        """Write a line to the run log (and the console when verbose)."""

    def track(self, iterable: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
        """Wrap a long loop in a progress bar."""


RunFn = Callable[[Sample, Any, RunContext], HOIResult]


@dataclass(frozen=True)
class MethodSpec:
    """A method plugin.

    Attributes:
        name: registry name (``arthoi-bench run --method NAME``).
        description: one line for ``arthoi-bench ls methods``.
        config_cls: a dataclass whose fields are the method's options (``-o key=value``).
        run: ``run(sample, config, ctx) -> HOIResult``; import heavy modules inside it, not at module level.
        ablations: named config overrides; ``"full"`` (or the first entry) is the default.
        uses_ground_truth: ground-truth fields (from :data:`GT_FIELDS`) the method reads. Anything listed
            makes the method 3D-/GT-supervised and every table marks it so.
        capabilities: which of :data:`CAPABILITIES` the method has (the paper's Table 1).
        kind: ``"method"``, ``"baseline"``, ``"adapter"`` (imported outputs) or ``"reference"`` (not a
            method: ``ground-truth`` replays the ground truth).
        reference: citation or URL.
    """

    name: str
    description: str
    config_cls: type
    run: RunFn
    ablations: Mapping[str, Ablation] = field(
        default_factory=lambda: {"full": Ablation("the method as configured")}
    )
    uses_ground_truth: tuple[str, ...] = ()
    capabilities: frozenset[str] = frozenset()
    kind: str = "method"
    reference: str = ""

    def __post_init__(self) -> None:
        if not dataclasses.is_dataclass(self.config_cls):
            raise TypeError(f"method '{self.name}': config_cls must be a dataclass")
        unknown = set(self.uses_ground_truth) - set(GT_FIELDS)
        if unknown:
            raise TypeError(f"method '{self.name}': unknown ground-truth fields {sorted(unknown)}")
        if not self.ablations:
            raise TypeError(f"method '{self.name}': at least one ablation is required")
        for ablation in self.ablations.values():
            _apply_overrides(self, self.config_cls(), ablation.overrides, origin="ablation")

    @property
    def default_ablation(self) -> str:
        """``"full"`` when defined, else the first ablation."""
        return "full" if "full" in self.ablations else next(iter(self.ablations))

    @property
    def supervised_3d(self) -> bool:
        """True when the method reads any ground truth (tables mark it)."""
        return bool(self.uses_ground_truth)

    def resolve_config(self, ablation: str | None = None, overrides: Mapping[str, str] | None = None) -> Any:
        """Build the config: defaults, then the ablation's overrides, then the user's ``key=value`` strings.

        Raises:
            UserError: unknown ablation or option (with suggestions), or a value that does not parse.
        """
        ablation = ablation or self.default_ablation
        if ablation not in self.ablations:
            raise UserError(
                f"method '{self.name}' has no ablation '{ablation}'{suggest(ablation, self.ablations)}"
            )
        config = _apply_overrides(
            self, self.config_cls(), self.ablations[ablation].overrides, origin="ablation"
        )
        return _apply_overrides(self, config, overrides or {}, origin="option")

    def options_help(self) -> list[tuple[str, str, str]]:
        """(name, default, help) for every config field."""
        return [
            (f.name, repr(getattr(self.config_cls(), f.name)), f.metadata.get("help", ""))
            for f in dataclasses.fields(self.config_cls)
        ]


def suggest(name: str, known: Iterable[str]) -> str:
    """A ``"; did you mean …?"`` tail for unknown names (empty when nothing is close), plus the known list."""
    known = list(known)
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
    tail = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return f"{tail} (known: {', '.join(sorted(known))})"


def _apply_overrides(spec: MethodSpec, config: Any, overrides: Mapping[str, Any], origin: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(config)}
    hints = typing.get_type_hints(type(config))
    changes = {}
    for key, value in overrides.items():
        if key not in fields:
            raise UserError(f"method '{spec.name}' has no {origin} '{key}'{suggest(key, fields)}")
        changes[key] = parse_value(key, value, hints[key]) if isinstance(value, str) else value
    return dataclasses.replace(config, **changes)


def parse_value(key: str, text: str, annotation: Any) -> Any:
    """Parse a ``-o key=value`` string into the field's type (bool, int, float, str, Literal, tuple)."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    try:
        if annotation is bool:
            lowered = text.lower()
            if lowered not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(text)
            return lowered in ("true", "1", "yes")
        if annotation in (int, float, str):
            return annotation(text)
        if origin is typing.Literal:
            if text not in args:
                raise ValueError(f"choose one of {list(args)}")
            return text
        if origin is tuple:
            item = args[0] if args else str
            return tuple(parse_value(key, part, item) for part in text.split(",") if part)
        if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)) and type(None) in args:
            if text.lower() == "none":
                return None
            inner = next(a for a in args if a is not type(None))
            return parse_value(key, text, inner)
    except ValueError as exc:
        raise UserError(f"option '{key}': cannot parse '{text}' as {annotation} ({exc})") from None
    raise UserError(f"option '{key}': values of type {annotation} cannot be set from the command line")
