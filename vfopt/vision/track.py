"""Detection over a sequence of frames: look where the markers were first.

Between two frames of a 30 frames/s camera the object moves a few pixels and the
reference marker not at all, so :class:`MarkerTracker` first searches for the object
marker in a small square around its last refined corners (:meth:`MarkerDetector.region`,
:data:`~vfopt.vision.detect.REGION_SIDE_PX` = 160 px, about 8 % of a 640x480 frame),
and refines the reference marker's edges from its last corners without looking for it
again; only where either fails (the object marker not in its region, an edge not where
it was, the two planes inconsistent) it searches the whole frame
(:meth:`MarkerDetector.find`). A region search costs a fraction of a full-frame one; the
answer is the same, since the corners are refined on the whole frame either way and the
region is far larger than the marker and its quiet zone. A reference marker that moved
(the camera bumped) fails its refinement and is found again in the whole frame.

The tracker holds the last corners of both markers (its only state, per sequence:
:meth:`MarkerTracker.reset` forgets them); the :class:`MarkerDetector` it wraps keeps none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfopt.vision.camera import FloatArray
from vfopt.vision.detect import MarkerDetector, MarkerObservation

FOLLOW_FRAMES = 3
"""A marker lost by detection is followed from its corners of the last detection up to this many frames later."""


@dataclass(slots=True)
class TrackerStats:
    """How the tracker's frames went: found in the region, in the whole frame, followed from the last
    corners, or missed."""

    regional: int = 0
    full: int = 0
    followed: int = 0
    missed: int = 0


class MarkerTracker:
    """:meth:`detect` like :meth:`MarkerDetector.detect`, searching around the last detection first.

    Parameters
    ----------
    detector
        The detector that finds and measures the markers.
    follow_frames
        Follow a marker that detection loses from its last corners (:data:`FOLLOW_FRAMES`;
        0: never).
    """

    def __init__(self, detector: MarkerDetector, follow_frames: int = FOLLOW_FRAMES) -> None:
        self.detector = detector
        self.follow_frames = int(follow_frames)
        self.stats = TrackerStats()
        self._last: dict[int, FloatArray] = {}
        self._misses = 0

    def reset(self) -> None:
        """Forget the last detection (a new sequence of frames)."""
        self._last = {}
        self._misses = 0
        self.stats = TrackerStats()

    def detect(self, image: np.ndarray) -> MarkerObservation | None:
        """The observation in ``image`` (None when a marker is not found, as :meth:`MarkerDetector.detect`)."""
        detector = self.detector
        grey = detector.grey(image)
        layout = detector.layout
        ref, obj = layout.reference_id, layout.object_id
        if ref in self._last and obj in self._last:
            found = detector.find(grey, {obj: detector.region(self._last[obj])})
            if found is not None:
                # the reference marker does not move: its last corners are where its edges are refined
                markers = {ref: self._last[ref], obj: found.get(obj, self._last[obj])}
                if obj in found:
                    obs, corners = detector.measure(grey, markers)
                    if obs is not None:
                        self.stats.regional += 1
                        return self._seen(obs, corners)
                elif self._misses < self.follow_frames:
                    obs, corners = detector.measure(grey, markers)
                    if obs is not None and detector.reads_as(grey, corners[obj], obj):
                        self.stats.followed += 1
                        return self._seen(obs, corners)
        found = detector.find(grey)
        obs, corners = (None, {}) if found is None else detector.measure(grey, found)
        if obs is not None:
            self.stats.full += 1
            return self._seen(obs, corners)
        self.stats.missed += 1
        self._misses += 1
        for k, c in corners.items():  # keep what was seen of either marker, for the next region search
            self._last[k] = c
        return None

    def _seen(self, obs: MarkerObservation, corners: dict[int, FloatArray]) -> MarkerObservation:
        self._last, self._misses = corners, 0
        return obs
