"""``lfp_baxter.drivers.hardware``'s typed fault: what ``Hardware.fault()`` returns, and its kind."""

import pickle

import pytest

from lfp_baxter.drivers.hardware import FAULT_KINDS, Fault, as_fault


def test_a_fault_is_its_text_with_a_kind():
    fault = Fault.transient("no /robot/state from the robot")
    assert fault == "no /robot/state from the robot" and isinstance(fault, str) and fault.kind == "transient"
    assert f"bridge in fault: {fault}" == "bridge in fault: no /robot/state from the robot"
    assert Fault.operator("e-stop pressed").kind == "operator" and Fault("disabled").kind == "operator"
    assert set(FAULT_KINDS) == {"transient", "operator"}
    back = pickle.loads(pickle.dumps(fault))
    assert back == fault and back.kind == "transient"


def test_a_plain_string_is_a_fault_that_needs_the_operator():
    assert as_fault(None) is None and as_fault("") is None
    assert as_fault("the robot is disabled").kind == "operator"
    transient = Fault.transient("stale")
    assert as_fault(transient) is transient


@pytest.mark.parametrize("reason,kind,expected", [("", "operator", "must say why"),
                                                  ("x", "soon", "one of transient, operator")])
def test_a_fault_says_why_and_is_of_a_known_kind(reason, kind, expected):
    with pytest.raises(ValueError, match=expected):
        Fault(reason, kind)
