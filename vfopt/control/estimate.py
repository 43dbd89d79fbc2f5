r"""The object's size, estimated online from where the camera, the encoders and the closed chain disagree.

Flush on a pad, the object's centre c lies at a fixed distance from the sticking finger's
line: with the object flush on the left pad (the slide-on-right chain, the left finger at
theta_s), c = R(theta_s) (d - h/2, -(f_w + w/2)) (:mod:`vfopt.model.kinematics`), so

.. math::

    w = 2 \left( |m_s \cdot c| - f_w \right), \qquad m_s = (-\sin\theta_s, \cos\theta_s),

where w is the object's extent across the grasp and theta_s is read off the measured yaw
(psi = theta_s - 90 deg + k 90 deg on a pad): the camera alone. The far side touches the
other pad, whose surface lies f_w from the other finger's line (through P = (w_p, 0), at
the encoder angle theta_o less that encoder's offset, learnt from the yaw while that
finger was the sticking one): with n_o the other finger's normal and e_s, m_s the axes of
the pad the object is flush on,

.. math::

    |n_o \cdot (c - P)| - f_w = \tfrac{h}{2} |n_o \cdot e_s| + \tfrac{w}{2} |n_o \cdot m_s|,

the closed chain through the encoders. Both are linear in a common scale lambda of the
object (w = lambda w_0, h = lambda h_0 for the believed extents), so each measured frame
gives up to two samples lambda_i with a standard deviation sigma_i, and

.. math::

    \hat\lambda = \frac{\lambda_0 / \sigma_0^2 + \sum_i \gamma^{n-i} \lambda_i / \sigma_i^2}
                       {1 / \sigma_0^2 + \sum_i \gamma^{n-i} / \sigma_i^2}

is the least-squares estimate over the recent samples (older ones forgotten by gamma per
frame) with the prior lambda_0 = 1 (the believed object) of standard deviation sigma_0.
A sample further than :data:`GATE` standard deviations from the estimate is ignored once
there are a few. Its uncertainty is that of the weighted mean, plus a floor for what the
samples share (the camera's calibration, the contact model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vfopt.frozen import replace
from vfopt.model import HandGeometry, Mode, Rectangle

PRIOR_STD = 0.25
"""Standard deviation of the prior scale (the believed object is 1): a quarter of its size."""
CAMERA_STD_M = 0.0004
"""One frame's error in w from the camera alone (position and yaw noise)."""
CHAIN_STD_M = 0.0006
"""One frame's error in the closed-chain sample, with the other encoder's offset learnt ..."""
CHAIN_UNCALIBRATED_STD_M = 0.003
"""... and before it is (an encoder may be half a degree off: about 1 mm at the contact)."""
FLOOR_M = 0.0002
"""What every sample shares (camera calibration, the contact model): the estimate is never surer."""
FORGETTING = 0.93
"""Each frame weighs the older samples down by this factor."""
OFFSET_FORGETTING = 0.8
"""The same for the encoder offsets (they drift)."""
GATE = 5.0
"""Samples further than this many standard deviations from the estimate are ignored ..."""
GATE_AFTER = 3.0
"""... once the samples weigh this many frames' worth."""
PROVISIONAL_GATE = 3.0
"""Frames taught on a guessed pad (the start's, where the yaw does not tell) give way to the first frame whose
pad is known if its sample is further than this many standard deviations from their estimate
(:meth:`SizeEstimate.update`)."""
FLUSH_TOLERANCE_RAD = math.radians(1.5)
"""A frame teaches only if the yaw agrees this well with one finger's encoder (the object flush on its pad)."""
YAW_SEAT_MARGIN_RAD = math.radians(2.0)
"""The yaw says the pad (:func:`told_pad`) where one pad's residual (:func:`pad_residuals`) is within the flush
tolerance and the other's is this much larger: about three standard deviations of the difference
of two encoder offsets of 0.5 deg each (``--faults hardware``). On the first frames of 180 runs
(Table II task 3 sets F, E1, H, J, K, L) the yaw told 81 times, never the wrong pad; the guesses
wrong were 17 of 180 with the model's angles alone, 5 with the yaw first (where it did not tell).
On 90 fresh ones (sets P, Q, R, session 9) it told 43 times, never wrong: 17 -> 4 wrong guesses."""
SCALE_BOUNDS = (0.5, 2.0)
"""The estimate is kept within these scales of the believed object."""


