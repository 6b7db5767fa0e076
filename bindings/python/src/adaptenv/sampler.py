"""The classical tiled sampler (ae_sampler) over the integer summed-area table.

Samples come back as numpy structured arrays of :data:`SAMPLE_DTYPE`, whose
layout is exactly ``ae_sample`` (fields ``direction`` (3 x float32), ``pdf``,
``tile``, ``pixel_x``, ``pixel_y``): the C calls write into the array itself.

Sampler.sample and Sampler.pdf use the C batch API (adaptenv/batch.h: SIMD
kernels, one C call per array, the GIL released): the numpy arrays are handed
to C through strides, without copies when they are float32 with strides that
are multiples of 4 bytes (any (N, 2) / (N, 3) view, e.g. ``s["direction"]`` of
a sample array). Results are written by C into the returned array itself, or
into a caller's array passed as ``out=`` (also strided, e.g. ``s["pdf"]``).
The light grid's sample, pdf and cell lookups take the same path; the other
vectorised calls (tiles, rectangles, per-pixel queries) loop in Python over
the single C calls, which release the GIL too.
"""
from __future__ import annotations

import enum
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _common as c
from ._common import ffi, lib
from .envmap import EnvMap

#: numpy dtype with the exact layout of ``ae_sample``.
SAMPLE_DTYPE: np.dtype = c.struct_dtype("ae_sample")

#: Defaults of ae_sampler_config, as ae_sampler_config_init sets them
#: (0 tiles = the library's default tiling, reduced for small maps).
SAMPLER_DEFAULTS: Dict[str, Any] = c.c_defaults("ae_sampler_config", lib.ae_sampler_config_init)

SamplerInfo = c.record_class(
    "ae_sampler_info", "SamplerInfo",
    "What a sampler holds (ae_sampler_info): tiling, tiles with energy / "
    "skipped, table_skipped, table_bytes, bytes, build_seconds, table_bits.")
TileInfo = c.record_class(
    "ae_tile_info", "TileInfo",
    "One tile (ae_tile_info): rect, energy E_t, probability as sampled, "
    "units Q_t, solid_angle.")

_D = SAMPLER_DEFAULTS

#: True when the library has the batch API (adaptenv/batch.h).
HAS_BATCH: bool = hasattr(lib, "ae_sampler_sample_batch")

if HAS_BATCH:
    class Isa(enum.IntEnum):
        """Instruction set of the batch kernels (ae_isa)."""
        AUTO = lib.AE_ISA_AUTO      #: the process-wide choice (CPU features, $AE_ISA)
        SCALAR = lib.AE_ISA_SCALAR  #: portable C
        AVX2 = lib.AE_ISA_AVX2      #: x86-64 AVX2 + FMA
        AVX512 = lib.AE_ISA_AVX512  #: x86-64 AVX-512 F, DQ, BW, VL

    c.register_enum("ae_isa", Isa)
    #: Defaults of ae_batch_options (ae_batch_options_init).
    BATCH_DEFAULTS: Dict[str, Any] = c.c_defaults("ae_batch_options", lib.ae_batch_options_init)
    _DEFAULT_ISA: Any = BATCH_DEFAULTS["isa"]

    def batch_isa() -> "Isa":
        """The ISA the batch calls use by default in this process."""
        return Isa(lib.ae_batch_isa())

    def isa_supported(isa: Union["Isa", str]) -> bool:
        """Whether this build and CPU can run `isa`."""
        return bool(lib.ae_isa_supported(_isa_value(isa)))

    def isa_name(isa: Union["Isa", str]) -> str:
        """The library's name of `isa` (``ae_isa_name``): "auto", "scalar",
        "avx2", "avx512"; "unknown" for other values."""
        return ffi.string(lib.ae_isa_name(_isa_value(isa))).decode("ascii")
else:  # an older installed library without batch.h
    Isa = None  # type: ignore[assignment,misc]
    BATCH_DEFAULTS = {}
    _DEFAULT_ISA = None


