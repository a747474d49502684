"""The README and the site: the set-up's two commands and the CI running the second;
every code block of README.md and docs/*.md run as its marker says (tools/docs/blocks.py),
the tables beside quick commands equal to what those print; the CLI reference generated
from the parsers; the docstrings' roles as links; and the site built with --strict."""

import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tools.docs import blocks as docblocks  # noqa: E402
from tools.docs import hooks  # noqa: E402

README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCKS = docblocks.all_blocks()
TEST_COMMAND = 'pip install torch==2.13.0 && pip install -e ".[dev,ray,learn,torchrl,docs]" && python -m pytest'
LEARN = importlib.util.find_spec("stable_baselines3") is not None


def section(title):
    start = README.index(f"## {title}\n")
    end = README.find("\n## ", start + 1)
    return README[start:end]


def setup_blocks():
    return [b for b in BLOCKS if b.page == "README.md" and b.kind == "setup"]


def test_set_up_has_two_commands_and_says_what_a_standard_machine_needs():
    setup = section("Set up")
    commands = re.findall(r"```bash\n(.*?)```", setup, flags=re.S)
    assert [c.strip() for c in commands] == [b.code.strip() for b in setup_blocks()]
    assert len(commands) == 2 and all(c.count("\n") == 1 for c in commands)
    assert commands[0].strip() == (
        "pip install -e . && python -m riskenv.evaluate --policy mpc --alpha 0.95"
    )
    assert commands[1].strip() == TEST_COMMAND
    assert "Python ≥ 3.11" in setup and "virtual environment" in setup
    assert "python3 -m venv .venv" in setup
    assert "pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu" in setup


def test_ci_runs_the_readme_test_command_then_builds_the_site_then_lints():
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    test = ci.index(TEST_COMMAND)
    assert ci.index("mkdocs build --strict") > test
    assert ci.index("ruff check . && ruff format --check .") > test


def test_the_readme_is_short_and_links_every_page():
    assert len(README.splitlines()) <= 200
    nav = (ROOT / "mkdocs.yml").read_text()
    for page in sorted((ROOT / "docs").glob("[!i]*.md")):
        assert f"docs/{page.name}" in README, page.name
        assert page.name in nav, page.name
    assert "mkdocs serve" in README


def test_every_block_says_how_it_is_checked(tmp_path):
    assert len(BLOCKS) >= 30
    for block in BLOCKS:
        assert block.language in ("bash", "python", "text", "toml"), block.where
        if block.language == "python":
            assert block.kind in ("run", "output", "screen", "gpu"), block.where
    page = tmp_path / "x.md"
    page.write_text("<!-- check: slow -->\n```bash\nls\n```\n")
    with pytest.raises(ValueError, match=r"x.md: unknown check marker 'slow'"):
        docblocks.blocks(page)
    page.write_text("<!-- check: run table -->\n```bash\nls\n```\n\nno table\n")
    with pytest.raises(ValueError, match=r"x.md:2: a 'table' marker with no table after it"):
        docblocks.blocks(page)


def needs(block, command=""):
    """Skip what needs an extra that is not installed here."""
    if ("ppo" in command or "torchrl" in block.code) and not LEARN:
        pytest.skip("needs the learn extra")
    if command.startswith("mkdocs") and importlib.util.find_spec("mkdocs") is None:
        pytest.skip("needs the docs extra")
    if "torchrl" in block.code:
        pytest.importorskip("torchrl", reason="the snippet needs the torchrl extra")


def run(argv, *, shell=False):
    if shell:
        argv = re.sub(r"^python ", f"{sys.executable} ", argv)
    elif argv[0] == "mkdocs":
        argv = [sys.executable, "-m", "mkdocs", *argv[1:]]
    else:
        argv = [sys.executable if a == "python" else a for a in argv]
    return subprocess.run(
        argv, shell=shell, cwd=ROOT, capture_output=True, text=True, timeout=900, check=False
    )


PYTHON = [b for b in BLOCKS if b.language == "python" and b.kind == "run"]
COMMANDS = [
    (b, c)
    for b in BLOCKS
    if b.language == "bash" and b.kind in ("run", "shortened", "parse")
    for c in b.commands()
]


