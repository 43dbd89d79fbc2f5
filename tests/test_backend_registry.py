"""The backends of ``vfopt run --backend`` as a registry (vfopt.backend_registry)."""

from __future__ import annotations

from pathlib import Path

import pytest

from vfopt.backend_registry import BACKENDS, BackendInputs
from vfopt.backends import check_hand
from vfopt.errors import ConfigError
from vfopt.problem import load_problem
from vfopt.sim import Faults, SimHand

ROOT = Path(__file__).resolve().parents[1]
FIG5 = load_problem(ROOT / "problems" / "fig5.toml")
CONFIG = ROOT / "hardware" / "vf_hand.toml"


def test_the_built_ins_come_first_from_vfopt() -> None:
    assert BACKENDS.names()[:3] == ("sim", "emulated", "hardware")
    assert all(BACKENDS.origin(name) == "vfopt" for name in ("sim", "emulated", "hardware"))
    assert set(BACKENDS.get("hardware").options) == {"hardware", "camera"}
    assert set(BACKENDS.get("emulated").options) == {"hardware"} and not BACKENDS.get("sim").options


def test_sim_is_made_from_the_inputs_and_conforms() -> None:
    inputs = BackendInputs(FIG5, seed=3, faults="none")
    hand = BACKENDS.get("sim").factory(inputs)
    assert isinstance(hand, SimHand) and hand.plant.faults == Faults.none()
    assert check_hand(lambda: SimHand(FIG5, inputs.simulated_faults()), seed=3) == []


def test_the_fault_set_given_is_the_one_used_and_an_unknown_name_is_refused() -> None:
    mine = Faults.none()
    assert BackendInputs(FIG5, faults="default", fault_set=mine).simulated_faults() is mine
    assert BackendInputs(FIG5).simulated_faults() == Faults()
    assert BackendInputs(FIG5, faults="hardware").simulated_faults() == Faults.hardware()
    with pytest.raises(ConfigError, match="faults: expected a fault set among default, none, hardware, found 'some'"):
        BackendInputs(FIG5, faults="some").simulated_faults()


def test_hardware_is_made_unopened_from_its_configuration_option() -> None:
    from vfopt.hardware.hand import HardwareHand

    hand = BACKENDS.get("hardware").factory(BackendInputs(FIG5, options={"hardware": str(CONFIG)}))
    assert isinstance(hand, HardwareHand) and hand.config.motor_port == "/dev/vf-hand-motors"
    with pytest.raises(ConfigError, match=r"nothing\.toml"):
        BACKENDS.get("hardware").factory(BackendInputs(FIG5, options={"hardware": "nothing.toml"}))
