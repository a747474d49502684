"""Type checks shared by every configuration's validation (numbers, not bools)."""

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


def from_fields(values: Mapping[str, Any], kind: type, label: str) -> Any:
    """The dataclass ``kind`` built from a mapping of its fields (as a CLI option such
    as ``--option 'belief={model="cv"}'`` gives); an unknown key raises ``ValueError``
    naming it and ``label``."""
    known = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(
            f"{label}: unknown field(s) {', '.join(map(repr, unknown))}; "
            f"fields are: {', '.join(sorted(known))}"
        )
    return kind(**values)
