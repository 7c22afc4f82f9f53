"""The state-name convention: which dimensions have a range known in advance."""

from __future__ import annotations

from contract.layout import bounded_state
from sim.observation import OBJECT_STATE_NAMES, STATE_NAMES


def test_quaternions_gripper_and_joints_are_bounded_and_positions_are_not() -> None:
    bounded = {name for name in (*STATE_NAMES, *OBJECT_STATE_NAMES) if bounded_state(name)}
    expected = {
        *(f"eef_quat.{axis}" for axis in "xyzw"),
        "gripper",
        *(f"joint.{i}" for i in range(7)),
        *(f"object{slot}.quat.{axis}" for slot in (0, 1) for axis in "xyzw"),
    }
    assert bounded == expected
    for name in ("eef_pos.z", "object0.pos.x", "object1.rel.y", "object.3", "quat", "quat.q"):
        assert not bounded_state(name), name
