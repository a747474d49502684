"""Sweeps: the TOML grid, backends (local pool and Ray), episodes.csv as a dataset,
--resume, faults, and the report redrawn from files."""

import csv
import logging
import math
import os
import re
import subprocess
import sys
import time
import types

import numpy as np
import pytest
from faults_common import alive
from sweep_policies import (
    CR,
    GRID,
    GRID_EPISODES,
    P3,
    ROOT,
    TESTS,
    metrics,
    policy_grid,
    read_rows,
    run_cli,
    run_sweep,
    sweep_file,
)

from riskenv.backends.run import RayBackend, _ray_outcome
from riskenv.episodes.loop import run_episode
from riskenv.episodes.records import EpisodeTask
from riskenv.evaluate import main, run
from riskenv.scenarios.scenario import Scenario
from riskenv.sweep import SweepError, parse


@pytest.fixture(scope="module")
def ray_session():
    """A local Ray with 2 CPUs for this module's Ray tests (the harness reuses it)."""
    ray = pytest.importorskip("ray", reason="the Ray tests need the ray extra")
    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def one_process(tmp_path_factory):
    """The GRID sweep run by one local worker: the reference the other backends match."""
    out = tmp_path_factory.mktemp("one")
    code, run = run_sweep(out, GRID)
    assert code == 0
    return run


# ------------------------------------------------------------------------ sweep files


def test_the_example_sweep_is_the_documented_grid():
    grid = parse((ROOT / "examples" / "sweep.toml").read_text(), "examples/sweep.toml")
    assert [p.label for p in grid.policies] == ["mpc", "mpc[horizon=12]", "rvo-risk", "orca"]
    assert dict(grid.policies[1].options) == {"horizon": 12}
    assert grid.alphas == (0.9, 0.95, 0.99) and tuple(grid.seeds) == tuple(range(7, 27))
    scenarios = [(s.name, s.max_steps) for s in grid.scenarios]
    assert scenarios == [("paper-3r2o", 300), ("paper-5r4o[max_steps=300]", 300)]
    assert len(grid.tasks()) == 2 * (3 + 3 + 3 + 1) * 20


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("alphas = [0.9,, 0.99]\n", ":1:15: key 'alphas': invalid TOML: Invalid value"),
        (GRID.replace("alphas =", "alpha ="), ":2: key 'alpha': unknown key"),
        (GRID.replace("[0.9, 0.99]", "[0.9,\n  1.5]"), ":3: key 'alphas[1]': alpha must lie in (0, 1), got 1.5"),
        (GRID.replace("[0.9, 0.99]", "0.9"), ":2: key 'alphas': expected a list of numbers in (0, 1), got 0.9"),
        (GRID.replace("{start = 3, count = 3}", '"3"'), ":3: key 'seeds': expected a list of seeds"),
        (GRID.replace("count = 3", "count = 0"), ":3: key 'seeds.count': count must be an integer >= 1, got 0"),
        (GRID.replace("{start = 3, count = 3}", "[3, 4, 3]"), ":3: key 'seeds[2]': seed 3 is listed twice"),
        (GRID.replace('name = "random"', 'name = "randm"'), ":6: key 'policy[0].name': unknown policy 'randm'; known policies: "),
        (GRID.replace('name = "random"', "name = 3"), ":6: key 'policy[0].name': expected a non-empty string, got 3"),
        (GRID.replace("gain = 0.5", "gian = 0.5"), ":10: key 'policy[1].options.gian': policy 'sweep_policies:Steady' does not take option(s) 'gian'"),
        (GRID.replace("options =", "option ="), ":10: key 'policy[1].option': unknown key; expected one of name, options, label"),
        (GRID.replace('"crossing"', '"crosing"'), ":17: key 'scenario[1].name': unknown scenario 'crosing'"),
        (GRID.replace("max_steps = 10", "max_step = 10"), ":18: key 'scenario[1].overrides.max_step': unknown scenario field(s) 'max_step'"),
        (GRID.replace("max_steps = 10", "max_steps = -1"), ":18: key 'scenario[1].overrides.max_steps': scenario max_steps must be"),
        (GRID.replace('"sweep_policies:Steady"\noptions = {gain = 0.5}', '"random"'), ":8: key 'policy[1]': row name 'random' is already that of policy[0]; give a label"),
        (GRID.split("[[scenario]]")[0], ": key 'scenario': missing; expected at least one [[scenario]] table"),
    ],
    ids=["syntax", "unknown-key", "bad-alpha", "alpha-type", "seeds-type", "seed-count", "seed-twice",
         "unknown-policy", "name-type", "unknown-option", "policy-key", "unknown-scenario",
         "unknown-field", "bad-override", "same-row-name", "no-scenario"],
)  # fmt: skip
def test_a_malformed_sweep_file_exits_2_naming_the_line_and_key(tmp_path, capsys, text, where):
    path = sweep_file(tmp_path, text)
    with pytest.raises(SystemExit) as exit_:
        main(["--sweep", path])
    assert exit_.value.code == 2
    assert f"{path}{where}" in capsys.readouterr().err
    with pytest.raises(SweepError):
        parse(text, path)


