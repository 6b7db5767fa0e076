"""Shared fixtures: procedural maps (numpy), samplers, statistics helpers."""
from __future__ import annotations

import math

import numpy as np
import pytest

import adaptenv as ae


def map_directions(w: int, h: int) -> np.ndarray:
    """Unit direction of every pixel centre, H x W x 3 (the library's mapping)."""
    theta = (np.arange(h) + 0.5) / h * np.pi
    phi = np.pi * (1.0 - 2.0 * (np.arange(w) + 0.5) / w)  # u = 0.5 - phi / (2 pi)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    return np.stack([st * np.sin(phi)[None, :], np.broadcast_to(ct, (h, w)),
                     st * np.cos(phi)[None, :]], axis=-1)


def sun_sky(w: int = 64, h: int = 32, sun_dir=(0.35, 0.6, 0.72), sun_cos: float = 0.97,
            sun: float = 60.0, black_ground: bool = False) -> np.ndarray:
    """A sky gradient over a grey (or black) ground, plus a bright sun disc."""
    d = map_directions(w, h)
    up = d[..., 1]
    sky = np.where(up > 0, 0.3 + 0.7 * up, 0.0 if black_ground else 0.1)
    img = sky[..., None] * np.array([0.6, 0.8, 1.0])
    s = np.asarray(sun_dir, float)
    s /= np.linalg.norm(s)
    img[(d @ s) > sun_cos] = sun
    return img.astype(np.float32)


def luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb[..., 0] * 0.2126 + rgb[..., 1] * 0.7152 + rgb[..., 2] * 0.0722


def chi2_z(observed: np.ndarray, expected: np.ndarray, min_expected: float = 5.0) -> float:
    """Chi-square statistic as a Wilson-Hilferty z-score (bins with small
    expectation merged into one); |z| < ~4 is consistent."""
    observed = np.asarray(observed, float).ravel()
    expected = np.asarray(expected, float).ravel()
    assert observed.sum() == pytest.approx(expected.sum(), rel=1e-6)
    small = expected < min_expected
    o = np.append(observed[~small], observed[small].sum())
    e = np.append(expected[~small], expected[small].sum())
    keep = e > 0
    assert np.all(o[~keep] == 0), "samples in bins of probability 0"
    o, e = o[keep], e[keep]
    x2 = float(np.sum((o - e) ** 2 / e))
    k = len(e) - 1
    return ((x2 / k) ** (1 / 3) - (1 - 2 / (9 * k))) / math.sqrt(2 / (9 * k))


def uniforms(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((n, 2), dtype=np.float32)


@pytest.fixture(scope="module")
def sky_image() -> np.ndarray:
    return sun_sky()


@pytest.fixture(scope="module")
def sky_map(sky_image) -> ae.EnvMap:
    return ae.EnvMap(sky_image)


@pytest.fixture(scope="module")
def sky_sampler(sky_map) -> ae.Sampler:
    return ae.Sampler(sky_map)