@dataclass(frozen=True, slots=True)
class SizeSample:
    """One frame's evidence: the scale from the camera alone and from the closed chain (None: not usable)."""

    camera: float | None
    chain: float | None
    chain_std: float  # of ``chain``, in scale units


@dataclass(frozen=True, slots=True)
class SizeEstimate:
    """The object's scale relative to the believed one, and what it was learnt from (see the module).

    ``believed`` is the model's object; :attr:`obj` the object as estimated.
    """

    believed: Rectangle
    sum_w: float = 0.0
    sum_wx: float = 0.0
    frames: int = 0
    offsets: tuple[float | None, float | None] = (None, None)  # encoder minus true angle, left and right
    provisional: bool = False  # every sample so far taught on a guessed pad (see update)

    @property
    def scale(self) -> float:
        w0 = 1.0 / PRIOR_STD**2
        value = (w0 + self.sum_wx) / (w0 + self.sum_w)
        return min(max(value, SCALE_BOUNDS[0]), SCALE_BOUNDS[1])

    @property
    def scale_std(self) -> float:
        floor = FLOOR_M / self.reference_m
        return math.sqrt(1.0 / (1.0 / PRIOR_STD**2 + self.sum_w) + floor**2)

    @property
    def reference_m(self) -> float:
        """The believed object's width: the length the scale multiplies."""
        return self.believed.width_m

    @property
    def width_m(self) -> float:
        return self.scale * self.believed.width_m

    @property
    def width_std_m(self) -> float:
        return self.scale_std * self.believed.width_m

    @property
    def obj(self) -> Rectangle:
        """The object as estimated."""
        return Rectangle(self.believed.width_m * self.scale, self.believed.height_m * self.scale)

    def update(self, hand: HandGeometry, seat: Mode, x_m: float, y_m: float, yaw_rad: float, quarter_turns: int,
               theta_left_rad: float, theta_right_rad: float, seat_known: bool = False) -> SizeEstimate:
        """With one measured frame: the object at (x, y, yaw), the encoder angles.

        ``seat`` (the chain the controller believes the object on) and ``quarter_turns``
        are only a guess: the pad the object is flush on is the one the yaw tells
        (:func:`flush_seat`); where it does not, ``seat``'s if it is ``seat_known`` (a motion
        put the object there; the start's seat is a guess); else the pad whose residual is the
        smaller. A frame whose pad is beyond :data:`FLUSH_TOLERANCE_RAD` (mid-roll, a wrong
        label) teaches nothing.

        What frames on a guessed pad teach is provisional: the first frame whose pad is
        known, if :data:`PROVISIONAL_GATE` standard deviations from it, replaces it (and the
        encoder offsets learnt with it). Set E1 pair 6 (replan, session 11): the start's frames
        took the wrong pad, 29.3 mm for the 25 mm cube, and averaged with the frames after the
        first slide the servo's second move was made with 27.5 mm; now with 25.4 mm.
        """
        flush = flush_pad(yaw_rad, theta_left_rad, theta_right_rad, self.offsets, seat if seat_known else None)
        if flush is None:
            return replace(self, frames=self.frames + 1)
        seat, quarter_turns, known = flush
        frame = (seat, x_m, y_m, yaw_rad, quarter_turns, theta_left_rad, theta_right_rad)
        est = self if known else replace(self, provisional=self.provisional or self.sum_w == 0.0)
        est, sample = est._taught(hand, *frame)
        if known and est.provisional:  # the first frame whose pad is known: the guesses give way if it disagrees
            std = math.hypot(CAMERA_STD_M / est.reference_m, est.scale_std)
            if sample.camera is not None and abs(sample.camera - est.scale) > PROVISIONAL_GATE * std:
                est, sample = SizeEstimate(self.believed, frames=est.frames)._taught(hand, *frame)
            est = replace(est, provisional=False)
        sum_w, sum_wx = FORGETTING * est.sum_w, FORGETTING * est.sum_wx
        gate = est.sum_w >= GATE_AFTER / (CAMERA_STD_M / est.reference_m) ** 2
        for value, std in ((sample.camera, CAMERA_STD_M / est.reference_m), (sample.chain, sample.chain_std)):
            if value is None or not math.isfinite(value):
                continue
            if gate and abs(value - est.scale) > GATE * math.hypot(std, est.scale_std):
                continue
            w = 1.0 / std**2
            sum_w += w
            sum_wx += w * value
        return replace(est, sum_w=sum_w, sum_wx=sum_wx, frames=est.frames + 1)

    def _taught(self, hand: HandGeometry, seat: Mode, x_m: float, y_m: float, yaw_rad: float, quarter_turns: int,
                theta_left_rad: float, theta_right_rad: float) -> tuple[SizeEstimate, SizeSample]:
        """This estimate with the sticking finger's encoder offset learnt from one frame, and the frame's sample."""
        est = self._learn_offset(seat, yaw_rad, quarter_turns, theta_left_rad, theta_right_rad)
        return est, size_sample(hand, self.believed, seat, x_m, y_m, yaw_rad, quarter_turns, theta_left_rad,
                                theta_right_rad, est.offsets)

    def _learn_offset(self, seat: Mode, yaw_rad: float, quarter_turns: int, theta_left_rad: float,
                      theta_right_rad: float) -> SizeEstimate:
        """The sticking finger's encoder offset, from the yaw the camera measures (flush on its pad)."""
        left = seat is Mode.SLIDE_RIGHT  # flush on the left pad: the left finger sticks
        encoder = theta_left_rad if left else theta_right_rad
        offset = _wrap(encoder - sticking_angle(yaw_rad, quarter_turns, encoder))
        i = 0 if left else 1
        old = self.offsets[i]
        new = offset if old is None else OFFSET_FORGETTING * old + (1.0 - OFFSET_FORGETTING) * offset
        offsets = (new, self.offsets[1]) if i == 0 else (self.offsets[0], new)
        return replace(self, offsets=offsets)


