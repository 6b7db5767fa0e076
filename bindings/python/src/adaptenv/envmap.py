"""The environment map (ae_envmap): pixels, orientation, importance weights.

Orientation and cell mapping are the C library's (see envmap.h): +Y up, the
top row looks up, phi = atan2(dir.x, dir.z) decreasing from +pi at the left
edge to -pi at the right edge; pixel (x, y) covers u = 0.5 - phi / (2 pi) in
[x/W, (x+1)/W) and v = theta / pi in [y/H, (y+1)/H).
"""
from __future__ import annotations

import enum
import os
from typing import Any, Dict, Optional, Sequence, Tuple, Union

import numpy as np

from . import _common as c
from ._common import ffi, lib


class Importance(enum.IntEnum):
    """What the importance of a pixel is (ae_importance)."""
    LUMINANCE = lib.AE_IMPORTANCE_LUMINANCE  #: Rec.709 luminance (a 1-channel map: its value)
    CHANNEL = lib.AE_IMPORTANCE_CHANNEL      #: one channel, ``importance_channel``


class NonfinitePolicy(enum.IntEnum):
    """What to do with NaN and infinite pixels (ae_nonfinite_policy)."""
    ERROR = lib.AE_NONFINITE_ERROR  #: refuse the map (InvalidPixelError)
    ZERO = lib.AE_NONFINITE_ZERO    #: replace by 0 and count them in the info


c.register_enum("ae_importance", Importance)
c.register_enum("ae_nonfinite_policy", NonfinitePolicy)

#: Defaults of ae_envmap_options, as ae_envmap_options_init sets them.
ENVMAP_DEFAULTS: Dict[str, Any] = c.c_defaults("ae_envmap_options", lib.ae_envmap_options_init)

EnvMapInfo = c.record_class(
    "ae_envmap_info", "EnvMapInfo",
    "What a map holds (ae_envmap_info): size, kept channels, clamped/zeroed "
    "counts, positive pixels, is_constant, total_weight, bytes.")

_D = ENVMAP_DEFAULTS
FloatArray = np.ndarray


def _enum_value(cls: Any, v: Any, what: str) -> int:
    if isinstance(v, str):
        try:
            return int(cls[v.upper()])
        except KeyError:
            raise c.invalid_argument(f"{what}: unknown value {v!r}; one of "
                                     f"{[m.name.lower() for m in cls]}") from None
    return int(v)


def _options(importance: Any, importance_channel: int, nonfinite: Any,
             world_to_map: Any, num_threads: int) -> Any:
    return c.new_config("ae_envmap_options", lib.ae_envmap_options_init, {
        "importance": _enum_value(Importance, importance, "importance"),
        "importance_channel": importance_channel,
        "nonfinite": _enum_value(NonfinitePolicy, nonfinite, "nonfinite"),
        "world_to_map": world_to_map,
        "num_threads": num_threads,
    })


def _image_view(pixels: Any) -> Tuple[Any, np.ndarray]:
    """An ae_image_view of `pixels` (H x W x C or H x W), without copying when
    every row is contiguous float32 (any row stride); else a packed copy."""
    a = c.real_array(pixels, "pixels")
    if a.dtype.kind == "f" and a.dtype.itemsize > 4 and a.size:
        # A finite value that float32 cannot hold would become infinite (and
        # be refused, or zeroed, as a non-finite pixel it was not).
        with np.errstate(invalid="ignore"):
            big = np.isfinite(a) & (np.abs(a) > np.finfo(np.float32).max)
        if big.any():
            raise c.OutOfRangeError(lib.AE_ERROR_OUT_OF_RANGE,
                                    "pixels: a finite value beyond float32's range (3.4e38)")
    if a.dtype != np.float32 or not a.dtype.isnative:
        a = a.astype(np.float32)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3:
        raise c.invalid_argument(f"pixels: expected an H x W x C or H x W array, got shape {a.shape}")
    h, w, ch = a.shape

    def rows_contiguous(arr: np.ndarray) -> bool:
        s = arr.strides
        if ch > 1 and s[2] != 4:
            return False
        if w > 1 and s[1] != 4 * ch:
            return False
        if h > 1 and (s[0] < 4 * ch * w or s[0] % 4 != 0):
            return False
        return arr.ctypes.data % 4 == 0

    if a.size and not rows_contiguous(a):
        a = np.ascontiguousarray(a)
    view = ffi.new("ae_image_view *")
    view.pixels = ffi.cast("const float *", a.ctypes.data) if a.size else ffi.NULL
    try:
        view.width, view.height, view.channels = w, h, ch
    except OverflowError:
        raise c.TooLargeError(lib.AE_ERROR_TOO_LARGE, f"pixels: shape {a.shape} too large") from None
    view.row_stride = a.strides[0] if h > 1 else 0
    return view, a


