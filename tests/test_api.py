import dataclasses
import zipfile

import numpy as np
import pytest

from arthoi_bench.api import HOIResult, ObjectMotion, ValidationError
from arthoi_bench.api.result import JointEstimate
from arthoi_bench.testing import make_toy_sample


def _result(sample, **kw):
    T = sample.n_frames
    motion = ObjectMotion(
        np.broadcast_to(np.eye(4), (2, T, 4, 4)).copy(),
        np.zeros(len(sample.canonical_object.points), np.int64),
        (None, JointEstimate("revolute", np.array([0.0, 0, 1]), np.zeros(3), np.linspace(0, 1, T))),
    )
    fields = dict(
        sample_id=sample.id,
        method="m",
        ablation="a",
        n_frames=T,
        fps=30.0,
        object_motion=motion,
        timings={"stage1": 1.5},
        diagnostics={"loss": np.arange(3.0), "note": "x"},
    )
    fields.update(kw)
    return HOIResult(**fields)


def test_sample_validates_and_withholds_ground_truth():
    sample = make_toy_sample()
    seen = sample.for_method()
    assert seen.ground_truth is None
    assert sample.ground_truth is not None  # the original is untouched
    only_depth = sample.for_method(["depth"]).ground_truth
    assert (
        only_depth.depth is not None
        and only_depth.part_transforms is None
        and only_depth.point_part_labels is None
    )


def test_unknown_ground_truth_field_is_refused():
    with pytest.raises(ValidationError, match="unknown ground-truth"):
        make_toy_sample().for_method(["transforms"])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda s: {"video": s.video[:, :, :, :2]}, "field 'video' has shape"),
        (lambda s: {"video": s.video.astype(np.float32)}, "dtype"),
        (
            lambda s: {"masks": dataclasses.replace(s.masks, object=s.masks.object[:-1])},
            "mismatched frame counts",
        ),
        (
            lambda s: {"masks": dataclasses.replace(s.masks, object=np.zeros_like(s.masks.object))},
            "is empty in frames",
        ),
        (lambda s: {"fps": float("nan")}, "fps"),
    ],
)
def test_sample_validation_names_the_field(change, message):
    sample = make_toy_sample()
    with pytest.raises(ValidationError, match=message):
        dataclasses.replace(sample, **change(sample))


def test_nan_in_pose_is_rejected():
    sample = make_toy_sample()
    gt = sample.ground_truth
    bad = gt.part_transforms.copy()
    bad[1, 2, 0, 3] = np.nan
    with pytest.raises(ValidationError, match="ground_truth.part_transforms' contains 1 non-finite"):
        dataclasses.replace(sample, ground_truth=dataclasses.replace(gt, part_transforms=bad))
    result = _result(sample)
    bad = result.object_motion.part_transforms.copy()
    bad[0, 1, 1, 1] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        dataclasses.replace(
            result, object_motion=dataclasses.replace(result.object_motion, part_transforms=bad)
        )


def test_result_rejects_non_rigid_and_bad_labels():
    sample = make_toy_sample()
    result = _result(sample)
    scaled = result.object_motion.part_transforms * 1.1
    with pytest.raises(ValidationError, match="non-rigid"):
        dataclasses.replace(
            result, object_motion=dataclasses.replace(result.object_motion, part_transforms=scaled)
        )
    labels = result.object_motion.point_labels + 5
    with pytest.raises(ValidationError, match="outside"):
        dataclasses.replace(
            result, object_motion=dataclasses.replace(result.object_motion, point_labels=labels)
        )
    with pytest.raises(ValidationError, match="P="):
        result.validate(n_points=3)


def test_result_round_trip(tmp_path):
    sample = make_toy_sample()
    result = _result(sample)
    result.save(tmp_path / "r")
    back = HOIResult.load(tmp_path / "r", n_points=len(sample.canonical_object.points))
    np.testing.assert_array_equal(back.object_motion.part_transforms, result.object_motion.part_transforms)
    np.testing.assert_array_equal(back.object_motion.point_labels, result.object_motion.point_labels)
    assert back.object_motion.joints[0] is None
    np.testing.assert_array_equal(back.object_motion.joints[1].states, result.object_motion.joints[1].states)
    assert back.timings == {"stage1": 1.5}
    assert back.diagnostics["note"] == "x"
    np.testing.assert_array_equal(back.diagnostics["loss"], np.arange(3.0))


def test_truncated_result_file_gives_clear_error(tmp_path):
    sample = make_toy_sample()
    _result(sample).save(tmp_path / "r")
    data = (tmp_path / "r.npz").read_bytes()
    (tmp_path / "r.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValidationError, match=r"r\.npz: corrupt or truncated"):
        HOIResult.load(tmp_path / "r")
    (tmp_path / "r.json").write_text("{not json")
    with pytest.raises(ValidationError, match=r"r\.json: not valid JSON"):
        HOIResult.load(tmp_path / "r")


def test_result_file_with_wrong_schema_version(tmp_path):
    import json

    sample = make_toy_sample()
    _result(sample).save(tmp_path / "r")
    meta = json.loads((tmp_path / "r.json").read_text())
    meta["schema_version"] = 99
    (tmp_path / "r.json").write_text(json.dumps(meta))
    with pytest.raises(ValidationError, match="schema_version"):
        HOIResult.load(tmp_path / "r")
    assert zipfile.is_zipfile(tmp_path / "r.npz")
