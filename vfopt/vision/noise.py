r"""The camera sensor's noise: seeded, nearly Gaussian, added to a uint8 frame with saturation.

A frame's grey level g (an integer, 0..255) becomes

.. math::

    g' = \min(255, \max(0, g + \lfloor \sigma z + 1/2 \rfloor)), \qquad
    z = \Phi^{-1}\left(\frac{k + 1/2}{65536}\right),

with k uniform on 0..65535 (16 random bits from the generator), independently for each pixel,
Phi the standard normal's CDF and sigma ``noise_std`` in grey levels. So z is a **quantised
standard normal** of 65,536 equally likely levels, the midpoint quantiles of 65,536 bins of
equal probability (inverse-CDF sampling from a table, :func:`normal_levels`). How it differs
from an exact normal:

- the tails are cut: |z| <= Phi^-1(1 - 2^-17) = 4.3249 (an exact normal goes beyond with
  probability 1.5e-5, about 5 of a frame's 307,200 pixels);
- its variance is 1 - 2.0e-5, its fourth moment 2.9991 (a normal's: 1, 3); it is exactly
  symmetric (level 65535 - k is minus level k), so its mean is 0;
- z takes 65,536 values, not a continuum: below |z| = 3 neighbouring levels are at most
  0.0035 apart (0.007 grey levels at sigma = 2), far finer than the rounding to whole grey
  levels that follows.

The rounding to whole levels (round half up) and the clipping to 0..255 are those of any
8-bit sensor (the renderer rounded the same way before): the added integer noise has standard
deviation sqrt(sigma^2 + 1/12) to within 0.01 % for sigma >= 1 (2.0207 at sigma = 2), mean 0
away from the clipping.

Why a table: drawing a frame's 307,200 standard normals (the Box-Muller transform of float32
uniforms the renderer used before) and the float arithmetic around them took 1.95 ms of CPU a
frame; 16 random bits a pixel and one table look-up of the whole integer offset
``floor(sigma z + 1/2)`` (:func:`grey_offsets`) take 0.77 ms (``benchmarks/gym.py``, its
frames section, 2026-12-17 at load 4). The draw is seeded like everything else: the same
generator state gives the same frame on every platform (the bits are read little-endian).
"""

from __future__ import annotations

import functools
from statistics import NormalDist

import numpy as np

LEVELS = 65_536
"""Equally likely levels of the quantised normal: 16 random bits a pixel."""


@functools.lru_cache(maxsize=1)
def normal_levels() -> np.ndarray:
    r"""The quantised standard normal's levels, ``Phi^-1((k + 1/2) / 65536)``, k = 0..65535 (float64, read-only).

    Increasing and exactly antisymmetric (the upper half is minus the lower half reversed);
    computed once (``statistics.NormalDist.inv_cdf``, about 15 ms) and cached.
    """
    inv_cdf = NormalDist().inv_cdf
    lower = np.array([inv_cdf((k + 0.5) / LEVELS) for k in range(LEVELS // 2)])
    levels = np.concatenate([lower, -lower[::-1]])
    levels.setflags(write=False)
    return levels


@functools.lru_cache(maxsize=16)
def grey_offsets(noise_std: float) -> np.ndarray:
    """The integer grey-level offset of each level, ``floor(noise_std * z + 1/2)`` (int16, read-only, cached).

    Offsets beyond +-255 are cut to +-255: the clipping to 0..255 gives the same frame.
    """
    offsets = np.clip(np.floor(noise_std * normal_levels() + 0.5), -255.0, 255.0).astype(np.int16)
    offsets.setflags(write=False)
    return offsets


def level_indices(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` independent uniform level indices (uint16), 16 bits each of ``ceil(n / 4)`` 64-bit draws of ``rng``.

    The draws are ``rng.integers(0, 2**64, dtype=np.uint64)`` (the generator's raw 64-bit
    words, for any bit generator), read as little-endian 16-bit words.
    """
    words = rng.integers(0, 1 << 64, (n + 3) // 4, dtype=np.uint64)
    return words.astype("<u8", copy=False).view("<u2")[:n]


def add_noise(image: np.ndarray, noise_std: float, rng: np.random.Generator,
              work: np.ndarray | None = None) -> np.ndarray:
    """A new uint8 frame: ``image`` (uint8) with the sensor noise of standard deviation ``noise_std`` (see the module).

    ``work`` (int16, the image's shape, or None: allocated) is written over; a renderer
    keeps one across frames. The same frame either way.
    """
    if image.dtype != np.uint8:
        raise ValueError(f"expected a uint8 image, found {image.dtype}")
    if work is None:
        work = np.empty(image.shape, dtype=np.int16)
    elif work.dtype != np.int16 or work.shape != image.shape:
        raise ValueError(f"expected work int16 of shape {image.shape}, found {work.dtype} {work.shape}")
    indices = level_indices(rng, image.size).reshape(image.shape)
    np.take(grey_offsets(float(noise_std)), indices, out=work)
    np.add(work, image, out=work)
    np.clip(work, 0, 255, out=work)
    frame = np.empty(image.shape, dtype=np.uint8)
    np.copyto(frame, work, casting="unsafe")
    return frame