class EnvMap(c.Owned):
    """A latitude-longitude environment map (owns an ``ae_envmap``).

    The pixels are copied: the array may be changed or freed afterwards.

    Args:
        pixels: H x W x C (C = 1, 3 or 4; alpha ignored) or H x W array, top
            row first. float32 with contiguous rows is used as is, with any row
            stride (e.g. a crop of a larger image); other layouts and dtypes
            are converted first.
        importance: :class:`Importance` (or ``"luminance"`` / ``"channel"``).
        importance_channel: the channel used with ``Importance.CHANNEL``.
        nonfinite: :class:`NonfinitePolicy` (or ``"error"`` / ``"zero"``).
        world_to_map: 3x3 rotation (map = R @ world), orthonormal, det +1.
        num_threads: threads that copy and check the pixels (0: all cores).

    Every default is the C library's (``ae_envmap_options_init``).

    Raises:
        InvalidPixelError: a NaN/Inf pixel under ``NonfinitePolicy.ERROR``.
        OutOfRangeError: a finite float64 pixel beyond float32's range.
        InvalidArgumentError: bad shape, channels or rotation.
    """

    def __init__(self, pixels: Any, *,
                 importance: Union[Importance, str] = _D["importance"],
                 importance_channel: int = _D["importance_channel"],
                 nonfinite: Union[NonfinitePolicy, str] = _D["nonfinite"],
                 world_to_map: Any = _D["world_to_map"],
                 num_threads: int = _D["num_threads"]) -> None:
        opts = _options(importance, importance_channel, nonfinite, world_to_map, num_threads)
        view, keep = _image_view(pixels)
        out = ffi.new("ae_envmap **")
        c.check(lib.ae_envmap_create(view, opts, out))
        del keep  # the library copied the pixels
        self._cdata = c.gc_handle(out[0], lib.ae_envmap_release)

    @classmethod
    def from_exr(cls, path: Union[str, "os.PathLike[str]"], *,
                 importance: Union[Importance, str] = _D["importance"],
                 importance_channel: int = _D["importance_channel"],
                 nonfinite: Union[NonfinitePolicy, str] = _D["nonfinite"],
                 world_to_map: Any = _D["world_to_map"],
                 num_threads: int = _D["num_threads"]) -> "EnvMap":
        """Loads an OpenEXR file (``ae_envmap_load_exr``; see exr.h for what is
        read). Options as for the constructor.

        Raises:
            FileIOError: missing or unreadable file.
            InvalidArgumentError: a path with an embedded NUL byte (a
                ValueError, as open() raises).
            CorruptDataError: not an EXR file, broken or truncated.
            UnsupportedError: no R,G,B or Y channels, deep data, uint channels...
            UnsupportedError: also when this build has no EXR support
                (``adaptenv.HAS_EXR`` is False).
        """
        if not hasattr(lib, "ae_envmap_load_exr"):
            raise c.UnsupportedError(lib.AE_ERROR_UNSUPPORTED,
                                     "this adaptenv build has no EXR support (adaptenv_exr)")
        opts = _options(importance, importance_channel, nonfinite, world_to_map, num_threads)
        out = ffi.new("ae_envmap **")
        p = os.fsencode(os.fspath(path))
        if b"\0" in p:  # C would read only up to it: a different file (open() refuses it too)
            raise c.invalid_argument("path: embedded null byte")
        c.check(lib.ae_envmap_load_exr(p, opts, out))
        self = cls.__new__(cls)
        self._cdata = c.gc_handle(out[0], lib.ae_envmap_release)
        return self

    # ---- information --------------------------------------------------------

    @property
    def info(self) -> Any:
        """An :class:`EnvMapInfo` (ae_envmap_get_info)."""
        p = ffi.new("ae_envmap_info *")
        c.check(lib.ae_envmap_get_info(self._h(), p))
        return c.record(EnvMapInfo, p)

    @property
    def width(self) -> int:
        return int(self.info.width)

    @property
    def height(self) -> int:
        return int(self.info.height)

    @property
    def shape(self) -> Tuple[int, int]:
        """(height, width), like the numpy image."""
        i = self.info
        return int(i.height), int(i.width)

    def __repr__(self) -> str:
        if self.closed:
            return "<adaptenv.EnvMap (closed)>"
        i = self.info
        return f"<adaptenv.EnvMap {i.width}x{i.height}, {i.channels} channel(s)>"

    # ---- per-direction and per-pixel queries (vectorised) --------------------

    def eval(self, directions: Any) -> FloatArray:
        """Radiance (RGB, float32, shape (..., 3)) of the pixel each world-space
        direction (shape (..., 3), finite, non-zero) falls in."""
        d = c.float_rows(c.direction_rows(directions, "directions"), 3, np.float32, "directions")
        out = np.empty(d.shape, np.float32)
        n = d.size // 3
        if n:
            h, dp, op, f = self._h(), c.ptr("float *", d), c.ptr("float *", out), lib.ae_envmap_eval
            for i in range(n):
                st = f(h, dp + 3 * i, op + 3 * i)
                if st:
                    raise c.make_error(st, i)
        return out

    def direction_to_pixel(self, directions: Any) -> Tuple[np.ndarray, np.ndarray]:
        """Pixel (x, y) containing each world-space direction: two uint32
        arrays of shape directions.shape[:-1]."""
        d = c.float_rows(c.direction_rows(directions, "directions"), 3, np.float32, "directions")
        n = d.size // 3
        xs = np.empty(d.shape[:-1], np.uint32)
        ys = np.empty(d.shape[:-1], np.uint32)
        if n:
            h, dp, f = self._h(), c.ptr("float *", d), lib.ae_envmap_direction_to_pixel
            xp, yp = c.ptr("uint32_t *", xs), c.ptr("uint32_t *", ys)
            for i in range(n):
                st = f(h, dp + 3 * i, xp + i, yp + i)
                if st:
                    raise c.make_error(st, i)
        return xs, ys

    def pixel_to_direction(self, px: Any, py: Any) -> FloatArray:
        """World-space unit directions (float32, shape (..., 3)) at continuous
        map coordinates (px in [0, W], py in [0, H]; pixel centres at +0.5);
        px and py broadcast against each other."""
        x, y = np.broadcast_arrays(np.asarray(c.real_array(px, "px"), np.float64),
                                   np.asarray(c.real_array(py, "py"), np.float64))
        x, y = np.asarray(x, order="C"), np.asarray(y, order="C")
        out = np.empty(x.shape + (3,), np.float32)
        if x.size:
            h, op, f = self._h(), c.ptr("float *", out), lib.ae_envmap_pixel_to_direction
            xf, yf = x.reshape(-1), y.reshape(-1)
            for i in range(x.size):
                st = f(h, float(xf[i]), float(yf[i]), op + 3 * i)
                if st:
                    raise c.make_error(st, i)
        return out

    def row_solid_angle(self, y: Any) -> Union[float, np.ndarray]:
        """Solid angle (sr) of every pixel in row(s) y; a float for a scalar y."""
        ys = c.index_array(y, "y")
        out = np.empty(ys.shape, np.float64)
        h, op, f = self._h(), c.ptr("double *", out), lib.ae_envmap_row_solid_angle
        for i, v in enumerate(ys.reshape(-1).tolist()):
            st = f(h, v, op + i)
            if st:
                raise c.make_error(st, i if ys.ndim else None)
        return float(out) if out.ndim == 0 else out

    def pixel_weight(self, x: Any, y: Any) -> Union[float, np.ndarray]:
        """Importance weight (importance x solid angle) of pixel(s) (x, y);
        x and y broadcast; a float for scalars."""
        xs, ys = np.broadcast_arrays(c.index_array(x, "x"), c.index_array(y, "y"))
        out = np.empty(xs.shape, np.float64)
        h, op, f = self._h(), c.ptr("double *", out), lib.ae_envmap_pixel_weight
        for i, (a, b) in enumerate(zip(xs.reshape(-1).tolist(), ys.reshape(-1).tolist())):
            st = f(h, a, b, op + i)
            if st:
                raise c.make_error(st, i if xs.ndim else None)
        return float(out) if out.ndim == 0 else out

    def weights(self) -> np.ndarray:
        """All pixel weights as an H x W float64 array (one C call per pixel:
        for small maps and tests)."""
        hgt, wid = self.shape
        yy, xx = np.meshgrid(np.arange(hgt), np.arange(wid), indexing="ij")
        return self.pixel_weight(xx, yy)
