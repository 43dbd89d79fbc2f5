"""Gymnasium environment benchmark: env.step against stepping the Hand directly. Measures, never asserts.

Run from the repository root::

    .venv/bin/python benchmarks/gym.py [--steps 1000] [--problems 20] [--seed 0]

For each configuration (the motion-capture stand-in without a frame; the rendered camera with ArUco
detection, without and with the frame in the observation), a seeded random policy plays
``--steps`` steps of ``vfopt/VFHand-v0`` over ``--problems`` random feasible problems
(default faults, episodes of at most 25 steps). Timed: every ``env.step`` (resets apart).

The baseline is the same work done on the Hand directly: every command the environment
sent to :class:`vfopt.sim.SimHand` is recorded, and replayed on a fresh SimHand with the
same problem, faults, camera and seed (the same plant steps, the same frames rendered),
timing only ``hand.step``. ``x hand`` = env time / hand time: what the motion layer, the
perception (detection) and the observations add. One env step is one whole motion plus a
measurement, many 1/30 s hand periods (``periods``), so steps/s is the hand's periods/s
divided by that. The ``period`` rows run ``vfopt/VFHandPeriod-v0`` (``period=True``), whose
step is one control period (a new random action each period, episodes of 1,125 periods), with
each period's frame rendered and measured in the camera rows.

Then the frames alone (``--frames``, 0 to skip): the camera's frames of one recorded period
episode rendered again, interleaved in rounds, by one :class:`vfopt.vision.render.FrameRenderer`
(what ``SimCamera`` does: the static scene drawn once, buffers kept) and by :func:`render`
(a new renderer a frame, every array fresh: the cost before the FrameRenderer), the same images;
the median ms a frame and the ratio.

Wall time with ``time.perf_counter`` in this one process; the first line prints the load
average, since other processes on the machine inflate single times. ``cpu steps/s`` divides
by the thread's CPU time instead (``time.thread_time``): what a step costs when the process
has a core to itself, which on a loaded machine the wall time does not show.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any
from unittest import mock

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

from vfopt.backends import Command, Observation  # noqa: E402
from vfopt.envs import hand_env  # noqa: E402
from vfopt.envs.hand_env import VFHandEnv  # noqa: E402
from vfopt.envs.problems import RandomProblems  # noqa: E402
from vfopt.problem import Problem  # noqa: E402
from vfopt.sim import SimHand  # noqa: E402

CONFIGS = (("mocap, no frame", "mocap", False, False), ("camera, no frame", "camera", False, False),
           ("camera, frame", "camera", True, False), ("period, mocap", "mocap", False, True),
           ("period, camera", "camera", False, True), ("period, frame", "camera", True, True))
"""(label, perception, frame in the observation, one control period per step: vfopt/VFHandPeriod-v0)."""
TARGETS = {False: 2000.0, True: 200.0}  # the steps/s without and with the frame
EPISODE_STEPS = 25
EPISODE_PERIODS = 1125
"""Episodes of the period env: 37.5 s of hand time, about the 25 action steps' (45 periods each)."""


class RecordingHand(SimHand):
    """A SimHand that keeps, per episode, its seed and every (command, duration) it was stepped with."""

    episodes: list[tuple[RecordingHand, int, list[tuple[Command, float]]]] = []  # noqa: RUF012 (a benchmark's log)

    def __init__(self, problem: Problem, *args: Any, **kwargs: Any) -> None:
        super().__init__(problem, *args, **kwargs)
        self.problem = problem
        self.args, self.kwargs = args, kwargs

    def reset(self, seed: int | None = None) -> Observation:
        RecordingHand.episodes.append((self, int(seed or 0), []))
        return super().reset(seed)

    def step(self, command: Command, duration_s: float) -> Observation:
        RecordingHand.episodes[-1][2].append((command, duration_s))
        return super().step(command, duration_s)


def play(perception: str, frame: bool, period: bool, steps: int, problems: RandomProblems,
         seed: int) -> dict[str, float]:
    """Random actions on the env; the env's step times, then the same commands on bare hands."""
    RecordingHand.episodes = []
    with mock.patch.object(hand_env, "SimHand", RecordingHand):
        env = VFHandEnv(problems, perception=perception, frame=frame, period=period,
                        max_steps=EPISODE_PERIODS if period else EPISODE_STEPS)
        env.action_space.seed(seed)
        env.reset(seed=seed)
        step_times, cpu_time, periods, resets = [], 0.0, 0, 0
        for _ in range(steps):
            action = env.action_space.sample()
            cpu_started, started = time.thread_time(), time.perf_counter()
            _, _, terminated, truncated, _ = env.step(action)
            step_times.append(time.perf_counter() - started)
            cpu_time += time.thread_time() - cpu_started
            periods += len(env.feedback)
            if terminated or truncated:
                env.reset()
                resets += 1
        env.close()
    hand_time = 0.0
    hand_periods = 0
    for recorded, hand_seed, commands in RecordingHand.episodes:
        bare = SimHand(recorded.problem, *recorded.args, **recorded.kwargs)
        with bare:
            bare.reset(hand_seed)
            started = time.perf_counter()
            for command, duration in commands:
                bare.step(command, duration)
            hand_time += time.perf_counter() - started
        hand_periods += len(commands)
    env_time = sum(step_times)
    return {"steps": steps, "env_s": env_time, "cpu_s": cpu_time, "median_ms": statistics.median(step_times) * 1e3,
            "periods": periods, "hand_s": hand_time, "hand_periods": hand_periods, "resets": resets}


