"""experiments/controller_sweep.py's bad input (the sweep itself is the experiment's)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(("argv", "message"), [
    (["--fault", "slip_bias=9"], "faults.slip_bias: expected a number in [-1, 1], found 9.0"),
    (["--faults", "nope"], "argument --faults: invalid choice: 'nope'"),
    (["--controllers", "pid"], "expected --controllers among"),
])
def test_bad_input_is_exit_2_and_one_line(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    spec = importlib.util.spec_from_file_location("controller_sweep", ROOT / "experiments" / "controller_sweep.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["controller_sweep"] = module
    spec.loader.exec_module(module)
    with pytest.raises(SystemExit) as exit_info:
        module.main(argv)
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and message in captured.err