# --------------------------------------------------------------- results as a dataset


def test_a_sweep_writes_one_row_per_episode_and_a_summary(one_process):
    rows = read_rows(one_process)
    assert len(rows) == GRID_EPISODES and not any(r["error"] for r in rows)
    keys = [(r["scenario"], r["policy"], r["alpha"], r["seed"]) for r in rows]
    assert keys[:4] == [
        (P3, "random", "", "3"), (P3, "random", "", "4"),
        (P3, "random", "", "5"), (P3, "sweep_policies:Steady[gain=0.5]", "0.9", "3"),
    ]  # fmt: skip
    assert {r["mpc_solves"] for r in rows if r["scenario"] == CR} == {"10"}
    with open(one_process / "summary.csv", newline="") as f:
        summary = list(csv.DictReader(f))
    assert [(s["scenario"], s["policy"], s["alpha"], s["episodes"]) for s in summary] == [
        (sc, p, a, "3") for sc in (P3, CR)
        for p, a in (("random", ""), ("sweep_policies:Steady[gain=0.5]", "0.9"),
                     ("sweep_policies:Steady[gain=0.5]", "0.99"))
    ]  # fmt: skip
    steady = summary[1]  # the fake solve time is α ms: α and the options reached the policy
    assert float(steady["mean_solve_ms"]) == pytest.approx(0.9)
    mins = [float(r["min_d_rr_m"]) for r in rows[3:6]]
    assert float(steady["min_d_rr_m"]) == pytest.approx(np.mean(mins))
    assert float(steady["min_d_rr_m_ci95"]) > 0
    assert len(list((one_process / "trajectories").glob("*.npz"))) == GRID_EPISODES


def test_two_workers_give_the_same_episodes_as_one(one_process, tmp_path):
    code, two = run_sweep(tmp_path, GRID, "--workers", "2")
    assert code == 0 and metrics(two) == metrics(one_process)
    for npz in (one_process / "trajectories").iterdir():
        with np.load(npz) as a, np.load(two / "trajectories" / npz.name) as b:
            np.testing.assert_array_equal(a["robots"], b["robots"])


def test_an_episode_that_raises_is_one_failed_row_and_the_sweep_finishes(tmp_path, capsys):
    code, out = run_sweep(tmp_path, policy_grid("sweep_policies:RaisesOnSeed"))
    assert code == 1
    rows = read_rows(out)
    assert [r["seed"] for r in rows] == ["3", "4", "5"]
    assert [bool(r["error"]) for r in rows] == [False, True, False]
    assert rows[1]["error"].startswith("RuntimeError: boom on seed 4")
    assert rows[1]["success"] == "False" and rows[1]["min_d_rr_m"] == ""
    assert "seed 4 failed: RuntimeError: boom on seed 4" in capsys.readouterr().err
    with open(out / "summary.csv", newline="") as f:
        (summary,) = csv.DictReader(f)
    assert summary["episodes"] == "3" and float(summary["success_rate"]) < 1


def test_report_redraws_the_summary_and_figures_from_the_files(one_process, tmp_path):
    out = tmp_path / "copy"
    out.mkdir()
    (out / "episodes.csv").write_bytes((one_process / "episodes.csv").read_bytes())
    done = run_cli("riskenv.report", str(out))
    assert done.returncode == 0, done.stderr
    assert "| sweep_policies:Steady[gain=0.5] | crossing[max_steps=10]   | 0.99 |" in done.stdout
    assert (out / "summary.csv").read_text() == (one_process / "summary.csv").read_text()
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert [unhashed(p) for p in pngs] == [
        "comparison_crossing-max_steps-10-~.png", "comparison_paper-3r2o-max_steps-15-~.png",
        "tradeoff_crossing-max_steps-10-~.png", "tradeoff_paper-3r2o-max_steps-15-~.png"]  # fmt: skip
    assert all((out / p).read_bytes().startswith(b"\x89PNG") for p in pngs)
    assert run_cli("riskenv.report", str(tmp_path / "empty")).returncode == 2


def unhashed(name):
    """A file name without the hashes that make it unique (riskenv.results.table.slug)."""
    return re.sub(r"-[0-9a-f]{8}(\.\w+)$", r"\1", re.sub(r"~[0-9a-f]{8}", "~", name))