def _isa_value(isa: Any) -> int:
    if isinstance(isa, str):
        try:
            return int(Isa[isa.upper()])
        except KeyError:
            raise c.invalid_argument(f"isa: unknown value {isa!r}") from None
    return int(isa)


def _batch_options(isa: Any) -> Any:
    if isa is None or not HAS_BATCH:
        return ffi.NULL
    return c.new_config("ae_batch_options", lib.ae_batch_options_init, {"isa": _isa_value(isa)})


def _strided_rows(a: Any, width: int, what: str) -> Tuple[np.ndarray, int, int]:
    """`a` (..., width) as a 2-D float32 view (N, width) whose strides are
    whole floats: (array, row stride, column stride) in floats. Copies only
    when the dtype or the layout requires it."""
    arr = np.asarray(a, dtype=np.float32)
    if arr.ndim == 0 or arr.shape[-1] != width:
        raise c.invalid_argument(f"{what}: expected an array of shape (..., {width}), got {arr.shape}")
    if not arr.dtype.isnative:
        arr = arr.astype(np.float32)
    flat = arr.reshape(-1, width)  # a view whenever numpy can make one
    n = flat.shape[0]
    s0, s1 = flat.strides

    def ok() -> bool:
        if flat.ctypes.data % 4:
            return False
        if width > 1 and (s1 <= 0 or s1 % 4):
            return False
        return n <= 1 or (s0 > 0 and s0 % 4 == 0)

    if not ok():
        flat = np.ascontiguousarray(flat)
        s0, s1 = flat.strides
    rs = s0 // 4 if n > 1 else 1
    cs = s1 // 4 if width > 1 else 1
    return flat, rs, cs


def flat_run(arr: np.ndarray) -> Optional[Tuple[np.ndarray, int]]:
    """(1-D view, stride in 4-byte words) of `arr` when its elements, in C
    order, form one run with a positive stride of whole 4-byte words that
    numpy reaches without a copy; None otherwise."""
    flat = arr.reshape(-1)
    if arr.size and not np.may_share_memory(flat, arr):
        return None  # reshape had to copy
    if flat.ctypes.data % 4:
        return None
    if flat.size <= 1:
        return flat, 1
    s = flat.strides[0]
    if s <= 0 or s % 4:
        return None
    return flat, s // 4


def out_array(out: Optional[np.ndarray], shape: Tuple[int, ...], dtype: np.dtype,
              what: str = "out") -> Tuple[np.ndarray, np.ndarray, int]:
    """The array a batch call writes into: a new one, or the caller's `out`,
    which must have exactly `dtype` and `shape`, be writable and be one
    strided run (see flat_run) so that C writes into it in place. Returns
    (array to return, its 1-D view, stride in 4-byte words)."""
    dtype = np.dtype(dtype)
    if out is None:
        arr = np.empty(shape, dtype)
    else:
        if not isinstance(out, np.ndarray) or out.dtype != dtype or out.shape != tuple(shape):
            got = (f"dtype {out.dtype}, shape {out.shape}" if isinstance(out, np.ndarray)
                   else type(out).__name__)
            raise c.invalid_argument(f"{what}: expected an array of dtype {dtype} and shape "
                                     f"{tuple(shape)}, got {got}")
        if not out.flags.writeable:
            raise c.invalid_argument(f"{what}: the array is read-only")
        arr = out
    run = flat_run(arr)
    if run is None:
        raise c.invalid_argument(f"{what}: cannot be written in place (its elements are not one "
                                 "run with a positive stride of whole 4-byte words); pass a "
                                 "C-contiguous array")
    return arr, run[0], run[1]


