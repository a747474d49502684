"""The metric spec (riskenv/columns.py): one entry per number drives episodes.csv, the
rows, summary.csv, results.json, the table and the figures; old files still read."""

import csv
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import riskenv
from riskenv import report
from riskenv.episodes import columns
from riskenv.episodes.loop import run_episode
from riskenv.episodes.records import ROW_KEYS, EpisodeTask
from riskenv.evaluate import run
from riskenv.policy import RandomPolicy
from riskenv.results.dataset import read_episodes
from riskenv.results.files import EPISODE_COLUMNS, SUMMARY_COLUMNS
from riskenv.results.plots import TRADEOFF_PANELS
from riskenv.results.table import HEADERS

ROOT = Path(__file__).resolve().parent.parent
KINDS = ("collisions_robot", "collisions_obstacle", "collisions_wall")


class Intervening:
    """Stands still and reports 3 safety interventions."""

    def reset(self, env, seed=None):
        pass

    def act(self, observations):
        return {a: [0.0, 0.0] for a in observations}

    def statistics(self):
        return {"safety_interventions": 3}


def header(path: Path) -> list[str]:
    with open(path, newline="") as f:
        return next(csv.reader(f))


def test_every_output_has_exactly_the_columns_of_the_spec(tmp_path):
    results = run(policies=["random"], episodes=2, overrides={"max_steps": 10}, out=tmp_path)
    keys = list(columns.KEYS)
    assert header(tmp_path / "episodes.csv") == ["policy", "alpha", "scenario", "seed", "success", *keys, "error"]  # fmt: skip
    assert list(EPISODE_COLUMNS) == header(tmp_path / "episodes.csv")
    assert list(ROW_KEYS) == ["policy", "alpha", "scenario", "episodes", "success_rate", *keys]
    assert header(tmp_path / "summary.csv") == list(SUMMARY_COLUMNS)
    assert list(SUMMARY_COLUMNS) == [*ROW_KEYS, *(f"{k}_ci95" for k in keys)]
    (row,) = json.loads((tmp_path / "results.json").read_text())["rows"]
    assert set(row) == {*ROW_KEYS, *(f"{k}_ci95" for k in keys)}
    printed = [c.strip() for c in results.table().splitlines()[0].strip("|").split("|")]
    assert printed == ["Policy", "Scenario", "α", "Success", "Episodes", *(c.header for c in columns.COLUMNS)]  # fmt: skip
    assert printed == list(HEADERS)
    assert tuple((c.key, c.header) for c in columns.COLUMNS if c.figure) == TRADEOFF_PANELS


def test_the_collision_kinds_add_up_and_match_the_ground_truth():
    scenario = riskenv.scenarios.get("paper-3r2o")
    record = run_episode(EpisodeTask("random", None, scenario, 7)).record
    env = riskenv.parallel_env(scenario)
    policy = RandomPolicy()
    obs, _ = env.reset(seed=7)
    policy.reset(env, 7)
    while env.agents:
        obs, *_ = env.step(policy.act({a: obs[a] for a in env.agents}))
    truth = env.episode_metrics()
    assert [getattr(record, k) for k in KINDS] == [getattr(truth, k) for k in KINDS]
    assert sum(getattr(record, k) for k in KINDS) == record.collisions == truth.collisions > 0


def test_a_policy_statistic_is_a_column_and_zero_for_policies_without_it(tmp_path):
    results = run(policies=["random", "test_columns:Intervening"], overrides={"max_steps": 5})
    assert [r["safety_interventions"] for r in results.rows] == [0, 3]
    assert [e.safety_interventions for e in results.episodes] == [0, 3]
    cells = [c.strip() for c in results.table().splitlines()[3].strip("|").split("|")]
    assert cells[HEADERS.index("Safety interventions")] == "3"


