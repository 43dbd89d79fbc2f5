"""Gymnasium environment benchmark: env.step against stepping the Hand directly. Measures, never asserts.

Run from the repository root::

    .venv/bin/python benchmarks/gym.py [--steps 1000] [--problems 20] [--seed 0] [--rounds 1]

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

The ``old noise`` rows run the same env with the renderer's noise as it was before
:mod:`vfopt.vision.noise` (:class:`BoxMullerNoise`, kept here for this comparison: the
Box-Muller transform of float32 uniforms in buffers kept across frames, patched into
:mod:`vfopt.vision.render` for the env and its hand replay), so ``x old`` (old noise time /
this noise's) compares the two in the same process. With ``--rounds N`` every row is played
N times, the rows interleaved within each round, and the medians are printed with every
round's cpu steps/s.

Then the frames alone (``--frames``, 0 to skip): the camera's frames of one recorded period
episode rendered again, interleaved in rounds, by one :class:`vfopt.vision.render.FrameRenderer`
(what ``SimCamera`` does: the static scene drawn once, buffers kept), by one with the old noise,
and by :func:`render` (a new renderer a frame, every array fresh); the median ms a frame and the
ratios. And the noise alone on those frames' blurred images: :func:`vfopt.vision.noise.add_noise`
against :class:`BoxMullerNoise`.

Wall time with ``time.perf_counter`` in this one process; the first line prints the load
average, since other processes on the machine inflate single times. ``cpu steps/s`` divides
by the thread's CPU time instead (``time.thread_time``): what a step costs when the process
has a core to itself, which on a loaded machine the wall time does not show.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

from vfopt.backends import Command, Observation  # noqa: E402
from vfopt.envs import hand_env  # noqa: E402
from vfopt.envs.hand_env import VFHandEnv  # noqa: E402
from vfopt.envs.problems import RandomProblems  # noqa: E402
from vfopt.problem import Problem  # noqa: E402
from vfopt.sim import SimHand  # noqa: E402

CONFIGS = (("mocap, no frame", "mocap", False, False, False), ("camera, no frame", "camera", False, False, False),
           ("camera, frame", "camera", True, False, False), ("camera, frame, old noise", "camera", True, False, True),
           ("period, mocap", "mocap", False, True, False), ("period, camera", "camera", False, True, False),
           ("period, frame", "camera", True, True, False), ("period, frame, old noise", "camera", True, True, True))
"""(label, perception, frame in the observation, one control period per step: vfopt/VFHandPeriod-v0, the old noise)."""
render_module = importlib.import_module("vfopt.vision.render")  # the module (vfopt.vision.render is also a function)
TARGETS = {False: 2000.0, True: 200.0}  # the steps/s without and with the frame
EPISODE_STEPS = 25
EPISODE_PERIODS = 1125
"""Episodes of the period env: 37.5 s of hand time, about the 25 action steps' (45 periods each)."""


