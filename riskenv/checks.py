"""Type checks shared by every configuration's validation (numbers, not bools), and the
one rule for α and for counts, shared by the harness and :func:`controllers.risk.kappa`."""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from typing import Any


def is_real(value: Any) -> bool:
    """A real number (numpy's included), but not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """A finite real number, not a bool."""
    return is_real(value) and math.isfinite(value)


def is_integer(value: Any) -> bool:
    """An integer (numpy's included), but not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def plain_numbers(value: Any) -> Any:
    """``value`` with numpy scalars as the Python numbers they equal (``np.float64(0.5)``
    → ``0.5``, ``np.bool_`` → ``bool``), inside dicts, lists and tuples too, so that a
    setting names its row as the same setting from the command line does."""
    if isinstance(value, Mapping):
        return {k: plain_numbers(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(plain_numbers(v) for v in value)
    item = getattr(value, "item", None)
    if type(value).__module__ == "numpy" and getattr(value, "ndim", None) == 0 and callable(item):
        return item()
    return value


def from_fields(values: Mapping[str, Any], kind: type, label: str, noun: str = "field") -> Any:
    """The dataclass ``kind`` built from a mapping of its fields (as a CLI option such
    as ``--option 'belief={model="cv"}'`` gives); an unknown key raises ``ValueError``
    naming it and ``label`` (``noun``: what the message calls the fields, e.g. ``key``)."""
    known = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(
            f"{label}: unknown {noun}(s) {', '.join(map(repr, unknown))}; "
            f"{noun}s are: {', '.join(sorted(known))}"
        )
    return kind(**values)


def check_alpha(alpha: Any) -> float:
    """``alpha`` as a float if it is a number in the open interval (0, 1), else
    ``ValueError`` naming it: the one rule for α, of the harness and of κ(α)."""
    if not is_real(alpha):
        raise ValueError(
            f"alpha must be a number in (0, 1), got {alpha!r} ({type(alpha).__name__})"
        )
    if not 0 < alpha < 1:  # also rejects NaN
        raise ValueError(f"alpha must lie in (0, 1), got {alpha}")
    return float(alpha)


def check_count(name: str, value: Any, low: int = 1) -> int:
    """``value`` as an int if it is an integer >= ``low``, else ``ValueError``."""
    if not is_integer(value) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)
