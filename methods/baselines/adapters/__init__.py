"""Baseline adapters: other methods' native outputs → HOIResult files (``arthoi-bench import``).

One module per native layout (docs/baselines.md): :mod:`.chois`, :mod:`.lingo`, :mod:`.trumans`,
:mod:`.d3d_hoi`, :mod:`.dadn3d` (3DADN), :mod:`.object_pose` (generic per-frame object poses, e.g.
SAM3D + FoundationPose), :mod:`.smplx_params` (generic SMPL-X parameters) and :mod:`.zerohsi`. Each
registers a :class:`~arthoi_bench.api.method.MethodSpec` of kind ``"adapter"`` (entry points in
pyproject.toml) whose ``run`` refuses to run and whose :meth:`~.base.BaselineAdapter.import_sample`
converts one sample folder; frame and unit changes live in :mod:`.base`.
"""

from __future__ import annotations

#: Adapter name → ``module:SPEC`` (the entry points; this package's registry of adapters).
ADAPTER_SPECS: dict[str, str] = {
    "chois": "arthoi_bench.methods.baselines.adapters.chois:SPEC",
    "lingo": "arthoi_bench.methods.baselines.adapters.lingo:SPEC",
    "trumans": "arthoi_bench.methods.baselines.adapters.trumans:SPEC",
    "d3d-hoi": "arthoi_bench.methods.baselines.adapters.d3d_hoi:SPEC",
    "3dadn": "arthoi_bench.methods.baselines.adapters.dadn3d:SPEC",
    "object-pose": "arthoi_bench.methods.baselines.adapters.object_pose:SPEC",
    "smplx-params": "arthoi_bench.methods.baselines.adapters.smplx_params:SPEC",
    "zerohsi": "arthoi_bench.methods.baselines.adapters.zerohsi:SPEC",
}
