"""What users pass: every dtype, order, stride and flag numpy offers, paths
with NUL bytes, values that float32 rounds into range, non-integral
coordinates. Each is either answered exactly as its float32 / int
equivalent, or refused with the documented exception; none is silently
changed."""
from __future__ import annotations

import os

import numpy as np
import pytest

import adaptenv as ae
from conftest import sun_sky, uniforms

REAL_DTYPES = [np.bool_, np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32,
               np.uint64, np.float16, np.float32, np.float64, np.longdouble]
FLOAT_DTYPES = [np.float16, np.float32, np.float64, np.longdouble]
NOT_REAL = [np.array([[0.5 + 0j, 0.5]], np.complex64), np.array([[0.5 + 0j, 0.5]], np.complex128),
            np.array([["0.5", "0.5"]]), np.array([[b"0.5", b"0.5"]]),
            np.array([["2020-01-01", "2020-01-02"]], "datetime64[D]"),
            np.array([[np.timedelta64(1, "s"), np.timedelta64(0, "s")]]),
            np.array([[0.5, 0.5j]], object), np.array([["0.5", 0.5]], object)]


@pytest.fixture(scope="module")
def grid(sky_sampler):
    g = ae.LightGrid(sky_sampler, cells_x=8, cells_y=4)
    g.commit()
    return g


def samplers(sky_sampler, grid):
    """(name, sample(u), pdf(dirs)) of every call that takes u and directions."""
    return [("sampler", sky_sampler.sample, sky_sampler.pdf),
            ("grid", lambda u: grid.sample(3, u), lambda d: grid.pdf(3, d))]


# ---- paths ------------------------------------------------------------------

@pytest.mark.skipif(not ae.HAS_EXR, reason="built without adaptenv_exr")
@pytest.mark.parametrize("kind", ["str", "bytes", "pathlike"])
def test_path_with_nul_is_refused_like_open(tmp_path, kind):
    from test_envmap import write_exr
    good = tmp_path / "a.exr"
    write_exr(good, sun_sky(16, 8))
    ae.EnvMap.from_exr(good)  # the part before the NUL is a readable map
    text = str(good) + "\x00/../night.exr"
    path = {"str": text, "bytes": os.fsencode(text), "pathlike": _PathLike(text)}[kind]
    with pytest.raises(ValueError):
        open(path)
    with pytest.raises(ValueError) as e:
        ae.EnvMap.from_exr(path)
    assert isinstance(e.value, ae.InvalidArgumentError)
    assert "null byte" in e.value.message


class _PathLike:
    def __init__(self, p: str) -> None:
        self.p = p

    def __fspath__(self) -> str:
        return self.p


# ---- u: range checks see the caller's values -----------------------------------

@pytest.mark.parametrize("which", ["sampler", "grid"])
def test_u_just_above_one_in_float64_is_out_of_range(sky_sampler, grid, which):
    sample = dict((n, s) for n, s, _ in samplers(sky_sampler, grid))[which]
    assert np.float32(1 + 1e-12) == 1.0  # what a conversion first would have accepted
    for bad in (1 + 1e-12, -1e-300, np.nan, np.inf):
        for u in ([0.5, bad], [[0.25, 0.5], [bad, 0.5]], np.array([[bad, 0.5]] * 3, order="F")):
            with pytest.raises(ae.OutOfRangeError):
                sample(np.asarray(u, np.float64))
            with pytest.raises(ae.OutOfRangeError):
                sample(np.asarray(u, np.longdouble))
    with pytest.raises(ae.OutOfRangeError) as e:
        sample(np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 1 + 1e-12]]))
    assert e.value.index == 2
    # Exactly 1 (and 0) stay accepted, as in float32.
    np.testing.assert_array_equal(sample(np.array([[1.0, 0.0]])), sample(np.array([[1, 0]], np.float32)))


def test_single_call_loops_check_the_callers_u(sky_sampler):
    tile = int(np.argmax(sky_sampler.tile_probabilities()))
    with pytest.raises(ae.OutOfRangeError):
        sky_sampler.sample_tile(tile, np.array([0.5, 1 + 1e-12]))
    with pytest.raises(ae.OutOfRangeError):
        sky_sampler.sample_rect((0, 0, 64, 16), [[0.5, 0.5], [-1e-20, 0.5]])
    s = sky_sampler.sample_rect((0, 0, 64, 16), np.array([[0.5, 0.5]]))
    assert s.shape == (1,)


