"""The Gymnasium environment over the simulated VF hand: one episode is one problem.

One step is one iteration of the paper's controllers (section V-A): one action
(:mod:`vfopt.envs.actions`) executed to its end through the motion layer
(:func:`vfopt.control.motion.advance`, once per 1/30 s control period, on
:class:`~vfopt.sim.SimHand`), then a measurement from a frame exposed ``settle_s`` after
the hand stopped (:mod:`vfopt.envs.perception`). With ``period=True`` one step is one
control period instead: the chosen action's motion advanced by one period (begun anew when
the action changes or its motion has ended), then a measurement on that period's frame.
docs/gym.md describes the spaces, the reward (:mod:`vfopt.envs.reward`) and the seeding.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from vfopt.backends import Command, Observation
from vfopt.control.base import Feedback
from vfopt.control.motion import MotionProgress, MotionSettings, advance, begin, hold
from vfopt.envs.actions import (
    DEFAULT_STEP_SIZES_DEG,
    MAX_STEP_DEG,
    HandAction,
    continuous_action,
    discrete_actions,
    step_sizes_rad,
)
from vfopt.envs.faults import named_faults
from vfopt.envs.perception import CameraPerception, MocapPerception, Perception
from vfopt.envs.problems import ProblemSource, ProblemSpec, RandomProblems
from vfopt.envs.reward import RewardWeights
from vfopt.errors import ConfigError
from vfopt.execution import RunMetrics, RunOptions, RunSample, SwitchCounter, goal_pose, measure
from vfopt.model.state import Friction, ObjectPose
from vfopt.problem import Problem
from vfopt.sim import CameraSettings, Faults, SimHand

CONTROL_PERIOD_S = RunOptions().period_s
"""The motion layer runs once per camera frame period, as in :func:`vfopt.execution.run`."""
PERIOD_EPISODE_S = 150.0
"""Hand time after which an episode of one-period steps is truncated by default (4,500 steps)."""
MOTION_TIMEOUT_S = 30.0
"""A motion still under way after this much hand time is ended (none takes this long)."""
DEFAULT_SETTLE_S = 0.25
"""Measure from a frame exposed this long after the hand stopped: the controllers' settle
time (0.1 s) plus the 0.15 s a driver stopped short of its target takes to count as done
(:class:`MotionSettings` ``still_s``), so a controller replaying the step sees the frame as fresh."""
GOAL_ERROR_BOUND_M = 0.2
"""Bound of the observed position error (the workspace is about 10 cm across)."""
PERCEPTIONS = ("camera", "mocap")


class VFHandEnv(gymnasium.Env[dict[str, Any], Any]):
    """The VF hand on the simulator, the goal one problem per episode.

    Parameters
    ----------
    problems
        What each episode solves (:mod:`vfopt.envs.problems`): a problem file, a set
        file (with ``case``), :class:`RandomProblems` (default: 100 drawn from seed 0),
        a :class:`~vfopt.problem.Problem` or a sequence of them.
    case
        The case (1-based) of a set file every episode uses (None: drawn per episode).
    faults
        The simulator's faults: a name ``vfopt.sim`` offers (``"default"``, ``"none"``, ...)
        or a :class:`~vfopt.sim.Faults`.
    perception
        ``"camera"`` (rendered frames, ArUco detection) or ``"mocap"`` (the true pose
        with noise, no image; fast), see :mod:`vfopt.envs.perception`.
    frame
        Put the camera frame, (H, W, 1) uint8, in the observation (``perception="camera"`` only).
    continuous
        False: the discrete table of :func:`~vfopt.envs.actions.discrete_actions`; True:
        a Box [-1, 1]^2 (:func:`~vfopt.envs.actions.continuous_action`).
    step_sizes_deg
        The discrete slides' sizes, deg of the position finger, each in (0, 60].
    max_step_deg
        The continuous slides' largest size (deg, in (0, 60]).
    period
        False: one step is one whole action and a settled measurement; True: one step is
        one 1/30 s control period of the chosen action's motion (:meth:`step`).
    max_steps
        Steps after which an episode is truncated (default 150 actions, or with
        ``period`` 4,500 periods: 150 s).
    reward
        :class:`~vfopt.envs.reward.RewardWeights`.
    settle_s
        How long after the hand stops the measured frame is exposed.
    camera
        :class:`~vfopt.sim.CameraSettings` of the simulated camera (timing and drops also
        the motion-capture stand-in's).
    motion
        :class:`~vfopt.control.motion.MotionSettings` (the controllers' defaults).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (Gymnasium's class attribute)

    def __init__(
        self,
        problems: ProblemSpec | None = None,
        *,
        case: int | None = None,
        faults: str | Faults = "default",
        perception: str = "camera",
        frame: bool = False,
        continuous: bool = False,
        step_sizes_deg: Sequence[float] = DEFAULT_STEP_SIZES_DEG,
        max_step_deg: float = 32.0,
        period: bool = False,
        max_steps: int | None = None,
        reward: RewardWeights | None = None,
        settle_s: float = DEFAULT_SETTLE_S,
        camera: CameraSettings | None = None,
        motion: MotionSettings | None = None,
    ) -> None:
        from vfopt.vision.camera import Camera
        from vfopt.vision.markers import MarkerLayout

        self.source = ProblemSource(RandomProblems() if problems is None else problems, case)
        self.faults = named_faults(faults)
        if perception not in PERCEPTIONS:
            raise ConfigError(f"expected a perception among {', '.join(PERCEPTIONS)}, found {perception!r}",
                              key="perception")
        if frame and perception != "camera":
            raise ConfigError(f"expected perception 'camera' for frame=True, found {perception!r}", key="frame")
        self.period = bool(period)
        if max_steps is None:
            max_steps = round(PERIOD_EPISODE_S / CONTROL_PERIOD_S) if self.period else 150
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise ConfigError(f"expected an integer max_steps >= 1, found {max_steps!r}", key="max_steps")
        if not (isinstance(settle_s, (int, float)) and math.isfinite(settle_s) and settle_s >= 0):
            raise ConfigError(f"expected settle_s >= 0 (s), found {settle_s!r}", key="settle_s")
        self.sizes_rad = step_sizes_rad(step_sizes_deg)
        if isinstance(max_step_deg, bool) or not (isinstance(max_step_deg, (int, float)) and 0 < max_step_deg
                                                   <= MAX_STEP_DEG):
            raise ConfigError(f"expected a number in (0, {MAX_STEP_DEG:g}] deg, found {max_step_deg!r}",
                              key="max_step_deg")
        self.max_step_rad = math.radians(max_step_deg)
        self.continuous = bool(continuous)
        self.actions: tuple[HandAction, ...] = discrete_actions(self.sizes_rad)
        self.max_steps = max_steps
        self.weights = reward or RewardWeights()
        self.settle_s = float(settle_s)
        self.motion_settings = motion or MotionSettings()
        self.vision_camera = Camera()
        self.layout = MarkerLayout()
        settings = camera or CameraSettings()
        self.perception: Perception = (
            CameraPerception(settings, self.vision_camera, self.layout) if perception == "camera"
            else MocapPerception(settings, self.vision_camera, self.layout)
        )
        self.with_frame = bool(frame)
        self.spaces = self._observation_space()
        self.observation_space = self.spaces
        self.action_space: spaces.Space[Any] = (
            spaces.Box(-1.0, 1.0, (2,), np.float32) if self.continuous else spaces.Discrete(len(self.actions))
        )
        self.problem: Problem | None = None
        self._hand: SimHand | None = None
        self._hand_problem: Problem | None = None
        self._obs: Observation | None = None
        self._frame: np.ndarray | None = None
        self._seen = False
        self._relative = np.zeros(3, dtype=np.float32)
        self._goal = ObjectPose(0.0, 0.0, 0.0)
        self._commanded = (Friction.HIGH, Friction.HIGH)
        self._current: HandAction | None = None
        self._progress: MotionProgress | None = None
        self._samples: list[RunSample] = []
        self._switches = SwitchCounter()
        self._distance = 0.0
        self._steps = 0
        self._over = True
        self.feedback: list[Feedback] = []
        """Every control period's feedback since the last action, the measurement last (for policies)."""

    # -- spaces ----------------------------------------------------------------------
    def _observation_space(self) -> spaces.Dict:
        bound = np.array([GOAL_ERROR_BOUND_M, GOAL_ERROR_BOUND_M, math.pi], dtype=np.float32)
        self._goal_low, self._goal_high = -bound, bound
        entries: dict[str, spaces.Space[Any]] = {
            "encoders": spaces.Box(-math.pi, math.pi, (2,), np.float32),
            "friction": spaces.MultiBinary(2),
            "object_to_goal": spaces.Box(-bound, bound, dtype=np.float32),
            "seen": spaces.Discrete(2),
        }
        if self.with_frame:
            cam = self.vision_camera
            entries["frame"] = spaces.Box(0, 255, (cam.height_px, cam.width_px, 1), np.uint8)
        return spaces.Dict(entries)

    # -- episode ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None,
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        case = options.pop("case", None)
        if options:
            raise ConfigError(f"expected reset options among 'case', found {sorted(options)}", key="options")
        problem = self.source.choose(self.np_random, case)
        hand_seed = int(self.np_random.integers(0, 2**31 - 1))
        hand = self._hand_for(problem)
        self.problem = problem
        self._goal = goal_pose(problem)
        self._samples = []
        self._switches = SwitchCounter()
        self._steps = 0
        self._seen = False
        self._relative = np.zeros(3, dtype=np.float32)
        self._frame = None
        self._current, self._progress = None, None
        self.feedback = []
        obs = hand.reset(hand_seed)
        self.perception.reset(hand_seed, hand)
        self._commanded = obs.friction
        self._record(obs)
        self._measure(obs, ready_s=0.0)
        self._distance = self.weights.distance(hand.true_pose(), self._goal)
        self._over = False
        return self._observation(), {"problem": problem.name, "t_s": self._t(), "seen": self._seen}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._over or self._hand is None or self._obs is None:
            raise gymnasium.error.ResetNeeded("the episode is over (or never began): call reset() first")
        chosen = self.decode(action)
        started = self._obs.t_s
        before = self._switches.switches
        self.feedback = []
        if self.period:
            obs = self._advance_one_period(chosen)
        else:
            obs = self._execute(chosen)
            if obs.fault is None:
                obs = self._measure(obs, ready_s=obs.t_s + self.settle_s)
        self._steps += 1
        truth = self._hand.true_pose()
        distance = self.weights.distance(truth, self._goal)
        reached = self._within_tolerance(truth)
        fault = obs.fault is not None
        reward = self.weights.step(self._distance, distance, self._switches.switches - before, obs.t_s - started,
                                   reached, fault)
        self._distance = distance
        terminated = reached or fault
        truncated = not terminated and self._steps >= self.max_steps
        info: dict[str, Any] = {"t_s": obs.t_s, "action": chosen.label, "seen": self._seen}
        if self.period:
            info["motion_done"] = self._progress is None or self._progress.done
        if terminated or truncated:
            self._over = True
            status = "reached" if reached else "fault" if fault else "truncated"
            info.update(status=status, message=f"{obs.fault.value}: {obs.message}" if obs.fault else "",
                        metrics=_metrics_dict(self.metrics()))
        return self._observation(), float(reward), terminated, truncated, info

    def close(self) -> None:
        if self._hand is not None:
            self._hand.close()
        self._hand = None
        self._hand_problem = None

    # -- what policies and evaluations use -------------------------------------------
    def decode(self, action: Any) -> HandAction:
        """The :class:`HandAction` of an element of the action space (ValueError outside it)."""
        if self.continuous:
            a = np.asarray(action, dtype=float).reshape(-1)
            if a.shape != (2,) or not np.all(np.isfinite(a)):
                raise ConfigError(f"expected a finite action of shape (2,), found {action!r}", key="action")
            return continuous_action(a, self.max_step_rad)
        integer = isinstance(action, (int, np.integer)) or (
            isinstance(action, np.ndarray) and action.shape == () and np.issubdtype(action.dtype, np.integer))
        if isinstance(action, (bool, np.bool_)) or not integer:
            raise ConfigError(f"expected an integer action, found {action!r}", key="action")
        index = int(action)
        if not 0 <= index < len(self.actions):
            raise ConfigError(f"expected an action from 0 to {len(self.actions) - 1}, found {index}", key="action")
        return self.actions[index]

    def metrics(self) -> RunMetrics:
        """The paper's four metrics of the episode so far (true poses: this is a simulator)."""
        return measure(tuple(self._samples), self._goal, self._t())

    def within_tolerance(self) -> bool:
        """Whether the object is now within the problem's tolerances of the goal (true pose)."""
        return self._hand is not None and self._within_tolerance(self._hand.true_pose())

    # -- internals -------------------------------------------------------------------
    def _hand_for(self, problem: Problem) -> SimHand:
        if self._hand is None or self._hand_problem is not problem:
            self.close()
            settings = self.perception.settings if self.perception.renders else None
            self._hand = SimHand(problem, self.faults, settings, vision_camera=self.vision_camera, layout=self.layout)
            self._hand.open()
            self._hand_problem = problem
        return self._hand

    def _execute(self, chosen: HandAction) -> Observation:
        """Run the action's motion to its end (or a fault); the last observation."""
        assert self._obs is not None and self.problem is not None
        obs = self._obs
        motion = chosen.motion()
        if motion is None:
            return obs
        geometry = self.problem.model.hand
        progress = begin(motion, self._commanded)
        started = obs.t_s
        while not progress.done:
            command, progress = advance(progress, obs, geometry, self.motion_settings)
            obs = self._send(command)
            if obs.fault is not None or obs.t_s - started > MOTION_TIMEOUT_S:
                break
        self._commanded = progress.commanded
        return obs

    def _advance_one_period(self, chosen: HandAction) -> Observation:
        """One control period of ``chosen``'s motion (begun anew if the action changed or its
        motion ended; measure holds), then a measurement on that period's frame."""
        assert self._obs is not None and self.problem is not None
        if chosen != self._current or self._progress is None or self._progress.done:
            motion = chosen.motion()
            self._progress = None if motion is None else begin(motion, self._commanded)
            self._current = chosen
        if self._progress is None:
            command = hold(self._commanded, capture=True)
        else:
            command, self._progress = advance(self._progress, self._obs, self.problem.model.hand,
                                              self.motion_settings, capture=True)
            self._commanded = self._progress.commanded
        obs = self._send(command)
        if obs.fault is None:
            self._perceive(obs)
        return obs

    def _measure(self, obs: Observation, ready_s: float) -> Observation:
        """Hold until a frame exposed at ``ready_s`` or later is available, take it, detect."""
        settings = self.perception.settings
        exposure = math.ceil(ready_s * settings.fps - 1e-9) / settings.fps
        available = exposure + settings.latency_s
        while True:
            capture = obs.t_s + CONTROL_PERIOD_S >= available - 1e-9
            obs = self._send(hold(self._commanded, capture=capture))
            if capture or obs.fault is not None:
                break
        if obs.fault is not None:
            return obs
        self._perceive(obs)
        return obs

    def _perceive(self, obs: Observation) -> None:
        """Detect the object in ``obs``'s frame; the observation's pose relative to the goal."""
        seen_obs, marker = self.perception.measure(obs)
        self.feedback[-1] = Feedback(seen_obs, marker)
        self._frame = obs.frame
        self._seen = marker is not None
        if marker is not None:
            pose = marker.pose
            self._relative = np.clip(np.array(
                [pose.x_m - self._goal.x_m, pose.y_m - self._goal.y_m,
                 math.remainder(pose.yaw_rad - self._goal.yaw_rad, 2.0 * math.pi)], dtype=np.float32,
            ), self._goal_low, self._goal_high)
            self._samples[-1] = replace(self._samples[-1], object_measured=pose)

    def _send(self, command: Command) -> Observation:
        assert self._hand is not None
        obs = self._hand.step(command, CONTROL_PERIOD_S)
        self._record(obs)
        return obs

    def _record(self, obs: Observation) -> None:
        assert self._hand is not None
        self._obs = obs
        moving = obs.moving_left or obs.moving_right
        self._samples.append(RunSample(obs.t_s, obs.friction_left, obs.friction_right, obs.theta_left_rad,
                                       obs.theta_right_rad, moving, self._hand.true_pose(), None))
        self._switches.add(obs.friction, moving)
        self.feedback.append(Feedback(obs))

    def _within_tolerance(self, pose: ObjectPose) -> bool:
        assert self.problem is not None
        tolerances = self.problem.tolerances
        yaw_error = abs(math.remainder(pose.yaw_rad - self._goal.yaw_rad, 2.0 * math.pi))
        return pose.distance_to(self._goal) <= tolerances.position_m and yaw_error <= tolerances.orientation_rad

    def _t(self) -> float:
        return 0.0 if self._obs is None else self._obs.t_s

    def _observation(self) -> dict[str, np.ndarray]:
        obs = self._obs
        assert obs is not None
        out: dict[str, Any] = {
            "encoders": np.clip(np.array([obs.theta_left_rad, obs.theta_right_rad], dtype=np.float32),
                                -math.pi, math.pi),
            "friction": np.array([obs.friction_left is Friction.HIGH, obs.friction_right is Friction.HIGH],
                                 dtype=np.int8),
            "object_to_goal": self._relative.copy(),
            "seen": np.int64(self._seen),
        }
        if self.with_frame:
            space = self.spaces["frame"]
            frame = self._frame
            out["frame"] = (np.zeros(space.shape, np.uint8) if frame is None
                            else np.asarray(frame, dtype=np.uint8).reshape(space.shape).copy())
        return out


def _metrics_dict(m: RunMetrics) -> dict[str, float]:
    return {"position_error_m": m.position_error_m, "orientation_error_deg": m.orientation_error_deg,
            "time_s": m.time_s, "path_length_m": m.path_length_m, "switches": m.switches}
