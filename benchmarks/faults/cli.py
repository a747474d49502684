"""Bad and good command-line flags, alone and in combination."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from .common import SHORT, Case, Outcome, cli_case


def cli_cases() -> list[Case]:
    cases = []
    flags = {
        "--alpha": (
            ["0", "1", "-0.5", "1.5", "nan", "inf", "", "x", "1e309", "0.9.9", " "],
            "alpha",
        ),
        "--episodes": (["0", "-1", "1.5", "", "x", "1e3", " ", "nan"], "episodes"),
        "--seed": (["-1", "1.5", "", "x", "nan", " "], "seed"),
        "--workers": (["0", "-1", "1.5", "", "x"], "workers"),
        "--max-steps": (["0", "-1", "1.5", "", "x", "10000000", "99999999999"], "max-steps"),
        "--episode-timeout": (["-1", "", "x", "nan", "-inf"], "episode-timeout"),
        "--scenario": (
            [
                "",
                " ",
                "nope",
                "random-0r0o",
                "circle-0",
                "paper-3r2o ",
                "PAPER-3R2O",
                "random-3r",
                "circle-x",
                "circle-100000",
            ],
            "",
        ),
        "--policy": (
            [
                "",
                " ",
                "nope",
                "os:getcwd",
                "os:path",
                "x.y:Z",
                ":",
                "a:",
                ":b",
                "riskenv.scenarios.scenario:Scenario",
                "math:pi",
                "fault_policies:not_a_policy",
                "os:system",
                "builtins:print",
                "riskenv:nothing",
            ],
            "",
        ),
        "--backend": (["x", "", "Local", "ray2"], "backend"),
        "--render": (["x", "", "rgb_array"], "render"),
    }
    for flag, (values, mentions) in flags.items():
        for value in values:
            argv = [flag, value, *SHORT]
            cases.append(Case("cli", f"{flag} {value!r}", cli_case(argv, mentions=mentions)))
    combos = [
        (["--resume"], "--out"),
        (["--plot"], "--out"),
        (["--overwrite"], "--out"),
        (["--out", "{tmp}/o", "--resume", "--overwrite"], "contradict"),
        (["--address", "h:1"], "ray"),
        (["--render", "human", "--workers", "2"], "workers"),
        (["--video", "{tmp}/v.mp4", "--workers", "2"], "workers"),
        (["--video", "{tmp}/v.mp4", "--render", "human"], ""),
        (["--video", ""], "--video"),
        (["--out", ""], "--out"),
        (["--out", " "], "--out"),
        (["--out", "/proc/riskenv"], "cannot be used"),
        (["--out", "/dev/null"], "--out"),
        (["--out", "{tmp}/file"], "--out"),
        (["--sweep", ""], "--sweep"),
        (["--sweep", "{tmp}/none.toml"], "cannot read"),
        (["--sweep", "{tmp}", "--quiet"], "cannot read"),
        (["--checkpoint", "{tmp}/none", "--policy", "ppo"], "checkpoint"),
        (["--checkpoint", "", "--policy", "ppo"], "--checkpoint"),
        (["--checkpoint", "{tmp}", "--policy", "random"], "checkpoint"),
        (["--backend", "ray", "--address", "127.0.0.1:9"], "cannot reach"),
        (["--backend", "ray", "--address", "nohost"], "host:port"),
        (["--backend", "ray", "--address", "h:1", "--workers", "2"], "address"),
        (["--address", ""], "--address"),
        (["--policy", "random", "--alpha"], "alpha"),
        (["--policy"], "policy"),
        (["--episodes"], "episodes"),
        (["--unknown"], "unrecognized"),
        (["extra"], "unrecognized"),
        (["--sweep", "{tmp}/s.toml", "--policy", "random"], "leave out"),
        (["--policy", "mpc", "--option", "side_trigger=always"], "side_trigger"),
        (["--policy", "mpc", "--option", "side_trigger=1"], "side_trigger"),
        (["--policy", "mpc", "--option", 'warm_starts=["left", "left"]'], "warm_starts"),
    ]
    for argv, mentions in combos:
        action = cli_case([*argv, *SHORT], mentions=mentions)
        cases.append(Case("cli", " ".join(argv), _with_files(action)))
    good = [
        ["--policy", "random"],
        ["--policy", "random", "--alpha", "0.000001", "0.999999"],
        ["--policy", "rvo", "--scenario", "circle-3"],
        ["--policy", "random", "--scenario", "random-1r0o"],
        ["--policy", "random", "--seed", "0"],
        ["--policy", "random", "--seed", str(2**62)],
        ["--policy", "random", "--max-steps", "1"],
        ["--policy", "random", "--episode-timeout", "0"],
        ["--policy", "random", "--workers", "2", "--episodes", "3"],
        ["--policy", "random", "--out", "{tmp}/o ü ß"],
        ["--policy", "random", "--out", "{tmp}/o", "--plot"],
        ["--policy", "random", "mpc", "--alpha", "0.9", "0.9"],
        ["--policy", "mpc", "--option", "side_trigger=penalised"],
        ["--policy", "random", "--scenario", "circle-1"],
        ["--policy", "random", "--scenario", "random-1000r1000o", "--max-steps", "1"],
    ]
    for argv in good:
        cases.append(Case("cli", "ok " + " ".join(argv), cli_case([*argv, *SHORT], "ok"), "ok"))
    return cases


def _with_files(action: Callable[[Path], Outcome]) -> Callable[[Path], Outcome]:
    def prepared(tmp: Path) -> Outcome:
        (tmp / "file").write_text("x")
        (tmp / "s.toml").write_text(
            'seeds=[1]\n[[policy]]\nname="random"\n[[scenario]]\nname="paper-3r2o"\n'
        )
        return action(tmp)

    return prepared
