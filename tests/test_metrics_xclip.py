"""Tests of metrics/xclip.py on a tiny random X-CLIP model and a tiny CLIP tokenizer built here, offline.

Only the last test (``needs_weights``) uses the real ``microsoft/xclip-base-patch32``, when it is cached.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import socket
import string
import sys
from pathlib import Path

import numpy as np
import pytest

from arthoi_bench.api import HOIResult, HumanMotion
from arthoi_bench.metrics import xclip
from arthoi_bench.metrics.xclip import (
    DEFAULT_MODEL_ID,
    GENERIC_PROMPTS,
    XCLIP_SCORE,
    XCLIPUnavailable,
    aggregate_xclip,
    candidate_prompts,
    clip_frame_indices,
    prompt_probabilities,
    resolve_model_path,
)
from arthoi_bench.testing import make_toy_hoi_sample

PROMPT = "The person is opening the door."


def _write_tiny_tokenizer(folder: Path) -> tuple[Path, Path]:
    """A CLIP BPE vocabulary of letters, digits and a little punctuation (each alone and word-final)."""
    symbols = list(string.ascii_lowercase + string.digits + ".,'-")
    merges = [("o", "p"), ("e", "n"), ("i", "n"), ("in", "g</w>"), ("o", "o"), ("t", "h")]
    vocab: dict[str, int] = {}
    for token in symbols + [s + "</w>" for s in symbols] + [a + b for a, b in merges]:
        vocab.setdefault(token, len(vocab))
    # The end-of-text token must have the largest id: X-CLIP pools the text at argmax(input_ids).
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    vocab_file, merges_file = folder / "vocab.json", folder / "merges.txt"
    vocab_file.write_text(json.dumps(vocab))
    merges_file.write_text("#version: 0.2\n" + "".join(f"{a} {b}\n" for a, b in merges))
    return vocab_file, merges_file


def _require_backend() -> None:
    pytest.importorskip("transformers")
    pytest.importorskip("torch")


def _build_tiny_xclip(folder: Path) -> None:
    import torch
    from transformers import CLIPTokenizer, XCLIPConfig, XCLIPModel, XCLIPProcessor

    try:  # transformers ≥ 5 names the torchvision-free backend explicitly
        from transformers import VideoMAEImageProcessorPil as ImageProcessor
    except ImportError:
        from transformers import VideoMAEImageProcessor as ImageProcessor

    folder.mkdir(parents=True, exist_ok=True)
    tokenizer = CLIPTokenizer(*map(str, _write_tiny_tokenizer(folder)))
    image_processor = ImageProcessor(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32})
    XCLIPProcessor(image_processor=image_processor, tokenizer=tokenizer).save_pretrained(folder)
    config = XCLIPConfig(
        text_config=dict(
            vocab_size=len(tokenizer), hidden_size=32, intermediate_size=64, num_hidden_layers=1,
            num_attention_heads=2, max_position_embeddings=48,
        ),
        vision_config=dict(
            hidden_size=32, intermediate_size=64, num_hidden_layers=1, num_attention_heads=2,
            mit_hidden_size=32, mit_intermediate_size=64, mit_num_attention_heads=2, image_size=32,
            patch_size=16, num_frames=8,
        ),
        projection_dim=32, prompt_layers=1, prompt_num_attention_heads=2,
    )  # fmt: skip
    torch.manual_seed(0)
    XCLIPModel(config).save_pretrained(folder)


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    _require_backend()
    folder = tmp_path_factory.mktemp("xclip") / "tiny-xclip"
    _build_tiny_xclip(folder)
    return folder


@pytest.fixture(autouse=True)
def _no_user_model(monkeypatch):
    """Tests see neither the user's $ARTHOI_XCLIP_MODEL nor their Hugging Face cache."""
    monkeypatch.delenv(xclip.MODEL_ENV, raising=False)
    for name in ("HF_HOME", "HUGGINGFACE_HUB_CACHE", "XDG_CACHE_HOME"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("HF_HUB_CACHE", "/nonexistent/hf-hub-cache")


def _sample(n_frames: int = 12, **changes):
    sample = make_toy_hoi_sample(n_frames=n_frames)
    return dataclasses.replace(sample, **changes) if changes else sample


def _result(sample, render: np.ndarray | None = None, human: bool = True) -> HOIResult:
    """The sample's pose prior passed through as the human motion (a box human), optionally a render."""
    prior = sample.pose_prior
    motion = HumanMotion(prior.body_model, dict(prior.params), dict(prior.constants)) if human else None
    return HOIResult(
        sample_id=sample.id, method="test", ablation="default", n_frames=sample.n_frames, fps=sample.fps,
        human_motion=motion, render=render,
    )  # fmt: skip


# ----------------------------------------------------------------------------------------- score
def test_score_is_a_probability_of_the_rendered_motion(tiny_model, monkeypatch):
    from arthoi_bench.render import mesh_video

    calls = []
    real_render = mesh_video.render_sequence

    def spy(sequence, camera, frames=None, **kwargs):
        calls.append(list(frames))
        return real_render(sequence, camera, frames=frames, **kwargs)

    monkeypatch.setattr(mesh_video, "render_sequence", spy)
    sample = _sample()
    record = XCLIP_SCORE.evaluate(_result(sample), sample, {"model_path": str(tiny_model)})
    assert record.status == "ok", record.reason
    assert 0.0 < record.values["xclip"] < 1.0
    assert record.params["video_source"] == "rendered"
    assert calls == [list(range(8))]  # only the 8 sampled frames are rendered
    assert record.params["candidates"] == [*GENERIC_PROMPTS, PROMPT]
    assert record.params["candidate_source"] == "builtin"
    assert record.params["frame_indices"] == [list(range(8))]
    assert record.params["model_path"] == str(tiny_model)
    assert record.values["chance"] == pytest.approx(1 / 11) and record.values["n_candidates"] == 11
    json.dumps(record.to_json())  # a record line must be JSON

    # Scoring the rendered video as the result's own render gives the same number.
    full = real_render(xclip_sequence(sample), sample.camera)
    rendered = XCLIP_SCORE.evaluate(_result(sample, render=full), sample, {"model_path": str(tiny_model)})
    assert rendered.params["video_source"] == "result.render"
    assert rendered.values["xclip"] == pytest.approx(record.values["xclip"], abs=1e-12)


def xclip_sequence(sample):
    from arthoi_bench.metrics.sequence import build_sequence

    return build_sequence(_result(sample), sample)


def test_probabilities_over_the_candidates_sum_to_one(tiny_model):
    rng = np.random.default_rng(0)
    clips = rng.integers(0, 256, (2, 8, 12, 16, 3), dtype=np.uint8)
    candidates = ["a person opening a door", "a person walking", PROMPT]
    probabilities = prompt_probabilities(clips, candidates, tiny_model)
    assert probabilities.shape == (2, 3)
    np.testing.assert_allclose(probabilities.sum(axis=1), 1.0, atol=1e-12)
    assert np.all((probabilities > 0) & (probabilities < 1))
    with pytest.raises(ValueError, match="8 frames"):
        prompt_probabilities(clips[:, :5], candidates, tiny_model)


def test_same_input_same_score(tiny_model):
    sample = _sample()
    params = {"model_path": str(tiny_model)}
    first = XCLIP_SCORE.evaluate(_result(sample), sample, params)
    second = XCLIP_SCORE.evaluate(_result(sample), sample, params)
    xclip._load_cached.cache_clear()  # a fresh load from disk, too
    third = XCLIP_SCORE.evaluate(_result(sample), sample, params)
    assert first.values == second.values == third.values


def test_the_render_is_what_is_scored(tiny_model):
    sample = _sample(n_frames=10)
    rng = np.random.default_rng(1)
    video = rng.integers(0, 256, (10, 12, 16, 3), dtype=np.uint8)
    record = XCLIP_SCORE.evaluate(_result(sample, render=video), sample, {"model_path": str(tiny_model)})
    expected = prompt_probabilities(video[None, :8], record.params["candidates"], tiny_model)[0]
    assert record.values["xclip"] == pytest.approx(expected[-1], abs=1e-12)
    assert record.values["top1"] == float(np.argmax(expected) == len(expected) - 1)
    # A result with a render but no human motion is still scored (its render is the synthesis).
    no_human = XCLIP_SCORE.evaluate(
        _result(sample, video, human=False), sample, {"model_path": str(tiny_model)}
    )
    assert no_human.values == record.values


# --------------------------------------------------------------------------------------- windows
def test_window_definitions():
    np.testing.assert_array_equal(clip_frame_indices(20, "start"), [np.arange(8)])
    np.testing.assert_array_equal(clip_frame_indices(20, "center"), [np.arange(6, 14)])  # (20 − 8) // 2
    np.testing.assert_array_equal(clip_frame_indices(21, "center"), [np.arange(6, 14)])  # floor
    np.testing.assert_array_equal(
        clip_frame_indices(20, "multi", n_windows=3), [np.arange(8), np.arange(6, 14), np.arange(12, 20)]
    )
    np.testing.assert_array_equal(
        clip_frame_indices(9, "multi", n_windows=4), [np.arange(8), np.arange(1, 9)]
    )
    np.testing.assert_array_equal(clip_frame_indices(5, "center"), [[0, 1, 2, 3, 4, 4, 4, 4]])  # last repeats
    np.testing.assert_array_equal(
        clip_frame_indices(20, "start", frame_sample_rate=2.0), [np.arange(0, 16, 2)]
    )
    with pytest.raises(ValueError, match="window"):
        clip_frame_indices(20, "middle")


def test_center_and_multi_windows_pick_the_documented_frames(tiny_model):
    sample = _sample(n_frames=20)
    video = np.random.default_rng(2).integers(0, 256, (20, 12, 16, 3), dtype=np.uint8)
    result = _result(sample, render=video)
    base = {"model_path": str(tiny_model)}
    center = XCLIP_SCORE.evaluate(result, sample, {**base, "window": "center"})
    assert center.params["frame_indices"] == [list(range(6, 14))]
    multi = XCLIP_SCORE.evaluate(result, sample, {**base, "window": "multi", "n_windows": 3})
    windows = [list(range(0, 8)), list(range(6, 14)), list(range(12, 20))]
    assert multi.params["frame_indices"] == windows and multi.values["n_windows"] == 3
    per_window = prompt_probabilities(video[np.array(windows)], multi.params["candidates"], tiny_model)
    assert multi.values["xclip"] == pytest.approx(per_window[:, -1].mean(), abs=1e-12)
    # The centre window alone is the multi run's second window; scored in a batch of one instead of
    # three, float32 matmuls may round differently (seen: 1.7e-6 relative on a CI machine).
    assert center.values["xclip"] == pytest.approx(per_window[1, -1], rel=1e-5)
    others = np.delete(per_window[:, -1], 1)
    own_gap = abs(per_window[1, -1] - center.values["xclip"])
    assert np.abs(others - center.values["xclip"]).min() > 10 * own_gap  # not the other windows' score


# ------------------------------------------------------------------------------------ candidates
def test_candidate_sources():
    assert candidate_prompts("b", ["a", "b", "a"], {}) == (["a", "b"], "param")  # duplicates dropped
    assert candidate_prompts("c", ["a", "b"], {}) == (["a", "b", "c"], "param")  # own prompt added
    assert candidate_prompts("x", None, {"candidate_prompts": ["x", "y"]}) == (["x", "y"], "provenance")
    prompts, source = candidate_prompts("a person opening a door", None, {})
    assert source == "builtin" and prompts == list(GENERIC_PROMPTS)


def test_candidates_param_and_provenance_are_recorded(tiny_model):
    sample = _sample(provenance={"dataset": "toy-hoi", "candidate_prompts": ["a person walking", PROMPT]})
    record = XCLIP_SCORE.evaluate(_result(sample), sample, {"model_path": str(tiny_model)})
    assert record.params["candidates"] == ["a person walking", PROMPT]
    assert record.params["candidate_source"] == "provenance"
    assert record.values["chance"] == 0.5
    given = XCLIP_SCORE.evaluate(
        _result(sample), sample, {"model_path": str(tiny_model), "candidates": ["a person lifting a box"]}
    )
    assert given.params["candidates"] == ["a person lifting a box", PROMPT]
    assert given.params["candidate_source"] == "param"


# ------------------------------------------------------------------------ unavailable / n.a.
def test_no_weights_is_unavailable_never_a_number(tmp_path):
    _require_backend()  # without the packages the reason is "not installed" (next test)
    sample = _sample()
    missing = tmp_path / "no-such-model"
    record = XCLIP_SCORE.evaluate(_result(sample), sample, {"model_path": str(missing)})
    assert record.status == "unavailable"
    assert record.reason == f"X-CLIP: unavailable, no weights at {missing}"
    assert record.values == {}
    (tmp_path / "empty").mkdir()
    empty = XCLIP_SCORE.evaluate(_result(sample), sample, {"model_path": str(tmp_path / "empty")})
    assert empty.status == "unavailable" and empty.values == {}
    # The default: the (here empty) Hugging Face cache entry of the paper's model.
    default = XCLIP_SCORE.evaluate(_result(sample), sample, {})
    expected = Path("/nonexistent/hf-hub-cache") / "models--microsoft--xclip-base-patch32"
    assert (
        default.status == "unavailable" and default.reason == f"X-CLIP: unavailable, no weights at {expected}"
    )
    assert aggregate_xclip([record, default]) == {
        "xclip": None,
        "top1": None,
        "chance": None,
        "n_samples": 0.0,
    }


def test_without_transformers_it_is_unavailable(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "transformers", None)  # makes `import transformers` fail
    sample = _sample()
    record = XCLIP_SCORE.evaluate(_result(sample), sample, {"model_path": str(tmp_path)})
    assert record.status == "unavailable"
    assert record.reason == "X-CLIP: unavailable, transformers not installed"
    assert record.values == {}


def test_nothing_to_score_is_not_applicable(tiny_model):
    sample = _sample()
    record = XCLIP_SCORE.evaluate(_result(sample, human=False), sample, {"model_path": str(tiny_model)})
    assert record.status == "not_applicable" and record.reason == "result has no human motion and no render"
    no_prompt = _sample(prompt="")
    record = XCLIP_SCORE.evaluate(_result(no_prompt), no_prompt, {"model_path": str(tiny_model)})
    assert record.status == "not_applicable" and record.reason == "sample has no prompt"


# ------------------------------------------------------------------------- finding the weights
def _fake_hf_cache(cache: Path, model: Path, repo_id: str = DEFAULT_MODEL_ID) -> Path:
    """The hub cache layout: models--owner--name/{refs/main, snapshots/<commit>/files}."""
    commit = "0123456789abcdef0123456789abcdef01234567"
    entry = cache / f"models--{repo_id.replace('/', '--')}"
    snapshot = entry / "snapshots" / commit
    shutil.copytree(model, snapshot)
    (entry / "refs").mkdir(parents=True)
    (entry / "refs" / "main").write_text(commit)
    return snapshot


def test_hf_cache_found_offline_with_hf_hub_offline(tiny_model, tmp_path, monkeypatch):
    snapshot = _fake_hf_cache(tmp_path / "hub", tiny_model)
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "hub"))

    def no_network(*args, **kwargs):
        raise AssertionError("X-CLIP tried to open a network connection")

    monkeypatch.setattr(socket.socket, "connect", no_network)
    assert resolve_model_path() == snapshot
    assert resolve_model_path(DEFAULT_MODEL_ID) == snapshot
    sample = _sample()
    record = XCLIP_SCORE.evaluate(_result(sample), sample, {})
    assert record.status == "ok", record.reason
    assert record.params["model_path"] == str(snapshot)
    # HF_HOME/hub is the fallback location, and $ARTHOI_XCLIP_MODEL wins over the cache.
    monkeypatch.delenv("HF_HUB_CACHE")
    monkeypatch.setenv("HF_HOME", str(tmp_path))
    assert resolve_model_path() == snapshot
    monkeypatch.setenv(xclip.MODEL_ENV, str(tiny_model))
    assert resolve_model_path() == tiny_model
    with pytest.raises(XCLIPUnavailable, match="no weights at"):
        resolve_model_path("someone/not-cached")


# ------------------------------------------------------------------------------ the real model
@pytest.mark.needs_weights
def test_real_xclip_base_patch32(monkeypatch):
    """Runs on microsoft/xclip-base-patch32 when the user has it ($ARTHOI_XCLIP_MODEL or the HF cache)."""
    monkeypatch.undo()  # this one looks where the user keeps the weights
    try:
        folder = resolve_model_path()
    except XCLIPUnavailable as error:
        pytest.skip(str(error))
    sample = _sample(n_frames=16)
    record = XCLIP_SCORE.evaluate(_result(sample), sample, {"model_path": str(folder), "window": "multi"})
    assert record.status == "ok", record.reason
    assert 0.0 < record.values["xclip"] < 1.0 and record.values["n_windows"] == 4
    clips = np.zeros((1, 8, 224, 224, 3), np.uint8)
    np.testing.assert_allclose(prompt_probabilities(clips, GENERIC_PROMPTS, folder).sum(), 1.0, atol=1e-9)
