"""EnvMap: creation from numpy (layouts, strides, dtypes), EXR loading,
the cell mapping, weights, and refused input."""
from __future__ import annotations

import struct

import numpy as np
import pytest

import adaptenv as ae
from conftest import luminance, map_directions, sun_sky


def solid_angles(w: int, h: int) -> np.ndarray:
    y = np.arange(h + 1)
    c = np.cos(np.pi * y / h)
    return (2 * np.pi / w) * (c[:-1] - c[1:])


def test_defaults_come_from_c():
    d = ae.ENVMAP_DEFAULTS
    assert d["importance"] == ae.Importance.LUMINANCE
    assert d["nonfinite"] == ae.NonfinitePolicy.ERROR
    assert d["world_to_map"] == (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    import inspect
    sig = inspect.signature(ae.EnvMap)
    assert sig.parameters["nonfinite"].default == d["nonfinite"]
    assert sig.parameters["num_threads"].default == d["num_threads"]


def test_info_and_weights(sky_image, sky_map):
    h, w, _ = sky_image.shape
    info = sky_map.info
    assert (info.width, info.height, info.channels) == (w, h, 3)
    assert sky_map.shape == (h, w)
    expected = luminance(sky_image.astype(np.float64)) * solid_angles(w, h)[:, None]
    weights = sky_map.weights()
    np.testing.assert_allclose(weights, expected, rtol=1e-5)
    assert info.total_weight == pytest.approx(expected.sum(), rel=1e-6)
    np.testing.assert_allclose(sky_map.row_solid_angle(np.arange(h)), solid_angles(w, h), rtol=1e-12)
    assert isinstance(sky_map.row_solid_angle(3), float)
    assert info.positive_pixels == w * h and not info.is_constant


@pytest.mark.parametrize("layout", ["hwc4", "hw", "hw1", "float64", "fortran", "bgr_view",
                                    "row_padded", "big_endian"])
def test_layouts_give_the_same_map(layout):
    rgb = sun_sky(32, 16)
    ref = ae.EnvMap(rgb)
    if layout == "hwc4":
        img = np.concatenate([rgb, np.full(rgb.shape[:2] + (1,), 7.0, np.float32)], axis=2)
    elif layout in ("hw", "hw1"):
        lum = luminance(rgb).astype(np.float32)
        ref = ae.EnvMap(np.repeat(lum[..., None], 3, axis=2))
        img = lum if layout == "hw" else lum[..., None]
    elif layout == "float64":
        img = rgb.astype(np.float64)
    elif layout == "fortran":
        img = np.asfortranarray(rgb)
    elif layout == "bgr_view":  # negative channel stride: copied
        img = rgb[..., ::-1][..., ::-1]
    elif layout == "row_padded":  # rows contiguous, row stride > width: used as is
        wide = np.zeros((16, 48, 3), np.float32)
        wide[:, 5:37] = rgb
        img = wide[:, 5:37]
        assert not img.flags.c_contiguous
    else:
        img = rgb.astype(">f4")
    m = ae.EnvMap(img)
    np.testing.assert_allclose(m.weights(), ref.weights(), rtol=1e-6)


def test_eval_and_round_trips(sky_image, sky_map):
    h, w, _ = sky_image.shape
    d = map_directions(w, h).reshape(-1, 3)
    x, y = sky_map.direction_to_pixel(d)
    yy, xx = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    np.testing.assert_array_equal(x, xx.ravel())
    np.testing.assert_array_equal(y, yy.ravel())
    np.testing.assert_array_equal(sky_map.eval(d), sky_image.reshape(-1, 3))
    back = sky_map.pixel_to_direction(xx + 0.5, yy + 0.5).reshape(-1, 3)
    np.testing.assert_allclose(back, d, atol=2e-6)
    # poles and seam: +Y is row 0, -Y row H-1; -Z (the seam) column 0, +Z the centre
    x, y = sky_map.direction_to_pixel([[0, 1, 0], [0, -1, 0], [0, 0, -1], [0, 0, 1]])
    assert y[0] == 0 and y[1] == h - 1
    assert x[2] == 0 and x[3] == w // 2
    np.testing.assert_allclose(sky_map.pixel_to_direction(0.0, 0.0), [0, 1, 0], atol=1e-6)


def test_rotation():
    rgb = sun_sky(32, 16)
    rz = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 degrees about z
    m = ae.EnvMap(rgb, world_to_map=rz)
    world = np.array([[1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(m.eval(world), ae.EnvMap(rgb).eval(world @ np.array(rz).T))
    with pytest.raises(ae.InvalidArgumentError):
        ae.EnvMap(rgb, world_to_map=[[2, 0, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ae.InvalidArgumentError):
        ae.EnvMap(rgb, world_to_map=[1, 0, 0])


def test_nonfinite_and_negative_pixels():
    rgb = sun_sky(16, 8)
    rgb[2, 3, 1] = np.nan
    rgb[4, 4, 0] = -1.0
    with pytest.raises(ae.InvalidPixelError) as e:
        ae.EnvMap(rgb)
    assert e.value.status == ae.Status.INVALID_PIXEL
    assert "NaN" in e.value.message and "NaN" in str(e.value)
    assert isinstance(e.value, ValueError) and isinstance(e.value, ae.AdaptenvError)
    m = ae.EnvMap(rgb, nonfinite="zero")
    assert m.info.nonfinite_zeroed == 1 and m.info.negative_clamped == 1
    m = ae.EnvMap(rgb, nonfinite=ae.NonfinitePolicy.ZERO, importance="channel", importance_channel=2)
    assert m.info.nonfinite_zeroed == 1


@pytest.mark.parametrize("bad", [np.zeros((8, 16, 2), np.float32), np.zeros((0, 16, 3), np.float32),
                                 np.zeros((4,), np.float32), np.zeros((2, 2, 2, 3), np.float32)])
def test_bad_images(bad):
    with pytest.raises(ae.InvalidArgumentError) as e:
        ae.EnvMap(bad)
    assert e.value.message


def test_bad_options_and_queries(sky_map):
    with pytest.raises(ae.InvalidArgumentError):
        ae.EnvMap(sun_sky(16, 8), importance="brightest")
    with pytest.raises(ae.AdaptenvError):
        ae.EnvMap(sun_sky(16, 8), importance="channel", importance_channel=5)
    with pytest.raises(ae.InvalidArgumentError) as e:
        sky_map.eval([[0.0, 0.0, 0.0]])
    assert e.value.index == 0
    with pytest.raises(ae.AdaptenvError) as e:
        sky_map.eval([[0, 1, 0], [np.nan, 0, 1]])
    assert e.value.index == 1
    with pytest.raises(ae.InvalidArgumentError):
        sky_map.eval([1.0, 2.0])
    with pytest.raises(ae.OutOfRangeError):
        sky_map.pixel_weight(64, 0)
    with pytest.raises(ae.OutOfRangeError):
        sky_map.row_solid_angle(-1)


def test_zero_energy_map_cannot_be_sampled():
    m = ae.EnvMap(np.zeros((8, 16, 3), np.float32))
    assert m.info.positive_pixels == 0
    with pytest.raises(ae.ZeroEnergyError) as e:
        ae.Sampler(m)
    assert e.value.status == ae.Status.ZERO_ENERGY and e.value.message


# ---- EXR ------------------------------------------------------------------

def write_exr(path, rgb: np.ndarray) -> None:
    """A minimal uncompressed scanline OpenEXR file (float B, G, R channels)."""
    h, w, _ = rgb.shape

    def attr(name, typ, data):
        return name.encode() + b"\0" + typ.encode() + b"\0" + struct.pack("<i", len(data)) + data

    chans = b"".join(c.encode() + b"\0" + struct.pack("<iB3xii", 2, 0, 1, 1) for c in "BGR") + b"\0"
    box = struct.pack("<iiii", 0, 0, w - 1, h - 1)
    header = (b"\x76\x2f\x31\x01" + struct.pack("<i", 2) + attr("channels", "chlist", chans)
              + attr("compression", "compression", b"\0") + attr("dataWindow", "box2i", box)
              + attr("displayWindow", "box2i", box) + attr("lineOrder", "lineOrder", b"\0")
              + attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
              + attr("screenWindowCenter", "v2f", struct.pack("<ff", 0, 0))
              + attr("screenWindowWidth", "float", struct.pack("<f", 1.0)) + b"\0")
    line_bytes = w * 3 * 4
    first = len(header) + 8 * h
    offsets = struct.pack(f"<{h}Q", *[first + y * (8 + line_bytes) for y in range(h)])
    chunks = b"".join(struct.pack("<ii", y, line_bytes)
                      + np.ascontiguousarray(rgb[y][:, ::-1].T).astype("<f4").tobytes()
                      for y in range(h))
    with open(path, "wb") as f:
        f.write(header + offsets + chunks)


needs_exr = pytest.mark.skipif(not ae.HAS_EXR, reason="built without adaptenv_exr")


@needs_exr
def test_exr_round_trip(tmp_path):
    rgb = sun_sky(24, 12)
    p = tmp_path / "sky.exr"
    write_exr(p, rgb)
    m = ae.EnvMap.from_exr(p)
    assert m.shape == (12, 24)
    ref = ae.EnvMap(rgb)
    np.testing.assert_array_equal(m.eval(map_directions(24, 12).reshape(-1, 3)), rgb.reshape(-1, 3))
    np.testing.assert_allclose(m.weights(), ref.weights(), rtol=1e-12)
    m2 = ae.EnvMap.from_exr(str(p), importance="channel", importance_channel=0)
    assert m2.info.total_weight != pytest.approx(m.info.total_weight)


@needs_exr
def test_exr_errors(tmp_path):
    with pytest.raises(ae.FileIOError) as e:
        ae.EnvMap.from_exr(tmp_path / "missing.exr")
    assert e.value.status == ae.Status.IO and "missing.exr" in e.value.message
    assert isinstance(e.value, OSError)
    junk = tmp_path / "junk.exr"
    junk.write_bytes(b"this is not an EXR file" * 10)
    with pytest.raises(ae.CorruptDataError):
        ae.EnvMap.from_exr(junk)
    good = tmp_path / "good.exr"
    write_exr(good, sun_sky(24, 12))
    cut = tmp_path / "cut.exr"
    cut.write_bytes(good.read_bytes()[:-500])
    with pytest.raises(ae.CorruptDataError):
        ae.EnvMap.from_exr(cut)
