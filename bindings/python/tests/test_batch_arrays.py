"""numpy arrays in and out of every batch call without copies where the
layout allows (inputs read in place, results written by C into the returned
array or a caller's ``out=``), the ``isa=`` option of the light grid's batch
calls, Sampler(isa=...), and the small API pieces (isa_name,
report_error)."""
from __future__ import annotations

import numpy as np
import pytest

import adaptenv as ae
from adaptenv import sampler as ae_sampler
from conftest import sun_sky, uniforms
from test_light_grid import CELLS_X, CELLS_Y, learn

pytestmark = pytest.mark.skipif(not ae.HAS_BATCH, reason="library without batch.h")


@pytest.fixture(scope="module")
def grid(sky_sampler) -> ae.LightGrid:
    g = ae.LightGrid(sky_sampler, cells_x=CELLS_X, cells_y=CELLS_Y, num_threads=2)
    learn(g, cells=range(8, 16), points=20)
    g.commit()
    return g


def isas():
    return [i for i in ae.Isa if ae.isa_supported(i)]


def test_inputs_are_read_in_place(sky_sampler):
    """The views handed to C share memory with the caller's arrays: float32
    (N, 2) / (N, 3) arrays, strided rows and the ``direction`` field of a
    sample array; only other dtypes or unusable strides are copied."""
    u = uniforms(100, 1)
    s = sky_sampler.sample(u)
    for arr, width in ((u, 2), (u[::3], 2), (s["direction"], 3), (s["direction"][::2], 3),
                       (u.reshape(10, 10, 2), 2)):
        flat, _, _ = ae_sampler._strided_rows(arr, width, "x")
        assert np.shares_memory(flat, arr), arr.strides
    flat, _, _ = ae_sampler._strided_rows(u.astype(np.float64), 2, "u")
    assert flat.dtype == np.float32  # converted: a copy is unavoidable
    # A field view is one strided run that C can write into.
    run = ae_sampler.flat_run(s["pdf"])
    assert run is not None and np.shares_memory(run[0], s) and run[1] == ae.SAMPLE_DTYPE.itemsize // 4


def test_sampler_writes_into_out(sky_sampler):
    u = uniforms(2000, 2)
    ref = sky_sampler.sample(u)
    out = np.zeros(2000, ae.SAMPLE_DTYPE)
    got = sky_sampler.sample(u, out=out)
    assert got is out and np.shares_memory(got, out)
    np.testing.assert_array_equal(out, ref)
    # strided outputs: every other element of a larger array, and the pdf
    # field view of a sample array
    big = np.zeros(4000, ae.SAMPLE_DTYPE)
    assert sky_sampler.sample(u, out=big[::2]).base is big
    np.testing.assert_array_equal(big[::2], ref)
    assert np.all(big[1::2]["pdf"] == 0), "nothing written between the strided elements"
    pdf = np.zeros(2000, np.float32)
    assert sky_sampler.pdf(ref["direction"], out=pdf) is pdf
    np.testing.assert_array_equal(pdf, ref["pdf"])
    other = np.zeros(2000, ae.SAMPLE_DTYPE)
    view = other["pdf"]
    assert sky_sampler.pdf(ref["direction"], out=view) is view
    np.testing.assert_array_equal(other["pdf"], ref["pdf"])
    # shaped outputs
    o = np.empty((20, 100), ae.SAMPLE_DTYPE)
    sky_sampler.sample(u.reshape(20, 100, 2), out=o)
    np.testing.assert_array_equal(o.reshape(-1), ref)


def test_bad_out_arrays(sky_sampler):
    u = uniforms(10, 3)
    bad = [np.zeros(10, np.float32), np.zeros(9, ae.SAMPLE_DTYPE), [0] * 10,
           np.zeros((2, 10), ae.SAMPLE_DTYPE)[:, 0]]
    ro = np.zeros(10, ae.SAMPLE_DTYPE)
    ro.flags.writeable = False
    bad.append(ro)
    for out in bad:
        with pytest.raises(ae.InvalidArgumentError):
            sky_sampler.sample(u, out=out)
    # right dtype and shape, but no single strided run: refused, not copied
    with pytest.raises(ae.InvalidArgumentError, match="in place"):
        sky_sampler.sample(u.reshape(2, 5, 2), out=np.zeros((2, 10), ae.SAMPLE_DTYPE)[:, :5])
    d = sky_sampler.sample(u)["direction"]
    for out in (np.zeros(10, np.float64), np.zeros(10, ">f4"), np.zeros((10, 2), np.float32)[::-1, 0]):
        with pytest.raises(ae.InvalidArgumentError):
            sky_sampler.pdf(d, out=out)
    # a failing call writes nothing into out
    out = np.zeros(10, ae.SAMPLE_DTYPE)
    with pytest.raises(ae.OutOfRangeError):
        sky_sampler.sample(np.vstack([u[:9], [[2.0, 0.5]]]), out=out)
    assert np.all(out == np.zeros(1, ae.SAMPLE_DTYPE))


