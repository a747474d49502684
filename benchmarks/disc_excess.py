"""How much of the disc's coverage is σ_max conservatism: measured against an exact belief.

Robots stand at their starts (zero commands) while robot 0's belief predicts the
obstacles N = 8 steps ahead every cycle. Per α, after warm-up (cycle ≥ 5): the share
of true positions inside the κ(α)·σ_max disc (the MPC's inflation) and inside the
α-ellipse, and the disc coverage an exact belief would have, the mean over the samples
of P(|e| ≤ κ(α)·σ_max) for e ~ N(0, Σ) (:func:`disc_probability`). If the belief is
calibrated (ellipse ≈ α), the measured disc coverage matches the exact one: its excess
over α is the anisotropy of Σ, not a belief that is too wide.

    python benchmarks/disc_excess.py --scenario paper-5r4o-rb --seeds 900 909 --steps 150
    python benchmarks/disc_excess.py --scenario paper-5r4o \
        --sensor '{"model": "range_bearing", "p_miss": 0.1}' \
        --belief '{"negative_information": "off"}'
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from scipy.stats import chi2

import riskenv
from controllers.belief import ObstacleBelief, belief_config
from riskenv.calibrate.coverage import normalised_radii, radius

ALPHAS = (0.90, 0.95, 0.99)
HORIZON = 8


def disc_probability(covs: np.ndarray, kappa: float, n: int = 64) -> np.ndarray:
    """P(|e| ≤ κ·σ_max) for e ~ N(0, Σ), Σ (..., 2, 2): with ρ = λ_min / λ_max,
    P(X₁ + ρ X₂ ≤ κ²) for independent χ²₁ X₁, X₂, by Gauss–Legendre over X₁'s quantile."""
    lam = np.linalg.eigvalsh(covs)
    rho = np.clip(lam[..., 0] / np.maximum(lam[..., 1], 1e-300), 0.0, 1.0)
    k2 = kappa * kappa
    nodes, weights = np.polynomial.legendre.leggauss(n)
    top = chi2.cdf(k2, 1)  # X₁ ≤ κ² is needed
    u = 0.5 * (nodes + 1.0) * top  # quantiles of X₁ in (0, top)
    x1 = chi2.ppf(u, 1)
    rest = np.maximum(k2 - x1, 0.0)
    inner = chi2.cdf(rest[None] / np.maximum(rho[..., None], 1e-300), 1)  # (..., n)
    return 0.5 * top * np.sum(weights * inner, axis=-1)


def samples(
    scenario: str, seed: int, steps: int, belief: dict, sensor: dict | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Disc and ellipse radii and covariances of every prediction after warm-up."""
    fields = {} if sensor is None else {"sensor": sensor}
    env = riskenv.parallel_env(scenario, max_steps=steps + HORIZON + 1, **fields)
    obs, _ = env.reset(seed=seed)
    layout = env.unwrapped.observation_layout
    belief = ObstacleBelief.from_scenario(env.unwrapped.scenario, belief_config(belief, "disc"))
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.possible_agents}
    truth, made = [env.unwrapped.simulation.world.obstacle_positions()], []
    for t in range(steps + HORIZON):
        seen = layout.decode(obs["robot_0"])
        belief.observe(seen)
        if 5 <= t < steps:
            made.append((t, *belief.predict(HORIZON)))
        obs, *_ = env.step(zero)
        truth.append(env.unwrapped.simulation.world.obstacle_positions())
    env.close()
    truth = np.array(truth)
    discs, mahas, covs = [], [], []
    for t, means, cov in made:
        d, m = normalised_radii(truth[t + 1 : t + 1 + HORIZON], means, cov)
        discs.append(d.ravel()), mahas.append(m.ravel()), covs.append(cov.reshape(-1, 2, 2))
    disc, maha, cov = np.concatenate(discs), np.concatenate(mahas), np.concatenate(covs)
    ok = np.isfinite(disc) & np.isfinite(maha)
    return disc[ok], maha[ok], cov[ok]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-5r4o-rb")
    parser.add_argument("--seeds", type=int, nargs=2, default=(900, 909))
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--belief", default="{}", help="belief fields as JSON")
    parser.add_argument("--sensor", default=None, help="the scenario's sensor fields as JSON")
    args = parser.parse_args()
    seeds = range(args.seeds[0], args.seeds[1] + 1)
    belief, sensor = json.loads(args.belief), args.sensor and json.loads(args.sensor)
    runs = [samples(args.scenario, s, args.steps, belief, sensor) for s in seeds]
    disc, maha, cov = (np.concatenate([r[i] for r in runs]) for i in range(3))
    print("| α | disc | disc of an exact belief | ellipse |\n|---|---|---|---|")
    for alpha in ALPHAS:
        k = radius(alpha)
        exact = float(np.mean(disc_probability(cov, k)))
        cells = (np.mean(disc <= k), exact, np.mean(maha <= k))
        print(f"| {alpha:.2f} | " + " | ".join(f"{c:.3f}" for c in cells) + " |")


if __name__ == "__main__":
    main()
