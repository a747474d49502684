"""The Python API as careful as the CLI with a results directory; one writer per
directory, also between threads; no writing through links; --resume refuses rows made
by other code or files (issue 20, classes 2, 4 and 5)."""

import json
import os
import sys
import threading

import numpy as np
import pytest

from riskenv.evaluate import main, run
from riskenv.evaluate.fingerprint import (
    SOURCES,
    code_fingerprint,
    fingerprint,
    packages_fingerprint,
    path_fingerprint,
    riskenv_packages,
)
from riskenv.results.dataset import DatasetError
from riskenv.results.lock import DirectoryLocked, locked
from riskenv.scenarios import get

STEPS = {"max_steps": 3}
SHORT = ["--max-steps", "3", "--quiet"]


def episodes(out):
    return (out / "episodes.csv").read_text().splitlines()[1:]


def test_run_into_a_directory_of_episodes_needs_resume_or_overwrite(tmp_path):
    out = tmp_path / "o"
    run(policies=["random"], out=out, overrides=STEPS)
    before = (out / "episodes.csv").read_text()
    with pytest.raises(
        ValueError,
        match="episodes.csv already holds episodes: pass --resume "
        r"\(resume=True\) to continue that run or --overwrite \(overwrite=True\)",
    ):
        run(policies=["random"], seed=3, out=out, overrides=STEPS)  # fmt: skip
    assert (out / "episodes.csv").read_text() == before
    again = run(policies=["random"], seed=3, out=out, overrides=STEPS, overwrite=True)
    assert [e.seed for e in again.episodes] == [3] and len(episodes(out)) == 1


def test_results_save_refuses_to_replace_results_unless_asked(tmp_path):
    results = run(policies=["random"], overrides=STEPS)
    results.save(tmp_path / "o")
    with pytest.raises(
        ValueError,
        match=r"already holds results \(episodes.csv, results.json, "
        r"summary.csv\): pass overwrite=True",
    ):
        results.save(tmp_path / "o")  # fmt: skip
    assert len(results.save(tmp_path / "o", overwrite=True)) == 4  # and a trajectory


def test_a_numpy_override_names_the_row_as_the_cli_does_and_resumes_it(tmp_path):
    out = tmp_path / "o"
    first = run(policies=["random"], out=out, overrides={**STEPS, "sigma_meas": np.float64(0.5)})
    assert first.rows[0]["scenario"] == "paper-3r2o[sigma_meas=0.5,max_steps=3]"
    assert main(["--policy", "random", "--set", "sigma_meas=0.5", "--out", str(out),
                 "--resume", "--episodes", "2", *SHORT]) == 0  # fmt: skip
    assert len(episodes(out)) == 2  # one row, resumed: not two rows
    named = run(policies=["mpc"], options={"horizon": np.int64(6)}, overrides=STEPS)
    assert named.rows[0]["policy"] == "mpc[horizon=6]"


