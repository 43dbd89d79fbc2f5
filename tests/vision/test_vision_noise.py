"""The sensor noise (vfopt/vision/noise.py): its distribution, seeding, saturation and buffers."""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np
import pytest

from vfopt.vision.noise import LEVELS, add_noise, grey_offsets, level_indices, normal_levels

N = 1_000_000  # pixels of the statistical tests: a 1000 x 1000 flat image


def test_the_levels_are_the_normal_quantiles_at_the_bin_midpoints() -> None:
    z = normal_levels()
    assert z.shape == (LEVELS,) and z.dtype == np.float64 and not z.flags.writeable
    assert np.all(np.diff(z) > 0) and np.array_equal(z, -z[::-1])
    cdf = NormalDist().cdf
    for k in (0, 1, 17, 1000, 32767, 40000, 65535):
        assert cdf(float(z[k])) == pytest.approx((k + 0.5) / LEVELS, rel=1e-9, abs=1e-15)
    assert float(z.max()) == pytest.approx(4.3249, abs=1e-4)  # the tails are cut there
    assert float(z.mean()) == 0.0
    assert float(z.std()) == pytest.approx(1.0, abs=3e-5)
    assert float(np.mean(z**4)) == pytest.approx(3.0, abs=1e-3)  # a normal's fourth moment


@pytest.mark.parametrize("sigma", [2.0, 3.7])
def test_the_noise_has_the_stated_std_zero_mean_and_the_rounded_normals_histogram(sigma: float) -> None:
    flat = np.full((1000, N // 1000), 128, dtype=np.uint8)  # far from the clipping: |offset| <= 4.33 sigma + 1
    d = add_noise(flat, sigma, np.random.default_rng(11)).astype(float) - 128.0
    std = math.sqrt(sigma**2 + 1.0 / 12.0)  # a normal's, rounded to whole grey levels
    assert abs(float(d.mean())) < 5.0 * std / math.sqrt(N)
    assert float(d.std()) == pytest.approx(std, rel=0.003)  # 0.07 % is one standard error
    assert float(np.mean(d**4)) / float(d.var()) ** 2 == pytest.approx(3.0, abs=0.03)
    # Each offset k as often as an exact normal rounds to k, within 5 standard errors.
    values, counts = np.unique(d, return_counts=True)
    normal = NormalDist(0.0, sigma)
    for k, count in zip(values, counts):
        p = normal.cdf(k + 0.5) - normal.cdf(k - 0.5)
        assert abs(count - N * p) < 5.0 * math.sqrt(N * p) + 2.0, (k, count, N * p)
    assert float(np.abs(d).max()) <= math.floor(4.3249 * sigma + 0.5)


def test_the_same_seed_gives_the_same_frame_and_another_seed_another() -> None:
    image = np.random.default_rng(0).integers(0, 256, (48, 64), dtype=np.uint8)
    a = add_noise(image, 2.0, np.random.default_rng(5))
    b = add_noise(image, 2.0, np.random.default_rng(5))
    c = add_noise(image, 2.0, np.random.default_rng(6))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.count_nonzero(a != c) > image.size // 2  # independent draws, not one shifted pixel
    gen = np.random.default_rng(5)
    first, second = add_noise(image, 2.0, gen), add_noise(image, 2.0, gen)
    assert np.array_equal(first, a) and not np.array_equal(second, a)  # the generator moves on


def test_levels_come_from_the_generators_64_bit_words_little_endian() -> None:
    words = np.random.default_rng(3).integers(0, 1 << 64, 3, dtype=np.uint64)
    expected = [(int(w) >> (16 * j)) & 0xFFFF for w in words for j in range(4)]
    got = level_indices(np.random.default_rng(3), 10)
    assert got.dtype == np.dtype("<u2") and got.tolist() == expected[:10]


def test_the_noise_saturates_instead_of_wrapping() -> None:
    bright, dark = np.full((500, 200), 250, np.uint8), np.full((500, 200), 3, np.uint8)
    up = add_noise(bright, 10.0, np.random.default_rng(1)).astype(int)
    down = add_noise(dark, 10.0, np.random.default_rng(1)).astype(int)
    assert up.min() >= 250 - 44 and down.max() <= 3 + 44  # no level wrapped around 0/255
    p = 1.0 - NormalDist(0.0, 10.0).cdf(4.5)  # 250 + offset >= 255: offset >= 5, 10 z + 1/2 >= 5
    assert float(np.mean(up == 255)) == pytest.approx(p, abs=0.01)
    offsets = np.take(grey_offsets(10.0), level_indices(np.random.default_rng(1), bright.size)).reshape(bright.shape)
    assert np.array_equal(up, np.minimum(250 + offsets, 255)) and np.array_equal(down, np.maximum(3 + offsets, 0))


def test_large_sigmas_give_offsets_cut_at_255_with_the_same_frames() -> None:
    offsets = grey_offsets(200.0)
    assert offsets.dtype == np.int16 and offsets.min() == -255 and offsets.max() == 255 and not offsets.flags.writeable
    image = np.array([[0, 128, 255]] * 1000, dtype=np.uint8)
    frame = add_noise(image, 200.0, np.random.default_rng(2))
    exact = np.floor(200.0 * normal_levels()[level_indices(np.random.default_rng(2), image.size)] + 0.5)
    assert np.array_equal(frame, np.clip(image + exact.reshape(image.shape), 0, 255))


def test_a_work_buffer_gives_the_same_frame_and_bad_input_says_what_was_expected() -> None:
    image = np.random.default_rng(0).integers(0, 256, (30, 40), dtype=np.uint8)
    work = np.full(image.shape, -1, np.int16)
    a = add_noise(image, 3.0, np.random.default_rng(9), work=work)
    assert np.array_equal(a, add_noise(image, 3.0, np.random.default_rng(9)))
    assert a.dtype == np.uint8 and not np.shares_memory(a, work) and not np.shares_memory(a, image)
    with pytest.raises(ValueError, match=r"^expected work int16 of shape \(30, 40\), found float32 \(30, 40\)$"):
        add_noise(image, 3.0, np.random.default_rng(9), work=np.zeros(image.shape, np.float32))
    with pytest.raises(ValueError, match=r"^expected a uint8 image, found float64$"):
        add_noise(image.astype(float), 3.0, np.random.default_rng(9))