@pytest.mark.parametrize("block", PYTHON, ids=[b.where for b in PYTHON])
def test_python_blocks_run_as_written(block):
    needs(block)
    scope: dict = {}
    exec(compile(block.code, block.where, "exec"), scope)
    if "torchrl_env" in block.code:
        assert scope["rollout"]["robot", "observation"].shape[1:] == (3, 18)
        assert scope["rollout"]["state"].shape[1:] == (29,)
    shown = re.search(r"results\s+# (<Results: [^>]*>)", block.code)
    if shown:
        assert repr(scope["results"]).splitlines()[0] == shown.group(1)


@pytest.mark.parametrize(
    "block,command", COMMANDS, ids=[f"{b.where}:{c[:60]}" for b, c in COMMANDS]
)
def test_bash_blocks_run_as_their_marker_says(block, command, tmp_path):
    needs(block, command)
    if block.kind == "run":
        done = run(command, shell=True)
    elif block.kind == "shortened":
        done = run(docblocks.smoke(command, tmp_path / "out"))
    else:
        done = run(docblocks.with_help(command))
    assert done.returncode == 0, f"{block.where}: {command}\n{done.stderr[-3000:]}"
    if "--help" in docblocks.smoke(command, tmp_path) or block.kind == "parse":
        assert "usage:" in done.stdout.lower()
    if block.kind == "run" and block.table is not None:
        shown = docblocks.without_timings(docblocks.cells(block.table))
        printed = docblocks.without_timings(docblocks.cells(docblocks.printed_table(done.stdout)))
        assert printed == shown


def test_the_getting_started_page_has_the_readme_set_up():
    page = [b.code for b in BLOCKS if b.page == "getting-started.md" and b.kind == "setup"]
    assert page == [b.code for b in setup_blocks()]


def test_the_readme_first_command_runs():
    (first, _) = setup_blocks()
    command = first.code.strip().split(" && ", 1)[1]
    done = run(command, shell=True)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "| mpc    | paper-3r2o | 0.95 | Yes" in done.stdout


def test_shortening_and_tables_read_as_documented(tmp_path):
    argv = docblocks.shortened(
        "python -m riskenv.evaluate --policy mpc --scenario SCENARIO --out DIR", tmp_path
    )
    assert argv == [
        "python", "-m", "riskenv.evaluate", "--policy", "mpc", "--scenario", "paper-3r2o",
        "--out", str(tmp_path), "--episodes", "1", "--max-steps", "3", "--workers", "1",
        "--quiet",
    ]  # fmt: skip
    with pytest.raises(ValueError, match=r"cannot shorten 'python bench\.py': not a harness"):
        docblocks.shortened("python bench.py", tmp_path)
    table = "| a | Mean solve (ms) | Wall collisions | wall (s) |\n|---|---|---|---|\n| 1 | 0.3 | 2 | 9 |\n"
    assert docblocks.without_timings(docblocks.cells(table)) == [
        ["a", "Wall collisions"], ["1", "2"],
    ]  # fmt: skip


def test_the_cli_reference_holds_every_option_of_every_parser():
    from riskenv.calibrate import build_parser as calibrate_parser
    from riskenv.evaluate.cli import build_parser as evaluate_parser
    from riskenv.results.report import build_parser as report_parser

    for module, function, parser in [
        ("riskenv.evaluate.cli", "build_parser", evaluate_parser()),
        ("riskenv.calibrate", "build_parser", calibrate_parser()),
        ("riskenv.results.report", "build_parser", report_parser()),
    ]:
        text = hooks.cli_markdown(module, function)
        assert text.startswith(f"```text\nusage: {parser.prog} ")
        for action in parser._actions:
            assert (
                f"| `{action.option_strings[0] if action.option_strings else action.metavar}"
                in text
            )
        pages = "".join(p.read_text() for p in (ROOT / "docs").glob("*.md"))
        assert f"<!-- cli: {module}:{function} -->" in pages


def test_the_cli_reference_renders_sub_commands():
    pytest.importorskip("stable_baselines3", reason="the PPO parser needs the learn extra")
    text = hooks.cli_markdown("baselines.ppo.__main__", "build_parser")
    assert "### `python -m baselines.ppo train`" in text
    assert "| `--timesteps T` | robot-steps to train for; default 6000000 |" in text


def test_the_columns_table_is_the_metric_spec():
    from riskenv.episodes.columns import COLUMNS

    rows = hooks.columns_markdown().splitlines()
    assert rows[2] == (
        "| `time_to_finish_s` | Time to finish (s) | measure | simulated time at which the last "
        "robot arrived (s); empty unless all did |"
    )
    assert [r.split("`")[1] for r in rows[2:]] == [c.key for c in COLUMNS]
    assert "<!-- columns -->" in (ROOT / "docs" / "evaluating.md").read_text()


