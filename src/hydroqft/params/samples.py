"""Sample points of an uncertainty box and the checks of its sampler arguments.

:class:`BoxSamples` is what every sampler of :class:`hydroqft.params.uncertainty.
UncertaintyBox` returns: a read-only ``(N, d)`` array that is also a sequence of
``{symbol: value}`` mappings.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, overload

import numpy as np

from hydroqft.errors import HydroqftError

__all__ = ["MAX_POINTS", "BoxSamples", "Seed", "check_point_count", "count_argument",
           "qmc_engine", "random_generator"]

#: Most points a grid, vertex or edge enumeration may produce.
MAX_POINTS = 10_000_000

Seed = int | np.random.Generator | None


@dataclass(frozen=True, eq=False)
class BoxSamples(Sequence[dict[str, float]]):
    """Sample points of a box: a read-only ``(N, d)`` array and a sequence of mappings.

    Parameters
    ----------
    names : tuple of str
        Parameter symbols, the columns of ``values``.
    values : array_like, SI units
        One row per sample point, shape ``(N, len(names))``.

    Indexing with an integer gives ``{symbol: value}`` (Python floats); iterating
    yields those mappings in row order, so ``for p in box.grid(3): make_tf(**p)``.
    """

    names: tuple[str, ...]
    values: np.ndarray

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        values = np.array(self.values, dtype=float).reshape(-1, len(names))
        values.setflags(write=False)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "values", values)

    def __len__(self) -> int:
        return self.values.shape[0]

    @overload
    def __getitem__(self, index: int) -> dict[str, float]: ...

    @overload
    def __getitem__(self, index: slice) -> BoxSamples: ...

    def __getitem__(self, index: int | slice) -> dict[str, float] | BoxSamples:
        if isinstance(index, slice):
            return BoxSamples(self.names, self.values[index])
        row = self.values[index]
        return dict(zip(self.names, map(float, row), strict=True))

    def __iter__(self) -> Iterator[dict[str, float]]:
        for row in self.values:
            yield dict(zip(self.names, map(float, row), strict=True))

    def mappings(self) -> list[dict[str, float]]:
        """The points as mappings.

        Returns
        -------
        list of dict of str to float
            One ``{symbol: value}`` (SI) per point, in row order.
        """
        return list(self)

    def to_pandas(self) -> Any:
        """The points as a table.

        Returns
        -------
        pandas.DataFrame
            One row per point, one column per symbol (SI).
        """
        import pandas as pd

        return pd.DataFrame(self.values, columns=list(self.names))


def count_argument(n: Any, what: str) -> int:
    """``n`` as a positive ``int``; a one-line error naming ``what`` otherwise."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise HydroqftError(f"{what} must be a positive integer, got {n!r}")
    return int(n)


def check_point_count(count: int, what: str) -> None:
    """Refuse an enumeration of more than :data:`MAX_POINTS` points."""
    if count > MAX_POINTS:
        raise HydroqftError(f"{what}: {count} points is too many (at most {MAX_POINTS}); "
                            "use fewer points per axis or a random, sobol or lhs sample")


def random_generator(seed: Seed) -> np.random.Generator:
    """The numpy generator of ``seed`` (a generator is returned as it is)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                             or seed < 0):
        raise HydroqftError(f"seed must be a non-negative integer, a numpy Generator or "
                            f"None, got {seed!r}")
    return np.random.default_rng(seed)


def qmc_engine(engine: Any, d: int, seed: Seed) -> Any:
    """A scipy.stats.qmc engine of dimension ``d`` seeded by ``seed``."""
    try:
        return engine(d, rng=random_generator(seed))
    except TypeError:  # scipy < 1.15
        return engine(d, seed=seed)
