import ctypes

from svm_hw.messages import RgbdFrame, RobotCommand, RobotState, StageHealth, Text64


def test_sizes_and_type_names_match_shm_types() -> None:
    assert ctypes.sizeof(RobotState) == 168
    assert ctypes.sizeof(RobotCommand) == 128
    assert ctypes.sizeof(StageHealth) == 184
    assert ctypes.sizeof(RgbdFrame) == 104 + 640 * 480 * 5
    assert RobotState.type_name() == "svm::v1::RobotState"
    assert StageHealth.type_name() == "svm::v2::StageHealth"
    # Field offsets the Rust side reads (RobotState::position at 16, flags at 160).
    assert RobotState.position.offset == 16 and RobotState.flags.offset == 160
    assert StageHealth.pid.offset == 136 and StageHealth.wakes.offset == 176


def test_text_round_trips_and_never_cuts_a_character() -> None:
    t = Text64()
    t.set("robot")
    assert t.get() == "robot"
    t.set("é" * 40)  # 80 bytes
    assert t.get() == "é" * 32
