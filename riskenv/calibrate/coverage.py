"""Coverage of obstacle predictions against ground truth: the maths of :mod:`riskenv.calibrate`.

A prediction made at control step t for step t + k (k = 1 … N) is a mean μ and a
position covariance Σ. It *covers* the true position x at level α

- as a disc, the risk inflation of the paper (§3.4): ||x − μ|| ≤ κ(α)·σ_max(Σ);
- as an ellipse (Mahalanobis): sqrt((x − μ)ᵀ Σ⁻¹ (x − μ)) ≤ κ(α),

with κ(α) = sqrt(χ²₂⁻¹(α)). If the belief is right (x ~ N(μ, Σ)), the ellipse covers
with probability exactly α and the disc with at least α (exactly α when Σ is
isotropic). Each sample is reduced to these two normalised radii, so one run gives the
coverage at every α.

Samples fall into categories: ``first_cycles`` (t < :data:`WARMUP` cycles),
``after_warmup`` (the others), split into ``after_manoeuvre`` (the obstacle had a
manoeuvre at a step s with t − :data:`MANOEUVRE_WINDOW` < s ≤ t + k: within 10
cycles before the prediction was made, or during the predicted interval) and
``undisturbed`` (the rest). Intervals are a bootstrap over episodes (seeds), since
the samples of one episode are strongly correlated.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from riskenv.envs.policy import Predictions

WARMUP = 5
"""Control cycles at the start of an episode reported apart (the prior dominates)."""

MANOEUVRE_WINDOW = 10
"""A sample within this many cycles after a manoeuvre counts as ``after_manoeuvre``."""

CATEGORIES = ("all", "first_cycles", "after_warmup", "after_manoeuvre", "undisturbed")
MEASURES = ("disc", "mahalanobis")


def radius(alpha: float) -> float:
    """κ(α) = sqrt(χ²₂⁻¹(α)) = sqrt(−2 ln(1 − α)), the closed form for 2 degrees of freedom."""
    return float(np.sqrt(-2.0 * np.log1p(-alpha)))


def normalised_radii(
    truth: np.ndarray, means: np.ndarray, covs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(||e|| / σ_max, sqrt(eᵀΣ⁻¹e)) of e = truth − means, shapes (..., 2) and (..., 2, 2)
    → (...) each. A degenerate Σ gives ``inf`` where e ≠ 0 and 0 where e = 0; a sample
    that cannot be measured (a non-finite truth, mean or Σ, or a Σ that is not positive
    semi-definite) gives NaN, which no radius covers and :func:`episode_samples` leaves
    out, counting it as unscored."""
    e = np.asarray(truth, dtype=float) - np.asarray(means, dtype=float)
    covs = np.asarray(covs, dtype=float)
    a, d = covs[..., 0, 0], covs[..., 1, 1]
    b = 0.5 * (covs[..., 0, 1] + covs[..., 1, 0])
    lam_max = 0.5 * (a + d) + np.hypot(0.5 * (a - d), b)
    det = a * d - b * b
    ex, ey = e[..., 0], e[..., 1]
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite inputs: NaN, below
        quad = d * ex * ex - 2.0 * b * ex * ey + a * ey * ey  # eᵀ adj(Σ) e = det · eᵀΣ⁻¹e
    norm = np.hypot(ex, ey)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        disc = np.where(norm > 0, norm / np.sqrt(np.maximum(lam_max, 0.0)), 0.0)
        maha = np.where(quad > 0, np.sqrt(np.maximum(quad, 0.0) / det), 0.0)
    maha = np.where((det <= 0) & (norm > 0), np.inf, maha)
    finite = np.isfinite(e).all(axis=-1) & np.isfinite(covs).all(axis=(-2, -1))
    valid = finite & (a >= 0) & (d >= 0) & (det >= -1e-12 * np.maximum(a * d, 1e-300))
    return np.where(valid, disc, np.nan), np.where(valid, maha, np.nan)


@dataclass(frozen=True)
class EpisodeSamples:
    """The samples of one episode: per sample the horizon step k (1 … N), the
    normalised radii of :func:`normalised_radii` and the category masks."""

    step: np.ndarray
    disc: np.ndarray
    mahalanobis: np.ndarray
    masks: dict[str, np.ndarray]
    unscored: int = 0
    """Samples left out because they could not be measured (:func:`normalised_radii`)."""

    @property
    def size(self) -> int:
        """Number of samples."""
        return int(self.step.size)


