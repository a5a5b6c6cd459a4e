"""The safety screen of recommended gains, and the best screened point of a search.

See :mod:`imptune.safety.screen` for the checks and docs/tuning.md, "The safety
screen", for the default limits and why.
"""

from imptune.safety.screen import CHECKS, Check, ScreenReport, screen, screen_gains
from imptune.safety.select import Selection, screened_best, select

__all__ = [
    "CHECKS",
    "Check",
    "ScreenReport",
    "Selection",
    "screen",
    "screen_gains",
    "screened_best",
    "select",
]
