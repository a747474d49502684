"""Each copy's random streams in a batch: the seed rule and noise drawn in blocks.

Copy ``c`` of a batch runs the streams a :class:`~riskenv.envs.navigation.RiskNavEnv` would:
its root is ``SeedSequence(seed + c)`` (Gymnasium's vector rule, sub-environment ``i``
seeded with ``seed + i``), and its ``k``-th episode draws placement, obstacle motion and
sensing from the three children of the root's ``k``-th child, as ``reset(seed=seed + c)``
followed by ``k`` unseeded resets does. So copy ``c``'s episodes are exactly those of
``parallel_env(scenario_c).reset(seed=seed + c)``.

:class:`NoiseBlocks` draws a copy's standard normals for ``block`` steps at once. A
numpy ``Generator`` fills an array in order, so one draw of shape ``(block, *shape)``
holds the same numbers as ``block`` draws of ``shape`` (``tests/test_vector_env.py``);
numbers drawn past an episode's end are dropped with its generator.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

BLOCK = 64
"""Steps of noise drawn per generator call."""


def episode_generators(root: np.random.SeedSequence) -> list[np.random.Generator]:
    """The next episode's (placement, motion, sensing) generators of a copy's root."""
    return [np.random.default_rng(s) for s in root.spawn(1)[0].spawn(3)]


def copy_roots(seed: object, copies: int) -> list[np.random.SeedSequence | None]:
    """Roots from ``reset(seed=...)``: an int ``s`` gives copy c ``SeedSequence(s + c)``;
    a sequence gives one seed (or ``None``: keep the stream) per copy; ``None`` keeps all."""
    if seed is None:
        return [None] * copies
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        if seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        return [np.random.SeedSequence(int(seed) + c) for c in range(copies)]
    if isinstance(seed, Sequence) and not isinstance(seed, str):
        if len(seed) != copies:
            raise ValueError(f"seed must hold one seed per copy ({copies}), got {len(seed)}")
        return [None if s is None else copy_roots(s, 1)[0] for s in seed]
    raise ValueError(f"seed must be None, an integer >= 0 or one per copy, got {seed!r}")


class NoiseBlocks:
    """Standard normals per copy and step, shape ``(copies, *shape)`` padded with zeros,
    from each copy's own generator; ``shapes[c]`` is copy c's unpadded shape."""

    def __init__(self, shapes: Sequence[tuple[int, ...]], block: int = BLOCK) -> None:
        self.shapes = [tuple(s) for s in shapes]
        padded = tuple(np.max([s for s in self.shapes], axis=0)) if self.shapes else ()
        self.block = block
        self.buffer = np.zeros((len(self.shapes), block, *padded))
        self.pointer = np.full(len(self.shapes), block)
        self.rngs: list[np.random.Generator | None] = [None] * len(self.shapes)

    def restart(self, copy: int, rng: np.random.Generator) -> None:
        """Draw copy ``copy``'s numbers from ``rng`` from now on."""
        self.rngs[copy] = rng
        self.pointer[copy] = self.block

    def _refill(self, copy: int) -> None:
        shape = self.shapes[copy]
        index = (copy, slice(None), *(slice(0, k) for k in shape))
        self.buffer[index] = self.rngs[copy].standard_normal((self.block, *shape))
        self.pointer[copy] = 0

    def take(self, copies: np.ndarray | None = None) -> np.ndarray:
        """The next step's numbers of ``copies`` (default all), (k, *shape)."""
        copies = np.arange(len(self.shapes)) if copies is None else np.asarray(copies)
        for c in copies[self.pointer[copies] >= self.block]:
            self._refill(int(c))
        out = self.buffer[copies, self.pointer[copies]]
        self.pointer[copies] += 1
        return out
