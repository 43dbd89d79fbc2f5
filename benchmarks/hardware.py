"""Hardware benchmark: one control period over the emulated devices, and the loop it allows. Measures, never asserts.

Run from the repository root::

    .venv/bin/python benchmarks/hardware.py [--periods 500] [--baud 1000000]

1. One control period over the emulator, as ``HardwareHand.step`` spends it on the bus:
   the (Fast) Sync Read of both motors' state block, the Sync Write of their goals, and
   one friction query, through dynamixel-sdk and pyserial on pseudo-terminals
   (:mod:`vfopt.hardware.emulator`). Median and 95th percentile over ``--periods``
   periods; the issue's budget is 2 ms median at 1 Mbps (a 100 Hz loop fits). The baseline
   in the same process is one 1/30 s step of :class:`vfopt.sim.SimHand` without a camera,
   the simulator's whole period.
2. The loop rate ``vfopt run problems/fig5.toml --controller hybrid --backend emulated``
   achieves (control periods per wall second, rendering and detection included), next to
   the same run on the simulator.
3. The share of a 33 ms camera period the bus uses: measured (the period's time over
   33.3 ms) and on the wire (the period's bytes at ``--baud`` for the motors and 115200
   for the friction servos, 10 bits a byte; a pseudo-terminal does not pace bytes, a real
   adapter does).

Times are ``time.perf_counter`` wall times; the first line prints the load average, since
other processes on the machine inflate single times.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

from vfopt.backends import SAFE, Command, FingerCommand  # noqa: E402
from vfopt.hardware import available  # noqa: E402
from vfopt.hardware.config import HandConfig  # noqa: E402
from vfopt.hardware.emulator.rig import make_emulated_hand  # noqa: E402
from vfopt.model.state import Friction  # noqa: E402
from vfopt.problem import load_problem  # noqa: E402
from vfopt.sim import CameraSettings, Faults, SimHand  # noqa: E402

CAMERA_PERIOD_S = 1.0 / 30.0
FRICTION_BAUD = 115200


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def bus_period(periods: int, baud: int) -> tuple[list[float], float, float]:
    """Times of (sync read + sync write + friction query); bytes per period on each link."""
    problem = load_problem(REPO / "problems" / "fig5.toml")
    hand = make_emulated_hand(problem, Faults.none(), config=HandConfig(motor_baud=baud), seed=0)
    with hand:
        hand.reset(0)
        hand.step(Command(Friction.HIGH, Friction.LOW, FingerCommand.hold(), FingerCommand.squeeze()), 0.6)
        bus, link, rig = hand.bus, hand.friction, hand.rig
        ids = [hand.config.left.id, hand.config.right.id]
        goals = dict(hand._goals)  # what the last step wrote: the same packet every period
        motor_counters, friction_counters = rig.motor_server.counters, rig.friction_server.counters
        bytes0 = (motor_counters.bytes_in + motor_counters.bytes_out,
                  friction_counters.bytes_in + friction_counters.bytes_out)
        times = []
        for _ in range(periods):
            started = time.perf_counter()
            bus.sync_read_state(ids)
            bus.sync_write_goals(goals)
            link.query()
            times.append(time.perf_counter() - started)
        rig.motor_server.sync()
        rig.friction_server.sync()
        motor_bytes = (motor_counters.bytes_in + motor_counters.bytes_out - bytes0[0]) / periods
        friction_bytes = (friction_counters.bytes_in + friction_counters.bytes_out - bytes0[1]) / periods
        fast = bus.uses_fast_read(ids)
    print(f"  (Fast Sync Read: {'yes' if fast else 'no'}; {motor_bytes:.0f} motor bytes and {friction_bytes:.0f} "
          "friction bytes per period)")
    return times, motor_bytes, friction_bytes


def sim_period(periods: int) -> list[float]:
    problem = load_problem(REPO / "problems" / "fig5.toml")
    hand = SimHand(problem, Faults())
    with hand:
        hand.reset(0)
        times = []
        for _ in range(periods):
            started = time.perf_counter()
            hand.step(SAFE, CAMERA_PERIOD_S)
            times.append(time.perf_counter() - started)
    return times


def loop_rate() -> dict[str, tuple[int, float, str]]:
    """(periods, wall s, status) of fig5 hybrid on each backend."""
    from vfopt.control import ControllerKind, make_controller
    from vfopt.control.hybrid import HYBRID_SERVO
    from vfopt.execution import run
    from vfopt.planning.base import Budget
    from vfopt.planning.registry import REGISTRY

    problem = load_problem(REPO / "problems" / "fig5.toml")
    plan = REGISTRY.create("wastar-smooth").solve(problem, Budget(time_s=30.0))
    out = {}
    for backend in ("sim", "emulated"):
        controller = make_controller(ControllerKind.HYBRID, problem, plan=plan, ibvs=HYBRID_SERVO)
        hand = (SimHand(problem, Faults(), CameraSettings()) if backend == "sim"
                else make_emulated_hand(problem, Faults(), CameraSettings(), seed=0))
        started = time.perf_counter()
        result = run(controller, hand, problem, seed=0)
        out[backend] = (result.stats.steps, time.perf_counter() - started, result.status.value)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--periods", type=int, default=500)
    parser.add_argument("--baud", type=int, default=1_000_000, help="the emulated motors' baud rate")
    parser.add_argument("--no-run", action="store_true", help="skip the fig5 runs (item 2)")
    args = parser.parse_args(argv)
    why_not = available()
    if why_not is not None:
        print(f"skipped: {why_not}")
        return 0
    print(f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} CPUs")

    print(f"\n1. One control period over the emulator at {args.baud} baud ({args.periods} periods)")
    bus, motor_bytes, friction_bytes = bus_period(args.periods, args.baud)
    sim = sim_period(args.periods)
    median, p95 = statistics.median(bus), percentile(bus, 0.95)
    sim_median = statistics.median(sim)
    print(f"  sync read + sync write + friction query: median {median * 1e3:.3f} ms, p95 {p95 * 1e3:.3f} ms "
          "(budget: 2 ms median)")
    print(f"  baseline, SimHand.step(1/30 s) without a camera: median {sim_median * 1e3:.3f} ms; "
          f"ratio {median / sim_median:.1f}x")

    if not args.no_run:
        print("\n2. Loop rate of vfopt run problems/fig5.toml --controller hybrid (rendering and detection included)")
        rates = loop_rate()
        for backend, (steps, wall, status) in rates.items():
            print(f"  {backend:9} {steps} periods in {wall:.2f} s: {steps / wall:.0f} periods/s ({status})")
        (s_steps, s_wall, _), (e_steps, e_wall, _) = rates["sim"], rates["emulated"]
        print(f"  ratio emulated / sim, seconds per period: {(e_wall / e_steps) / (s_wall / s_steps):.2f}x")

    wire_s = motor_bytes * 10 / args.baud + friction_bytes * 10 / FRICTION_BAUD
    print(f"\n3. Share of a {CAMERA_PERIOD_S * 1e3:.1f} ms camera period the bus uses")
    print(f"  measured on the emulator: {median / CAMERA_PERIOD_S:.1%} (median period)")
    print(f"  on the wire: {motor_bytes:.0f} B at {args.baud} baud + {friction_bytes:.0f} B at {FRICTION_BAUD} baud "
          f"= {wire_s * 1e3:.2f} ms, {wire_s / CAMERA_PERIOD_S:.1%} (without the motors' return delay and the "
          "adapter's latency)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
