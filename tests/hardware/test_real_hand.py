"""The real hand (skipped unless asked for: ``pytest -m hardware``; needs hardware/vf_hand.toml's devices).

Run on the bench, with the hand powered and connected, nothing in it or a test object held.
"""

from __future__ import annotations

import pytest

from vfopt.backends import check_hand

pytestmark = pytest.mark.hardware


def test_the_real_hand_conforms() -> None:
    from vfopt.hardware.config import DEFAULT_CONFIG_PATH, load_hand_config
    from vfopt.hardware.hand import HardwareHand

    config = load_hand_config(DEFAULT_CONFIG_PATH)
    assert check_hand(lambda: HardwareHand(config), seed=0) == []


def test_the_real_motors_answer_a_scan() -> None:
    from vfopt.hardware.config import DEFAULT_CONFIG_PATH, load_hand_config
    from vfopt.hardware.dynamixel import DynamixelBus

    config = load_hand_config(DEFAULT_CONFIG_PATH)
    with DynamixelBus(config.motor_port, config.motor_baud) as bus:
        found = {m.ident: m for m in bus.scan(bauds=(config.motor_baud,))}
    assert {config.left.id, config.right.id} <= set(found)
    assert all(found[i].model_number == config.left.model_number for i in (config.left.id, config.right.id))