@pytest.mark.parametrize("dtype", REAL_DTYPES, ids=lambda t: np.dtype(t).name)
@pytest.mark.parametrize("which", ["sampler", "grid"])
def test_u_every_real_dtype(sky_sampler, grid, dtype, which):
    sample = dict((n, s) for n, s, _ in samplers(sky_sampler, grid))[which]
    exact = np.array([[0, 1], [1, 0], [0, 0], [1, 1]])  # held exactly by every dtype
    if np.dtype(dtype).kind == "f":
        exact = np.array([[0.25, 0.5], [0.75, 0.125], [0.0, 1.0], [0.5, 0.875]])
    u = exact.astype(dtype)
    ref = sample(exact.astype(np.float32))
    np.testing.assert_array_equal(sample(u), ref)
    if np.dtype(dtype).kind != "b":
        bad = u.copy()
        bad[2, 1] = 2
        with pytest.raises(ae.OutOfRangeError) as e:
            sample(bad)
        # The binding's own check names the row; the C batch call says it in its message.
        assert e.value.index == 2 or "u[2]" in e.value.message
    if np.dtype(dtype).kind == "i":
        with pytest.raises(ae.OutOfRangeError):
            sample(np.array([[0, -1]], dtype))


@pytest.mark.parametrize("u", NOT_REAL, ids=lambda a: a.dtype.name)
def test_u_that_is_not_real_numbers_is_refused(sky_sampler, grid, u):
    for name, sample, _ in samplers(sky_sampler, grid):
        with pytest.raises(ae.InvalidArgumentError):
            sample(u)
    with pytest.raises(ae.InvalidArgumentError):
        sky_sampler.sample_tile(0, u)


def test_u_object_arrays_and_lists(sky_sampler):
    ref = sky_sampler.sample(np.array([[0.25, 0.5]], np.float32))
    np.testing.assert_array_equal(sky_sampler.sample(np.array([[0.25, 0.5]], object)), ref)
    np.testing.assert_array_equal(sky_sampler.sample([[0.25, 0.5]]), ref)
    with pytest.raises(ae.OutOfRangeError):
        sky_sampler.sample(np.array([[0.25, 1 + 1e-12]], object))
    with pytest.raises(ae.InvalidArgumentError):
        sky_sampler.sample([[0.25, 0.5], [0.5]])  # ragged
    with pytest.raises(ae.InvalidArgumentError):
        sky_sampler.sample(np.array([[None, 0.5]], object))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_u_orders_strides_and_flags(sky_sampler, grid, dtype):
    base = uniforms(64, 5).astype(dtype)
    for name, sample, _ in samplers(sky_sampler, grid):
        ref = sample(np.ascontiguousarray(base, np.float32))
        views = {
            "F order": np.asfortranarray(base),
            "rows every other": np.repeat(base, 2, axis=0)[::2],
            "reversed columns": base[:, ::-1].copy()[:, ::-1],
            "reversed rows": base[::-1].copy()[::-1],
            "transposed": np.ascontiguousarray(base.T).T,
            "inside a wider array": np.concatenate([base, base], axis=1)[:, 1:3][:, [1, 0]][:, ::-1][:, ::-1],
            "unaligned": _unaligned(base),
            "byte-swapped": base.astype(np.dtype(dtype).newbyteorder()),
        }
        ro = base.copy()
        ro.setflags(write=False)
        views["read-only"] = ro
        for what, v in views.items():
            np.testing.assert_array_equal(v, base, err_msg=what)
            np.testing.assert_array_equal(sample(v), ref, err_msg=f"{name}: {what}")
        # Shapes: (..., 2) of any rank, empty arrays; anything else refused.
        np.testing.assert_array_equal(sample(base.reshape(4, 16, 2)), ref.reshape(4, 16))
        assert sample(np.empty((0, 2), dtype)).shape == (0,)
        for wrong in (np.array(0.5, dtype), base[:, 0], base.reshape(-1, 4), np.empty((3, 0), dtype)):
            with pytest.raises(ae.InvalidArgumentError):
                sample(wrong)


def _unaligned(a: np.ndarray) -> np.ndarray:
    """A copy of `a` at an odd address (not a multiple of its item size)."""
    buf = np.zeros(a.nbytes + 1, np.uint8)
    out = np.frombuffer(buf[1:].data, a.dtype).reshape(a.shape)
    out[...] = a
    assert not out.flags.aligned
    return out


# ---- directions and points ------------------------------------------------------

@pytest.mark.parametrize("dtype", [d for d in REAL_DTYPES if d is not np.bool_],
                         ids=lambda t: np.dtype(t).name)
