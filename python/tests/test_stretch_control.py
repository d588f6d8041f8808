import math

import pytest
from conftest import URDF

from svm_hw.stretch_control import (
    ARM, BASE_FORWARD, GRIPPER, LIFT, WRIST_YAW, ActiveCommand, CommandBox, GripperConversion,
    JointRange, gripper_conversion_of, Limits, LimitsError, bounded_target, clip_velocity,
)


def limits() -> Limits:
    return Limits.from_urdf(URDF)


def test_urdf_limits_with_margins() -> None:
    lim = limits()
    assert lim.lift == JointRange(0.01, 1.09)
    assert lim.arm.upper == pytest.approx(0.51)
    assert lim.wrist_yaw.lower == pytest.approx(-1.70)


def test_a_bad_urdf_or_scale_is_named() -> None:
    with pytest.raises(LimitsError, match="nope.urdf"):
        Limits.from_urdf("nope.urdf")
    with pytest.raises(LimitsError, match="--max-speed-scale"):
        limits().scaled(1.5)


def test_speed_limits_scale_the_whole_command() -> None:
    lim = limits().scaled(0.5)  # lift 0.075 m/s, arm 0.2 m/s
    position = [0.0, 0.0, 0.5, 0.2, 0.0, 0.0, 0.0, 0.1]
    c = clip_velocity([0.0, 0.0, 0.3, 0.1, 0, 0, 0, 0], position, lim)
    assert c.velocity[LIFT] == pytest.approx(0.075)
    assert c.velocity[ARM] == pytest.approx(0.025)  # same factor: the direction is kept
    assert c.scaled_by == pytest.approx(0.25)


def test_a_joint_at_its_limit_does_not_move_further() -> None:
    lim = limits()
    position = [0.0, 0.0, 1.09, 0.2, 0.0, 0.0, 0.0, 0.1]
    c = clip_velocity([0.1, 0.0, 0.05, 0.02, 0, 0, 0, 0], position, lim)
    assert c.velocity[LIFT] == 0.0 and c.at_limit == ("lift",)
    assert c.velocity[ARM] == pytest.approx(0.02) and c.velocity[BASE_FORWARD] == 0.1
    down = clip_velocity([0, 0, -0.05, 0, 0, 0, 0, 0], position, lim)
    assert down.velocity[LIFT] == pytest.approx(-0.05)


def test_a_non_finite_command_is_refused_whole() -> None:
    c = clip_velocity([0.1, math.nan, 0, 0, 0, 0, 0, 0], [0.0] * 8, limits())
    assert c.refused.startswith("base_rotation") and not any(c.velocity)


def test_bounded_steps_stay_in_range() -> None:
    rng = JointRange(0.0, 0.5)
    assert bounded_target(0.2, 0.1, 0.25, rng) == pytest.approx(0.225)
    assert bounded_target(0.49, 0.4, 0.25, rng) == 0.5
    assert bounded_target(0.01, -0.4, 0.25, rng) == 0.0


def test_gripper_conversion_round_trips_as_hello_robots_driver() -> None:
    g = GripperConversion()
    # 70 pct is 9 cm apart: each finger 0.045 / 0.171 rad.
    assert g.finger_rad_from_pct(70.0) == pytest.approx(0.045 / 0.171)
    assert g.pct_from_finger_rad(g.finger_rad_from_pct(33.0)) == pytest.approx(33.0)


def test_the_robots_own_gripper_conversion_is_used_where_it_has_one() -> None:
    class Own:
        def robotis_to_finger(self, pct: float) -> float:
            return pct / 100.0

        def finger_to_robotis(self, rad: float) -> float:
            return rad * 100.0

    class Motor:
        gripper_conversion = Own()

    own = gripper_conversion_of(Motor())
    assert own.finger_rad_from_pct(50.0) == 0.5 and own.pct_from_finger_rad(0.2) == 20.0
    assert isinstance(gripper_conversion_of(object()), GripperConversion)


def test_the_command_box_stops_after_the_deadline() -> None:
    box = CommandBox()
    v, stopped = box.current(0)
    assert stopped and not any(v)
    box.put(ActiveCommand((0.1,) + (0.0,) * 7, valid_until_ns=1000, goal_id=1))
    v, stopped = box.current(999)
    assert not stopped and v[BASE_FORWARD] == 0.1
    v, stopped = box.current(1001)
    assert stopped and v[BASE_FORWARD] == 0.0 and v[WRIST_YAW] == 0.0 and v[GRIPPER] == 0.0


def test_the_state_comes_from_the_status_layout_of_stretch_body(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("SVM_FAKE_STRETCH_DIR", str(tmp_path))
    import stretch_body.robot

    from svm_hw.stretch_robot import _status_positions, parse_args

    robot = stretch_body.robot.Robot()
    assert robot.startup()
    try:
        robot.end_of_arm.motors["stretch_gripper"].status["pos_pct"] = 70.0
        position, velocity, stamp = _status_positions(robot.get_status(), GripperConversion())
        assert position[3] == pytest.approx(0.85) and position[5] == 0.0
        assert position[8] == pytest.approx(0.045 / 0.171)  # the finger angle, not pct
        assert len(velocity) == 9 and stamp > 0
    finally:
        robot.stop()
    args = parse_args(["--urdf", URDF])
    assert args.max_speed_scale == 0.5 and args.wrist_rate_hz == 15.0


def test_a_held_goal_no_longer_moves_the_robot() -> None:
    box = CommandBox()
    box.put(ActiveCommand((0.1,) + (0.0,) * 7, valid_until_ns=1000, goal_id=1))
    box.hold_current()
    assert box.current(10) == ((0.0,) * 8, True)
    box.put(ActiveCommand((0.2,) + (0.0,) * 7, valid_until_ns=1000, goal_id=2))
    assert box.current(10)[0][BASE_FORWARD] == 0.2