def test_light_grid_writes_into_out(grid):
    rng = np.random.default_rng(4)
    u = rng.random((3000, 2), dtype=np.float32)
    cells = rng.integers(0, grid.num_cells, 3000).astype(np.uint32)
    ref = grid.sample(cells, u)
    out = np.empty(3000, ae.SAMPLE_DTYPE)
    assert grid.sample(cells, u, out=out) is out
    np.testing.assert_array_equal(out, ref)
    # strided cells and u (every other row) against the contiguous call
    big_cells, big_u = np.repeat(cells, 2), np.repeat(u, 2, axis=0)
    np.testing.assert_array_equal(grid.sample(big_cells[::2], big_u[::2]), ref)
    pdf = np.empty(3000, np.float32)
    assert grid.pdf(cells, ref["direction"], out=pdf) is pdf
    np.testing.assert_array_equal(pdf, ref["pdf"])
    view = out["pdf"]
    view[:] = 0
    assert grid.pdf(cells, ref["direction"], out=view) is view
    np.testing.assert_array_equal(out["pdf"], ref["pdf"])
    pts = rng.normal(size=(500, 3)).astype(np.float32)
    c_out = np.empty(500, np.uint32)
    assert grid.cell_of_point(pts, out=c_out) is c_out
    assert all(grid.cell_of_point(pts[i]) == c_out[i] for i in range(0, 500, 7))
    d_out = np.zeros((500, 2), np.uint32)
    grid.cell_of_direction(pts, out=d_out[:, 1])
    assert np.all(d_out[:, 0] == 0)
    assert all(grid.cell_of_direction(pts[i]) == d_out[i, 1] for i in range(0, 500, 7))
    one = np.empty((), ae.SAMPLE_DTYPE)
    assert grid.sample(int(cells[0]), u[0], out=one) is one
    assert one == ref[0]
    with pytest.raises(ae.InvalidArgumentError):
        grid.sample(cells, u, out=np.empty(2999, ae.SAMPLE_DTYPE))
    with pytest.raises(ae.InvalidArgumentError):
        grid.cell_of_point(pts, out=np.empty(500, np.int64))


def test_light_grid_isa_option(grid):
    u = uniforms(2000, 5)
    cells = (np.arange(2000) % grid.num_cells).astype(np.uint32)
    ref = grid.sample(cells, u, isa=ae.Isa.SCALAR)
    pts = np.random.default_rng(6).normal(size=(300, 3)).astype(np.float32)
    ref_cells = grid.cell_of_point(pts, isa="scalar")
    for isa in isas():
        s = grid.sample(cells, u, isa=isa)
        for f in ("pdf", "tile", "pixel_x", "pixel_y"):
            np.testing.assert_array_equal(s[f], ref[f])
        np.testing.assert_array_equal(grid.pdf(cells, s["direction"], isa=isa), s["pdf"])
        np.testing.assert_array_equal(grid.cell_of_point(pts, isa=isa), ref_cells)
        np.testing.assert_array_equal(grid.cell_of_direction(pts, isa=isa),
                                      grid.cell_of_direction(pts, isa=ae.Isa.SCALAR))
    with pytest.raises(ae.InvalidArgumentError):
        grid.sample(cells, u, isa="mmx")
    for isa in ae.Isa:
        if not ae.isa_supported(isa):
            with pytest.raises(ae.UnsupportedError):
                grid.sample(cells, u, isa=isa)


def test_sampler_isa_gives_identical_tables():
    m = ae.EnvMap(sun_sky(64, 32))
    ref = ae.Sampler(m, tile_rows=4, tile_cols=8)
    u = uniforms(2000, 7)
    ref_s = ae_sampler.sample_loop(ae.lib.ae_sampler_sample, (ref._h(),), u)
    for bits in (32, 64):
        for isa in isas():
            s = ae.Sampler(m, tile_rows=4, tile_cols=8, table_bits=bits, isa=isa)
            if bits == 32:
                assert s.info.table_bytes == ref.info.table_bytes
                np.testing.assert_array_equal(s.pixel_probabilities(), ref.pixel_probabilities())
                single = ae_sampler.sample_loop(ae.lib.ae_sampler_sample, (s._h(),), u)
                np.testing.assert_array_equal(single, ref_s)
            assert s.info.table_bits == bits
    with pytest.raises(ae.InvalidArgumentError):
        ae.Sampler(m, isa=99)
    with pytest.raises(ae.InvalidArgumentError):
        ae.Sampler(m, isa="sse2")
    for isa in ae.Isa:
        if not ae.isa_supported(isa):
            with pytest.raises(ae.UnsupportedError):
                ae.Sampler(m, isa=isa)


def test_isa_names_and_report_error():
    assert [ae.isa_name(i) for i in ae.Isa] == ["auto", "scalar", "avx2", "avx512"]
    assert ae.isa_name(99) == "unknown" and ae.isa_name("avx2") == "avx2"
    assert ae.report_error(ae.Status.IO, "my layer: 100% failed") == ae.Status.IO
    assert ae.last_error_message() == "my layer: 100% failed"