def test_directions_every_real_dtype(sky_sampler, grid, sky_map, dtype):
    exact = np.array([[1, 2, 3], [-3, 1, 0], [0, 0, 5], [2, -2, 1]])
    if np.dtype(dtype).kind == "u":
        exact = np.abs(exact)
    d = exact.astype(dtype)
    f32 = exact.astype(np.float32)
    for name, _, pdf in samplers(sky_sampler, grid):
        np.testing.assert_array_equal(pdf(d), pdf(f32), err_msg=name)
    np.testing.assert_array_equal(sky_map.eval(d), sky_map.eval(f32))
    np.testing.assert_array_equal(grid.cell_of_direction(d), grid.cell_of_direction(f32))
    np.testing.assert_array_equal(grid.cell_of_point(d), grid.cell_of_point(f32))


def test_float64_directions_keep_their_direction(sky_sampler, grid, sky_map):
    unit = np.array([[0.3, 0.8, -0.5], [0.0, -1.0, 0.0], [1e-30, 0.2, 0.7]])
    ref32 = unit.astype(np.float32)
    for scale in (1e-50, 1e-40, 1.0, 1e39, 1e300):
        d = unit * scale  # float32 would flush these to zero or overflow them to inf
        for name, _, pdf in samplers(sky_sampler, grid):
            np.testing.assert_allclose(pdf(d), pdf(ref32), rtol=1e-6, err_msg=f"{name} {scale}")
        np.testing.assert_array_equal(sky_map.eval(d), sky_map.eval(ref32))
    for bad in ([0.0, 0.0, 0.0], [np.nan, 1.0, 0.0], [np.inf, 0.0, 1.0], [1e-320, 0.0, 0.0]):
        d = np.array([[0.0, 1.0, 0.0], bad])
        if bad[0] == 1e-320:
            # A float64 subnormal is still a direction; its row is rescaled too.
            np.testing.assert_array_equal(sky_sampler.pdf(d), sky_sampler.pdf([[0, 1, 0], [1, 0, 0]]))
            continue
        for name, _, pdf in samplers(sky_sampler, grid):
            with pytest.raises(ae.InvalidArgumentError) as e:
                pdf(d)
            assert e.value.index == 1, name
        with pytest.raises(ae.InvalidArgumentError):
            sky_map.eval(d)
        with pytest.raises(ae.InvalidArgumentError):
            grid.cell_of_direction(d)
    for bad in ([0, 0, 1e39], [np.nan, 0, 0], [0, -np.inf, 0]):
        with pytest.raises(ae.InvalidArgumentError) as e:
            grid.cell_of_point(np.array([[0.0, 0.0, 1.0], bad]))
        assert e.value.index == 1
    for not_real in (np.array([[1, 0, 0j]]), np.array([["1", "0", "0"]]), np.array([[1, 0, 0j]], object)):
        for name, _, pdf in samplers(sky_sampler, grid):
            with pytest.raises(ae.InvalidArgumentError):
                pdf(not_real)
        with pytest.raises(ae.InvalidArgumentError):
            sky_map.eval(not_real)
        with pytest.raises(ae.InvalidArgumentError):
            grid.cell_of_point(not_real)


def test_direction_layouts(sky_sampler, grid):
    d = np.random.default_rng(2).normal(size=(50, 3))
    for name, _, pdf in samplers(sky_sampler, grid):
        ref = pdf(d.astype(np.float32))
        ro = d.astype(np.float32)
        ro.setflags(write=False)
        for what, v in {"F order": np.asfortranarray(d.astype(np.float32)), "read-only": ro,
                        "strided": np.repeat(d.astype(np.float32), 3, axis=0)[::3],
                        "reversed": d.astype(np.float32)[::-1][::-1], "unaligned": _unaligned(ro),
                        "byte-swapped": d.astype(">f4")}.items():
            np.testing.assert_array_equal(pdf(v), ref, err_msg=f"{name}: {what}")
        for wrong in (np.array(1.0), d[:, :2], d.reshape(-1)):
            with pytest.raises(ae.InvalidArgumentError):
                pdf(wrong)


# ---- integers: rectangles, tiles, cells, seeds, config ----------------------------