def test_plot_draws_the_summary_figures_of_every_scenario(tmp_path):
    code, out = run_sweep(tmp_path, GRID.replace("count = 3", "count = 1"), "--plot")
    assert code == 0
    names = {unhashed(p.name) for p in out.glob("*.png")}
    assert {
        "tradeoff_crossing-max_steps-10-~.png",
        "comparison_paper-3r2o-max_steps-15-~.png",
    } <= names
    assert (
        "trajectory_sweep_policies-Steady-gain-0.5-~_a0.99_crossing-max_steps-10-~_s3.png" in names
    )


# ----------------------------------------------------------------------------- faults


def test_a_dying_local_worker_is_retried_once_then_recorded_failed(tmp_path):
    log = tmp_path / "attempts"
    grid = policy_grid("sweep_policies:DiesOnSeed", "[3, 4, 5, 6]", f'{{log = "{log}"}}')
    code, out = run_sweep(tmp_path, grid, "--workers", "2")
    assert code == 1
    assert len(log.read_text().split()) == 2  # the first attempt, and one retry
    rows = read_rows(out)
    assert [r["seed"] for r in rows] == ["3", "4", "5", "6"]
    assert [r["error"].split(":")[0] for r in rows] == ["", "WorkerDied", "", ""]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_workers_end_when_the_harness_is_killed(tmp_path):
    log = tmp_path / "pids"
    grid = policy_grid("sweep_policies:NotesPidAndNaps", "[3, 4]", f'{{log = "{log}"}}')
    argv = [sys.executable, "-m", "riskenv.evaluate", "--sweep", sweep_file(tmp_path, grid),
            "--out", str(tmp_path / "out"), "--workers", "2", "--quiet"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(TESTS)}
    harness = subprocess.Popen(argv, cwd=ROOT, env=env, stderr=subprocess.DEVNULL)
    deadline, pids = time.monotonic() + 60, []
    while time.monotonic() < deadline and len(pids) < 2:
        time.sleep(0.05)
        pids = log.read_text().split() if log.exists() else []
    assert len(pids) == 2, "the workers never started their episodes"
    assert all(alive(int(p)) for p in pids)
    harness.kill()  # SIGKILL: no cleanup runs in the harness
    harness.wait(timeout=30)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(alive(int(p)) for p in pids):
        time.sleep(0.05)
    assert not any(alive(int(p)) for p in pids)


def test_processes_that_die_on_every_episode_are_not_respawned_for_each(tmp_path):
    log = tmp_path / "attempts"
    options = f'{{log = "{log}", seeds = [3, 4, 5, 6, 7, 8, 9, 10, 11, 12]}}'
    grid = policy_grid("sweep_policies:DiesOnSeed", "{start = 3, count = 10}", options)
    code, out = run_sweep(tmp_path, grid, "--workers", "2")
    assert code == 1
    errors = [r["error"] for r in read_rows(out)]
    assert len(errors) == 10 and all(e.startswith("WorkerDied: ") for e in errors)
    # a death takes only its own episode: once two have died twice, the rest are not run
    not_run = [e.startswith("WorkerDied: not run") for e in errors]
    assert not_run[:2] == [False, False] and sum(not_run) >= 6 and not_run == sorted(not_run)
    # each episode run once and retried once, bar the ones in flight when the row was dropped
    assert len(log.read_text().split()) <= 2 * (10 - sum(not_run)) + 2


def test_a_policy_that_kills_its_workers_does_not_stop_the_next_row(tmp_path):
    log = tmp_path / "attempts"
    options = f'{{log = "{log}", seeds = [3, 4, 5, 6, 7, 8]}}'
    grid = policy_grid("sweep_policies:DiesOnSeed", "{start = 3, count = 6}", options)
    grid += '\n[[policy]]\nname = "random"\n'
    code, out = run_sweep(tmp_path, grid, "--workers", "2")
    assert code == 1
    rows = read_rows(out)
    dying = [r for r in rows if r["policy"].startswith("sweep_policies:DiesOnSeed[")]
    healthy = [r for r in rows if r["policy"] == "random"]
    assert len(dying) == 6 and all(r["error"].startswith("WorkerDied: ") for r in dying)
    assert len(healthy) == 6 and all(r["error"] == "" for r in healthy)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_policy_calling_sys_exit_fails_its_episode_and_the_sweep_goes_on(tmp_path, workers):
    code, out = run_sweep(
        tmp_path,
        policy_grid("sweep_policies:ExitsOnSeed", "{start = 2, count = 4}"),
        "--workers",
        workers,
    )
    assert code == 1
    errors = {int(r["seed"]): r["error"] for r in read_rows(out)}
    assert sorted(errors) == [2, 3, 4, 5]
    assert errors[4].startswith("SystemExit") and not (errors[2] or errors[3] or errors[5])


# -------------------------------------------------------------------------------- Ray