def test_the_api_pages_list_every_module_of_a_package():
    listed = hooks.api_markdown("riskenv.sim").split("\n\n")
    on_disk = sorted(p.stem for p in (ROOT / "riskenv" / "sim").glob("[!_]*.py"))
    assert listed == ["::: riskenv.sim", *(f"::: riskenv.sim.{m}" for m in on_disk)]


def test_sphinx_roles_become_links_resolved_in_scope(tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)  # griffe would find the real riskenv here
    griffe = pytest.importorskip("griffe")
    from tools.docs import sphinx_roles

    assert sphinx_roles.split_role("~riskenv.scenarios.scenario.Scenario") == (
        "Scenario", "riskenv.scenarios.scenario.Scenario",
    )  # fmt: skip
    assert sphinx_roles.split_role("features <baselines.ppo.features>") == (
        "features", "baselines.ppo.features",
    )  # fmt: skip
    code = {
        "__init__.py": "",
        "a.py": "from pathlib import Path\n\nclass Thing:\n    def go(self):\n        pass\n",
    }
    with griffe.temporary_visited_package("riskenv", code) as pkg:
        module = pkg["a"]
        method = module["Thing.go"]
        index = {"Thing": ["riskenv.a.Thing"], "go": ["riskenv.a.Thing.go"]}
        text = ":meth:`go`, :class:`Thing`, :class:`Path`, :func:`~riskenv.a._hidden`"
        assert sphinx_roles.linked(method, text, index=index) == (
            "[`go`][riskenv.a.Thing.go], [`Thing`][riskenv.a.Thing], `Path`, `_hidden`"
        )
        assert sphinx_roles.linked(pkg, ":class:`Thing`", index=index) == (
            "[`Thing`][riskenv.a.Thing]"
        )
        twice = {"go": ["riskenv.a.Thing.go", "riskenv.b.Other.go"]}
        assert sphinx_roles.linked(pkg, ":meth:`go`", index=twice) == "`go`"
        assert "riskenv: cannot resolve :meth:`go`" in caplog.text
        assert sphinx_roles.linked(pkg, "The schema::\n\n    a = 1", index=index) == (
            "The schema:\n\n    a = 1"
        )


@pytest.mark.skipif(shutil.which("mkdocs") is None and importlib.util.find_spec("mkdocs") is None,
                    reason="mkdocs is not installed (the docs extra)")  # fmt: skip
def test_the_site_builds_strictly(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=600, check=False,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},  # Material's banner about MkDocs 2
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-5000:]
    assert "WARNING -" not in done.stderr
    html = (tmp_path / "evaluating" / "index.html").read_text()
    assert "--episode-timeout" in html  # the generated CLI reference


def test_the_tables_script_compares_all_but_the_timings():
    from tools.docs import tables

    def block(printed, shown):
        command = f"printf '{printed}'"
        return docblocks.Block("x.md", 1, "bash", command + "\n", "run", shown)

    shown = "| P | Mean solve (ms) | n |\n|---|---|---|\n| mpc | 0.1 | 3 |\n"
    assert (
        tables.compare(block("| P | Mean solve (ms) | n |\\n|-|-|-|\\n| mpc | 9.9 | 3 |\\n", shown))
        == []
    )
    assert tables.compare(
        block("| P | Mean solve (ms) | n |\\n|-|-|-|\\n| mpc | 0.1 | 4 |\\n", shown)
    ) == ["page:    ['mpc', '3']\nprinted: ['mpc', '4']"]
    with pytest.raises(ValueError, match="the command printed no table"):
        tables.compare(block("nothing", shown))


def test_the_readme_headline_figures_are_the_pages():
    """The README's short tables are cut from the pages' full ones: every figure of theirs
    is on a page (the paper protocol's table, printed by its command, is checked above)."""
    results = section("Results")
    pages = "".join(p.read_text(encoding="utf-8") for p in (ROOT / "docs").glob("*.md"))
    printed = {b.table for b in BLOCKS if b.page == "README.md" and b.table}
    for table in printed:
        results = results.replace(table, "")
    tables = re.findall(r"^\|.*\|$", results, flags=re.M)
    figures = {f for row in tables for f in re.findall(r"\d[\d,]*(?:\.\d+)?%?", row)}
    assert len(figures) >= 30
    assert sorted(f for f in figures if f not in pages) == []
