"""The README's set-up: exactly two commands, what a standard machine needs, and the
CI running the second command and the linters; its TorchRL snippet runs as written."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")


def section(title):
    start = README.index(f"## {title}\n")
    end = README.find("\n## ", start + 1)
    return README[start:end]


def blocks(text, language):
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


def test_set_up_has_two_commands_and_says_what_a_standard_machine_needs():
    setup = section("Set up")
    commands = blocks(setup, "bash")
    assert len(commands) == 2 and all(c.count("\n") == 1 for c in commands)
    assert "Python ≥ 3.11" in setup and "virtual environment" in setup
    assert "python3 -m venv .venv" in setup
    assert "pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu" in setup


def test_ci_runs_the_readme_test_command_then_the_linters():
    test_command = blocks(section("Set up"), "bash")[1].strip()
    ci = (ROOT / ".ci" / "run").read_text()
    lines = [line.strip() for line in ci.splitlines()]
    assert test_command in lines
    lint = lines.index("ruff check . && ruff format --check .")
    assert lint > lines.index(test_command)


def test_the_torchrl_snippet_runs_as_written():
    pytest.importorskip("torchrl", reason="the snippet needs the torchrl extra")
    (snippet,) = [b for b in blocks(README, "python") if "torchrl_env" in b]
    scope: dict = {}
    with pytest.warns(UserWarning, match="PettingZoo in TorchRL is tested using version"):
        exec(compile(snippet, "README.md", "exec"), scope)
    rollout = scope["rollout"]
    assert rollout["robot", "observation"].shape[1:] == (3, 18)
    assert rollout["state"].shape[1:] == (29,)


def test_the_results_snippet_runs_and_its_repr_is_as_shown():
    (snippet,) = [b for b in blocks(README, "python") if "results = run(" in b]
    scope: dict = {}
    exec(compile(snippet, "README.md", "exec"), scope)
    shown = re.search(r"results\s+# (<Results: [^>]*>)", snippet).group(1)
    assert repr(scope["results"]).splitlines()[0] == shown
