"""The calibration tool: its maths on cases with a known answer, its categories, its
files, and its errors."""

import csv
import json
import math

import numpy as np
import pytest
from scipy.stats import ncx2

import riskenv
from riskenv import calibrate
from riskenv.calibrate import coverage

ALPHAS = (0.90, 0.95, 0.99)


def test_normalised_radii_by_hand():
    disc, maha = coverage.normalised_radii(
        np.array([[3.0, 4.0]]), np.zeros((1, 2)), np.diag([4.0, 1.0])[None]
    )
    assert disc[0] == pytest.approx(5.0 / 2.0)  # ||e|| / sqrt(λ_max)
    assert maha[0] == pytest.approx(math.sqrt(9.0 / 4.0 + 16.0))
    assert coverage.radius(0.95) == pytest.approx(2.4477, abs=1e-4)  # κ(0.95)


def synthetic(episodes, cycles, bias=0.0, cov=None, seed=0):
    """Episodes whose predictions are exact in distribution (plus ``bias`` along x)."""
    rng = np.random.default_rng(seed)
    cov = np.diag([0.04, 0.04]) if cov is None else np.asarray(cov)
    n, m = 4, 2
    out = []
    for _ in range(episodes):
        truth = rng.uniform(0.0, 10.0, (cycles + n + 1, m, 2))
        predictions = []
        for t in range(cycles):
            noise = rng.multivariate_normal(np.zeros(2), cov, (n, m))
            means = truth[t + 1 : t + n + 1] - noise - np.array([bias, 0.0])
            covs = np.broadcast_to(cov, (n, m, 2, 2)).copy()
            predictions.append((t, {"robot_0": (means, covs)}))
        flags = np.zeros(truth.shape[:2], dtype=np.uint8)
        out.append(coverage.episode_samples(predictions, truth, flags))
    return out


def counts_of(samples):
    return coverage.CoverageCounts.of(samples, [coverage.radius(a) for a in ALPHAS], 4)


def test_a_belief_that_is_the_truth_covers_alpha_within_its_interval():
    samples = synthetic(60, 30, cov=[[0.09, 0.03], [0.03, 0.02]])
    counts = counts_of(samples)
    weights = coverage.bootstrap_weights(len(samples), 500, seed=1)
    maha = counts.coverage("mahalanobis", "all")
    ci = coverage.interval(counts, "mahalanobis", "all", weights)
    for a, value, (lo, hi) in zip(ALPHAS, maha, ci, strict=True):
        assert lo <= a <= hi and abs(value - a) < 0.01
    # the σ_max disc covers more than α when Σ is not isotropic
    assert (counts.coverage("disc", "all") > maha + 0.005).all()


def test_a_known_bias_gives_the_computed_under_coverage():
    sigma, bias = 0.2, 0.2  # one standard deviation off, isotropic Σ
    counts = counts_of(synthetic(40, 30, bias=bias, cov=np.eye(2) * sigma**2))
    kappa2 = np.array([coverage.radius(a) ** 2 for a in ALPHAS])
    expected = ncx2.cdf(kappa2, 2, (bias / sigma) ** 2)  # |e|²/σ² is non-central χ²₂
    np.testing.assert_allclose(counts.coverage("disc", "all"), expected, atol=0.01)
    np.testing.assert_allclose(counts.coverage("mahalanobis", "all"), expected, atol=0.01)
    assert (expected < np.array(ALPHAS) - 0.02).all()


def test_the_categories_follow_the_warmup_and_the_manoeuvre_window():
    n, m, steps = 3, 1, 30
    truth = np.zeros((steps + 1, m, 2))
    flags = np.zeros((steps + 1, m), dtype=np.uint8)
    flags[15, 0] = 1  # a manoeuvre in the step that ended at 15
    preds = [(t, {"r": (np.zeros((n, m, 2)), np.broadcast_to(np.eye(2), (n, m, 2, 2)))})
             for t in range(steps)]  # fmt: skip
    s = coverage.episode_samples(preds, truth, flags)
    t = np.repeat(np.arange(steps), n)[: s.size]
    k = s.step
    assert s.size == sum(min(n, steps - t0) for t0 in range(steps))
    np.testing.assert_array_equal(s.masks["first_cycles"], t < coverage.WARMUP)
    near = (t - coverage.MANOEUVRE_WINDOW < 15) & (t + k >= 15)  # s in (t − 10, t + k]
    late = t >= coverage.WARMUP  # the two split the samples after warm-up
    np.testing.assert_array_equal(s.masks["after_manoeuvre"], near & late)
    np.testing.assert_array_equal(s.masks["undisturbed"], ~near & late)
    assert (s.masks["after_manoeuvre"] | s.masks["undisturbed"]).sum() == late.sum()


def short_scenario():
    return riskenv.scenarios.get("paper-3r2o").replace(max_steps=12)