def test_a_column_added_to_the_spec_reaches_every_output(tmp_path):
    """A new entry in COLUMNS, here a policy statistic, is a column of episodes.csv,
    summary.csv, results.json and the table, and a file of the layout before it reads."""
    script = textwrap.dedent(
        """
        import csv, json, sys
        from pathlib import Path
        from riskenv.episodes import columns as C
        C.COLUMNS = (*C.COLUMNS, C.Column("acts", "Acts", 1, C.COUNT, C.statistic("acts"),
                                          "act calls", since=C.LAYOUT_VERSION + 1))
        C.KEYS, C.LAYOUT_VERSION = tuple(c.key for c in C.COLUMNS), C.LAYOUT_VERSION + 1
        from riskenv.evaluate import run
        from riskenv.results.dataset import read_episodes

        class Counting:
            def reset(self, env, seed=None):
                self.acts = 0
            def act(self, observations):
                self.acts += 1
                return {a: [0.0, 0.0] for a in observations}
            def statistics(self):
                return {"acts": self.acts}

        out = Path(sys.argv[1])
        results = run(policies=["__main__:Counting"], episodes=2, overrides={"max_steps": 4},
                      out=out)
        rows = list(csv.DictReader(open(out / "episodes.csv")))
        summary = list(csv.DictReader(open(out / "summary.csv")))
        row = json.loads((out / "results.json").read_text())["rows"][0]
        print(rows[0]["acts"], summary[0]["acts"], summary[0]["acts_ci95"], row["acts"])
        print(results.table().splitlines()[0].split("|")[-2].strip())
        lines = (out / "episodes.csv").read_text().splitlines()
        old = [",".join(line.split(",")[:-2] + line.split(",")[-1:]) for line in lines]
        (out / "episodes.csv").write_text("\\n".join(old) + "\\n")  # the layout before "acts"
        print(read_episodes(out / "episodes.csv")[0].acts)
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["4 4.0 0.0 4.0", "Acts", "nan"]


def test_an_episodes_csv_of_the_first_layout_reports_and_resumes(tmp_path, capsys):
    out = tmp_path / "out"
    run(policies=["random"], seed=3, episodes=2, overrides={"max_steps": 6}, out=out)
    full = read_episodes(out / "episodes.csv")
    first = columns.keys_of_layout(1)
    assert set(columns.KEYS) - set(first) == {*KINDS, "safety_interventions"}
    old = ["policy", "alpha", "scenario", "seed", "success", *first, "error"]
    with open(out / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    with open(out / "episodes.csv", "w", newline="") as f:  # as riskenv 0.1.0 wrote it
        writer = csv.DictWriter(f, old, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)

    assert report.main([str(out)]) == 0
    table = capsys.readouterr().out
    assert "| random | paper-3r2o[max_steps=6] |" in table or "| random | paper-3r2o" in table
    older = read_episodes(out / "episodes.csv")
    assert [r.collisions for r in older] == [r.collisions for r in full]
    assert all(r.collisions_robot != r.collisions_robot for r in older)  # unknown: NaN

    run(policies=["random"], seed=3, episodes=3, overrides={"max_steps": 6}, out=out, resume=True)
    assert header(out / "episodes.csv") == list(EPISODE_COLUMNS)  # rewritten in this layout
    with open(out / "episodes.csv", newline="") as f:
        now = list(csv.DictReader(f))
    assert [r["seed"] for r in now] == ["3", "4", "5"]
    assert [r["collisions_robot"] == "" for r in now] == [True, True, False]


def test_a_malformed_column_is_refused():
    with pytest.raises(ValueError, match="column kind must be one of count, measure, got 'rate'"):
        columns.Column("x", "X", 1, "rate", columns.statistic("x"), "x")
    with pytest.raises(ValueError, match="column decimals must be an integer in 0 … 6, got -1"):
        columns.Column("x", "X", -1, "count", columns.statistic("x"), "x")
    with pytest.raises(ValueError, match="a column key must be an identifier, got 'a b'"):
        columns.Column("a b", "X", 1, "count", columns.statistic("x"), "x")
    with pytest.raises(KeyError, match="no column 'nope'; the columns are time_to_finish_s"):
        columns.column("nope")
