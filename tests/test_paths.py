"""The paths users rely on (../shared/design/architecture.md, "Paths that must keep
working") keep working after the layout move, each in a fresh interpreter that turns
DeprecationWarnings into errors, so a face that warns fails here."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

IMPORTS = [
    "import riskenv; riskenv.parallel_env('paper-3r2o').reset(seed=7); riskenv.Scenario; "
    "riskenv.RiskNavEnv; riskenv.env; riskenv.scenarios.get('circle-8'); riskenv.__version__",
    "from riskenv import riskenv_v0; riskenv_v0.parallel_env('paper-3r2o'); riskenv_v0.env",
    "from riskenv.marl import torchrl_env, FlatInfos",
    "from riskenv.evaluate import run, main, Evaluation",
    "import riskenv.calibrate; riskenv.calibrate.run; riskenv.calibrate.main",
    "from riskenv.report import main",
    "from riskenv.sweep import PolicyEntry, Sweep, load",
    "from riskenv.policy import Policy, RandomPolicy, configure, obstacle_predictions",
    "from controllers import RiskBoundedMPC",
    "import baselines.orca; baselines.orca.orca_velocities",
    "from baselines.ppo.training import LinearDecay, TrainConfig",
    "import riskenv.scenarios, riskenv.scenarios.presets as p; "
    "assert riskenv.scenarios._PRESETS is p._PRESETS",
    "from riskenv.envs import registry; from riskenv.envs.policy import RandomPolicy; "
    "assert registry.load('random') is RandomPolicy",
]


def _python(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-W", "error::DeprecationWarning", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip


@pytest.mark.parametrize("code", IMPORTS)
def test_an_import_path_works_in_a_fresh_interpreter(code):
    done = _python("-c", code)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize(
    ("module", "usage"),
    [
        (["riskenv.evaluate", "--help"], "usage: python -m riskenv.evaluate"),
        (["riskenv.report", "--help"], "usage: python -m riskenv.report"),
        (["riskenv.calibrate", "--help"], "usage: python -m riskenv.calibrate"),
        (["baselines.ppo", "train", "--help"], "usage: python -m baselines.ppo train"),
    ],
)
def test_a_python_m_command_works(module, usage):
    done = _python("-m", *module)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(usage)


@pytest.mark.parametrize("script", ["riskenv-evaluate", "riskenv-report"])
def test_an_installed_script_works(script):
    path = shutil.which(script, path=str(Path(sys.executable).parent))
    assert path is not None, f"{script} is not installed beside {sys.executable}"
    done = subprocess.run([path, "--help"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "usage:" in done.stdout


@pytest.mark.parametrize("module", ["riskenv.backends.worker", "riskenv.backends.reaper"])
def test_the_subprocess_modules_run_by_name(module):
    # the pool and the Ray watchdog start these with -m; without arguments each says how
    done = _python("-m", module)
    assert done.returncode == 2
    assert f"usage: python -m {module}" in done.stderr


def test_the_evaluate_cli_loads_once_under_python_m():
    # the package's __main__ runs the CLI; riskenv.evaluate is not a second __main__ copy
    code = (
        "import runpy, sys; sys.argv = ['x', '--help']\n"
        "try:\n    runpy.run_module('riskenv.evaluate', run_name='__main__')\n"
        "except SystemExit:\n    pass\n"
        "import riskenv.evaluate.cli as cli\n"
        "assert sys.modules['riskenv.evaluate'].main is cli.main\n"
        "assert [m for m in sys.modules if m.endswith('evaluate.evaluation')] == "
        "['riskenv.evaluate.evaluation']"
    )
    done = _python("-c", code)
    assert done.returncode == 0, done.stderr