def _samples_struct(out: np.ndarray, stride: Optional[int] = None) -> Any:
    """An ae_batch_samples writing into a 1-D SAMPLE_DTYPE array (or view)
    whose elements are `stride` 4-byte words apart (default: contiguous)."""
    b = ffi.new("ae_batch_samples *")
    if out.size == 0:
        return b
    fp = ffi.cast("float *", out.ctypes.data)
    up = ffi.cast("uint32_t *", fp)
    if stride is None:
        stride = SAMPLE_DTYPE.itemsize // 4
    off = {name: SAMPLE_DTYPE.fields[name][1] // 4 for name in SAMPLE_DTYPE.names}
    b.dir_x, b.dir_y, b.dir_z = fp + off["direction"], fp + off["direction"] + 1, fp + off["direction"] + 2
    b.dir_stride = stride
    b.pdf = fp + off["pdf"]
    b.tile, b.pixel_x, b.pixel_y = up + off["tile"], up + off["pixel_x"], up + off["pixel_y"]
    b.stride = stride
    return b


def sample_loop(fn: Any, head: Sequence[Any], u: Any) -> np.ndarray:
    """Calls ``fn(*head, u_i, &out_i)`` for every row of u (shape (..., 2))
    and returns the SAMPLE_DTYPE array of shape u.shape[:-1]."""
    uu = c.float_rows(c.unit_rows(u, 2, "u"), 2, np.float32, "u")
    out = np.empty(uu.shape[:-1], SAMPLE_DTYPE)
    n = out.size
    if n:
        up = c.ptr("float *", uu)
        op = ffi.cast("ae_sample *", ffi.from_buffer(out, require_writable=True))
        for i in range(n):
            st = fn(*head, up + 2 * i, op + i)
            if st:
                raise c.make_error(st, i if out.ndim else None)
    return out


def pdf_loop(fn: Any, head: Sequence[Any], directions: Any) -> np.ndarray:
    """``fn(*head, dir_i, &pdf_i)`` over directions (..., 3): float32 (...)."""
    d = c.float_rows(c.direction_rows(directions, "directions"), 3, np.float32, "directions")
    out = np.empty(d.shape[:-1], np.float32)
    if out.size:
        dp, op = c.ptr("float *", d), c.ptr("float *", out)
        for i in range(out.size):
            st = fn(*head, dp + 3 * i, op + i)
            if st:
                raise c.make_error(st, i if out.ndim else None)
    return out


class Sampler(c.Owned):
    """The classical tiled sampler of a map (owns an ``ae_sampler``).

    Keeps its :class:`EnvMap` alive (the C sampler references the map).

    Args:
        envmap: the map.
        tile_rows, tile_cols: tiling; 0 = the library's default (16 x 32,
            reduced to the map's size).
        num_threads: threads that build the table (0: all cores).
        table_bits: width of the table entries, 32 (4 bytes per pixel) or 64
            (8 bytes per pixel: each tile's exact fixed-point weights, for
            tiles that hold a very bright source next to dim pixels, e.g. a
            1e8 sun; sampled by the scalar kernels only, no OpenCL upload).
        isa: the :class:`Isa` (or its name) of the table build and of the
            batch calls that do not force one (``ae_sampler_config.isa``;
            tables and answers are identical on every ISA). The default,
            AUTO: the process-wide choice.

    Every default is the C library's (``ae_sampler_config_init``).

    Raises:
        ZeroEnergyError: the map has no pixel with positive importance.
        InvalidArgumentError: a tiling larger than the map, or table_bits
            other than 32 and 64.
        UnsupportedError: an `isa` this CPU or build lacks.
    """

    def __init__(self, envmap: EnvMap, *,
                 tile_rows: int = _D["tile_rows"],
                 tile_cols: int = _D["tile_cols"],
                 num_threads: int = _D["num_threads"],
                 table_bits: int = _D["table_bits"],
                 isa: Union["Isa", str, int] = _D["isa"]) -> None:
        if not isinstance(envmap, EnvMap):
            raise TypeError(f"envmap: expected an adaptenv.EnvMap, got {type(envmap).__name__}")
        cfg = c.new_config("ae_sampler_config", lib.ae_sampler_config_init, {
            "tile_rows": tile_rows, "tile_cols": tile_cols, "num_threads": num_threads,
            "table_bits": table_bits, "isa": _isa_value(isa)})
        map_h = envmap._h()
        out = ffi.new("ae_sampler **")
        c.check(lib.ae_sampler_create(map_h, cfg, out))
        self._cdata = c.gc_handle(out[0], lib.ae_sampler_release, map_h)
        self._envmap = envmap
        self._num_tiles = None

    @property
    def envmap(self) -> EnvMap:
        """The map this sampler was built from."""
        return self._envmap

    @property
    def info(self) -> Any:
        """A :class:`SamplerInfo` (ae_sampler_get_info)."""
        p = ffi.new("ae_sampler_info *")
        c.check(lib.ae_sampler_get_info(self._h(), p))
        return c.record(SamplerInfo, p)

    @property
    def num_tiles(self) -> int:
        """tile_rows * tile_cols."""
        if self._num_tiles is None:
            i = self.info
            self._num_tiles = int(i.tile_rows) * int(i.tile_cols)
        return self._num_tiles

    def tile_info(self, tile: int) -> Any:
        """A :class:`TileInfo` of one tile (row-major index)."""
        p = ffi.new("ae_tile_info *")
        c.check(lib.ae_sampler_get_tile_info(self._h(), c.uint32(tile, "tile"), p))
        return c.record(TileInfo, p)

    def tile_infos(self) -> List[Any]:
        """TileInfo of every tile, in index order."""
        return [self.tile_info(t) for t in range(self.num_tiles)]

    def tile_probabilities(self) -> np.ndarray:
        """P(tile) of the classical distribution, exactly as sampled (float64, (num_tiles,))."""
        return np.array([t.probability for t in self.tile_infos()], np.float64)

    def __repr__(self) -> str:
        if self.closed:
            return "<adaptenv.Sampler (closed)>"
        i = self.info
        return f"<adaptenv.Sampler {i.tile_rows}x{i.tile_cols} tiles, {i.tiles_with_energy} with energy>"

    # ---- sampling ------------------------------------------------------------

    def sample(self, u: Any, *, isa: Any = _DEFAULT_ISA,
               out: Optional[np.ndarray] = None) -> np.ndarray:
        """Draws one direction per row of `u` (shape (..., 2), values in
        [0, 1]; float32 used without a copy). Returns a SAMPLE_DTYPE array of
        shape u.shape[:-1] (``out["direction"]``, ``out["pdf"]``, ...).

        Element i is exactly what ``ae_sampler_sample`` gives for u[i] (the
        batch kernels' directions within 1 ulp). `isa` forces the batch
        kernels' instruction set (:class:`Isa`; default: the process's choice).
        `out`: a SAMPLE_DTYPE array of that shape to write into (and return)
        instead of a new one; C writes into it in place.

        Raises:
            OutOfRangeError: a u outside [0, 1] or NaN (nothing is written),
                as the caller gave it: a float64 1 + 1e-12 is refused, not
                rounded to 1.
            InvalidArgumentError: a u that is not real numbers (complex,
                strings, ...).
            UnsupportedError: an `isa` this CPU or build lacks.
            InvalidArgumentError: an `out` of another dtype or shape, read-only,
                or with a layout C cannot write in place.
        """
        h = self._h()
        if not HAS_BATCH:
            res = sample_loop(lib.ae_sampler_sample, (h,), u)
            if out is None:
                return res
            out_array(out, res.shape, SAMPLE_DTYPE)[0][...] = res
            return out
        flat, rs, cs = _strided_rows(c.unit_rows(u, 2, "u"), 2, "u")
        res, oflat, ostride = out_array(out, np.shape(u)[:-1], SAMPLE_DTYPE)
        n = flat.shape[0]
        if n:
            base = ffi.cast("float *", flat.ctypes.data)
            ub = ffi.new("ae_batch_uniforms *")
            ub.u0, ub.u1, ub.stride = base, base + cs, rs
            c.check(lib.ae_sampler_sample_batch(h, n, ub, _samples_struct(oflat, ostride),
                                                _batch_options(isa)))
        del flat
        return res

    def pdf(self, directions: Any, *, isa: Any = _DEFAULT_ISA,
            out: Optional[np.ndarray] = None) -> np.ndarray:
        """Solid-angle pdf (float32, shape (...)) of world-space directions
        (..., 3), exactly ``ae_sampler_pdf`` of each;
        ``pdf(s["direction"]) == s["pdf"]`` bit for bit (that field view is
        passed without a copy). `out`: a float32 array of shape (...) to write
        into (and return), strided views included (e.g. ``s["pdf"]``).

        Raises:
            InvalidArgumentError: a zero or non-finite direction, or an
                unusable `out` (as in :meth:`sample`).
        """
        h = self._h()
        if not HAS_BATCH:
            res = pdf_loop(lib.ae_sampler_pdf, (h,), directions)
            if out is None:
                return res
            out_array(out, res.shape, np.float32)[0][...] = res
            return out
        flat, rs, cs = _strided_rows(c.direction_rows(directions, "directions"), 3, "directions")
        res, oflat, ostride = out_array(out, np.shape(directions)[:-1], np.float32)
        n = flat.shape[0]
        if n:
            base = ffi.cast("float *", flat.ctypes.data)
            db = ffi.new("ae_batch_directions *")
            db.x, db.y, db.z, db.stride = base, base + cs, base + 2 * cs, rs
            c.check(lib.ae_sampler_pdf_batch(h, n, db, ffi.cast("float *", oflat.ctypes.data),
                                             ostride, _batch_options(isa)))
        del flat
        return res

    def sample_tile(self, tile: int, u: Any) -> np.ndarray:
        """Draws inside one tile from its table; pdf is conditional on the tile.

        Raises:
            ZeroEnergyError: the tile has no energy.
        """
        return sample_loop(lib.ae_sampler_sample_tile, (self._h(), c.uint32(tile, "tile")), u)

    def sample_rect(self, rect: Sequence[int], u: Any) -> np.ndarray:
        """Draws from the map restricted to a pixel rectangle (x0, y0, x1, y1),
        half-open; pdf is that of the restricted distribution.

        Raises:
            InvalidArgumentError: a coordinate that is not an integer (a
                float only when integral: 2.0, never 2.5 truncated).
            ZeroEnergyError: the rectangle has no weight.
            OutOfRangeError: an inverted rectangle or one outside the map.
        """
        return sample_loop(lib.ae_sampler_sample_rect, (self._h(), c.rect_ptr(rect)), u)

    def pixel_probability(self, x: Any, y: Any) -> Any:
        """Exact probability of pixel(s) (x, y) under the classical
        distribution (float64; x and y broadcast; a float for scalars)."""
        xs, ys = np.broadcast_arrays(c.index_array(x, "x"), c.index_array(y, "y"))
        out = np.empty(xs.shape, np.float64)
        h, op, f = self._h(), c.ptr("double *", out), lib.ae_sampler_pixel_probability
        for i, (a, b) in enumerate(zip(xs.reshape(-1).tolist(), ys.reshape(-1).tolist())):
            st = f(h, a, b, op + i)
            if st:
                raise c.make_error(st, i if xs.ndim else None)
        return float(out) if out.ndim == 0 else out

    def pixel_probabilities(self) -> np.ndarray:
        """Probability of every pixel, H x W float64 (for small maps and tests)."""
        hgt, wid = self._envmap.shape
        yy, xx = np.meshgrid(np.arange(hgt), np.arange(wid), indexing="ij")
        return self.pixel_probability(xx, yy)

    def tile_rect_units(self, tile: int, rect: Sequence[int]) -> int:
        """Integer units of the part of `rect` inside `tile`."""
        out = ffi.new("uint64_t *")
        c.check(lib.ae_sampler_tile_rect_units(self._h(), c.uint32(tile, "tile"), c.rect_ptr(rect), out))
        return int(out[0])

    def rect_weight(self, rect: Sequence[int]) -> float:
        """Importance weight of a pixel rectangle, from the tables."""
        out = ffi.new("double *")
        c.check(lib.ae_sampler_rect_weight(self._h(), c.rect_ptr(rect), out))
        return float(out[0])