def episode_samples(
    predictions: Sequence[tuple[int, Predictions]],
    obstacles: np.ndarray,
    manoeuvres: np.ndarray,
) -> EpisodeSamples:
    """Every (cycle, robot, obstacle, k) sample of one episode whose target step lies
    within the record (a NaN mean, an obstacle the robot has no track of, is none).

    ``predictions``: per act, its step t and the policy's predictions;
    ``obstacles``: true positions (T+1, M, 2); ``manoeuvres``: (T+1, M) flags, row s for
    the step that ended at s (:meth:`riskenv.sim.metrics.EpisodeRecorder.trajectory`).
    """
    last = len(obstacles) - 1
    hit = np.asarray(manoeuvres) != 0
    # events[s] = manoeuvres at steps ≤ s, so a window (a, b] holds events[b] − events[a]
    events = np.vstack([np.zeros((1, hit.shape[1]), int), np.cumsum(hit, axis=0)])
    parts: dict[str, list[np.ndarray]] = {"step": [], "disc": [], "maha": [], "t": [], "m": []}
    for t, per_agent in predictions:
        for means, covs in per_agent.values():
            n = min(len(means), last - t)
            if n <= 0:
                continue
            k = np.arange(1, n + 1)
            disc, maha = normalised_radii(obstacles[t + k], means[:n], covs[:n])
            lo = max(t - MANOEUVRE_WINDOW, -1) + 1  # events at steps s ≥ lo ... t + k
            near = events[t + k + 1] - events[lo]  # (n, M)
            # a NaN mean (an obstacle not tracked yet) or any other non-finite number
            # gives NaN radii: left out below and counted as unscored
            parts["step"].append(np.repeat(k, means.shape[1]))
            parts["disc"].append(disc.ravel())
            parts["maha"].append(maha.ravel())
            parts["t"].append(np.full(disc.size, t))
            parts["m"].append(near.ravel() > 0)
    if not parts["step"]:
        empty = np.empty(0)
        return EpisodeSamples(
            empty.astype(int), empty, empty, {c: empty.astype(bool) for c in CATEGORIES}
        )
    step, disc, maha, t, near = (
        np.concatenate(parts[key]) for key in ("step", "disc", "maha", "t", "m")
    )
    scored = ~(np.isnan(disc) | np.isnan(maha))
    unscored = int(scored.size - np.count_nonzero(scored))
    step, disc, maha, t, near = (x[scored] for x in (step, disc, maha, t, near))
    first = t < WARMUP
    masks = {
        "all": np.ones(step.size, dtype=bool),
        "first_cycles": first,
        "after_warmup": ~first,
        "after_manoeuvre": near & ~first,
        "undisturbed": ~near & ~first,
    }
    return EpisodeSamples(step, disc, maha, masks, unscored)


@dataclass(frozen=True)
class CoverageCounts:
    """Per episode e, category c, horizon step k and level α: samples ``n[e, c, k]`` and
    covered samples ``hits[measure][e, c, k, a]``. Summed over k, a ratio of sums is
    the coverage; resampling e gives its interval."""

    n: np.ndarray
    hits: dict[str, np.ndarray]
    kappas: np.ndarray

    @classmethod
    def of(
        cls, episodes: Sequence[EpisodeSamples], kappas: Sequence[float], horizon: int
    ) -> CoverageCounts:
        """The counts of ``episodes`` at the radii ``kappas`` = κ(α) per α."""
        kap = np.asarray(kappas, dtype=float)
        n = np.zeros((len(episodes), len(CATEGORIES), horizon))
        hits = {m: np.zeros((*n.shape, kap.size)) for m in MEASURES}
        for e, s in enumerate(episodes):
            if not s.size:
                continue
            covered = {"disc": s.disc[:, None] <= kap, "mahalanobis": s.mahalanobis[:, None] <= kap}
            for c, name in enumerate(CATEGORIES):
                mask = s.masks[name]
                n[e, c] = np.bincount(s.step[mask] - 1, minlength=horizon)[:horizon]
                for measure, inside in covered.items():
                    for a in range(kap.size):
                        hits[measure][e, c, :, a] = np.bincount(
                            s.step[mask] - 1, weights=inside[mask, a], minlength=horizon
                        )[:horizon]
        return cls(n, hits, kap)

    def coverage(
        self, measure: str, category: str, weights: np.ndarray | None = None
    ) -> np.ndarray:
        """Coverage per α (A,) of a category, with per-episode ``weights`` (B, E) → (B, A)."""
        c = CATEGORIES.index(category)
        n = self.n[:, c].sum(axis=1)  # (E,)
        hits = self.hits[measure][:, c].sum(axis=1)  # (E, A)
        if weights is None:
            return _ratio(hits.sum(axis=0), n.sum())
        return _ratio(weights @ hits, (weights @ n)[:, None])

    def by_step(self, measure: str, category: str = "all") -> np.ndarray:
        """Coverage per horizon step and α, (N, A)."""
        c = CATEGORIES.index(category)
        return _ratio(self.hits[measure][:, c].sum(axis=0), self.n[:, c].sum(axis=0)[:, None])

    def samples(self, category: str) -> int:
        """Number of samples of a category."""
        return int(self.n[:, CATEGORIES.index(category)].sum())


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1), np.nan)


def bootstrap_weights(episodes: int, resamples: int, seed: int = 0) -> np.ndarray:
    """(B, E) multinomial counts: B resamples of E episodes with replacement (seeded)."""
    rng = np.random.default_rng(seed)
    return rng.multinomial(episodes, np.full(episodes, 1.0 / episodes), size=resamples).astype(
        float
    )


def interval(
    counts: CoverageCounts, measure: str, category: str, weights: np.ndarray
) -> np.ndarray:
    """The percentile 95% interval per α, (A, 2), of the seed-clustered bootstrap; NaN
    with fewer than two episodes holding samples of the category (one episode's
    resamples are all alike: an interval of zero width would claim a certainty that one
    seed cannot give)."""
    boot = counts.coverage(measure, category, weights)
    held = np.count_nonzero(counts.n[:, CATEGORIES.index(category)].sum(axis=1) > 0)
    if held < 2:
        return np.full((boot.shape[1], 2), np.nan)
    with np.errstate(invalid="ignore"):
        return (
            np.nanpercentile(boot, [2.5, 97.5], axis=0).T
            if np.isfinite(boot).any()
            else np.full((boot.shape[1], 2), np.nan)
        )