class BoxMullerNoise:
    """The renderer's noise before vfopt.vision.noise (kept for the comparison): Box-Muller, float32, buffers kept.

    Called like :func:`vfopt.vision.noise.add_noise` (``work`` is ignored: it keeps its own
    float32 buffers, as the FrameRenderer did): ``m = 2 ceil(n / 2)`` float32 uniforms u,
    z_i = sqrt(-2 ln(1 - u_i)) cos(2 pi u_{i + m/2}), z_{i + m/2} = the same with sin, then
    the frame trunc(clip(image + sigma z + 1/2, 0, 255)).
    """

    def __init__(self) -> None:
        self._out: np.ndarray | None = None
        self._scratch: np.ndarray | None = None

    def __call__(self, image: np.ndarray, noise_std: float, rng: np.random.Generator,
                 work: np.ndarray | None = None) -> np.ndarray:
        n = image.size
        half = (n + 1) // 2
        if self._out is None or self._out.size != 2 * half:
            self._out, self._scratch = np.empty(2 * half, np.float32), np.empty(2 * half, np.float32)
        uniform, result = self._scratch, self._out
        assert uniform is not None
        rng.random(dtype=np.float32, out=uniform)
        radius, angle = uniform[:half], uniform[half:]
        np.subtract(np.float32(1.0), radius, out=radius)
        np.log(radius, out=radius)
        radius *= np.float32(-2.0)
        np.sqrt(radius, out=radius)
        angle *= np.float32(2.0 * math.pi)
        np.cos(angle, out=result[:half])
        result[:half] *= radius
        np.sin(angle, out=result[half:])
        result[half:] *= radius
        noisy = result[:n].reshape(image.shape)
        noisy *= np.float32(noise_std)
        noisy += image
        noisy += np.float32(0.5)
        np.clip(noisy, 0.0, 255.0, out=noisy)
        frame = np.empty(image.shape, dtype=np.uint8)
        np.copyto(frame, noisy, casting="unsafe")
        return frame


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
         seed: int, old_noise: bool = False) -> dict[str, float]:
    """Random actions on the env; the env's step times, then the same commands on bare hands."""
    if old_noise:
        with mock.patch.object(render_module, "add_noise", BoxMullerNoise()):
            return play(perception, frame, period, steps, problems, seed)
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
    """Median ms a frame: one FrameRenderer over an episode's states, with either noise, against render() per frame."""
    import cv2

    from vfopt.sim import CameraSettings
    from vfopt.vision import Camera, MarkerLayout
    from vfopt.vision.noise import add_noise
    from vfopt.vision.render import FrameRenderer, RenderOptions, render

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
    old_renderers = {id(m): FrameRenderer(camera, layout, m.hand, m.obj) for *_, m in states}
    old_noise = BoxMullerNoise()
    clean = RenderOptions(blur_px=options.blur_px)
    blurred = [renderers[id(m)].render(left, right, pose, clean) for left, right, pose, m in states]
    work = np.empty(blurred[0].shape, np.int16)

    def one(name: str, n: int) -> None:
        left, right, pose, model = states[n]
        if name == "FrameRenderer":
            renderers[id(model)].render(left, right, pose, options, n)
        elif name == "old noise":
            with mock.patch.object(render_module, "add_noise", old_noise):
                old_renderers[id(model)].render(left, right, pose, options, n)
        elif name == "render()":
            render(camera, layout, model.hand, model.obj, left, right, pose, options, n)
        elif name == "add_noise":
            add_noise(blurred[n], options.noise_std, np.random.default_rng(n), work=work)
        elif name == "BoxMullerNoise":
            old_noise(blurred[n], options.noise_std, np.random.default_rng(n))
        else:
            cv2.GaussianBlur(blurred[n], (0, 0), options.blur_px)

    names = ("FrameRenderer", "old noise", "render()", "add_noise", "BoxMullerNoise", "blur")
    timings: dict[str, list[float]] = {name: [] for name in names}
    cpu: dict[str, list[float]] = {name: [] for name in names}
    for r in range(rounds):
        for name in (names if r % 2 == 0 else names[::-1]):
            for n in range(len(states)):
                cpu_started, started = time.thread_time(), time.perf_counter()
                one(name, n)
                timings[name].append(time.perf_counter() - started)
                cpu[name].append(time.thread_time() - cpu_started)
    wall = {name: statistics.median(timings[name]) for name in names}
    med = {name: statistics.median(cpu[name]) for name in names}
    print(f"\nframes: {count} states of a seeded period episode x {rounds} rounds, interleaved; noise "
          f"{options.noise_std:g}, blur {options.blur_px:g}; median ms a frame, wall (cpu)")
    print(f"  FrameRenderer     {wall['FrameRenderer'] * 1e3:6.2f} ({med['FrameRenderer'] * 1e3:5.2f})")
    print(f"  ... old noise     {wall['old noise'] * 1e3:6.2f} ({med['old noise'] * 1e3:5.2f}): the Box-Muller "
          f"noise, as before vfopt.vision.noise; ratio {med['old noise'] / med['FrameRenderer']:.2f} (cpu)")
    print(f"  render()          {wall['render()'] * 1e3:6.2f} ({med['render()'] * 1e3:5.2f}): a new renderer a frame, "
          f"fresh arrays; ratio {med['render()'] / med['FrameRenderer']:.2f} (cpu)")
    print(f"  noise alone: add_noise {wall['add_noise'] * 1e3:.2f} ({med['add_noise'] * 1e3:.2f}), BoxMullerNoise "
          f"{wall['BoxMullerNoise'] * 1e3:.2f} ({med['BoxMullerNoise'] * 1e3:.2f}): ratio "
          f"{med['BoxMullerNoise'] / med['add_noise']:.2f} (cpu); the blur alone {med['blur'] * 1e3:.2f} (cpu)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1000, help="env steps per configuration (default 1000)")
    parser.add_argument("--problems", type=int, default=20, help="random problems (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the problems, the actions and the hand")
    parser.add_argument("--frames", type=int, default=100, help="frames of the render comparison (0: skip)")
    parser.add_argument("--rounds", type=int, default=1, help="rounds of every row, interleaved (default 1)")
    args = parser.parse_args(argv)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; python {sys.version.split()[0]}")
    problems = RandomProblems(count=args.problems, seed=args.seed)
    problems.problems()  # drawn once here, not timed
    print(f"vfopt/VFHand-v0, random actions, {args.problems} random problems, default faults, "
          f"episodes of at most {EPISODE_STEPS} steps ({EPISODE_PERIODS} for the period rows: "
          f"vfopt/VFHandPeriod-v0, a new random action every period), {args.steps} steps per row, "
          f"{args.rounds} round(s)\n")
    results: dict[str, list[dict[str, float]]] = {label: [] for label, *_ in CONFIGS}
    for r in range(args.rounds):
        for label, perception, frame, period, old in (CONFIGS if r % 2 == 0 else CONFIGS[::-1]):
            results[label].append(play(perception, frame, period, args.steps, problems, args.seed, old))
    print(f"{'configuration':25} {'steps/s':>8} {'cpu steps/s':>11} {'target':>7} {'median ms':>9} {'periods':>8} "
          f"{'env us/period':>13} {'hand us/period':>14} {'x hand':>7} {'x old':>6}"
          + ("  cpu steps/s of each round" if args.rounds > 1 else ""))
    cpu_rates: dict[str, float] = {}
    for label, _, frame, _, old in CONFIGS:
        runs = results[label]
        rate = statistics.median(x["steps"] / x["env_s"] for x in runs)
        cpu_rate = cpu_rates[label] = statistics.median(x["steps"] / x["cpu_s"] for x in runs)
        env_us = statistics.median(x["env_s"] / x["periods"] * 1e6 for x in runs)
        hand_us = statistics.median(x["hand_s"] / x["hand_periods"] * 1e6 for x in runs)
        x_hand = statistics.median((x["env_s"] / x["periods"]) / (x["hand_s"] / x["hand_periods"]) for x in runs)
        x_old = f"{cpu_rates[label[: -len(', old noise')]] / cpu_rate:6.2f}" if old else ""
        each = " ".join(f"{x['steps'] / x['cpu_s']:.0f}" for x in runs) if args.rounds > 1 else ""
        print(f"{label:25} {rate:8.0f} {cpu_rate:11.0f} {TARGETS[frame]:7.0f} "
              f"{statistics.median(x['median_ms'] for x in runs):9.2f} {runs[0]['periods'] / runs[0]['steps']:8.1f} "
              f"{env_us:13.1f} {hand_us:14.1f} {x_hand:7.2f} {x_old:>6}  {each}")
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    if args.frames > 0:
        frames(problems, args.seed, args.frames)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
