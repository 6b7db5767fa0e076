"""Sampler: the distribution on the sphere (chi-square), pdf consistency,
unbiasedness, the batch path against the single calls, refused input."""
from __future__ import annotations

import math

import numpy as np
import pytest

import adaptenv as ae
from adaptenv import sampler as ae_sampler
from conftest import chi2_z, luminance, map_directions, sun_sky, uniforms


def map_coords(d: np.ndarray, w: int, h: int):
    """Continuous map coordinates (u * W, and the fraction of the row band in
    cos(theta)) of unit directions, computed here independently of the library."""
    u = (0.5 - np.arctan2(d[:, 0], d[:, 2]) / (2 * np.pi)) * w
    theta = np.arccos(np.clip(d[:, 1], -1, 1))
    row = np.minimum((theta / np.pi * h).astype(int), h - 1)
    c0, c1 = np.cos(np.pi * row / h), np.cos(np.pi * (row + 1) / h)
    return u, row, (c0 - d[:, 1]) / (c0 - c1)


def test_defaults_and_info(sky_sampler):
    assert ae.SAMPLER_DEFAULTS["tile_rows"] == 0  # 0: the library's default tiling
    info = sky_sampler.info
    assert (info.tile_rows, info.tile_cols) == (ae.lib.AE_DEFAULT_TILE_ROWS, ae.lib.AE_DEFAULT_TILE_COLS)
    assert sky_sampler.num_tiles == info.tile_rows * info.tile_cols
    tp = sky_sampler.tile_probabilities()
    assert tp.sum() == pytest.approx(1.0, abs=1e-12)
    t = sky_sampler.tile_info(0)
    assert isinstance(t.rect, ae.Rect) and t.rect.x0 == 0 and t.units > 0
    s = ae.Sampler(sky_sampler.envmap, tile_rows=4, tile_cols=8, num_threads=1)
    assert s.num_tiles == 32 and "4x8" in repr(s)


def test_chi_square_on_the_sphere(sky_map, sky_sampler):
    """Samples binned by their directions alone (each pixel split 2 x 2 in phi and
    cos(theta), where the density is uniform) against the exact probabilities."""
    h, w = sky_map.shape
    n = 200_000
    s = sky_sampler.sample(uniforms(n, 11))
    d = s["direction"].astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-6)
    u, row, fc = map_coords(d, w, h)
    col = np.minimum(u.astype(int), w - 1)
    sub = (np.minimum((u - col) * 2, 1.999).astype(int) * 2 + np.minimum(fc * 2, 1.999).astype(int))
    counts = np.bincount(((row * w + col) * 4 + sub), minlength=w * h * 4)
    p = sky_sampler.pixel_probabilities()
    assert p.sum() == pytest.approx(1.0, abs=1e-9)
    expected = np.repeat(p.reshape(-1), 4) / 4 * n
    z = chi2_z(counts, expected)
    assert abs(z) < 4.5, f"chi-square z = {z:.2f}"
    # the reported pixel is the one the direction lies in
    x, y = sky_map.direction_to_pixel(s["direction"])
    np.testing.assert_array_equal(x, s["pixel_x"])
    np.testing.assert_array_equal(y, s["pixel_y"])


def test_pdf_consistency(sky_map, sky_sampler):
    s = sky_sampler.sample(uniforms(20_000, 12))
    # bit for bit, with the field view passed as is (strided, no copy)
    np.testing.assert_array_equal(sky_sampler.pdf(s["direction"]), s["pdf"])
    np.testing.assert_array_equal(sky_sampler.pdf(s["direction"].astype(np.float64)), s["pdf"])
    # pdf = P(pixel) / Omega(row)
    p = sky_sampler.pixel_probability(s["pixel_x"], s["pixel_y"])
    omega = sky_map.row_solid_angle(s["pixel_y"])
    np.testing.assert_allclose(s["pdf"], p / omega, rtol=1e-6)
    # the tile reported contains the pixel
    for t in np.unique(s["tile"])[:20]:
        r = sky_sampler.tile_info(int(t)).rect
        sel = s["tile"] == t
        assert np.all((s["pixel_x"][sel] >= r.x0) & (s["pixel_x"][sel] < r.x1))
        assert np.all((s["pixel_y"][sel] >= r.y0) & (s["pixel_y"][sel] < r.y1))