def pad_residuals(yaw_rad: float, theta_left_rad: float, theta_right_rad: float,
                  offsets: tuple[float | None, float | None] = (None, None)) -> dict[Mode, tuple[float, int]]:
    r"""By chain, how far the yaw is from flush on that chain's pad, and the label k that fits best:
    :math:`|\psi - (\theta - 90^\circ + k\,90^\circ)|` with theta the pad finger's encoder less its learnt
    offset (the left pad's finger for the slide-on-right chain, the right pad's for slide-on-left), so each
    residual is at most 45 deg.
    """
    out = {}
    for chain, encoder, offset in ((Mode.SLIDE_RIGHT, theta_left_rad, offsets[0]),
                                   (Mode.SLIDE_LEFT, theta_right_rad, offsets[1])):
        theta = encoder - (offset or 0.0)
        k = round((yaw_rad - theta + math.pi / 2.0) / (math.pi / 2.0))
        out[chain] = (abs(yaw_rad - (theta - math.pi / 2.0 + k * math.pi / 2.0)), k % 4)
    return out


def told_pad(residuals: dict[Mode, tuple[float, int]]) -> Mode | None:
    """The chain whose pad the yaw tells from ``residuals`` (:func:`pad_residuals`): its residual within
    :data:`FLUSH_TOLERANCE_RAD` and the other's :data:`YAW_SEAT_MARGIN_RAD` larger; else None."""
    (a, (ra, _)), (b, (rb, _)) = residuals.items()
    best, low, high = (a, ra, rb) if ra <= rb else (b, rb, ra)
    return best if low <= FLUSH_TOLERANCE_RAD and high - low >= YAW_SEAT_MARGIN_RAD else None


