"""The ``arthoi`` method plugin and the ``rigid`` baseline on a tiny synthetic cabinet."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from arthoi_bench.api.method import MethodSpec
from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample
from arthoi_bench.datasets.synth_artic import SyntheticSet
from arthoi_bench.datasets.synth_artic.generator import SynthConfig, generate_set
from arthoi_bench.methods.arthoi.method import SPEC as ARTHOI
from arthoi_bench.methods.arthoi.method import stage1_config
from arthoi_bench.methods.arthoi.stage2 import Stage2Config
from arthoi_bench.methods.baselines.rigid import SPEC as RIGID
from arthoi_bench.metrics.articulation import ROTATION_ERROR
from arthoi_bench.runner import Context

SEED = 6


def _sample(root: Path, n_frames: tuple[int, int]) -> Sample:
    config = SynthConfig(
        width=64, height=48, min_frames=n_frames[0], max_frames=n_frames[1], n_points=1500, supersample=1,
        assets=("proc-cabinet",),
    )  # fmt: skip
    generate_set(root, SEED, config=config, show_progress=False, workers=1)
    dataset = SyntheticSet(root, SEED)
    return dataset.get(next(iter(dataset.ids())))


@pytest.fixture(scope="module")
def short_sample(tmp_path_factory: pytest.TempPathFactory) -> Sample:
    return _sample(tmp_path_factory.mktemp("synth-short"), (8, 10))


def _run(
    spec: MethodSpec, sample: Sample, ablation: str | None = None, artifacts: Path | None = None
) -> HOIResult:
    start = time.perf_counter()
    config = spec.resolve_config(ablation, {"iterations": "30"})
    ctx = Context(seed=0, show_progress=False, artifacts=artifacts)
    result = spec.run(sample.for_method(spec.uses_ground_truth), config, ctx)
    seconds = time.perf_counter() - start
    record = ROTATION_ERROR.evaluate(result, sample, {})
    print(
        f"\n{spec.name}/{ablation or spec.default_ablation} on {sample.id} (T = {sample.n_frames}): "
        f"{seconds:.1f} s, rotation error {record.status} mean {record.values.get('mean')} "
        f"max {record.values.get('max')}, timings {dict(result.timings)}"
    )
    return result


def _check(result: HOIResult, sample: Sample, n_parts: int) -> None:
    result.validate(n_points=len(sample.canonical_object.points))
    motion = result.object_motion
    assert motion is not None
    assert result.n_frames == sample.n_frames
    assert motion.part_transforms.shape == (n_parts, sample.n_frames, 4, 4)
    assert len(motion.joints) == n_parts
    np.testing.assert_allclose(motion.part_transforms[:, 0], np.broadcast_to(np.eye(4), (n_parts, 4, 4)))
    assert motion.point_labels.min() >= 0 and motion.point_labels.max() < n_parts


def test_ablations_set_the_intended_flags() -> None:
    from arthoi_bench.methods.arthoi.method import stage2_config

    expected = {  # (Stage I: use_La, use_Ls, use_Ltr), (Stage II: use_Lk, use_Ls)
        "full": ((True, True, True), (True, True)),
        "joint_opt": ((True, True, True), (True, True)),
        "no_La": ((False, True, True), (True, True)),
        "no_Lk": ((True, True, True), (False, True)),
        "no_Ls": ((True, False, True), (True, False)),
        "no_Ltr": ((True, True, False), (True, True)),
        "prior_human": ((True, True, True), (True, True)),
    }
    assert set(ARTHOI.ablations) == set(expected)
    for name, (flags_1, flags_2) in expected.items():
        config = stage1_config(ARTHOI.resolve_config(name))
        assert (config.use_La, config.use_Ls, config.use_Ltr) == flags_1, name
        config_2 = stage2_config(ARTHOI.resolve_config(name), seed=0)
        assert (config_2.use_Lk, config_2.use_Ls) == flags_2, name
        assert ARTHOI.resolve_config(name).joint_opt == (name == "joint_opt"), name
        assert (ARTHOI.resolve_config(name).human_iterations == 0) == (name == "prior_human"), name
    rigid = stage1_config(RIGID.resolve_config())
    assert (rigid.use_La, rigid.use_Ls, rigid.use_Ltr) == (False, True, True)
    # The joint prior is arthoi's (a rigid body has no joint); the hold applies to both.
    assert stage1_config(ARTHOI.resolve_config()).joint_prior and not rigid.joint_prior
    assert stage1_config(ARTHOI.resolve_config()).min_part_tracks == rigid.min_part_tracks == 6
    options = {"joint_prior_margin_m": "0.05", "min_part_tracks": "0"}
    custom = stage1_config(ARTHOI.resolve_config(None, options))
    assert (custom.joint_prior_margin_m, custom.min_part_tracks) == (0.05, 0)
    # The joint type is read from the prompt by default; set by name it is taken as given.
    default = ARTHOI.resolve_config()
    assert default.joint_type == "prompt"
    assert stage1_config(default, "The person is opening the drawer.").joint_type == "prismatic"
    assert stage1_config(default, "The person is opening the door.").joint_type == "revolute"
    assert stage1_config(default, "The person is opening the cabinet.").joint_type == "auto"
    assert stage1_config(default).joint_type == "auto"  # no prompt
    auto = ARTHOI.resolve_config(None, {"joint_type": "auto"})
    assert stage1_config(auto, "The person is opening the drawer.").joint_type == "auto"
    with pytest.raises(ValueError, match="joint_type: 'slider'"):
        stage1_config(ARTHOI.resolve_config(None, {"joint_type": "slider"}), "A drawer slides open.")
    # Stage II's mesh collision is on by default and reaches Stage2Config when switched off.
    assert stage2_config(ARTHOI.resolve_config(), seed=0).collision_mesh
    assert not stage2_config(ARTHOI.resolve_config(None, {"collision_mesh": "false"}), seed=0).collision_mesh
    # Stage II's rates and the contact-target gate reach Stage2Config.
    options = {"human_lr_pose": "0.004", "human_lr_root": "0.002", "contact_max_lift_m": "0.25"}
    custom_2 = stage2_config(ARTHOI.resolve_config(None, {**options, "kinematic_surface": "false"}), seed=0)
    assert (custom_2.lr_pose, custom_2.lr_root, custom_2.contact_max_lift_m) == (0.004, 0.002, 0.25)
    # The method holds each contact interval's grasp in the part's frame, pulling the hand's skin there
    # (measured, docs/arthoi.md); Stage2Config keeps the paper's per-frame joint targets.
    method_2 = stage2_config(ARTHOI.resolve_config(), seed=0)
    assert method_2.kinematic_surface and not custom_2.kinematic_surface
    assert method_2.contact_hold and method_2.contact_hold_weight_m == 0.02
    assert not (Stage2Config().contact_hold or Stage2Config().kinematic_surface)
    # The method sweeps the windows and weighs L_r^h as a pixel sum over a 1e5-pixel box (measured,
    # docs/arthoi.md); Stage2Config keeps the paper's plain form.
    default_2 = stage2_config(ARTHOI.resolve_config(), seed=0)
    assert (default_2.window_schedule, default_2.lambda_r) == ("sweep", 1e5)
    assert (Stage2Config().window_schedule, Stage2Config().lambda_r) == ("random", 1.0)
    plain = stage2_config(
        ARTHOI.resolve_config(None, {"human_window_schedule": "random", "lambda_r_human": "1"}), seed=0
    )
    assert (plain.window_schedule, plain.lambda_r) == ("random", 1.0)
    # The free hand's targets go (a hand 0.2 m behind the nearest; measured, docs/arthoi.md); the paper's
    # Stage2Config keeps every target, and 0 switches it off.
    assert default_2.contact_hand_margin_m == 0.2 and Stage2Config().contact_hand_margin_m == 0.0
    off = stage2_config(ARTHOI.resolve_config(None, {"contact_hand_margin_m": "0"}), seed=0)
    assert off.contact_hand_margin_m == 0.0
    assert ARTHOI.capabilities == frozenset({"HOI", "RGB", "Art", "Phy", "ZS"})
    assert not ARTHOI.uses_ground_truth and not RIGID.uses_ground_truth


def test_collision_body_with_joint_opt_is_refused_before_any_work(
    short_sample: Sample, monkeypatch: pytest.MonkeyPatch
) -> None:
    import arthoi_bench.methods.arthoi.flow_segmentation as segmentation
    from arthoi_bench.api.errors import UserError

    def no_segmentation(*args: object, **kwargs: object) -> None:
        raise AssertionError("segmentation ran before the options were checked")

    monkeypatch.setattr(segmentation, "segment_parts", no_segmentation)
    config = ARTHOI.resolve_config("joint_opt", {"collision_body": "true"})
    with pytest.raises(UserError, match="collision_body is not available with joint_opt"):
        ARTHOI.run(short_sample.for_method(()), config, Context(seed=0, show_progress=False))
    # The signed L_c and the mesh L_c both replace the paper's: asking for both is refused too.
    config = ARTHOI.resolve_config(None, {"collision_signed": "true"})
    with pytest.raises(UserError, match="collision_mesh=false"):
        ARTHOI.run(short_sample.for_method(()), config, Context(seed=0, show_progress=False))
    config = ARTHOI.resolve_config(None, {"human_window_schedule": "cyclic"})
    with pytest.raises(UserError, match="'cyclic' is not one of random, sweep"):
        ARTHOI.run(short_sample.for_method(()), config, Context(seed=0, show_progress=False))
    config = ARTHOI.resolve_config(None, {"joint_type": "hinge"})
    with pytest.raises(UserError, match="'hinge' is not one of prompt, auto, prismatic, revolute"):
        ARTHOI.run(short_sample.for_method(()), config, Context(seed=0, show_progress=False))


@pytest.mark.parametrize("option", ["region_veto", "fill_through"])
@pytest.mark.parametrize("value", ["true", "false"])
def test_segmentation_options_reach_the_segmentation(
    short_sample: Sample, monkeypatch: pytest.MonkeyPatch, option: str, value: str
) -> None:
    import arthoi_bench.methods.arthoi.flow_segmentation as segmentation

    seen = []

    class Stop(Exception):
        pass

    def capture(sample: object, config: segmentation.FlowSegmentationConfig, **kwargs: object) -> None:
        seen.append(getattr(config, option))
        raise Stop

    monkeypatch.setattr(segmentation, "segment_parts", capture)
    config = ARTHOI.resolve_config(None, {option: value})
    with pytest.raises(Stop):
        ARTHOI.run(short_sample.for_method(()), config, Context(seed=0, show_progress=False))
    assert seen == [value == "true"]


def test_spec_modules_import_no_torch() -> None:
    code = (
        "import sys, arthoi_bench.methods.arthoi.method, arthoi_bench.methods.baselines.rigid; "
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_arthoi_on_short_sample(short_sample: Sample) -> None:
    result = _run(ARTHOI, short_sample)
    n_parts = result.object_motion.part_transforms.shape[0]  # type: ignore[union-attr]
    # A sample whose door has not started moving yet gives the static result (K = 1).
    assert n_parts in (1, 2)
    _check(result, short_sample, n_parts)
    assert {"gaussians", "segmentation", "total"} <= set(result.timings)
    if n_parts == 2:  # Stage I ran: per part, its searched frames, where its hinge became a box edge
        assert result.diagnostics["stage1_relocalised"].shape == (1, short_sample.n_frames)
        assert result.diagnostics["stage1_edge_hinge_from"].shape == (1,)
        assert result.diagnostics["stage1_slide_from"].shape == (1,)  # and where it began to slide


def test_rigid_on_short_sample(short_sample: Sample, tmp_path: Path) -> None:
    result = _run(RIGID, short_sample, artifacts=tmp_path / "artifacts")
    _check(result, short_sample, 1)
    assert (result.object_motion.point_labels == 0).all()  # type: ignore[union-attr]
    assert {"gaussians", "tracking", "stage1", "outputs"} <= set(result.timings)
    names = {
        "gaussians_ply": "gaussians.ply", "overlay_mp4": "overlay.mp4", "stage1_loss_png": "stage1_loss.png"
    }  # fmt: skip
    assert result.diagnostics["outputs"] == names
    for name in names.values():
        assert (tmp_path / "artifacts" / name).stat().st_size > 0


@pytest.mark.slow
@pytest.mark.parametrize("ablation", ["full", "no_La", "no_Ls", "no_Ltr", "rigid"])
def test_moving_sample(tmp_path_factory: pytest.TempPathFactory, ablation: str) -> None:
    sample = _sample(tmp_path_factory.getbasetemp() / "synth-moving", (20, 20))
    if ablation == "rigid":
        _check(_run(RIGID, sample), sample, 1)
        return
    result = _run(ARTHOI, sample, ablation)
    _check(result, sample, 2)
    assert np.isfinite(result.diagnostics["stage1_loss_curves"][1:, 0]).all()
    assert result.diagnostics["n_binding_pairs"] >= 0
    # One moving part: its searched frames and the frame its hinge became a box edge (−1: never).
    assert result.diagnostics["stage1_relocalised"].shape == (1, sample.n_frames)
    assert result.diagnostics["stage1_edge_hinge_from"].shape == (1,)
    assert -1 <= int(result.diagnostics["stage1_edge_hinge_from"][0]) < sample.n_frames
    assert -1 <= int(result.diagnostics["stage1_slide_from"][0]) < sample.n_frames