def frames(problems: RandomProblems, seed: int, count: int, rounds: int = 5) -> None:
    """Median ms a frame: one FrameRenderer over an episode's states against render() per frame."""
    from vfopt.sim import CameraSettings
    from vfopt.vision import Camera, MarkerLayout
    from vfopt.vision.render import FrameRenderer, render

    env = VFHandEnv(problems, perception="mocap", period=True)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    states = []
    for _ in range(count):
        if any(env.step(env.action_space.sample())[2:4]):
            env.reset()
        assert env._hand is not None
        s = env._hand.true_state()
        states.append((s.left.theta_rad, s.right.theta_rad, s.pose, env._hand.model))
    env.close()
    camera, layout, options = Camera(), MarkerLayout(), CameraSettings().render_options()
    renderers = {id(m): FrameRenderer(camera, layout, m.hand, m.obj) for *_, m in states}
    timings: dict[str, list[float]] = {"FrameRenderer": [], "render()": []}
    cpu: dict[str, list[float]] = {"FrameRenderer": [], "render()": []}
    for r in range(rounds):
        for name in (("FrameRenderer", "render()") if r % 2 == 0 else ("render()", "FrameRenderer")):
            for n, (left, right, pose, model) in enumerate(states):
                cpu_started, started = time.thread_time(), time.perf_counter()
                if name == "FrameRenderer":
                    renderers[id(model)].render(left, right, pose, options, n)
                else:
                    render(camera, layout, model.hand, model.obj, left, right, pose, options, n)
                timings[name].append(time.perf_counter() - started)
                cpu[name].append(time.thread_time() - cpu_started)
    new_cpu, old_cpu = statistics.median(cpu["FrameRenderer"]), statistics.median(cpu["render()"])
    new, old = statistics.median(timings["FrameRenderer"]), statistics.median(timings["render()"])
    print(f"\nframes: {count} states of a seeded period episode x {rounds} rounds, interleaved; noise "
          f"{options.noise_std:g}, blur {options.blur_px:g}")
    print(f"  FrameRenderer {new * 1e3:7.2f} ms a frame (median; cpu {new_cpu * 1e3:5.2f} ms)")
    print(f"  render()      {old * 1e3:7.2f} ms a frame (median; cpu {old_cpu * 1e3:5.2f} ms): fresh arrays, as every "
          f"frame before; ratio {old / new:.2f} (cpu {old_cpu / new_cpu:.2f})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1000, help="env steps per configuration (default 1000)")
    parser.add_argument("--problems", type=int, default=20, help="random problems (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the problems, the actions and the hand")
    parser.add_argument("--frames", type=int, default=100, help="frames of the render comparison (0: skip)")
    args = parser.parse_args(argv)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; python {sys.version.split()[0]}")
    problems = RandomProblems(count=args.problems, seed=args.seed)
    problems.problems()  # drawn once here, not timed
    print(f"vfopt/VFHand-v0, random actions, {args.problems} random problems, default faults, "
          f"episodes of at most {EPISODE_STEPS} steps ({EPISODE_PERIODS} for the period rows: "
          f"vfopt/VFHandPeriod-v0, a new random action every period), {args.steps} steps per row\n")
    print(f"{'configuration':18} {'steps/s':>8} {'cpu steps/s':>11} {'target':>7} {'median ms':>9} {'periods':>8} "
          f"{'env us/period':>13} {'hand us/period':>14} {'x hand':>7}")
    for label, perception, frame, period in CONFIGS:
        r = play(perception, frame, period, args.steps, problems, args.seed)
        rate = r["steps"] / r["env_s"]
        env_us = r["env_s"] / r["periods"] * 1e6
        hand_us = r["hand_s"] / r["hand_periods"] * 1e6
        cpu_rate = r["steps"] / r["cpu_s"]
        print(f"{label:18} {rate:8.0f} {cpu_rate:11.0f} {TARGETS[frame]:7.0f} {r['median_ms']:9.2f} "
              f"{r['periods'] / r['steps']:8.1f} {env_us:13.1f} {hand_us:14.1f} {env_us / hand_us:7.2f}")
    if args.frames > 0:
        frames(problems, args.seed, args.frames)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
