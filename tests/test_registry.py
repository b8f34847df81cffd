import subprocess
import sys

import pytest

from arthoi_bench import registry
from arthoi_bench.api import RegistryError
from arthoi_bench.testing import DUMMY_METHOD, TOY_DATASET


@pytest.fixture
def fake_entry_points(monkeypatch):
    """Pretend a third-party package declared entry points (nothing is installed)."""
    table = {
        "arthoi_bench.methods": [
            ("dummy", "arthoi_bench.testing:DUMMY_METHOD", lambda: DUMMY_METHOD),
            ("broken", "nowhere:X", lambda: (_ for _ in ()).throw(ImportError("no module nowhere"))),
        ],
        "arthoi_bench.datasets": [("toy", "arthoi_bench.testing:TOY_DATASET", lambda: TOY_DATASET)],
        "arthoi_bench.metrics": [],
    }
    monkeypatch.setattr(registry, "_entry_points", lambda group: table[group])
    monkeypatch.delenv(registry.PLUGINS_ENV, raising=False)


def test_entry_points_are_found(fake_entry_points):
    assert registry.names("methods") == ["broken", "dummy"]
    assert registry.get_method("dummy") is DUMMY_METHOD
    assert registry.get_dataset("toy") is TOY_DATASET


def test_typo_suggests(fake_entry_points):
    with pytest.raises(RegistryError, match="unknown method 'dumy'; did you mean 'dummy'"):
        registry.get_method("dumy")


def test_broken_plugin_is_reported_as_broken(fake_entry_points):
    with pytest.raises(RegistryError, match="failed to load: ImportError"):
        registry.get_method("broken")


def test_environment_variable_plugins(monkeypatch):
    monkeypatch.setattr(registry, "_entry_points", lambda group: [])
    monkeypatch.setenv(registry.PLUGINS_ENV, "arthoi_bench.testing:PLUGINS")
    assert registry.names("methods") == ["dummy", "dummy-depth", "dummy-hoi"]
    assert registry.names("datasets") == ["toy", "toy-hoi"]
    monkeypatch.setenv(registry.PLUGINS_ENV, "arthoi_bench.testing:NOPE")
    with pytest.raises(RegistryError, match="has no attribute 'NOPE'"):
        registry.names("methods")


def test_builtins_are_registered_as_entry_points():
    assert {"static", "oracle-3d"} <= set(registry.names("methods"))
    assert "synth-artic" in registry.names("datasets")
    assert "rotation_error" in registry.names("metrics")


def test_listing_does_not_import_heavy_modules():
    code = (
        "import sys; from arthoi_bench.cli.main import main;"
        "main(['ls', 'methods']); main(['ls', 'datasets']); main(['ls', 'metrics']);"
        "heavy = [m for m in ('torch', 'cv2', 'mujoco', 'trimesh', 'matplotlib') if m in sys.modules];"
        "print('HEAVY', heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "HEAVY []" in out, out
