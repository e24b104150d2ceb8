"""The puck the robot knows: what the start-up sightings must show before a size is learnt.

The sightings here are plain ``PuckSighting`` values (what ``PuckLocator.survey`` answers); the
locator's survey on real renders is in test_puck_locator.py, the driver's start-up in
tests/drivers/grid_arm/test_perception.py and test_driver.py.
"""

import json

import numpy as np
import pytest

from lfp_baxter.calibration.perception.puck_locator import PuckSighting
from lfp_baxter.calibration.perception.puck_size import (MEASURED, MIN_SURVEY_CONFIDENCE, NOMINAL_WITHIN,
                                                         NOT_MEASURED, SIZES_AGREE, SURVEY_SIGHTINGS, SURVEY_SIZES,
                                                         PuckSize, PuckSizeError, measured_puck, nominal_puck)
from lfp_baxter.core.grid import Cell

NOMINAL = 0.036


def found(diameter_m: float, confidence: float = 0.93) -> PuckSighting:
    return PuckSighting("found", np.array([0.48, 0.02]), Cell(0, 0), confidence, (np.array([0.48, 0.02]),),
                        f"puck in cell (0, 0): diameter {diameter_m * 1000:.1f} mm", diameter_m=diameter_m)


def test_the_survey_takes_pucks_of_half_to_twice_the_file_with_a_margin():
    assert SURVEY_SIZES[0] < 0.5 and SURVEY_SIZES[1] > 2.0
    assert SURVEY_SIGHTINGS >= 2 and 0.8 < MIN_SURVEY_CONFIDENCE < 1.0


@pytest.mark.parametrize("share", [0.5, 0.75, 1.5, 2.0])
def test_a_whole_puck_seen_alike_twice_is_learnt_at_its_measured_size(share):
    true = share * NOMINAL
    size = measured_puck([found(true * 0.995), found(true * 1.005)], NOMINAL)
    assert size.source == MEASURED and size.diameter_m == pytest.approx(true) and size.measured_m == size.diameter_m
    assert size.share == pytest.approx(share) and not size.is_nominal


def test_a_measurement_near_the_file_is_the_files_puck_exactly():
    size = measured_puck([found(NOMINAL * 1.004)] * 2, NOMINAL)
    assert size.is_nominal and size.diameter_m == NOMINAL and size.share == 1.0
    assert size.measured_m == pytest.approx(NOMINAL * 1.004) and size.source == MEASURED
    beyond = measured_puck([found(NOMINAL * (1 + NOMINAL_WITHIN + 0.01))] * 2, NOMINAL)
    assert not beyond.is_nominal and beyond.diameter_m > NOMINAL


def test_a_partly_hidden_puck_is_not_learnt_as_a_small_one():
    # half a puck: the area of a disc of ~0.7 of its diameter, but not a disc (IoU ~0.65)
    with pytest.raises(PuckSizeError, match=r"not a whole disc \(IoU 0.65 < .*partly hidden"):
        measured_puck([found(0.7 * NOMINAL, confidence=0.65), found(NOMINAL)], NOMINAL)
    with pytest.raises(PuckSizeError, match="not a whole disc"):
        measured_puck([found(NOMINAL), found(0.7 * NOMINAL, confidence=MIN_SURVEY_CONFIDENCE - 0.01)], NOMINAL)


def test_sightings_that_disagree_on_the_size_are_refused():
    with pytest.raises(PuckSizeError, match=r"changed between 2 looks \(36.0, 38.0 mm\)"):
        measured_puck([found(0.036), found(0.038)], NOMINAL)
    assert measured_puck([found(0.036), found(0.036 * (1 + SIZES_AGREE * 0.9))], NOMINAL).source == MEASURED


def test_no_puck_in_view_says_what_was_seen_and_what_was_wanted():
    none = PuckSighting("none", None, None, 0.0, (), "no dark blob, nor any other change from the background")
    with pytest.raises(PuckSizeError, match=r"no puck to measure \(one whole puck of 45%-220% of the workspace "
                                            r"file's 36.0 mm\): no dark blob") as error:
        measured_puck([none, none], NOMINAL)
    assert isinstance(error.value, ValueError)
    with pytest.raises(ValueError, match="need 2 sightings"):
        measured_puck([found(NOMINAL)], NOMINAL)


def test_the_record_of_a_size_is_json_and_says_where_it_came_from():
    size = measured_puck([found(0.027), found(0.027)], NOMINAL)
    data = json.loads(json.dumps(size.as_dict()))
    assert data == {"diameter_mm": 27.0, "share_of_nominal": 0.75, "nominal_mm": 36.0, "measured_mm": 27.0,
                    "source": "measured at start-up"}
    assert nominal_puck(NOMINAL).as_dict()["source"] == NOT_MEASURED and nominal_puck(NOMINAL).is_nominal
    with pytest.raises(ValueError, match="must be > 0"):
        PuckSize(0.0, NOMINAL, MEASURED)
