"""What each row of a results directory was made with, beside ``episodes.csv``:
``scenarios.json`` and ``policies.json``, written by a run and compared by
``--resume``, which refuses a row defined otherwise, naming the key."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from riskenv.results.dataset import DatasetError, read_episode_rows
from riskenv.results.files import to_json, write_json
from riskenv.sweep.grid import Sweep, scenario_fields

SCENARIOS_FILE = "scenarios.json"
"""Beside episodes.csv: the definition of every scenario its episodes ran in."""
POLICIES_FILE = "policies.json"
"""Beside episodes.csv: every policy row's policy and resolved options."""


def _earlier(path: Path) -> dict[str, Any]:
    """The JSON object of ``path``; :class:`DatasetError` if it is not one."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise DatasetError(
            f"{path} cannot be read: {err}; remove it to resume without the check, or start "
            "afresh (--overwrite, or another --out)"
        ) from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise DatasetError(f"{path} is not an object of definitions; remove it or start afresh")
    return data


def flat(fields: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``fields`` with nested dicts as dotted keys: ``{"options": {"h": 8}}`` →
    ``{"options.h": 8}``."""
    out: dict[str, Any] = {}
    for key, value in fields.items():
        if isinstance(value, dict) and value:
            out.update(flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def record_definitions(
    path: Path,
    defined: dict[str, Any],
    what: str,
    resume: bool = False,
    ignore: tuple[str, ...] = (),
    shared_keys_only: bool = False,
    force: bool = False,
    optional: str = "",
) -> None:
    """Write ``defined`` ({row name: fields}) to the JSON file ``path``; with ``resume``,
    first refuse (:class:`DatasetError`, naming each differing key, nested ones dotted)
    a ``what`` (``"scenario"``, ``"policy row"``) that the file defines otherwise, since
    its episodes would mix with ones made otherwise. Keys in ``ignore`` may differ; with
    ``shared_keys_only``, so may a key that one side lacks (a field added since). The
    file's other rows are kept. Keys under ``optional`` (a dotted prefix) are compared
    only when both sides have them (a file written before they were recorded). With
    ``force`` nothing is refused: the new definitions are recorded. A resumed directory
    without scenarios.json is checked against the scenarios its results.json records (a
    finished run's); one without either is refused if made by this version
    (:func:`record_scenarios`), else (an older, interrupted run) taken as it is."""
    now = json.loads(json.dumps(to_json(defined)))  # tuples as lists, as read back
    earlier = _earlier(path) if resume and path.is_file() else {}
    compared, source = earlier, path
    if resume and not path.exists() and what == "scenario":  # lost: results.json has them too
        compared, source = _finished_scenarios(path.parent), path.parent / "results.json"
    for name in sorted(now.keys() & compared.keys()) if not force else ():
        old, new = flat(compared[name]), flat(now[name])
        keys = [k for k in dict.fromkeys([*old, *new]) if k not in ignore]
        if shared_keys_only:
            keys = [k for k in keys if k in old and k in new]
        if optional:
            keys = [k for k in keys if not k.startswith(optional) or (k in old and k in new)]
        changed = [k for k in keys if old.get(k) != new.get(k)]
        if changed:
            diff = ", ".join(f"{k}={old.get(k)!r} there, {new.get(k)!r} now" for k in changed)
            code = any(k.startswith("fingerprint.") for k in changed)
            made = "made by other code or files" if code else "with other settings"
            raise DatasetError(
                f"{path.parent / 'episodes.csv'} holds episodes of {what} {name!r} {made} "
                f"({diff}; as {source.name} records): resume with the same "
                "settings, start afresh (--overwrite, or another --out), or pass "
                "--force-resume (force_resume=True) to add to them all the same"
            )
    write_json(path, {**earlier, **now})


def _finished_scenarios(directory: Path) -> dict[str, Any]:
    """The scenarios a finished run recorded in ``directory/results.json`` (``meta``),
    ``{}`` if there is none: what ``--resume`` checks when scenarios.json was lost."""
    try:
        meta = json.loads((directory / "results.json").read_text(encoding="utf-8"))["meta"]
        found = meta["scenarios"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    if not isinstance(found, dict):
        return {}
    return {k: v for k, v in found.items() if isinstance(v, dict)}


def recorded_names(directory: Path, grid: Sweep) -> Sweep:
    """``grid`` with each overridden scenario named as an older run in ``directory``
    named it, so that the directory resumes: before scenarios were named by their
    overrides, ``paper-3r2o`` with ``max_steps=8`` was ``paper-3r2o``. A scenario keeps
    its base name when ``scenarios.json`` records that name with the same settings, or
    (a run older still) when there is no such file and ``episodes.csv`` holds episodes
    of that name."""
    path = directory / SCENARIOS_FILE
    try:
        earlier = json.loads(path.read_text()) if path.is_file() else None
    except (OSError, ValueError) as err:
        raise DatasetError(f"{path} cannot be read: {err}") from None
    if earlier is None:
        log = directory / "episodes.csv"
        rows = read_episode_rows(log) if log.is_file() and log.stat().st_size else []
        held = {row["scenario"] for row in rows}
    named = []
    for sc in grid.scenarios:
        base = sc.name.partition("[")[0]
        if base != sc.name and (earlier is None or sc.name not in earlier):
            now = json.loads(json.dumps(to_json(scenario_fields(sc))))
            if earlier is None:
                same = base in held
            else:
                same = base in earlier and all(
                    earlier[base].get(k) == v for k, v in now.items() if k not in ("name", "seed")
                )
            sc = dataclasses.replace(sc, name=base) if same else sc
        named.append(sc)
    return dataclasses.replace(grid, scenarios=tuple(named))


def record_scenarios(
    directory: Path, defined: dict[str, Any], resume: bool = False, force: bool = False
) -> None:
    """``directory/scenarios.json`` of ``defined`` ({name: scenario fields}), checked on
    ``resume`` unless ``force`` (:func:`record_definitions`; a scenario's default
    ``seed`` may differ: each episode's seed is in its key)."""
    path = directory / SCENARIOS_FILE
    if resume and not force and not path.exists() and _made_here(directory):
        raise DatasetError(
            f"{path} is missing, though {directory} was made by a riskenv that writes it "
            "(its policies.json has fingerprints): its episodes cannot be checked against "
            "these settings; restore the file, start afresh (--overwrite, or another "
            "--out), or pass --force-resume (force_resume=True) to add to them all the same"
        )
    record_definitions(path, defined, "scenario", resume, ("seed",), True, force)


def _made_here(directory: Path) -> bool:
    """Whether ``directory`` holds episodes and a policies.json with fingerprints, but no
    results.json: a run of this version (which writes scenarios.json first), interrupted."""
    log, policies = directory / "episodes.csv", directory / POLICIES_FILE
    if (directory / "results.json").exists() or not log.is_file() or not log.stat().st_size:
        return False
    try:
        rows = json.loads(policies.read_text(encoding="utf-8"))
        return any(isinstance(r, dict) and "fingerprint" in r for r in rows.values())
    except (OSError, ValueError, AttributeError):
        return False


def record_policies(
    directory: Path, defined: dict[str, Any], resume: bool = False, force: bool = False
) -> None:
    """``directory/policies.json`` of ``defined`` ({row name: {"policy", "options",
    "fingerprint"}}), checked on ``resume`` unless ``force`` (:func:`record_definitions`;
    a fingerprint only if the file has one)."""
    path = directory / POLICIES_FILE
    record_definitions(path, defined, "policy row", resume, force=force, optional="fingerprint.")