def test_ray_without_ray_installed_exits_2_with_the_install_command(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(SystemExit) as exit_:
        main(["--policy", "random", "--backend", "ray"])
    assert exit_.value.code == 2
    assert "the ray backend needs Ray: pip install 'riskenv[ray]'" in capsys.readouterr().err
    with pytest.raises(ImportError, match=r"pip install 'riskenv\[ray\]'"):
        run(policies=["random"], backend="ray")


class FakeRef:
    def __init__(self, outcome):
        self.outcome = outcome  # a hashable stand-in for an ObjectRef


class FakeRay(types.SimpleNamespace):
    """Just enough of ``ray`` to see how the backend starts, uses and stops it."""

    def __init__(self, initialised):
        errors = types.SimpleNamespace(RayError=OSError, WorkerCrashedError=ConnectionError)
        super().__init__(calls=[], up=initialised, exceptions=errors)

    def is_initialized(self):
        return self.up

    def init(self, **kwargs):
        self.calls.append(("init", kwargs))
        self.up = True

    def shutdown(self):
        self.calls.append(("shutdown", {}))
        self.up = False

    def cluster_resources(self):
        return {"CPU": 2.0}

    def remote(self, function):
        fake = self

        class Remote:
            def options(self, **kwargs):
                fake.calls.append(("options", kwargs))
                return self

            def remote(self, task):  # runs at once; the "reference" holds the outcome
                return FakeRef(function(task))

        return Remote()

    def wait(self, refs, num_returns):
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref):
        return ref.outcome


@pytest.mark.parametrize(
    ("initialised", "backend", "init"),
    [
        (
            False,
            RayBackend(workers=2),
            {"address": "local", "num_cpus": 2, "include_dashboard": False},
        ),
        (False, RayBackend(address="ray://head:10001"), {"address": "ray://head:10001"}),
        (True, RayBackend(workers=2), None),  # the caller's Ray: used, and left running
    ],
)
def test_the_ray_backend_starts_and_stops_ray_only_when_it_must(
    monkeypatch, initialised, backend, init
):
    fake = FakeRay(initialised)
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.setattr("riskenv.backends.run.check_reachable", lambda address: None)  # no head
    scenario = Scenario(n_robots=1, n_obstacles=0, max_steps=3)
    tasks = [EpisodeTask("random", None, scenario, seed) for seed in (7, 8)]
    found = {}
    backend.run(tasks, lambda i, outcome: found.setdefault(i, outcome.record))
    assert found == {i: run_episode(task).record for i, task in enumerate(tasks)}
    names = [name for name, _ in fake.calls]
    assert names == (["options"] if init is None else ["init", "options", "shutdown"])
    if init is not None:  # a local Ray of the given CPUs, or a connection to the address
        assert {k: v for k, v in fake.calls[0][1].items() if k != "logging_level"} == init
    options = fake.calls[names.index("options")][1]
    assert options["max_retries"] == 1
    env = options["runtime_env"]["env_vars"]
    assert env["OMP_NUM_THREADS"] == env["OPENBLAS_NUM_THREADS"] == env["MKL_NUM_THREADS"] == "1"
    assert str(TESTS) in env["PYTHONPATH"].split(os.pathsep)  # module:Class policies import


@pytest.mark.parametrize(
    ("raised", "recorded"),
    [
        (ConnectionError("worker crashed\nmore lines"), "WorkerDied: the Ray task failed, also "
         "when retried: ConnectionError: worker crashed"),
        (OSError("runtime_env cannot be set up"), "OSError: runtime_env cannot be set up"),
    ],
)  # fmt: skip
def test_a_ray_error_is_recorded_as_a_death_only_when_the_worker_died(raised, recorded):
    fake = FakeRay(True)
    task = EpisodeTask("random", None, Scenario(), 3)

    def get(ref):
        raise raised

    fake.get = get
    record = _ray_outcome(fake, None, task).record
    assert record.error.startswith(recorded) and not record.success


def test_ray_gives_the_same_episodes_as_one_process(ray_session, one_process, tmp_path):
    code, out = run_sweep(tmp_path, GRID, "--backend", "ray")
    assert code == 0 and metrics(out) == metrics(one_process)
    assert ray_session.is_initialized()  # a Ray the harness did not start is left running


def test_a_dying_ray_worker_is_retried_once_then_recorded_failed(ray_session, tmp_path):
    log = tmp_path / "attempts"
    grid = policy_grid("sweep_policies:DiesOnSeed", "[3, 4, 5]", f'{{log = "{log}"}}')
    code, out = run_sweep(tmp_path, grid, "--backend", "ray")
    assert code == 1
    assert len(log.read_text().split()) == 2  # Ray's one retry
    rows = read_rows(out)
    assert [r["error"].split(":")[0] for r in rows] == ["", "WorkerDied", ""]
    assert "WorkerCrashedError" in rows[1]["error"]
    assert not math.isnan(float(rows[0]["min_d_rr_m"]))
