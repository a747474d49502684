"""riskenv, controllers and baselines import in one direction, with no circles (the order
is :data:`layers.LAYERS`), and the checker itself finds a planted circle and a planted
upward import."""

from __future__ import annotations

from pathlib import Path

import layers
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_no_import_circles():
    assert layers.circles(layers.graph(ROOT)) == []


def test_imports_follow_the_layer_order():
    assert layers.upward(layers.graph(ROOT)) == []


def test_every_module_is_in_a_layer():
    for name in layers.modules(ROOT):
        layers.layer(name)  # raises for a module of no layer


def test_the_graph_reads_every_form_of_import():
    edges = layers.graph(ROOT)
    # from riskenv.sim.overlays import PALETTE (a name) resolves to the module
    assert "riskenv.sim.overlays" in edges["controllers.mpc"]
    # from riskenv.episodes import columns (a module) resolves to the submodule
    assert "riskenv.episodes.columns" in edges["riskenv.episodes.loop"]
    # an import for types only counts: observation reads Scenario under TYPE_CHECKING
    assert "riskenv.scenarios.scenario" in edges["riskenv.envs.observation"]


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    for package in layers.PACKAGES:
        (tmp_path / package).mkdir(exist_ok=True)
        (tmp_path / package / "__init__.py").touch()
    return tmp_path


def test_a_planted_circle_is_found(tmp_path):
    root = _tree(
        tmp_path,
        {
            "riskenv/sim/__init__.py": "",
            "riskenv/sim/world.py": "from riskenv.sim.render import Frame\n",
            "riskenv/sim/render.py": (
                "from typing import TYPE_CHECKING\n"
                "if TYPE_CHECKING:\n    from riskenv.sim import world\n"
            ),
        },
    )
    assert layers.circles(layers.graph(root)) == [["riskenv.sim.render", "riskenv.sim.world"]]


def test_a_planted_upward_import_is_found(tmp_path):
    root = _tree(
        tmp_path,
        {
            "riskenv/checks.py": "",
            "riskenv/sim/__init__.py": "",
            "riskenv/sim/world.py": "def f():\n    from riskenv.evaluate import run\n",
            "riskenv/evaluate/__init__.py": "from riskenv.sim import world\n",
            "controllers/mpc.py": "from riskenv import checks\n",
        },
    )
    edges = layers.graph(root)
    assert layers.upward(edges) == [
        "riskenv.sim.world -> riskenv.evaluate (riskenv.evaluate is above riskenv.sim)"
    ]
    assert layers.circles(edges) == [["riskenv.evaluate", "riskenv.sim.world"]]


def test_the_faces_sit_above_riskenv_and_below_controllers():
    assert layers.layer("riskenv") > layers.layer("riskenv.calibrate.calibration")
    assert layers.layer("riskenv.policy") < layers.layer("controllers.mpc")
    assert layers.layer("riskenv.envs.policy") == layers.layer("riskenv.envs.navigation")
    with pytest.raises(ValueError, match=r"module 'elsewhere\.x' is in no layer"):
        layers.layer("elsewhere.x")
