"""Metric plugins: pure functions on arrays plus metadata (name, version, unit, direction, params).

A metric evaluates one (result, sample) pair into a :class:`MetricRecord` (values per sample, and
optionally per-frame values for pooled aggregation) and aggregates records into scores. Records keep
the metric's version and parameters; reports refuse to mix versions in one column.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample

Status = Literal["ok", "not_applicable", "unavailable"]


@dataclass(frozen=True)
class MetricRecord:
    """One metric on one sample.

    Attributes:
        metric: metric name; version: metric version.
        sample_id: the sample scored.
        params: the parameters used (thresholds etc.).
        values: named scalar values in SI units (None where undefined).
        per_frame: named per-frame series (pooled by aggregation), SI units.
        status: ``"ok"``, ``"not_applicable"`` (e.g. no joint estimate) or ``"unavailable"``
            (e.g. no weights).
        reason: why a record is not ``"ok"``.
    """

    metric: str
    version: int
    sample_id: str
    params: Mapping[str, Any]
    values: Mapping[str, float | None] = field(default_factory=dict)
    per_frame: Mapping[str, Sequence[float]] = field(default_factory=dict)
    status: Status = "ok"
    reason: str = ""

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict (one line of ``metrics/<name>@v<N>.jsonl``)."""
        return {
            "metric": self.metric,
            "version": self.version,
            "sample_id": self.sample_id,
            "params": dict(self.params),
            "values": dict(self.values),
            "per_frame": {k: [float(x) for x in v] for k, v in self.per_frame.items()},
            "status": self.status,
            "reason": self.reason,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> MetricRecord:
        """Inverse of :meth:`to_json`."""
        return cls(
            **{
                k: data[k]
                for k in (
                    "metric",
                    "version",
                    "sample_id",
                    "params",
                    "values",
                    "per_frame",
                    "status",
                    "reason",
                )
            }
        )


@dataclass(frozen=True)
class MetricSpec:
    """A metric plugin.

    Attributes:
        name: registry name; version: bump when the definition changes.
        description: the definition in one or two sentences (``arthoi-bench metric NAME --help``).
        unit: unit of the aggregated headline values as reported (e.g. ``"deg"``).
        higher_is_better: direction (reports draw ↑/↓ from it).
        requires: fields it needs, e.g. ``("result.object_motion", "gt.part_transforms")``.
        params: default parameters.
        evaluate: ``evaluate(result, sample, params) -> MetricRecord`` (sample carries ground truth).
        aggregate: ``aggregate(records) -> {key: value}`` over the ``"ok"`` records of a run.
        headline: the aggregated keys reports show, in order.
        value_units: SI units of aggregated keys whose unit is not ``unit`` (e.g. a count or a ratio).
    """

    name: str
    version: int
    description: str
    unit: str
    higher_is_better: bool
    requires: tuple[str, ...]
    params: Mapping[str, Any]
    evaluate: Callable[[HOIResult, Sample, Mapping[str, Any]], MetricRecord]
    aggregate: Callable[[Sequence[MetricRecord]], dict[str, float | None]]
    headline: tuple[str, ...] = ()
    value_units: Mapping[str, str] = field(default_factory=dict)

    def unit_of(self, key: str) -> str:
        """SI unit of one aggregated value."""
        return self.value_units.get(key, self.unit)

    @property
    def key(self) -> str:
        """File stem of its records: ``<name>@v<version>``."""
        return f"{self.name}@v{self.version}"
