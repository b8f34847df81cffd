"""Contracts between datasets, methods, metrics and reports (see docs/conventions.md)."""

from arthoi_bench.api.dataset import Dataset, DatasetSpec
from arthoi_bench.api.errors import (
    ArthoiError,
    BodyModelError,
    DatasetError,
    DatasetMissingError,
    RegistryError,
    StoreError,
    UserError,
    ValidationError,
)
from arthoi_bench.api.method import CAPABILITIES, Ablation, MethodSpec, RunContext
from arthoi_bench.api.metric import MetricRecord, MetricSpec
from arthoi_bench.api.result import HOIResult, HumanMotion, JointEstimate, ObjectMotion
from arthoi_bench.api.sample import (
    GT_FIELDS,
    Camera,
    CanonicalObject,
    GroundTruth,
    Masks,
    PosePrior,
    Sample,
    Scene,
)

__all__ = [
    "CAPABILITIES",
    "GT_FIELDS",
    "Ablation",
    "ArthoiError",
    "BodyModelError",
    "Camera",
    "CanonicalObject",
    "Dataset",
    "DatasetError",
    "DatasetMissingError",
    "DatasetSpec",
    "GroundTruth",
    "HOIResult",
    "HumanMotion",
    "JointEstimate",
    "Masks",
    "MethodSpec",
    "MetricRecord",
    "MetricSpec",
    "ObjectMotion",
    "PosePrior",
    "RegistryError",
    "RunContext",
    "Sample",
    "Scene",
    "StoreError",
    "UserError",
    "ValidationError",
]