def test_two_threads_of_one_process_cannot_share_a_directory(tmp_path):
    out, errors = tmp_path / "o", []

    def write(seed):
        try:
            run(
                policies=["random"], episodes=3, seed=seed, out=out, overrides=STEPS, overwrite=True
            )
        except DirectoryLocked as err:
            errors.append(str(err))

    threads = [threading.Thread(target=write, args=(s,)) for s in (0, 10)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [f"{out} is in use by another thread of this process; wait for it to "
                      "finish, or use another --out"]  # fmt: skip
    seeds = sorted(line.split(",")[3] for line in episodes(out))
    assert seeds in (["0", "1", "2"], ["10", "11", "12"])


def test_the_lock_is_reentrant_in_its_own_thread(tmp_path):
    with locked(tmp_path), locked(tmp_path):
        assert run(policies=["random"], out=tmp_path, overrides=STEPS).rows[0]["episodes"] == 1


@pytest.mark.parametrize("entry", [".lock", "episodes.csv", "results.json", "scenarios.json",
                                   "trajectories"])  # fmt: skip
def test_an_entry_that_is_a_link_is_refused_and_its_target_kept(tmp_path, entry, capsys):
    victim, out = tmp_path / "victim", tmp_path / "o"
    victim.write_text("precious")
    out.mkdir()
    os.symlink(victim, out / entry)
    with pytest.raises(SystemExit) as stop:
        main(["--policy", "random", "--out", str(out), "--overwrite", *SHORT])
    assert stop.value.code == 2
    assert f"{out / entry} is a symbolic link" in capsys.readouterr().err
    assert victim.read_text() == "precious"


def test_a_lost_scenarios_json_is_checked_against_results_json(tmp_path):
    mine = get("paper-3r2o").replace(name="mine", max_steps=3)
    run(policies=["random"], scenario=mine, out=tmp_path)
    (tmp_path / "scenarios.json").unlink()
    with pytest.raises(
        DatasetError,
        match=r"holds episodes of scenario 'mine' with other "
        r"settings \(max_steps=3 there, 4 now; as results.json records\)",
    ):
        run(policies=["random"], scenario=mine.replace(max_steps=4), out=tmp_path, resume=True)  # fmt: skip
    run(policies=["random"], scenario=mine, episodes=2, out=tmp_path, resume=True)
    assert len(episodes(tmp_path)) == 2


POLICY = """import numpy as np
class Driver:
    def __init__(self, weights=""):
        self.weights = weights
    def reset(self, env, seed=None):
        self.sc = env.scenario
    def act(self, observations):
        return {{a: np.zeros(2) for a in observations}}  # {note}
"""


@pytest.fixture
def versioned(tmp_path, monkeypatch):
    """A policy module in tmp_path and a weights file it takes: (spec, module, weights)."""
    module = tmp_path / f"versioned_{abs(hash(str(tmp_path))) % 10**8}.py"
    module.write_text(POLICY.format(note="first"))
    weights = tmp_path / "weights.bin"
    weights.write_bytes(b"one")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield f"{module.stem}:Driver", module, weights
    sys.modules.pop(module.stem, None)


def weighted_run(tmp_path, spec, weights):
    """One short run of ``spec`` taking ``weights`` into tmp_path/o: (out, its argv, the
    policies.json read back, its one row)."""
    out = tmp_path / "o"
    argv = ["--policy", spec, "--option", f"weights={weights}", "--out", str(out), *SHORT]
    assert main(argv) == 0
    recorded = json.loads((out / "policies.json").read_text())
    [row] = recorded.values()
    return out, argv, recorded, row


@pytest.mark.parametrize("change", ["code", "weights"])
def test_resume_refuses_rows_of_other_code_or_files_unless_forced(tmp_path, versioned, change,
                                                                  capsys):  # fmt: skip
    spec, module, weights = versioned
    out, argv, _, row = weighted_run(tmp_path, spec, weights)
    assert row["fingerprint"] == {
        "code": code_fingerprint(spec),
        "riskenv": packages_fingerprint(riskenv_packages()),
        "weights": path_fingerprint(weights),
    }
    if change == "code":
        module.write_text(POLICY.format(note="second"))
    else:
        weights.write_bytes(b"two, retrained in place")
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        main([*argv, "--episodes", "2", "--resume"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "made by other code or files (fingerprint." in err
    assert "--force-resume" in err and len(episodes(out)) == 1
    assert main([*argv, "--episodes", "2", "--force-resume"]) == 0
    assert len(episodes(out)) == 2


HELPED = """import numpy as np
from {package}.helper import speed
class Driver:
    def reset(self, env, seed=None):
        pass
    def act(self, observations):
        return {{a: np.full(2, speed()) for a in observations}}
"""


@pytest.fixture
def packaged(tmp_path, monkeypatch):
    """A policy in a package of tmp_path whose speed comes from another module of it:
    (spec, that module)."""
    package = f"helped_{abs(hash(str(tmp_path))) % 10**8}"
    (tmp_path / package).mkdir()
    (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / package / "policy.py").write_text(HELPED.format(package=package))
    helper = tmp_path / package / "helper.py"
    helper.write_text("def speed():\n    return 0.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield f"{package}.policy:Driver", helper
    for name in [n for n in sys.modules if n.partition(".")[0] == package]:
        sys.modules.pop(name)


def test_resume_refuses_rows_whose_policy_imports_changed_code(tmp_path, packaged, capsys):
    # the policy's own file is the same; a module it imports is not
    spec, helper = packaged
    out = tmp_path / "o"
    argv = ["--policy", spec, "--out", str(out), *SHORT]
    assert main(argv) == 0
    [row] = json.loads((out / "policies.json").read_text()).values()
    package = spec.partition(".")[0]
    assert set(row["fingerprint"]) == {"code", "riskenv", "package"}
    assert row["fingerprint"]["package"] == packages_fingerprint([package], SOURCES)
    (helper.parent / "__pycache__").mkdir(exist_ok=True)
    (helper.parent / "__pycache__" / "helper.pyc").write_bytes(b"a cache is not code")
    (helper.parent / ".helper.py.swp").write_bytes(b"nor is an editor's file")
    (helper.parent / "notes.txt").write_text("nor are data: only sources count here")
    assert packages_fingerprint([package], SOURCES) == row["fingerprint"]["package"]
    assert main([*argv, "--episodes", "2", "--resume"]) == 0  # so it still resumes
    helper.write_text("def speed():\n    return 0.5\n")
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        main([*argv, "--episodes", "2", "--resume"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "made by other code or files (fingerprint.package=" in err
    assert len(episodes(out)) == 2


def test_a_row_fingerprinted_before_riskenv_was_resumes_on_its_file_alone(tmp_path, versioned):
    # policies.json of an older riskenv records only "code" (and options' files)
    spec, _, weights = versioned
    out, argv, recorded, row = weighted_run(tmp_path, spec, weights)
    del row["fingerprint"]["riskenv"]
    (out / "policies.json").write_text(json.dumps(recorded))
    assert main([*argv, "--episodes", "2", "--resume"]) == 0
    assert len(episodes(out)) == 2


def test_a_wrapped_policy_is_fingerprinted_and_a_run_inside_a_package_is_left_out(
    tmp_path, packaged
):
    spec, helper = packaged
    package = spec.partition(".")[0]
    shielded = fingerprint("controllers.shield:ShieldedPolicy", {"policy": spec})
    assert shielded["policy.code"] == code_fingerprint(spec)
    assert shielded["policy.package"] == packages_fingerprint([package], SOURCES)
    assert "policy.code" not in fingerprint("rvo", {"policy": "no such policy"})
    before = packages_fingerprint([package])  # every file, as riskenv's own are hashed
    run = helper.parent / "runs" / "o"
    run.mkdir(parents=True)
    (run / "episodes.csv").write_text("policy,seed\n")
    assert packages_fingerprint([package], skip=run) == before
    assert packages_fingerprint([package]) != before


def test_a_namespace_package_gives_no_package_fingerprint(tmp_path, monkeypatch):
    # a folder of modules without __init__.py: only the policy's own file is hashed
    folder = tmp_path / f"loose_{abs(hash(str(tmp_path))) % 10**8}"
    folder.mkdir()
    (folder / "pol.py").write_text(POLICY.format(note="loose"))
    monkeypatch.syspath_prepend(str(tmp_path))
    assert packages_fingerprint([folder.name]) is None
    found = fingerprint(f"{folder.name}.pol:Driver", {})
    assert set(found) == {"code", "riskenv"}
    sys.modules.pop(f"{folder.name}.pol", None)
    sys.modules.pop(folder.name, None)


def test_riskenv_is_fingerprinted_as_the_three_packages_it_installs():
    assert riskenv_packages() == ("baselines", "controllers", "riskenv")
    assert packages_fingerprint(["no_such_package_here"]) is None
    both = packages_fingerprint(["controllers", "riskenv"])
    assert both.startswith("sha256:") and both != packages_fingerprint(["riskenv"])


def test_path_fingerprint_follows_the_contents_of_a_directory(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "model.zip").write_bytes(b"w1")
    first = path_fingerprint(tmp_path / "a")
    (tmp_path / "a" / "model.zip").write_bytes(b"w2")
    assert path_fingerprint(tmp_path / "a") != first
    assert first.startswith("sha256:") and len(first) == 7 + 16


def test_a_lost_scenarios_json_of_an_interrupted_run_is_refused_unless_forced(tmp_path):
    run(policies=["random"], out=tmp_path, overrides=STEPS)
    for name in ("results.json", "summary.csv", "scenarios.json"):  # as a killed run leaves it
        (tmp_path / name).unlink()
    with pytest.raises(
        DatasetError,
        match=r"scenarios.json is missing, though .* was made by a "
        r"riskenv that writes it \(its policies.json has fingerprints\)",
    ):
        run(policies=["random"], episodes=2, out=tmp_path, overrides=STEPS, resume=True)  # fmt: skip
    forced = run(policies=["random"], episodes=2, out=tmp_path, overrides=STEPS, force_resume=True)
    assert forced.meta["resumed_episodes"] == 1 and (tmp_path / "scenarios.json").is_file()