def test_rect_coordinates_are_never_truncated(sky_sampler):
    u = np.array([[0.3, 0.6]], np.float32)
    ref = sky_sampler.sample_rect((0, 0, 20, 10), u)
    w = sky_sampler.rect_weight((0, 0, 20, 10))
    for same in ((0.0, 0.0, 20.0, 10.0), (np.float32(0), np.int8(0), np.float64(20), np.uint16(10)),
                 np.array([0, 0, 20, 10]), np.array([0.0, 0.0, 20.0, 10.0]), ae.Rect(0, 0, 20, 10),
                 [np.array(0), np.array(0.0), 20, 10]):
        np.testing.assert_array_equal(sky_sampler.sample_rect(same, u), ref)
        assert sky_sampler.rect_weight(same) == w
    for bad in ((0, 0, 20.5, 10), (0, 0, np.float32(19.9), 10), (0.1, 0, 20, 10),
                (0, 0, np.nan, 10), (0, 0, np.inf, 10), (0, 0, "20", 10), (0, 0, 20 + 0j, 10),
                (0, 0, 20), (0, 0, 20, 10, 1), 5, np.array([0, 0, 20.5, 10]), (0, 0, None, 10)):
        for call in (lambda r: sky_sampler.sample_rect(r, u), sky_sampler.rect_weight,
                     lambda r: sky_sampler.tile_rect_units(0, r)):
            with pytest.raises(ae.InvalidArgumentError):
                call(bad)
    with pytest.raises(ae.OutOfRangeError):
        sky_sampler.rect_weight((-1, 0, 20, 10))


def test_integer_arguments_are_never_truncated(sky_sampler, sky_map):
    assert sky_sampler.tile_info(np.float32(3.0)) == sky_sampler.tile_info(3)
    for bad in (2.5, np.float32(2.5), "3", np.nan, 1j):
        with pytest.raises(ae.InvalidArgumentError):
            sky_sampler.tile_info(bad)
        with pytest.raises(ae.InvalidArgumentError):
            ae.Sampler(sky_map, tile_rows=bad)
        with pytest.raises(ae.InvalidArgumentError):
            ae.LightGrid(sky_sampler, cells_x=bad)
    g = ae.LightGrid(sky_sampler, cells_x=4.0, cells_y=np.int64(2))
    assert (g.info.cells_x, g.info.cells_y) == (4, 2)
    np.testing.assert_array_equal(g.learning_rays(7.0), g.learning_rays(7))
    with pytest.raises(ae.InvalidArgumentError):
        g.learning_rays(7.5)
    with pytest.raises(ae.InvalidArgumentError):
        g.sample([0.5, 1.0], [[0.5, 0.5], [0.5, 0.5]])  # cells must be integers
    with pytest.raises(ae.InvalidArgumentError):
        ae.LightGrid(sky_sampler, alpha="0.5")
    with pytest.raises(ae.InvalidArgumentError):
        ae.LightGrid(sky_sampler, camera_position=[0, 0, 1j])
    with pytest.raises(ae.InvalidArgumentError):
        g.report(0, g.learning_rays(1), np.full(g.learning_rays(1).size, 0.5 + 0j))


# ---- pixels ------------------------------------------------------------------------

@pytest.mark.parametrize("dtype", REAL_DTYPES, ids=lambda t: np.dtype(t).name)
def test_pixels_every_real_dtype(dtype):
    img = np.minimum(np.round(sun_sky(16, 8) * 4), 100)  # small integers: exact in every dtype
    if np.dtype(dtype).kind == "b":
        img = (img > 1).astype(np.float32)
    ref = ae.EnvMap(img.astype(np.float32)).weights()
    np.testing.assert_array_equal(ae.EnvMap(img.astype(dtype)).weights(), ref)
    np.testing.assert_array_equal(ae.EnvMap(np.asfortranarray(img.astype(dtype))).weights(), ref)
    np.testing.assert_array_equal(ae.EnvMap(img.astype(dtype)[:, ::-1][:, ::-1]).weights(), ref)


def test_pixels_refused_or_kept(sky_image):
    for bad in (sky_image.astype(np.complex64), sky_image.astype(str), sky_image.astype(object) + 1j):
        with pytest.raises(ae.InvalidArgumentError):
            ae.EnvMap(bad)
    big = sky_image.astype(np.float64)
    big[3, 4, 1] = 1e39  # finite, but infinite in float32
    for policy in ("error", "zero"):
        with pytest.raises(ae.OutOfRangeError):
            ae.EnvMap(big, nonfinite=policy)
    ro = sky_image.copy()
    ro.setflags(write=False)
    np.testing.assert_array_equal(ae.EnvMap(ro).weights(), ae.EnvMap(sky_image).weights())
    with pytest.raises(ae.InvalidArgumentError):
        ae.EnvMap(np.array(1.0, np.float32))
