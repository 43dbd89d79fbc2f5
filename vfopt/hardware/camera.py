"""Frame capture from the camera over the hand.

:class:`CaptureCamera` is a :class:`FrameSource` over OpenCV's ``VideoCapture`` (a USB
camera by index or device path, or a video file, which is how the tests run it): a
thread grabs frames as they come and keeps only the newest, grey (H, W) uint8, with its
capture time on the given :class:`~vfopt.hardware.clock.Clock`. A controller asking for
a frame gets the latest one at once, never a queue of old ones. The camera's intrinsics
and the ChArUco routine that fits them are in :mod:`vfopt.hardware.camera_calibration`.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from vfopt.errors import CommunicationError, ConfigError
from vfopt.hardware.clock import Clock, MonotonicClock
from vfopt.vision.camera import is_finite_real

log = logging.getLogger(__name__)

DEVICE = "camera"


@runtime_checkable
class FrameSource(Protocol):
    """Where the hand's camera frames come from (a real camera, or the emulated rig's renderer)."""

    def open(self) -> None: ...

    def close(self) -> None: ...

    def latest(self) -> tuple[np.ndarray | None, float | None]:
        """The newest frame, (H, W) uint8 grey, and its capture time on the source's clock.

        (None, None) before the first frame.
        """
        ...


# ---------------------------------------------------------------------------------------
# Capture
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CaptureStats:
    """Frames grabbed, frames replaced before anyone read them, and failed reads."""

    captured: int = 0
    overwritten: int = 0
    failed_reads: int = 0


class CaptureCamera:
    """A :class:`FrameSource` over ``cv2.VideoCapture``, a thread keeping only the newest frame.

    Parameters
    ----------
    index
        A ``VideoCapture`` index (0: the first camera), a device path (``/dev/video0``), a
        URL, or a video file.
    clock
        Capture times are ``clock.now()`` when a frame has been grabbed. The thread never
        sleeps on the clock (the emulator's virtual clock advances the plant when slept
        on): it waits in wall time.
    width, height, fps
        Asked of a camera (a file has its own). ``width`` and ``height`` are also checked
        against the first frame (a calibration holds for one size only); None accepts any.
    realtime
        Pace a video file at ``fps`` like a camera (default) rather than as fast as it
        decodes. A camera paces itself.
    open_timeout_s
        How long :meth:`open` waits for the first frame (wall time).
    max_failed_reads
        Consecutive failed reads after which a camera counts as lost (:meth:`latest`
        then raises :class:`CommunicationError`); a file simply ends.

    Nothing is opened until :meth:`open` (or ``with``).
    """

    def __init__(
        self,
        index: int | str,
        *,
        clock: Clock | None = None,
        width: int | None = 640,
        height: int | None = 480,
        fps: float = 30.0,
        realtime: bool = True,
        open_timeout_s: float = 5.0,
        max_failed_reads: int = 30,
    ) -> None:
        if not (is_finite_real(fps) and fps > 0):
            raise ConfigError(f"expected a frame rate > 0 (frames/s), found {fps!r}", key="fps")
        self.index = index
        self.clock = clock or MonotonicClock()
        self.width, self.height, self.fps = width, height, float(fps)
        self.realtime = realtime
        self.open_timeout_s = open_timeout_s
        self.max_failed_reads = max_failed_reads
        self.ended = False
        self._capture: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._frame: np.ndarray | None = None
        self._time: float | None = None
        self._unread = False
        self._error: str | None = None
        self._counts = {"captured": 0, "overwritten": 0, "failed_reads": 0}

    # -- life ------------------------------------------------------------------------
    @property
    def is_file(self) -> bool:
        return isinstance(self.index, str) and Path(self.index).is_file()

    def open(self) -> None:
        """Open the device or file, wait for the first frame, start the capture thread.

        Raises
        ------
        ConfigError
            A video file that does not exist, or frames of another size than ``width`` x
            ``height``.
        CommunicationError
            A camera (index or ``/dev/`` path) that is not there, cannot be opened, or
            gives no frame within ``open_timeout_s``; a file that is not a video.
        """
        if self._thread is not None:
            return
        import cv2

        index = self.index
        source = str(index)
        if isinstance(index, str) and "://" not in index and not Path(index).exists():
            if index.startswith("/dev/"):
                raise CommunicationError("no such device (is the camera plugged in?)", device=DEVICE, port=index)
            raise ConfigError(f"expected a camera device or a video file, found no such file {index!r}",
                              key="camera.index")
        capture = cv2.VideoCapture(index)
        if not capture.isOpened():
            capture.release()
            why = ("cannot open it as a video (not a video file, or a codec this OpenCV lacks)" if self.is_file
                   else "cannot open the camera (is it plugged in, and not used by another program?)")
            raise CommunicationError(why, device=DEVICE, port=source)
        if not self.is_file:
            if self.width is not None and self.height is not None:
                capture.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
                capture.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
            capture.set(cv2.CAP_PROP_FPS, self.fps)
            capture.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # where the backend allows: no queue of stale frames
        self._capture = capture
        self.ended = False
        self._error = None
        self._frame, self._time = None, None
        first = self._first_frame(capture, cv2)
        if self.width is not None and self.height is not None and first.shape != (self.height, self.width):
            self._release()
            raise ConfigError(
                f"expected {self.width}x{self.height} frames (the camera calibration's size), found "
                f"{first.shape[1]}x{first.shape[0]} from {source}",
                key="camera.index",
            )
        self._store(first)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"capture-{source}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the thread and release the device (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._release()

    def __enter__(self) -> CaptureCamera:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- frames ------------------------------------------------------------------------
    def latest(self) -> tuple[np.ndarray | None, float | None]:
        """The newest frame (read-only (H, W) uint8) and its capture time; (None, None) before the first.

        Raises :class:`CommunicationError` once a camera has failed ``max_failed_reads``
        times in a row (unplugged); a video file that has ended keeps its last frame.
        """
        with self._lock:
            if self._error is not None:
                raise CommunicationError(self._error, device=DEVICE, port=str(self.index))
            self._unread = False
            return self._frame, self._time

    @property
    def stats(self) -> CaptureStats:
        with self._lock:
            return CaptureStats(**self._counts)

    # -- internals ---------------------------------------------------------------------
    def _first_frame(self, capture: Any, cv2: Any) -> np.ndarray:
        deadline = time.monotonic() + self.open_timeout_s
        while True:
            ok, frame = capture.read()
            if ok and frame is not None:
                return grey_frame(frame, cv2)
            if self.is_file or time.monotonic() >= deadline:
                self._release()
                raise CommunicationError(
                    f"no frame within {self.open_timeout_s:g} s" if not self.is_file else "the video has no frame",
                    device=DEVICE,
                    port=str(self.index),
                )
            time.sleep(0.01)

    def _store(self, frame: np.ndarray) -> None:
        t = self.clock.now()
        frame.setflags(write=False)
        with self._lock:
            if self._unread:
                self._counts["overwritten"] += 1
            self._frame, self._time, self._unread = frame, t, True
            self._counts["captured"] += 1

    def _run(self) -> None:
        import cv2

        capture = self._capture
        period = 1.0 / self.fps
        pace = self.is_file and self.realtime
        next_at = time.monotonic() + period
        failures = 0
        while not self._stop.is_set():
            if pace:
                wait = next_at - time.monotonic()
                if wait > 0 and self._stop.wait(wait):
                    return
                next_at += period
            try:
                ok, frame = capture.read()
            except cv2.error as exc:
                ok, frame = False, None
                log.debug("camera %s: read failed: %s", self.index, exc)
            if ok and frame is not None:
                failures = 0
                self._store(grey_frame(frame, cv2))
                continue
            if self.is_file:
                self.ended = True
                return
            failures += 1
            with self._lock:
                self._counts["failed_reads"] += 1
            if failures >= self.max_failed_reads:
                with self._lock:
                    self._error = f"{failures} reads in a row failed: the camera is lost (unplugged?)"
                return
            time.sleep(0.01)

    def _release(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None


def grey_frame(frame: np.ndarray, cv2: Any) -> np.ndarray:
    """A captured frame as (H, W) uint8 grey, what :class:`vfopt.vision.detect.MarkerDetector` takes."""
    if frame.ndim == 3 and frame.shape[2] == 3:
        frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    elif frame.ndim == 3 and frame.shape[2] == 4:
        frame = cv2.cvtColor(frame, cv2.COLOR_BGRA2GRAY)
    elif frame.ndim == 3 and frame.shape[2] == 1:
        frame = frame[:, :, 0]
    if frame.dtype != np.uint8:
        frame = cv2.convertScaleAbs(frame, alpha=255.0 / max(1.0, float(np.iinfo(frame.dtype).max))
                                    if np.issubdtype(frame.dtype, np.integer) else 255.0)
    return np.ascontiguousarray(frame)
