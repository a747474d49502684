"""What calibration keeps of each episode: its coverage samples and manoeuvre counts
(:class:`EpisodeData`), written to ``DIR/samples/<episode>.npz`` as the episode ends,
before its row reaches ``DIR/episodes.csv``, so that an interrupted or killed run
resumes (``--resume``) to the calibration an uninterrupted run gives."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from riskenv.calibrate.coverage import CATEGORIES, EpisodeSamples, episode_samples
from riskenv.episodes.records import EpisodeOutcome, EpisodeRecord
from riskenv.results.files import episode_stem, write_npz
from riskenv.sim.obstacles import MANOEUVRES

SAMPLES_DIR = "samples"
"""In a calibration directory: one .npz of samples per episode that finished."""


@dataclass(frozen=True)
class EpisodeData:
    """One finished episode's samples and its manoeuvre events per kind."""

    samples: EpisodeSamples
    manoeuvres: dict[str, int]

    @classmethod
    def of(cls, outcome: EpisodeOutcome) -> EpisodeData:
        """The data of an episode that finished without an error (it has a trajectory)."""
        trajectory = outcome.trajectory or {}
        flags = trajectory["manoeuvres"]
        samples = episode_samples(outcome.predictions, trajectory["obstacles"], flags)
        kinds = {name: int(np.count_nonzero(flags & bit)) for bit, name in MANOEUVRES.items()}
        return cls(samples, kinds)


def samples_path(directory: Path, record: EpisodeRecord) -> Path:
    """``directory/samples/<episode_stem>.npz`` of the episode of ``record``."""
    return directory / SAMPLES_DIR / f"{episode_stem(record)}.npz"


def write(path: Path, data: EpisodeData) -> Path:
    """``data`` as an .npz at ``path``, atomically."""
    s = data.samples
    arrays = {
        "step": s.step,
        "disc": s.disc,
        "mahalanobis": s.mahalanobis,
        "unscored": np.asarray(s.unscored),
        **{f"mask_{c}": s.masks[c] for c in CATEGORIES},
        **{f"manoeuvre_{k}": np.asarray(v) for k, v in data.manoeuvres.items()},
    }
    return write_npz(path, arrays)


def read(path: Path) -> EpisodeData:
    """The :class:`EpisodeData` written at ``path``; ``ValueError`` naming the file if it
    is not one :func:`write` made."""
    try:
        with np.load(path) as f:
            masks = {c: f[f"mask_{c}"].astype(bool) for c in CATEGORIES}
            samples = EpisodeSamples(
                f["step"].astype(int), f["disc"], f["mahalanobis"], masks, int(f["unscored"])
            )
            kinds = {name: int(f[f"manoeuvre_{name}"]) for name in MANOEUVRES.values()}
    except (OSError, KeyError, ValueError) as err:
        raise ValueError(
            f"{path} cannot be read: {err}; remove it (its episode then runs again)"
        ) from None
    return EpisodeData(samples, kinds)
