import pickle

from lfp_baxter.core.errors import DriverTimeoutError, RobotFaultError
from lfp_baxter.drivers.hardware import Fault
from lfp_baxter.drivers.so101.bus_faults import ServoFault, ServoTimeoutError


def test_a_servo_fault_names_the_servo_and_carries_a_fault_of_its_kind():
    error = ServoFault(6, "reports overload", "operator", "gripper")
    assert str(error) == "servo 6 (gripper): reports overload"
    assert isinstance(error, RobotFaultError) and isinstance(error.fault, Fault)
    assert error.fault.kind == error.kind == "operator" and error.servo_id == 6
    assert pickle.loads(pickle.dumps(error.fault)).kind == "operator"


def test_a_servo_that_does_not_answer_is_a_timeout_too():
    error = ServoTimeoutError(3, "no answer", "transient")
    assert isinstance(error, DriverTimeoutError) and isinstance(error, ServoFault)
    assert str(error) == "servo 3: no answer" and error.kind == "transient"
