"""Examples and benchmark scripts run as a user would run them."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controllers.mpc import WARM_STARTS

ROOT = Path(__file__).resolve().parent.parent


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300, check=False
    )


def test_go_to_goal_prints_the_episode_metrics():
    done = run("examples/go_to_goal.py", "--scenario", "paper-3r2o", "--seed", "7")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0] == "scenario paper-3r2o, seed 7"
    keys = [line.split()[0] for line in lines[1:]]
    assert keys[:5] == ["success", "time_to_finish_s", "min_d_rr_m", "min_d_ro_m", "control_cycles"]


def test_bench_env_prints_a_table_and_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    args = ("--steps", "30", "--repeats", "1", "--clock", "cpu", "--out", str(out))
    done = run("benchmarks/bench_env.py", *args)
    assert done.returncode == 0, done.stderr
    assert "paper-3r2o" in done.stdout and "steps/s" in done.stdout
    assert json.loads(out.read_text())["clock"] == "cpu"
    rows = json.loads(out.read_text())["rows"]
    assert [r["scenario"] for r in rows] == [
        "paper-3r2o",
        "paper-5r2o",
        "paper-5r4o",
        "random-20r20o",
    ]
    assert all(r["steps"] == 30 and r["steps_per_s"] > 0 for r in rows)
    bad = run("benchmarks/bench_env.py", "--steps", "0")
    message = "--steps, --peer-steps and --repeats must be >= 1, got 0, 1000 and 5"
    assert bad.returncode == 2 and message in bad.stderr


def test_bench_env_trees_measures_two_trees_interleaved_and_writes_json(tmp_path):
    out = tmp_path / "trees.json"
    args = ("benchmarks/bench_env_trees.py", str(ROOT), str(ROOT), "--scenario", "paper-5r4o")
    done = run(*args, "--steps", "20", "--repeats", "2", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "paper-5r4o: steps/s, best of 2 × 20 steps, interleaved" in done.stdout
    result = json.loads(out.read_text())
    for tag in ("old", "new"):
        runs = result["runs"][tag]
        assert len(runs) == 2 and all(Path(r["file"]).parent == ROOT / "riskenv" for r in runs)
        assert result["best"][tag]["wall"] == max(r["wall"] for r in runs)
    assert result["ratio"]["cpu"] == result["best"]["new"]["cpu"] / result["best"]["old"]["cpu"]
    bad = run("benchmarks/bench_env_trees.py", str(ROOT), str(tmp_path))
    assert bad.returncode == 2
    assert f"{tmp_path} is not a riskenv source tree (no riskenv/__init__.py)" in bad.stderr
    bad = run("benchmarks/bench_env_trees.py", str(ROOT), str(ROOT), "--repeats", "0")
    assert "--steps and --repeats must be >= 1, got 5000 and 0" in bad.stderr


def test_run_mpc_reaches_every_goal_without_collisions():
    done = run("examples/run_mpc.py", "--scenario", "paper-3r2o", "--alpha", "0.95", "--seed", "7")
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0] == "paper-3r2o, alpha 0.95, seed 7"
    assert "success True" in done.stdout and "collisions 0," in done.stdout


def test_custom_policy_loads_by_module_path_and_drives():
    import riskenv
    from riskenv.envs import registry

    policy = registry.make("examples.custom_policy:MyPolicy", keep_away=1.0)
    env = riskenv.parallel_env("paper-3r2o", max_steps=60)
    obs, _ = env.reset(seed=7)
    policy.reset(env, 7)
    start = env.simulation.distance.copy()
    while env.agents:
        obs, *_ = env.step(policy.act(obs))
    assert np.all(env.simulation.distance < start - 3.0)  # it makes its way to the goals


def test_bench_deviation_prints_the_steps_and_writes_json(tmp_path):
    out = tmp_path / "deviation.json"
    done = run("benchmarks/bench_deviation.py", "--scenario", "paper-3r2o", "--episodes", "1",
               "--out", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = json.loads(out.read_text())["rows"]
    assert [r["step"] for r in rows] == list(range(2, 9))
    assert all(0 <= r["median_m"] <= r["p95_m"] <= r["max_m"] for r in rows)
    assert run("benchmarks/bench_deviation.py", "--episodes", "0").returncode == 2


def test_bench_mpc_prints_both_solvers_and_the_breakdown_and_writes_json(tmp_path):
    out = tmp_path / "mpc.json"
    args = ("--max-steps", "3", "--repeats", "1", "--team-steps", "2", "--out", str(out))
    done = run("benchmarks/bench_mpc.py", *args)
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    rows = result["rows"]
    assert [(r["scenario"], r["alpha"]) for r in rows][:3] == [
        ("paper-3r2o", a) for a in (0.9, 0.95, 0.99)
    ]
    assert rows[-1]["scenario"] == "random-50r50o" and rows[-1]["robots"] == 50
    for r in rows:
        steps = 2 if r["robots"] == 50 else 3
        for solver in ("newton", "scipy"):
            assert r[solver]["mean_solve_ms"] > 0 and r[solver]["solves"] == steps * r["robots"]
            assert r[solver]["check_ms"] > 0 and r[solver]["safety_interventions"] >= 0
    for parts in result["team_breakdown_ms"].values():
        assert sum(v for k, v in parts.items() if k != "cycle") == pytest.approx(parts["cycle"])
    assert "belief update" in done.stdout and "random-50r50o" in done.stdout
    meta = result["meta"]  # the MPC's default starts, recorded
    assert meta["warm_starts"] == ["shifted", "stop", "left", "right"]
    assert meta["side_trigger"] == "retreat"


def test_bench_solver_compares_the_solvers_on_recorded_problems(tmp_path):
    out = tmp_path / "solver.json"
    args = ("--max-steps", "2", "--repeats", "1", "--episodes", "2", "--workers", "1")
    done = run("benchmarks/bench_solver.py", *args, "--out", str(out))
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    cycles = 2 * (3 + 5 + 5) * 3  # robot-cycles: 2 cycles, 3 presets, 3 α
    # one problem per warm start tried: the first always, the others only after a
    # solution that pays a penalty (controllers.mpc.WARM_STARTS)
    assert cycles < result["costs"]["problems"] <= cycles * len(WARM_STARTS)
    assert set(result["costs"]["newton"]["outcomes"]) == {
        "converged",
        "iteration cap",
        "stalled",
        "failed",
    }
    assert [(r["scenario"], r["solver"]) for r in result["closed_loop"]] == [
        (name, solver)
        for name in ("paper-3r2o", "paper-5r2o", "paper-5r4o")
        for solver in ("newton", "scipy")
    ]
    assert "J_newton / J_scipy" in done.stdout


def test_bench_ppo_prints_a_table_and_writes_json(tmp_path):
    out = tmp_path / "ppo.json"
    done = run("benchmarks/bench_ppo.py", "--steps", "600", "--max-steps", "4", "--out", str(out))
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert [r["setting"] for r in result["training"]] == ["paper-3r2o", "3 presets"]
    assert [r["slots"] for r in result["training"]] == [12, 52]
    assert all(r["steps_per_s"] > 0 for r in result["training"])
    assert [r["scenario"] for r in result["acting"]][:3] == [
        "paper-3r2o",
        "paper-5r2o",
        "paper-5r4o",
    ]
    assert all(r["cycles"] == 4 and r["us_per_robot_step"] > 0 for r in result["acting"])
    assert "µs/robot-step" in done.stdout and "steps/s" in done.stdout
    bad = run("benchmarks/bench_ppo.py", "--steps", "0")
    assert bad.returncode == 2 and "--steps must be >= 1, got 0" in bad.stderr


def test_run_mpc_rejects_a_bad_alpha():
    done = run("examples/run_mpc.py", "--alpha", "1.5")
    assert done.returncode == 2 and "alpha must lie in (0, 1), got 1.5" in done.stderr


def test_the_harness_evaluates_the_custom_policy_by_module_path():
    done = run(
        "-m",
        "riskenv.evaluate",
        "--policy",
        "examples.custom_policy:MyPolicy",
        "--max-steps",
        "20",
        "--quiet",
    )
    assert done.returncode == 0, done.stderr
    assert "| examples.custom_policy:MyPolicy | paper-3r2o[max_steps=20] |" in done.stdout


def test_custom_policy_runs_by_itself_from_anywhere_and_prints_its_comparison(tmp_path):
    script = str(ROOT / "examples" / "custom_policy.py")
    done = subprocess.run(
        [sys.executable, script, "--episodes", "2"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = [line.split("|")[1:6] for line in done.stdout.splitlines()[2:]]
    assert [[c.strip() for c in r] for r in rows] == [
        ["MyPolicy", "paper-3r2o", "–", "50%", "2"],
        ["rvo", "paper-3r2o", "–", "100%", "2"],
        ["random", "paper-3r2o", "–", "0%", "2"],
    ]


def test_a_policy_file_path_works_from_any_directory(tmp_path):
    spec = f"{ROOT / 'examples' / 'custom_policy.py'}:MyPolicy"
    done = subprocess.run(
        [sys.executable, "-m", "riskenv.evaluate", "--policy", spec, "--max-steps", "5", "--quiet"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert f"| {spec} | paper-3r2o[max_steps=5] |" in done.stdout
    relative = subprocess.run(
        [sys.executable, "-m", "riskenv.evaluate", "--policy", "../nowhere.py:X", "--quiet"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert relative.returncode == 2
    assert f"policy file '{tmp_path.parent / 'nowhere.py'}' does not exist" in relative.stderr


def test_go_to_goal_render_without_pygame_names_the_extra():
    script = (
        "import runpy, sys\n"
        "sys.modules['pygame'] = None\n"
        "sys.argv = ['go_to_goal.py', '--render']\n"
        "runpy.run_path('examples/go_to_goal.py', run_name='__main__')\n"
    )
    done = run("-c", script)
    assert done.returncode == 2
    assert "--render needs pygame: pip install 'riskenv[render]'" in done.stderr


def test_render_human_without_a_screen_exits_2_saying_why():
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")}  # fmt: skip
    done = subprocess.run(
        [sys.executable, "-m", "riskenv.evaluate", "--policy", "random", "--render", "human"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 2
    assert (
        "--render human needs a screen, but there is no display (neither DISPLAY nor WAYLAND_DISPLAY is set)"
        in done.stderr
    )
    assert "--video FILE" in done.stderr


def test_display_problem_names_the_cause():
    from riskenv.sim.render import display_problem

    assert (
        display_problem({"SDL_VIDEODRIVER": "dummy", "DISPLAY": ":0"})
        == "SDL_VIDEODRIVER=dummy draws to no screen"
    )
    assert display_problem({"DISPLAY": ":0"}) == ""
    assert display_problem({"WAYLAND_DISPLAY": "wayland-0"}) == ""
