import dataclasses
import subprocess
import sys

import pytest

from arthoi_bench.cli.main import main


def test_unknown_method_is_a_one_line_user_error(capsys):
    assert main(["run", "--method", "statc", "--dataset", "synth-artic"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "unknown method 'statc'; did you mean 'static'" in err


def test_bad_arguments_exit_2_with_one_line():
    proc = subprocess.run(
        [sys.executable, "-m", "arthoi_bench.cli.main", "run"], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "required" in proc.stderr


def test_ls_methods_lists_descriptions(capsys):
    assert main(["ls", "methods"]) == 0
    out = capsys.readouterr().out
    assert "static" in out and "oracle-3d" in out and "uses GT: depth" in out


def test_ls_ablations_and_options(capsys, monkeypatch):
    monkeypatch.setenv("ARTHOI_BENCH_PLUGINS", "arthoi_bench.testing:PLUGINS")
    assert main(["ls", "ablations", "--method", "dummy"]) == 0
    out = capsys.readouterr().out
    assert "exact" in out and "angle_scale=1.0" in out
    assert main(["ls", "options", "--method", "dummy"]) == 0
    assert "noise_deg" in capsys.readouterr().out


def test_bad_option_and_sample_names(capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("ARTHOI_BENCH_PLUGINS", "arthoi_bench.testing:PLUGINS")
    base = ["run", "-m", "dummy", "-d", "toy", "--out", str(tmp_path)]
    assert main(base + ["-o", "angle_scal=1"]) == 2
    assert "did you mean 'angle_scale'" in capsys.readouterr().err
    assert main(base + ["-o", "angle_scale=abc"]) == 2
    assert "cannot parse 'abc'" in capsys.readouterr().err
    assert main(base + ["--samples", "toy-9"]) == 2
    assert "unknown sample 'toy-9'" in capsys.readouterr().err
    assert main(base + ["--ablation", "exat"]) == 2
    assert "did you mean 'exact'" in capsys.readouterr().err


def test_metric_help_describes_the_metric(capsys):
    assert main(["metric", "rotation_error", "--help"]) == 0
    out = capsys.readouterr().out
    assert "lower is better" in out and "'rad'" in out and "Geodesic angle" in out
    assert main(["metric", "--help"]) == 0
    assert main(["metric"]) == 2
    assert main(["metric", "rotaton_error"]) == 2
    assert "did you mean 'rotation_error'" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "eval", "report", "ls", "synth", "export"])
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert len(capsys.readouterr().out) > 100


def test_run_regenerates_a_stale_synthetic_set_and_keeps_a_current_one(tmp_path, monkeypatch, capsys):
    """A cached set of an older generator version is regenerated before a run; a current one is reused."""
    import json

    from arthoi_bench import registry
    from arthoi_bench.cli.main import _open_dataset
    from arthoi_bench.datasets.synth_artic.generator import SynthConfig, generate_set

    config = SynthConfig(
        width=32, height=24, min_frames=4, max_frames=4, n_points=300, supersample=1, assets=("proc-cabinet",)
    )
    folder = generate_set(tmp_path, 0, config=config, show_progress=False, workers=1)
    spec = registry.get_dataset("synth-artic")
    calls = []

    def fake_generate(root, seed, show_progress=True, force=False):  # noqa: ANN001, ANN202
        calls.append((root, seed, force))
        return folder

    recording = dataclasses.replace(spec, generate=fake_generate)
    monkeypatch.setattr(registry, "get_dataset", lambda name: recording)
    assert _open_dataset("synth-artic", tmp_path, 0, generate=True, show_progress=False).ids()
    assert calls == []  # a tiny set of the current versions: reused, whatever its config
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["generator_version"] = -1  # an older generator wrote it
    (folder / "manifest.json").write_text(json.dumps(manifest))
    _open_dataset("synth-artic", tmp_path, 0, generate=True, show_progress=False)
    assert calls == [(tmp_path, 0, True)]
    assert "another generator or format version" in capsys.readouterr().err
    _open_dataset("synth-artic", tmp_path, 0, generate=False, show_progress=False)  # eval: no regeneration
    assert len(calls) == 1
