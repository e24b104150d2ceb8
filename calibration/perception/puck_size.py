"""The puck the robot knows: its diameter, measured by the camera once at start-up.

The workspace file names a puck (``[puck] diameter_m``), but the puck on the table may be another
one. The robot measures it before its first trajectory: the locator's survey
(``PuckLocator.survey``) looks for one puck-like blob of ``SURVEY_SIZES`` of the file's diameter,
and ``measured_puck`` turns ``SURVEY_SIGHTINGS`` such sightings into the puck every later sighting
is gated against (the locator's usual tolerances around it) and modelled with (its silhouette,
the visibility check's outline).

A puck partly hidden at that moment (by the arm, a hand) must not be learnt as a small puck: half
a puck's area is that of a disc of ~0.7 of its diameter, well inside the survey's range, but the
shape is not a disc. So every sighting must be that of a whole disc (IoU with the model
silhouette of its measured size at least ``MIN_SURVEY_CONFIDENCE``: a whole puck of any size,
shade or light reads 0.87-0.95, half of one 0.5-0.7), and the sightings must agree on the size
(within ``SIZES_AGREE``): on a real camera they are separate frames, so a hand or a moving shadow
shows as a disagreement. A measurement within ``NOMINAL_WITHIN`` of the file's diameter is the
file's puck: the robot then works exactly as with the nominal puck (the same gates, models and
retract points), as the measurement's own spread (~1 %) cannot tell them apart. Where no size
can be trusted but the locator's usual gate sees the file's puck (a blurred mid-grey puck's IoU
can read 0.82), or more of the view has changed than a puck explains (a room changed before the
first look), the robot keeps the file's puck, as before, and its record says why
(``drivers/grid_arm/perception.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["MIN_SURVEY_CONFIDENCE", "NOMINAL_WITHIN", "SIZES_AGREE", "SURVEY_SIGHTINGS", "SURVEY_SIZES",
           "PuckSize", "PuckSizeError", "measured_puck", "nominal_puck"]

# The start-up gate, diameters as shares of the workspace file's: a puck of 50-200 % of it, with
# a margin for the measurement (an 18 mm puck reads 17.8-18.2 mm).
SURVEY_SIZES = (0.45, 2.2)
MIN_SURVEY_CONFIDENCE = 0.85  # IoU with the model silhouette: a whole disc, not a part of one
SURVEY_SIGHTINGS = 2  # separate frames that must agree
SIZES_AGREE = 0.03  # their measured diameters within this share of each other
NOMINAL_WITHIN = 0.03  # a measured puck this close to the file's diameter is the file's puck
MEASURED = "measured at start-up"
NOT_MEASURED = "the workspace file's (not measured)"


class PuckSizeError(ValueError):
    """The camera saw no puck whose size the robot can trust (the message says what it saw)."""


@dataclass(frozen=True)
class PuckSize:
    """The puck's diameter as the robot knows it, and where that came from."""

    diameter_m: float  # what the locator gates and models against
    nominal_m: float  # the workspace file's
    source: str  # MEASURED, or NOT_MEASURED (with why, where a measurement failed)
    measured_m: float | None = None  # what the camera measured (None: not measured)

    def __post_init__(self) -> None:
        if not (self.diameter_m > 0 and self.nominal_m > 0):
            raise ValueError(f"a puck's diameter must be > 0, got {self.diameter_m!r} (nominal {self.nominal_m!r})")

    @property
    def share(self) -> float:
        """The diameter as a share of the workspace file's."""
        return self.diameter_m / self.nominal_m

    @property
    def is_nominal(self) -> bool:
        return self.diameter_m == self.nominal_m

    def as_dict(self) -> dict:
        """JSON-able, for the run's record (the driver's ``describe()``)."""
        return {"diameter_mm": round(self.diameter_m * 1000, 2), "share_of_nominal": round(self.share, 4),
                "nominal_mm": round(self.nominal_m * 1000, 2),
                "measured_mm": None if self.measured_m is None else round(self.measured_m * 1000, 2),
                "source": self.source}


def nominal_puck(nominal_m: float, why: str | None = None) -> PuckSize:
    """The workspace file's puck, taken on trust: before a measurement, or (``why``: the
    ``PuckSizeError``'s message) where none could be trusted and the file's puck was seen."""
    return PuckSize(float(nominal_m), float(nominal_m), NOT_MEASURED if why is None else f"{NOT_MEASURED}: {why}")


def measured_puck(sightings: Sequence, nominal_m: float) -> PuckSize:
    """The puck that ``sightings`` (``PuckLocator.survey``'s, of separate frames) agree on.

    Raises ``PuckSizeError`` naming what was seen when they are too few, not one whole puck-like
    blob each, or disagree on its size."""
    low, high = SURVEY_SIZES
    wanted = f"one whole puck of {low:.0%}-{high:.0%} of the workspace file's {nominal_m * 1000:.1f} mm"
    if len(sightings) < SURVEY_SIGHTINGS:
        raise ValueError(f"need {SURVEY_SIGHTINGS} sightings to measure the puck, got {len(sightings)}")
    for sighting in sightings:
        if not sighting.found:
            raise PuckSizeError(f"the camera sees no puck to measure ({wanted}): {sighting.detail}")
        if sighting.confidence < MIN_SURVEY_CONFIDENCE:
            raise PuckSizeError(f"the puck in view is not a whole disc (IoU {sighting.confidence:.2f} < "
                                f"{MIN_SURVEY_CONFIDENCE}: partly hidden?), so its size is not measured: "
                                f"{sighting.detail}")
    diameters = [float(s.diameter_m) for s in sightings]
    if max(diameters) > (1.0 + SIZES_AGREE) * min(diameters):
        raise PuckSizeError(f"the puck's size changed between {len(diameters)} looks "
                            f"({', '.join(f'{d * 1000:.1f}' for d in diameters)} mm): something moved in view")
    measured = sum(diameters) / len(diameters)
    diameter = nominal_m if abs(measured / nominal_m - 1.0) <= NOMINAL_WITHIN else measured
    return PuckSize(float(diameter), float(nominal_m), MEASURED, float(measured))
