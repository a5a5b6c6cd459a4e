"""Pure random search: batches of points drawn uniformly in the box.

The baseline every other optimizer should beat. It has no state besides its random
stream, never stops by itself, and its batches can be evaluated in parallel.
"""

from __future__ import annotations

from ._validation import check_int
from .base import BoundsLike, FloatArray, Optimizer, SeedLike, register_optimizer

__all__ = ["RandomSearch"]


@register_optimizer("random")
class RandomSearch(Optimizer):
    """Uniform random sampling of the box.

    Parameters
    ----------
    bounds : BoundsLike
        The search box.
    seed : SeedLike
        Seed of the random stream.
    batch_size : int, default 10
        Points per batch, ``>= 1``.

    Raises
    ------
    ValueError
        If ``batch_size`` is not a positive integer.
    """

    def __init__(
        self, bounds: BoundsLike, *, seed: SeedLike = None, batch_size: int = 10
    ) -> None:
        super().__init__(bounds, seed=seed)
        self.batch_size = check_int("batch_size", batch_size, minimum=1)

    def _ask(self) -> FloatArray:
        U = self.rng.random((self.batch_size, self.dim))
        return self.bounds.lower + U * self.bounds.width

    def _tell(self, X: FloatArray, f: FloatArray) -> None:
        """Nothing to learn: the best point is tracked by the base class."""