def flush_seat(yaw_rad: float, theta_left_rad: float, theta_right_rad: float,
               offsets: tuple[float | None, float | None] = (None, None),
               believed: Mode | None = None) -> tuple[Mode, int] | None:
    """(the chain, the label) of the pad the object is flush on, by the yaw and the finger encoders.

    Flush on a pad the yaw is the pad finger's angle - 90 deg + k 90 deg: the residual of
    each finger modulo 90 deg (:func:`pad_residuals`) says which pad it is where it tells
    (:func:`told_pad`). Where it does not (the fingers within a couple of degrees of parallel,
    an encoder half a degree off), the pad of the chain the servo ``believed`` the object on,
    if the yaw agrees with that finger within :data:`FLUSH_TOLERANCE_RAD` (where a motion put
    the object, the servo knows which pad it made the sticking one): in set F's 30 replan runs,
    25 of 1173 frames found the other pad's residual the smaller, wrongly, and the servo's seat
    was never wrong where the yaw did not tell after a motion. With no belief (the start's seat
    is a guess: set K pair 15's was wrong, and taking it said 29.5 mm for the 25 mm cube), the
    pad whose residual is the smaller (set E1 pair 7's first frame: the wrong one, 29.3 mm; an
    estimate from both pads, as uncertain as they disagree, was tried and left: it took set K's
    pairs 3 and 12 from the right pad's 25 mm to 23.0). None when that pad's residual is beyond
    the tolerance.
    """
    flush = flush_pad(yaw_rad, theta_left_rad, theta_right_rad, offsets, believed)
    return None if flush is None else flush[:2]


def flush_pad(yaw_rad: float, theta_left_rad: float, theta_right_rad: float,
              offsets: tuple[float | None, float | None] = (None, None),
              believed: Mode | None = None) -> tuple[Mode, int, bool] | None:
    """:func:`flush_seat`'s (chain, label), and whether that pad is known (the yaw told it, or it is the
    ``believed`` one) rather than guessed from the smaller residual."""
    residuals = pad_residuals(yaw_rad, theta_left_rad, theta_right_rad, offsets)
    known = told_pad(residuals) or believed
    pad = known or min(residuals, key=lambda chain: residuals[chain][0])
    residual, k = residuals[pad]
    return (pad, k, known is not None) if residual <= FLUSH_TOLERANCE_RAD else None


def sticking_angle(yaw_rad: float, quarter_turns: int, near_rad: float) -> float:
    """The sticking finger's angle the yaw says (psi = theta - 90 deg + k 90 deg), the branch nearest ``near_rad``."""
    theta = yaw_rad + math.pi / 2.0 - quarter_turns * math.pi / 2.0
    return near_rad + _wrap(theta - near_rad)


def size_sample(hand: HandGeometry, believed: Rectangle, seat: Mode, x_m: float, y_m: float, yaw_rad: float,
                quarter_turns: int, theta_left_rad: float, theta_right_rad: float,
                offsets: tuple[float | None, float | None] = (None, None)) -> SizeSample:
    """The scale of the object that one frame gives, from the camera alone and through the closed chain.

    Slide-on-left frames are mirrored (x -> w_p - x, angles -> pi - angle, left and right
    swapped) onto the slide-on-right formulas of the module docstring.
    """
    w_p, f_w = hand.palm_width_m, hand.finger_width_m
    along0, across0 = believed.extents(quarter_turns)
    if seat is Mode.SLIDE_RIGHT:
        cx, cy, psi, k = x_m, y_m, yaw_rad, quarter_turns
        stick_enc, other_enc, other_offset = theta_left_rad, theta_right_rad, offsets[1]
    else:
        cx, cy, psi, k = w_p - x_m, y_m, -yaw_rad, -quarter_turns
        stick_enc, other_enc = math.pi - theta_right_rad, math.pi - theta_left_rad
        other_offset = None if offsets[0] is None else -offsets[0]
        along0, across0 = believed.extents(quarter_turns)
    theta_s = sticking_angle(psi, k, stick_enc)
    m_s = (-math.sin(theta_s), math.cos(theta_s))
    e_s = (math.cos(theta_s), math.sin(theta_s))
    camera = 2.0 * (abs(m_s[0] * cx + m_s[1] * cy) - f_w) / across0
    theta_o = other_enc - (other_offset or 0.0)
    n_o = (-math.sin(theta_o), math.cos(theta_o))
    gap = abs(n_o[0] * (cx - w_p) + n_o[1] * cy) - f_w
    reach = along0 * abs(n_o[0] * e_s[0] + n_o[1] * e_s[1]) + across0 * abs(n_o[0] * m_s[0] + n_o[1] * m_s[1])
    chain = 2.0 * gap / reach if reach > 1e-9 else None
    std = (CHAIN_STD_M if other_offset is not None else CHAIN_UNCALIBRATED_STD_M) / believed.width_m
    return SizeSample(camera, chain, std)


def _wrap(angle: float) -> float:
    """``angle`` in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