def test_pdf_integrates_to_one_and_is_positive_where_light_is():
    img = sun_sky(64, 32, black_ground=True)
    m = ae.EnvMap(img)
    s = ae.Sampler(m)
    h, w = m.shape
    pdf = s.pdf(map_directions(w, h)).reshape(h, w)
    weights = m.weights()
    assert np.all((pdf > 0) == (weights > 0)), "pdf > 0 exactly where the weight is > 0"
    omega = m.row_solid_angle(np.arange(h))[:, None]
    assert float((pdf * omega).sum()) == pytest.approx(1.0, abs=1e-5)
    samples = s.sample(uniforms(50_000, 3))
    assert np.all(samples["direction"][:, 1] >= -1e-6), "no sample below the black horizon"


def test_unbiased_estimates(sky_image, sky_map, sky_sampler):
    """E[f / pdf] equals the exact integral for f = L and f = L * max(0, cos)."""
    h, w = sky_map.shape
    n = 100_000
    s = sky_sampler.sample(uniforms(n, 13))
    y = luminance(sky_map.eval(s["direction"]).astype(np.float64))
    est = y / s["pdf"]
    assert est.mean() == pytest.approx(sky_map.info.total_weight, rel=1e-3)
    cos = np.maximum(s["direction"][:, 1].astype(np.float64), 0)
    est2 = y * cos / s["pdf"]
    c = np.maximum(np.cos(np.pi * np.arange(h + 1) / h), 0)
    row_cos_integral = (2 * np.pi / w) * (c[:-1] ** 2 - c[1:] ** 2) / 2
    exact = float((luminance(sky_image.astype(np.float64)) * row_cos_integral[:, None]).sum())
    sigma = est2.std() / math.sqrt(n)
    assert abs(est2.mean() - exact) < 4.5 * sigma + 1e-6 * exact


def test_batch_matches_single_calls(sky_sampler):
    u = uniforms(5_000, 14)
    batch = sky_sampler.sample(u)
    single = ae_sampler.sample_loop(ae.lib.ae_sampler_sample, (sky_sampler._h(),), u)
    for f in ("pdf", "tile", "pixel_x", "pixel_y"):
        np.testing.assert_array_equal(batch[f], single[f])
    # batch.h: each direction component within 1 ulp, or 2^-44 absolute when that small
    diff = np.abs(batch["direction"].astype(np.float64) - single["direction"])
    bound = np.maximum(np.spacing(np.abs(single["direction"])), 2.0 ** -44)
    assert np.all(diff <= bound)
    if ae.HAS_BATCH:
        for isa in ae.Isa:
            if ae.isa_supported(isa):
                other = sky_sampler.sample(u, isa=isa)
                np.testing.assert_array_equal(other["pdf"], batch["pdf"])
                np.testing.assert_array_equal(other["pixel_x"], batch["pixel_x"])
                np.testing.assert_array_equal(sky_sampler.pdf(other["direction"], isa=isa), other["pdf"])
        assert ae.batch_isa() != ae.Isa.AUTO


def test_shapes_and_layouts(sky_sampler):
    u = uniforms(24, 15)
    flat = sky_sampler.sample(u)
    grid = sky_sampler.sample(u.reshape(2, 3, 4, 2))
    assert grid.shape == (2, 3, 4) and grid.dtype == ae.SAMPLE_DTYPE
    np.testing.assert_array_equal(grid.reshape(-1)["pdf"], flat["pdf"])
    one = sky_sampler.sample(u[0])
    assert one.shape == () and one["pdf"] == flat["pdf"][0]
    # strided inputs: every other row, swapped-column views, Fortran order, float64, lists
    np.testing.assert_array_equal(sky_sampler.sample(u[::2])["pdf"], flat["pdf"][::2])
    np.testing.assert_array_equal(sky_sampler.sample(np.asfortranarray(u))["pdf"], flat["pdf"])
    np.testing.assert_array_equal(sky_sampler.sample(u[:, ::-1][:, ::-1])["pdf"], flat["pdf"])
    np.testing.assert_array_equal(sky_sampler.sample(u.tolist())["pdf"], flat["pdf"])
    assert sky_sampler.sample(np.zeros((0, 2), np.float32)).shape == (0,)
    assert sky_sampler.pdf(np.zeros((0, 3), np.float32)).shape == (0,)
    # u = 1 is the largest float below 1; u = (0, 0) the first pixel with q > 0
    a = sky_sampler.sample([[1.0, 1.0], [np.nextafter(np.float32(1), np.float32(0))] * 2])
    assert a["pixel_x"][0] == a["pixel_x"][1] and a["pdf"][0] == a["pdf"][1]


