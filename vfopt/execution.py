"""The run loop: a controller drives a hand backend until it finishes, fails or faults.

:func:`run` opens the backend, resets it with the seed, then once per control period
(1/30 s, the camera's rate): detects the marker in the observation's frame, asks the
controller for a command, sends it, and records a :class:`RunSample`. It ends when

============  ===============================================================================
status        when
============  ===============================================================================
reached       the controller finished and the object is within the problem's tolerances
not_reached   finished outside the tolerances, or gave up at an iteration or time cap
stalled       the controller saw no progress over its stall window
limit         a finger reached its joint limit, or the object the end of a finger's travel
lost_marker   no marker detection for too long (frames lost, marker out of view)
fault         any other fault of the backend (object lost, motor error), or a refused command
============  ===============================================================================

Whatever the ending (an exception included), the hand is left safe: both surfaces high,
no finger driven (:data:`vfopt.backends.SAFE`, sent until the hand reports it), and every
sample recorded so far is in the result (an exception other than a vfopt error is re-raised
after that; the samples are then lost with it, as the result is never returned).

Metrics are the paper's four (section VI): accuracy (final position error, and the
orientation error), time taken (until the controller finished), path length (distance
travelled by the object's centre) and switching actions (changes of the friction
configuration between consecutive motions, as a plan counts them: passing through
{high, high} to change the held finger is not a switch of its own). With a simulator they
are computed from the true pose; with a real hand from the measured one.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from vfopt.backends import SAFE_FRICTION, Command, Counting, Fault, GroundTruth, Hand, Observation
from vfopt.control.base import Controller, Feedback, StepNote, Verdict, goal_configuration
from vfopt.errors import VfoptError
from vfopt.model.state import Friction, ObjectPose

if TYPE_CHECKING:
    from vfopt.problem import Problem
    from vfopt.vision.camera import Camera
    from vfopt.vision.detect import MarkerObservation
    from vfopt.vision.markers import MarkerLayout

log = logging.getLogger(__name__)

Perceive = Callable[[Observation], "MarkerObservation | None"]
"""Turns an observation into a marker observation (default: ArUco detection in its frame)."""


class RunStatus(enum.Enum):
    REACHED = "reached"
    NOT_REACHED = "not_reached"
    STALLED = "stalled"
    LIMIT = "limit"
    LOST_MARKER = "lost_marker"
    FAULT = "fault"

    @property
    def success(self) -> bool:
        return self is RunStatus.REACHED


@dataclass(frozen=True, slots=True)
class RunSample:
    """The hand at one control period; ``object_true`` is None on a real hand.

    ``note`` is what the controller added at this period (:class:`vfopt.control.base.StepNote`:
    its events, a pose it predicted where the marker was not seen, its size estimate).
    """

    t_s: float
    friction_left: Friction
    friction_right: Friction
    theta_left_rad: float
    theta_right_rad: float
    moving: bool
    object_true: ObjectPose | None
    object_measured: ObjectPose | None
    note: StepNote | None = None


@dataclass(frozen=True, slots=True)
class RunMetrics:
    """The paper's four measures (section VI), and the orientation error."""

    position_error_m: float
    orientation_error_deg: float
    time_s: float
    path_length_m: float
    switches: int


@dataclass(frozen=True, slots=True)
class RunStats:
    """Counters of a run: loop steps, frames, detections, and the controller's step times.

    ``decision_p95_s`` is the 95th percentile, over the periods that brought a camera
    frame, of detecting the markers in it plus the controller's step: the perception-to-
    command latency the loop adds. ``counters``: the backend's own
    (:class:`~vfopt.backends.Counting`: packets that crossed the bus, retries, timeouts,
    ...); empty for a backend that counts nothing.
    """

    steps: int = 0
    frames: int = 0
    detections: int = 0
    control_max_s: float = 0.0
    control_mean_s: float = 0.0
    detect_mean_s: float = 0.0
    decision_p95_s: float = 0.0
    counters: Mapping[str, int] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, eq=False)