def test_run_writes_rows_csv_and_figure(tmp_path):
    result = calibrate.run(["mpc", "dmpc"], [0.9, 0.99], short_scenario(), seed=11, episodes=2,
                           out=tmp_path)  # fmt: skip
    rows = json.loads((tmp_path / "calibration.json").read_text())["rows"]
    assert [(r["policy"], r["alpha"]) for r in rows] == [
        ("mpc", 0.9), ("mpc", 0.99), ("dmpc", 0.9), ("dmpc", 0.99),
    ]  # fmt: skip
    for r in rows:
        assert r["scenario"] == "paper-3r2o" and r["episodes"] == 2
        assert len(r["by_step"]) == len(r["mahalanobis_by_step"]) == 8
        for key in ("coverage", "coverage_first_cycles", "coverage_after_warmup",
                    "coverage_after_manoeuvre", "coverage_undisturbed",
                    "mahalanobis_coverage_after_warmup"):  # fmt: skip
            lo, hi = r[f"{key}_ci95"]
            assert r[key] is None or 0.0 <= lo <= r[key] <= hi <= 1.0
        assert r["samples"] == r["samples_first_cycles"] + r["samples_after_warmup"]
    # dmpc takes no α: one run, scored at both levels from the same samples
    assert rows[2]["samples"] == rows[3]["samples"]
    assert rows[2]["coverage"] <= rows[3]["coverage"]
    with open(tmp_path / "calibration.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 4 and "coverage_after_warmup_ci95_low" in table[0]
    assert (tmp_path / "calibration.png").stat().st_size > 10_000
    assert "| mpc | paper-3r2o | 0.90 |" in result.table()


def test_options_reach_the_policies_and_name_the_row():
    result = calibrate.run("mpc", 0.95, short_scenario(), seed=11, episodes=1,
                           options={"belief": {"model": "cv"}})  # fmt: skip
    assert result.rows[0]["policy"] == 'mpc[belief={"model": "cv"}]'


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"policies": ["random"]}, r"policy 'random' does not expose obstacle predictions"),
        ({"alphas": [0.9, 1.5]}, r"alpha must lie in \(0, 1\), got 1.5"),
        ({"alphas": [0.0]}, r"alpha must lie in \(0, 1\), got 0.0"),
        ({"scenario": "circle-8"}, r"scenario 'circle-8' has no obstacles: calibration needs"),
        ({"scenario": "nowhere"}, r"unknown scenario 'nowhere'"),
        ({"policies": ["nope"]}, r"unknown policy 'nope'"),
        ({"episodes": 0}, r"episodes must be an integer >= 1, got 0"),
        ({"options": {"horizn": 3}}, r"none of the policies mpc takes option 'horizn'"),
        ({"options": {"alpha": 0.9}}, r"alpha is set by alphas \(--alpha\), not by options"),
    ],
)
def test_bad_input_is_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        calibrate.run(**{"policies": ["mpc"], "episodes": 1, **kwargs})


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--policy", "random"], "does not expose obstacle predictions"),
        (["--alpha", "1.5"], "alpha must lie in (0, 1), got 1.5"),
        (["--scenario", "circle-8"], "scenario 'circle-8' has no obstacles"),
        (["--option", "horizon"], "--option takes KEY=VALUE, got 'horizon'"),
    ],
)
def test_the_command_line_exits_2_naming_the_value(argv, message, capsys):
    with pytest.raises(SystemExit) as stop:
        calibrate.main([*argv, "--episodes", "1", "--quiet"])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err


def test_set_overrides_the_scenario_and_names_it():
    sensor = {"model": "range_bearing", "p_miss": 0.3, "latency_steps": 1}
    result = calibrate.run("mpc", 0.95, short_scenario(), seed=11, episodes=1,
                           overrides={"sensor": sensor})  # fmt: skip
    row = result.rows[0]
    assert row["scenario"] == (
        'paper-3r2o[sensor={model="range_bearing",p_miss=0.3,latency_steps=1}]'
    )
    assert row["samples"] > 0 and row["failed_episodes"] == 0


def test_untracked_obstacles_give_no_samples():
    truth = np.zeros((4, 2, 2))
    means = np.zeros((2, 2, 2))
    means[:, 1] = np.nan  # obstacle 1 not tracked yet
    covs = np.broadcast_to(np.eye(2), (2, 2, 2, 2))
    samples = coverage.episode_samples([(0, {"robot_0": (means, covs)})], truth,
                                       np.zeros((4, 2), int))  # fmt: skip
    assert samples.size == 2 and samples.step.tolist() == [1, 2]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--set", 'sensor={model="sonar"}'], "sensor model must be one of"),
        (["--set", "sensr=1"], "unknown --set field(s) 'sensr'"),
        (["--set", "max_steps"], "--set takes KEY=VALUE, got 'max_steps'"),
    ],
)
def test_set_errors_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as stop:
        calibrate.main([*argv, "--episodes", "1", "--quiet"])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
