"""A PPO checkpoint on disk: a directory that holds everything acting needs.

::

    DIR/model.zip         the stable-baselines3 PPO model
    DIR/checkpoint.json   format, feature config, action bound, whether observations
                          are normalised, and how it was trained (command, seed,
                          steps, time, library versions, last evaluation)
    DIR/vecnormalize.pkl  VecNormalize statistics, only when trained with --normalize
    DIR/curve.csv         the training curve (written by training)

:func:`load` takes the directory (or its ``model.zip``) and fails with a ``ValueError``
naming the path when something is missing or does not load. Loading unpickles
(``model.zip`` through stable-baselines3's cloudpickle, ``vecnormalize.pkl``): load
only checkpoints you trust, as with any pickle.
"""

from __future__ import annotations

import csv
import json
import math
import os
import pickle
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from baselines.ppo.features import FEATURE_VERSIONS, FeatureConfig
from riskenv.results.files import atomic_write, to_json

FORMAT = "riskenv-ppo/1"
MODEL, META, NORMALIZER, CURVE = "model.zip", "checkpoint.json", "vecnormalize.pkl", "curve.csv"
CURVE_FIELDS = ("timesteps", "wall_time_s", "success_rate", "collision_rate", "mean_time_s",
                "stage", "level")  # fmt: skip
"""Columns of curve.csv; timesteps and wall_time_s count from the first stage's start
(stage 0 trained from scratch, stage k fine-tuned from stage k − 1 with ``init``);
level is the curriculum's level trained on before the point (0 without one)."""


def shipped() -> Path:
    """The checkpoint shipped in the package (trained by ``python -m baselines.ppo train``)."""
    return Path(str(resources.files("baselines.ppo") / "checkpoint"))


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint: the model, its features, the frozen normaliser, its metadata."""

    path: Path
    model: PPO
    features: FeatureConfig
    v_max: float
    normalizer: VecNormalize | None
    meta: dict[str, Any]


def save(
    directory: str | os.PathLike[str],
    model: PPO,
    features: FeatureConfig,
    v_max: float,
    normalizer: VecNormalize | None,
    training: dict[str, Any],
) -> Path:
    """Write ``model`` and its metadata to ``directory`` (each file atomically)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / MODEL, model.save, mode="wb")
    if normalizer is not None:
        atomic_write(out / NORMALIZER, lambda f: pickle.dump(normalizer, f), mode="wb")
    else:
        (out / NORMALIZER).unlink(missing_ok=True)
    return write_meta(out, features, v_max, normalizer is not None, training)


def write_meta(
    directory: Path, features: FeatureConfig, v_max: float, normalize: bool, training: dict
) -> Path:
    """Write ``directory/checkpoint.json`` alone (atomically), beside a saved model."""
    meta = {
        "format": FORMAT,
        "features": features.as_dict(),
        "v_max": v_max,
        "normalize": normalize,
        "training": training,
    }
    atomic_write(directory / META, lambda f: json.dump(to_json(meta), f, indent=2))
    return directory


def read_curve(path: Path, up_to: float = math.inf) -> list[dict[str, float]]:
    """The points of a curve.csv up to ``up_to`` timesteps (none if there is no file); a
    curve written before stages existed is stage 0."""
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    points = [{k: float(row.get(k) or 0) for k in CURVE_FIELDS} for row in rows]
    for p in points:
        for key in ("timesteps", "stage", "level"):
            p[key] = int(p[key])
    return [p for p in points if p["timesteps"] <= up_to]


def load_shared(path: str | os.PathLike[str]) -> Checkpoint:
    """:func:`load`, once per process and version of the files: the harness builds a
    policy per episode, and acting never changes a checkpoint."""
    given = Path(path)
    directory = given.parent if given.suffix == ".zip" else given
    stamps = tuple(
        (directory / n).stat().st_mtime_ns if (directory / n).exists() else None
        for n in (MODEL, META, NORMALIZER)
    )
    key = (str(directory.resolve()), stamps)
    if key not in _SHARED:
        if len(_SHARED) >= 8:
            _SHARED.pop(next(iter(_SHARED)))
        _SHARED[key] = load(given)  # errors name the path as given
    return _SHARED[key]


_SHARED: dict[tuple[str, tuple[int | None, ...]], Checkpoint] = {}


class FeatureVersionError(ValueError):
    """A checkpoint's features are of a version this code does not compute."""


def feature_version(features: dict[str, Any]) -> Any:
    """The feature version of a checkpoint's ``features`` (1 when it names none: it was
    written before versions existed, on the layout that is now version 1)."""
    return features.get("version", 1)


def check_feature_version(directory: Path, features: dict[str, Any]) -> None:
    """``FeatureVersionError`` naming the checkpoint and its feature version unless this
    code computes that version."""
    version = feature_version(features)
    if version not in FEATURE_VERSIONS:
        known = ", ".join(map(str, FEATURE_VERSIONS))
        raise FeatureVersionError(
            f"PPO checkpoint {str(directory)!r} has feature version {version!r}; this code "
            f"computes feature version(s) {known}: retrain it on these features, or act with "
            "the riskenv release that wrote it"
        )


def load(path: str | os.PathLike[str], device: str = "cpu") -> Checkpoint:
    """The checkpoint at ``path`` (its directory or its ``model.zip``)."""
    given = Path(path)
    directory = given.parent if given.suffix == ".zip" else given
    if not given.exists():
        raise ValueError(f"PPO checkpoint {str(given)!r} does not exist")
    if given.suffix == ".zip" and given.name != MODEL:
        raise ValueError(
            f"PPO checkpoint {str(given)!r}: give the checkpoint directory or its {MODEL}"
        )
    for name in (MODEL, META):
        if not (directory / name).is_file():
            raise ValueError(
                f"PPO checkpoint {str(directory)!r} has no {name}: expected a directory "
                f"written by 'python -m baselines.ppo train' ({MODEL}, {META})"
            )
    try:
        meta = json.loads((directory / META).read_text())
        if meta.get("format") != FORMAT:
            raise ValueError(f"format {meta.get('format')!r}, expected {FORMAT!r}")
        check_feature_version(directory, meta["features"])
        features = FeatureConfig(**meta["features"])
        v_max = float(meta["v_max"])
        normalizer = None
        if meta["normalize"]:
            with open(directory / NORMALIZER, "rb") as f:
                normalizer = pickle.load(f)
            normalizer.training, normalizer.norm_reward = False, False  # frozen
        model = PPO.load(directory / MODEL, device=device)
    except FeatureVersionError:
        raise
    except Exception as err:  # a corrupt zip, bad JSON, a missing key, a pickle error…
        raise ValueError(
            f"PPO checkpoint {str(directory)!r} cannot be loaded: {type(err).__name__}: {err}"
        ) from err
    shape = model.observation_space.shape
    if shape != (features.size,):
        raise ValueError(
            f"PPO checkpoint {str(directory)!r}: the model takes observations of shape "
            f"{shape}, its features have size {features.size}"
        )
    return Checkpoint(directory, model, features, v_max, normalizer, meta)
