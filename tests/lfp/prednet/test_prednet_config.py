"""lfp/prednet/config.py: what a PredNetConfig accepts and how it round-trips."""

import json

import pytest
from tests.support.prednet_helpers import SMALL

from lfp_baxter.lfp.prednet import PredNetConfig


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(r_stack_sizes=(3, 5)), "r_stack_sizes has 2 entries"),
        (dict(stack_sizes=(1, 4, 6)), r"stack_sizes\[0\] = 1 must equal"),
        (dict(height=10), "must divide by 2\\*\\*\\(layers-1\\) = 4"),
        (dict(width=6), "must divide by"),
        (dict(layer_loss_weights=(1.0, 0.0)), "layer_loss_weights has 2 entries"),
        (dict(r_filter_size=4), "r_filter_size must be a positive odd integer"),
        (dict(stack_sizes=(3, 0, 6)), "positive integers"),
        (dict(pixel_max=0.0), "pixel_max"),
    ],
)
def test_config_validation(changes, message):
    fields = SMALL.to_dict() | {"layer_loss_weights": None} | changes
    with pytest.raises(ValueError, match=message):
        PredNetConfig(**fields)


def test_config_defaults_and_dict_round_trip():
    assert SMALL.layer_loss_weights == (1.0, 0.0, 0.0)
    as_json = json.loads(json.dumps(SMALL.to_dict()))
    assert PredNetConfig.from_dict(as_json) == SMALL
    with pytest.raises(ValueError, match="unknown PredNetConfig fields"):
        PredNetConfig.from_dict(as_json | {"peepholes": True})