def test_tile_and_rect_sampling(sky_map, sky_sampler):
    h, w = sky_map.shape
    t = int(np.argmax(sky_sampler.tile_probabilities()))
    r = sky_sampler.tile_info(t).rect
    s = sky_sampler.sample_tile(t, uniforms(2000, 16))
    assert np.all(s["tile"] == t)
    assert np.all((s["pixel_x"] >= r.x0) & (s["pixel_x"] < r.x1))
    rect = ae.Rect(3, 2, 40, 20)
    s = sky_sampler.sample_rect(rect, uniforms(5000, 17))
    assert np.all((s["pixel_x"] >= 3) & (s["pixel_x"] < 40) & (s["pixel_y"] >= 2) & (s["pixel_y"] < 20))
    weights = sky_map.weights()
    assert sky_sampler.rect_weight(rect) == pytest.approx(weights[2:20, 3:40].sum(), rel=1e-5)
    assert sky_sampler.rect_weight((0, 0, w, h)) == pytest.approx(weights.sum(), rel=1e-6)
    assert sky_sampler.tile_rect_units(t, (0, 0, w, h)) == sky_sampler.tile_info(t).units
    # restricted pdf: P(pixel) / rect probability / Omega
    p = sky_sampler.pixel_probability(s["pixel_x"], s["pixel_y"]) / sky_map.row_solid_angle(s["pixel_y"])
    ratio = s["pdf"] / p
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-5)


def test_bad_input_raises(sky_sampler):
    for bad in ([[1.5, 0.5]], [[-0.1, 0.5]], [[0.5, np.nan]]):
        with pytest.raises(ae.OutOfRangeError) as e:
            sky_sampler.sample(bad)
        assert e.value.status == ae.Status.OUT_OF_RANGE and e.value.message
    with pytest.raises(ae.InvalidArgumentError):
        sky_sampler.sample(np.zeros((4, 3), np.float32))
    with pytest.raises(ae.InvalidArgumentError):
        sky_sampler.pdf([[0.0, 0.0, 0.0]])
    with pytest.raises(ae.InvalidArgumentError):
        sky_sampler.pdf([[np.inf, 0.0, 1.0]])
    with pytest.raises(ae.AdaptenvError):
        sky_sampler.tile_info(sky_sampler.num_tiles)
    with pytest.raises(ae.OutOfRangeError):
        sky_sampler.tile_info(-1)
    with pytest.raises(ae.OutOfRangeError):
        sky_sampler.sample_rect((10, 10, 5, 20), [[0.5, 0.5]])
    with pytest.raises(ae.OutOfRangeError):
        sky_sampler.sample_rect((0, 0, 65, 20), [[0.5, 0.5]])
    with pytest.raises(ae.InvalidArgumentError):
        sky_sampler.sample_rect((0, 0, 5), [[0.5, 0.5]])
    with pytest.raises(ae.InvalidArgumentError):
        ae.Sampler(sky_sampler.envmap, tile_rows=33)
    with pytest.raises(TypeError):
        ae.Sampler(np.zeros((4, 8, 3)))
    if ae.HAS_BATCH:
        with pytest.raises(ae.InvalidArgumentError):
            sky_sampler.sample([[0.5, 0.5]], isa="mmx")


def test_zero_energy_tile():
    img = sun_sky(64, 32, black_ground=True)
    s = ae.Sampler(ae.EnvMap(img))
    dark = [t for t in range(s.num_tiles) if s.tile_info(t).energy == 0]
    assert dark and s.info.tiles_skipped == len(dark)
    with pytest.raises(ae.ZeroEnergyError):
        s.sample_tile(dark[0], [[0.5, 0.5]])
    with pytest.raises(ae.ZeroEnergyError):
        s.sample_rect((0, 20, 64, 32), [[0.5, 0.5]])


def test_constant_map():
    m = ae.EnvMap(np.full((16, 32, 3), 0.5, np.float32))
    s = ae.Sampler(m)
    assert m.info.is_constant and s.info.table_skipped
    x = s.sample(uniforms(1000, 18))
    np.testing.assert_allclose(x["pdf"], 1 / (4 * np.pi), rtol=1e-5)