class VideoFrame:
    """A camera frame kept for the run's video, with what was detected in it."""

    t_s: float
    image: np.ndarray = field(repr=False)
    marker_corners_px: np.ndarray | None = field(repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class RunResult:
    """The outcome of :func:`run`: status, message, metrics and every sample."""

    status: RunStatus
    message: str
    controller: str
    backend: str
    seed: int
    goal: ObjectPose
    metrics: RunMetrics
    samples: tuple[RunSample, ...]
    stats: RunStats = field(default_factory=RunStats)
    tolerance_m: float = math.nan
    video: tuple[VideoFrame, ...] = ()
    fault: Fault | None = None
    """The backend's fault that ended the run (status ``limit`` or ``fault``), if one did."""

    @property
    def success(self) -> bool:
        return self.status.success


@dataclass(frozen=True, slots=True)
class RunOptions:
    """How the loop runs.

    Parameters
    ----------
    period_s
        Control period (the camera's frame period).
    max_time_s
        Hand time after which the run ends as not_reached, whatever the controller says.
    video_every_s
        Keep a frame for the video this often (None: no video).
    video_max_frames
        At most this many video frames (the rest are skipped evenly).
    safe_timeout_s
        How long to wait, at the end, for the hand to report both surfaces high.
    """

    period_s: float = 1.0 / 30.0
    max_time_s: float = 900.0
    video_every_s: float | None = None
    video_max_frames: int = 400
    safe_timeout_s: float = 3.0


def goal_pose(problem: Problem) -> ObjectPose:
    """The pose the controllers aim at (see :func:`vfopt.control.base.goal_configuration`)."""
    return goal_configuration(problem).object


def run(
    controller: Controller[Any],
    hand: Hand,
    problem: Problem,
    *,
    seed: int = 0,
    options: RunOptions | None = None,
    perceive: Perceive | None = None,
    camera: Camera | None = None,
    layout: MarkerLayout | None = None,
) -> RunResult:
    """Run ``controller`` on ``hand`` (opened and closed here) for ``problem``.

    ``perceive`` maps an observation to a marker observation; the default detects the
    markers in its frame with :class:`vfopt.vision.detect.MarkerDetector` for ``camera``
    and ``layout`` (the vision defaults), built when the first frame arrives.
    """
    options = options or RunOptions()
    goal = goal_pose(problem)
    recorder = _Recorder(options, hand if isinstance(hand, GroundTruth) else None)
    detect = perceive if perceive is not None else _Detector(camera, layout)
    status = RunStatus.NOT_REACHED
    message = ""
    verdict: Verdict | None = None
    fault: Fault | None = None
    end_time = 0.0
    with hand:
        obs = hand.reset(seed)
        feedback = recorder.feedback(obs, detect)
        try:
            state = controller.start(feedback)
            while True:
                started = time.perf_counter()
                out = controller.step(state, feedback)
                recorder.control_time(time.perf_counter() - started, out.note)
                if out.verdict.final:
                    verdict, message = out.verdict, out.message
                    break
                if obs.t_s >= options.max_time_s:
                    status, message = RunStatus.NOT_REACHED, f"the run's time cap of {options.max_time_s:g} s"
                    break
                command = out.command
                if recorder.video_due(obs.t_s) and not command.capture:
                    command = _with_capture(command)
                obs = hand.step(command, options.period_s)
                feedback = recorder.feedback(obs, detect)
                if obs.fault is not None:
                    status = RunStatus.LIMIT if obs.fault.is_limit else RunStatus.FAULT
                    message = f"{obs.fault.value}: {obs.message}"
                    fault = obs.fault
                    break
                state = out.state
        except VfoptError as exc:
            status, message = RunStatus.FAULT, f"{type(exc).__name__}: {exc}"
            log.warning("run ended by an error: %s", exc)
        finally:
            end_time = obs.t_s
            obs = _make_safe(hand, recorder, detect, options, obs)
    result = recorder.result(controller.name, hand.name, seed, problem, goal, verdict, status, message, end_time)
    counters = dict(hand.counters()) if isinstance(hand, Counting) else {}
    return replace(result, stats=replace(result.stats, counters=counters), fault=fault)


def _with_capture(command: Command) -> Command:
    return Command(command.friction_left, command.friction_right, command.left, command.right, capture=True)


def _make_safe(hand: Hand, recorder: _Recorder, detect: Perceive, options: RunOptions, obs: Observation) -> Observation:
    """Send SAFE until the hand reports both surfaces high and (if it can) a final measurement."""
    waited = 0.0
    need_measure = True
    while waited < options.safe_timeout_s:
        try:
            obs = hand.step(Command(capture=True), options.period_s)
        except VfoptError as exc:  # the hand itself is failing: nothing more to do
            log.error("could not make the hand safe: %s", exc)
            break
        waited += options.period_s
        fb = recorder.feedback(obs, detect)
        if fb.marker is not None or (obs.frame is None and waited > 0.5):
            need_measure = False
        if obs.friction == SAFE_FRICTION and not need_measure:
            break
    return obs


class _Detector:
    """The default perception: ArUco detection searching around the last detection first
    (:class:`vfopt.vision.track.MarkerTracker`), built on first use."""

    def __init__(self, camera: Camera | None, layout: MarkerLayout | None) -> None:
        self.camera = camera
        self.layout = layout
        self._detector: Any = None

    def __call__(self, obs: Observation) -> MarkerObservation | None:
        if obs.frame is None:
            return None
        if self._detector is None:
            from vfopt.vision.camera import Camera
            from vfopt.vision.detect import MarkerDetector
            from vfopt.vision.markers import MarkerLayout
            from vfopt.vision.track import MarkerTracker

            self._detector = MarkerTracker(MarkerDetector(self.camera or Camera(), self.layout or MarkerLayout()))
        result: MarkerObservation | None = self._detector.detect(obs.frame)
        return result


class _Recorder:
    """Collects samples, video frames and counters (the loop's only mutable state)."""

    def __init__(self, options: RunOptions, truth: GroundTruth | None) -> None:
        self.options = options
        self.truth = truth
        self.samples: list[RunSample] = []
        self.video: list[VideoFrame] = []
        self.next_video_s = 0.0
        self.frames = 0
        self.detections = 0
        self.control_times: list[float] = []
        self.detect_times: list[float] = []
        self.decision_times: list[float] = []
        self.last_detect_s: float | None = None

    def video_due(self, t_s: float) -> bool:
        every = self.options.video_every_s
        return every is not None and t_s >= self.next_video_s

    def control_time(self, seconds: float, note: StepNote | None = None) -> None:
        """The controller's step took ``seconds`` on the last sample's feedback, and noted ``note`` on it."""
        self.control_times.append(seconds)
        if self.last_detect_s is not None:  # a period with a frame: detection plus the step
            self.decision_times.append(self.last_detect_s + seconds)
            self.last_detect_s = None
        if note is not None and self.samples:
            self.samples[-1] = replace(self.samples[-1], note=note)

    def feedback(self, obs: Observation, detect: Perceive) -> Feedback:
        marker = None
        if obs.frame is not None or not isinstance(detect, _Detector):
            started = time.perf_counter()
            marker = detect(obs)
            if obs.frame is not None:
                self.frames += 1
                self.detect_times.append(time.perf_counter() - started)
                self.last_detect_s = self.detect_times[-1]
        if marker is not None:
            self.detections += 1
        every = self.options.video_every_s
        if every is not None and obs.frame is not None and obs.t_s >= self.next_video_s:
            corners = None if marker is None else np.asarray(marker.object_corners_px, dtype=float)
            self.video.append(VideoFrame(obs.t_s, obs.frame, corners))
            self.next_video_s = obs.t_s + every
        true_pose = self.truth.true_pose() if self.truth is not None else None
        self.samples.append(
            RunSample(
                t_s=obs.t_s,
                friction_left=obs.friction_left,
                friction_right=obs.friction_right,
                theta_left_rad=obs.theta_left_rad,
                theta_right_rad=obs.theta_right_rad,
                moving=obs.moving_left or obs.moving_right,
                object_true=true_pose,
                object_measured=None if marker is None else marker.pose,
            )
        )
        return Feedback(obs, marker)

    def result(
        self,
        controller: str,
        backend: str,
        seed: int,
        problem: Problem,
        goal: ObjectPose,
        verdict: Verdict | None,
        status: RunStatus,
        message: str,
        end_time: float,
    ) -> RunResult:
        samples = tuple(self.samples)
        metrics = measure(samples, goal, end_time)
        tolerances = problem.tolerances
        if verdict is not None:
            basis = "true pose" if samples and all(x.object_true is not None for x in samples) else "measured pose"
            status, message = _judge(verdict, message, metrics, tolerances.position_m,
                                     math.degrees(tolerances.orientation_rad), basis)
        controls = self.control_times or [0.0]
        stats = RunStats(
            steps=len(self.control_times),
            frames=self.frames,
            detections=self.detections,
            control_max_s=max(controls),
            control_mean_s=sum(controls) / len(controls),
            detect_mean_s=sum(self.detect_times) / len(self.detect_times) if self.detect_times else 0.0,
            decision_p95_s=float(np.percentile(self.decision_times, 95)) if self.decision_times else 0.0,
        )
        video = tuple(self.video)
        cap = self.options.video_max_frames
        if len(video) > cap:
            keep = np.linspace(0, len(video) - 1, cap).round().astype(int)
            video = tuple(video[i] for i in keep)
        return RunResult(status, message, controller, backend, seed, goal, metrics, samples, stats,
                         tolerances.position_m, video)


def _judge(
    verdict: Verdict, message: str, metrics: RunMetrics, tolerance_m: float, tolerance_deg: float,
    basis: str = "true pose",
) -> tuple[RunStatus, str]:
    """The run's status from the controller's verdict and the metrics; the message names what the
    error is of (``basis``: the simulator's true pose, or the measured one on a real hand), so it
    reads apart from the controller's own, measured, error before it."""
    if verdict in (Verdict.STALLED, Verdict.LOST_MARKER, Verdict.NOT_REACHED):
        return RunStatus(verdict.value), message
    error_cm = metrics.position_error_m * 100
    if not math.isfinite(metrics.position_error_m):
        return RunStatus.NOT_REACHED, f"{message}; the final pose could not be measured"
    if metrics.position_error_m <= tolerance_m and metrics.orientation_error_deg <= tolerance_deg:
        return RunStatus.REACHED, f"{message}; {basis} {error_cm:.3f} cm from the goal"
    return RunStatus.NOT_REACHED, (
        f"{message}; {basis} {error_cm:.3f} cm and {metrics.orientation_error_deg:.1f} deg from the goal "
        f"(tolerance {tolerance_m * 100:g} cm, {tolerance_deg:g} deg)"
    )


def measure(samples: tuple[RunSample, ...], goal: ObjectPose, end_time_s: float) -> RunMetrics:
    """The paper's metrics of recorded samples (true poses where known, else measured)."""
    poses = [s.object_true for s in samples]
    if any(p is None for p in poses):
        poses = [s.object_measured for s in samples]
    known = [p for p in poses if p is not None]
    path = sum(a.distance_to(b) for a, b in zip(known, known[1:]))
    final = known[-1] if known else None
    if final is None:
        position_error, orientation_error = math.nan, math.nan
    else:
        position_error = final.distance_to(goal)
        orientation_error = abs(math.degrees(math.remainder(final.yaw_rad - goal.yaw_rad, 2.0 * math.pi)))
    return RunMetrics(position_error, orientation_error, end_time_s, path, count_switches(samples))


def count_switches(samples: tuple[RunSample, ...]) -> int:
    """Changes of friction configuration between consecutive motions (see the module docstring)."""
    counter = SwitchCounter()
    for s in samples:
        counter.add((s.friction_left, s.friction_right), s.moving)
    return counter.switches


@dataclass(slots=True)
class SwitchCounter:
    """:func:`count_switches`, one sample at a time (for a running count, as a reward needs).

    The samples form runs of one friction configuration; a run at {high, high} in which
    nothing moved is dropped (holding, or passing through to change the held finger), and
    the switches are the changes between the runs kept.
    """

    _run: tuple[Friction, Friction] | None = None
    _run_moved: bool = False
    _kept: tuple[Friction, Friction] | None = None
    _changes: int = 0

    def add(self, friction: tuple[Friction, Friction], moving: bool) -> None:
        if friction != self._run:
            self._close()
            self._run, self._run_moved = friction, False
        self._run_moved = self._run_moved or moving

    @property
    def switches(self) -> int:
        run = self._run
        pending = run is not None and self._keeps(run, self._run_moved) and self._kept is not None and run != self._kept
        return self._changes + int(pending)

    def _close(self) -> None:
        run = self._run
        if run is None or not self._keeps(run, self._run_moved):
            return
        if self._kept is not None and run != self._kept:
            self._changes += 1
        self._kept = run

    @staticmethod
    def _keeps(run: tuple[Friction, Friction], moved: bool) -> bool:
        return moved or run != SAFE_FRICTION
