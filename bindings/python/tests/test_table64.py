"""Sampler(table_bits=64): the C default, info, the distribution (chi-square),
pdf consistency, batch == single calls, refused widths, and the precision a
tile holding a 1e8 sun and dark sky gains over 32-bit entries."""
from __future__ import annotations

import numpy as np
import pytest

import adaptenv as ae
from adaptenv import sampler as ae_sampler
from conftest import chi2_z, sun_sky, uniforms


def test_default_is_the_c_default():
    assert ae.SAMPLER_DEFAULTS["table_bits"] == 32
    s = ae.Sampler(ae.EnvMap(sun_sky(64, 32)), tile_rows=4, tile_cols=8)
    assert s.info.table_bits == 32


@pytest.mark.parametrize("bits", [1, 16, 33, 63, 128])
def test_other_widths_are_refused(bits):
    with pytest.raises(ae.InvalidArgumentError, match="table_bits"):
        ae.Sampler(ae.EnvMap(sun_sky(64, 32)), table_bits=bits)
    # 0 means 32, as in C (a zeroed struct of an older caller)
    assert ae.Sampler(ae.EnvMap(sun_sky(64, 32)), table_bits=0).info.table_bits == 32


def test_info_bytes():
    m = ae.EnvMap(sun_sky(64, 32))
    s32 = ae.Sampler(m, tile_rows=4, tile_cols=8)
    s64 = ae.Sampler(m, tile_rows=4, tile_cols=8, table_bits=64)
    assert s64.info.table_bits == 64
    # 8 B per pixel and per tile row instead of 4 (every tile has energy here)
    assert s32.info.table_bytes == 4 * (64 * 32 + 32 * 8)
    assert s64.info.table_bytes == 8 * (64 * 32 + 32 * 8)
    # tile units saturate; the rect call gives the 64-bit total
    t = s64.tile_info(5)
    assert t.units == 2**32 - 1
    assert s64.tile_rect_units(5, tuple(t.rect)) > 2**32


def test_distribution_and_pdf():
    m = ae.EnvMap(sun_sky(64, 32, sun=1e6))
    s = ae.Sampler(m, tile_rows=4, tile_cols=8, table_bits=64)
    n = 200_000
    smp = s.sample(uniforms(n, 21))
    np.testing.assert_array_equal(s.pdf(smp["direction"]), smp["pdf"])
    assert np.all(smp["pdf"] > 0)
    p = s.pixel_probabilities()
    assert p.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all((p > 0) == (m.weights() > 0))
    counts = np.bincount(smp["pixel_y"].astype(np.int64) * 64 + smp["pixel_x"], minlength=64 * 32)
    z = chi2_z(counts, p.reshape(-1) * n)
    assert abs(z) < 4.5, f"chi-square z = {z:.2f}"
    # batch (scalar kernels on 64-bit tables, whatever the ISA) == single calls
    u = uniforms(3_000, 22)
    single = ae_sampler.sample_loop(ae.lib.ae_sampler_sample, (s._h(),), u)
    isas = [i for i in ae.Isa if ae.isa_supported(i)] if ae.HAS_BATCH else [None]
    for isa in isas:
        batch = s.sample(u, isa=isa) if isa is not None else s.sample(u)
        for f in ("direction", "pdf", "tile", "pixel_x", "pixel_y"):
            np.testing.assert_array_equal(batch[f], single[f])


def test_precision_with_a_1e8_sun_in_a_tile():
    """One 32x32-pixel tile of dark sky (0.5-1.5) with a 1e8 sun: in-tile
    probabilities against exact double weights."""
    rng = np.random.default_rng(5)
    img = (0.5 + rng.random((64, 128), dtype=np.float32)).astype(np.float32)
    img[40:42, 20:22] = 1e8
    m = ae.EnvMap(img)
    w = m.weights().astype(np.float64)
    errs = {}
    for bits in (32, 64):
        s = ae.Sampler(m, tile_rows=2, tile_cols=4, table_bits=bits)
        t = s.tile_info(4)  # rows 32-63, columns 0-31: holds the sun
        r = t.rect
        p = s.pixel_probabilities()[r.y0:r.y1, r.x0:r.x1] / t.probability
        exact = w[r.y0:r.y1, r.x0:r.x1] / w[r.y0:r.y1, r.x0:r.x1].sum()
        errs[bits] = float(np.max(np.abs(p - exact) / exact))
    # 32-bit: a sky pixel holds 0.3 (near the pole) to 11 units of 2^32, so
    # rounding shows; 64-bit: 51-bit fixed point below 2^27 above the sun,
    # >= 1e5 units per sky pixel.
    assert errs[32] > 1e-2
    assert errs[64] < 2e-5
    assert errs[64] * 1e4 < errs[32]
