"""The adaptive light grid (ae_light_grid): visibility learned per
camera-space cell, an unbiased tile distribution per cell.

Workflow::

    grid = LightGrid(sampler, camera_position=cam, cells_x=100, cells_y=50)
    for each learning point p (normal n) in cell c = grid.cell_of_point(p):
        rays = grid.learning_rays(seed)           # LEARNING_RAY_DTYPE array
        v = trace(p, rays["direction"]) * clip(n . dir, 0, 1)
        grid.report(c, rays, v)                   # thread-safe, lock-free
    grid.commit()
    s = grid.sample(cells, u); grid.pdf(cells, s["direction"]) == s["pdf"]

Learning rays come back as numpy structured arrays of
:data:`LEARNING_RAY_DTYPE` (exactly ``ae_learning_ray``: ``direction``,
``tile``, ``weight``) and are handed back to ``report`` without a copy.
sample, pdf and the cell lookups go through the C batch API (adaptenv/batch.h:
SIMD, one call per array, the same answers as the single calls): inputs
without copies where the layout allows (as Sampler.sample), results written
by C into the returned array or a caller's ``out=`` array; ``isa=`` forces the
kernels' instruction set.
"""
from __future__ import annotations

import enum
from typing import Any, Callable, Dict, Optional, Tuple, Union

import numpy as np

from . import _common as c
from ._common import ffi, lib
from .sampler import (_DEFAULT_ISA, HAS_BATCH, SAMPLE_DTYPE, Sampler, _batch_options,
                      _samples_struct, _strided_rows, flat_run, out_array)


class LearningEstimator(enum.IntEnum):
    """How learning rays are drawn (ae_learning_estimator)."""
    PER_TILE_BLOCKS = lib.AE_LEARN_PER_TILE_BLOCKS  #: one ray into one tile of each 2 x 4 block
    PER_TILE_ALL = lib.AE_LEARN_PER_TILE_ALL        #: one ray into every tile with energy
    NAIVE = lib.AE_LEARN_NAIVE                      #: from the classical distribution (comparison only)


class CellState(enum.IntEnum):
    """Why a cell uses the classical distribution, or that it does not (ae_cell_state)."""
    ADAPTIVE = lib.AE_CELL_ADAPTIVE
    UNVISITED = lib.AE_CELL_UNVISITED
    FEW_POINTS = lib.AE_CELL_FEW_POINTS
    OCCLUDED = lib.AE_CELL_OCCLUDED
    NO_GAIN = lib.AE_CELL_NO_GAIN
    UNCOMMITTED = lib.AE_CELL_UNCOMMITTED
    UNOCCLUDED = lib.AE_CELL_UNOCCLUDED    #: reports saw no occlusion: learning stopped
    FEW_REPORTS = lib.AE_CELL_FEW_REPORTS  #: fewer than min_reports and no learning points
    NO_PAYOFF = lib.AE_CELL_NO_PAYOFF      #: learned distribution better, not by adaptive_cost


c.register_enum("ae_learning_estimator", LearningEstimator)
c.register_enum("ae_cell_state", CellState)

#: numpy dtype with the exact layout of ``ae_learning_ray``.
LEARNING_RAY_DTYPE: np.dtype = c.struct_dtype("ae_learning_ray")

#: numpy dtype with the exact layout of ``ae_light_report`` (one next-event
#: sample: direction, pdf, visibility, cosine, contribution, cell, tile, reserved).
LIGHT_REPORT_DTYPE: np.dtype = c.struct_dtype("ae_light_report")

#: ``mis_compensation`` values: subtract the map's mean, or each cell's own.
MIS_GLOBAL_MEAN: int = int(lib.AE_MIS_GLOBAL_MEAN)
MIS_CELL_MEAN: int = int(lib.AE_MIS_CELL_MEAN)

#: ``tile`` of a report whose tile the library finds from its direction.
REPORT_TILE_UNKNOWN: int = int(lib.AE_REPORT_TILE_UNKNOWN)


def light_reports(cells: Any, directions: Any, pdf: Any, visibility: Any, cosine: Any,
                  contribution: Any, tiles: Any = None) -> np.ndarray:
    """A :data:`LIGHT_REPORT_DTYPE` array from per-sample arrays (broadcast
    to the directions' rows): what :meth:`LightGrid.report_samples` takes.
    `tiles` None: each tile is found from its direction."""
    d = c.float_rows(directions, 3, np.float32, "directions").reshape(-1, 3)
    n = d.shape[0]
    out = np.zeros(n, LIGHT_REPORT_DTYPE)
    out["direction"] = d
    for name, v in (("pdf", pdf), ("visibility", visibility), ("cosine", cosine),
                    ("contribution", contribution)):
        out[name] = np.broadcast_to(np.asarray(v, np.float32), (n,))
    out["cell"] = np.broadcast_to(c.index_array(cells, "cells"), (n,))
    if tiles is None:
        out["tile"] = REPORT_TILE_UNKNOWN
    else:
        out["tile"] = np.broadcast_to(c.index_array(tiles, "tiles"), (n,))
    return out

#: Defaults of ae_light_grid_config, as ae_light_grid_config_init sets them.
LIGHT_GRID_DEFAULTS: Dict[str, Any] = c.c_defaults("ae_light_grid_config",
                                                   lib.ae_light_grid_config_init)

LightGridInfo = c.record_class(
    "ae_light_grid_info", "LightGridInfo",
    "Statistics of a grid (ae_light_grid_info): cells, tiles, rays per point, "
    "committed, cells per state, learning points/rays, bytes, commit_seconds, MIS flags.")
CellInfo = c.record_class(
    "ae_light_grid_cell_info", "CellInfo",
    "One cell (ae_light_grid_cell_info): state (CellState), points, rays, estimated_gain.")

_D = LIGHT_GRID_DEFAULTS


def _estimator(v: Any) -> int:
    if isinstance(v, str):
        try:
            return int(LearningEstimator[v.upper()])
        except KeyError:
            raise c.invalid_argument(f"estimator: unknown value {v!r}") from None
    return int(v)


class LightGrid(c.Owned):
    """An adaptive light grid over a sampler's tiles (owns an ``ae_light_grid``).

    Keeps its :class:`Sampler` (and so its map) alive.

    Args:
        sampler: the classical sampler whose tiles the grid distributes.
        camera_position: world-space camera position (3 floats).
        world_to_camera: 3x3 rotation (camera = R @ world).
        cells_x, cells_y: the grid's lat-long resolution.
        estimator: :class:`LearningEstimator` (or its name as a string).
        naive_rays_per_point: rays per point of the naive estimator.
        alpha: defensive share of the classical distribution, (0, 1].
        pool_points: pseudo-points of 3 x 3 neighbour pooling (0: off).
        min_points: learning points a cell needs to adapt.
        rays_per_cell: the learning budget (advice, see info.points_per_cell).
        min_gain: minimum estimated gain to keep a learned distribution.
        num_threads: threads of commit (0: all cores).
        mis_compensation: sample the MIS-compensated distribution: True (or
            MIS_GLOBAL_MEAN) subtracts the map's mean, MIS_CELL_MEAN each
            adaptive cell's own visible mean.
        min_reports: next-event reports a cell needs before they decide it.
        unoccluded_reports: reports without occlusion after which a cell stops
            learning (0: never).
        adaptive_cost: cost of a learned cell's next-event sample relative to
            a classical one; a cell adapts only when it gains more.
        split_tiles: tiles per adaptive cell that may split into learned
            sub-rectangles (0: off; at most 16).
        split_size: sub-rectangles per side of a split tile (2 or 4).

    Every default is the C library's (``ae_light_grid_config_init``); see
    light_grid.h for the reasons behind them.
    """

    def __init__(self, sampler: Sampler, *,
                 camera_position: Any = _D["camera_position"],
                 world_to_camera: Any = _D["world_to_camera"],
                 cells_x: int = _D["cells_x"],
                 cells_y: int = _D["cells_y"],
                 estimator: Union[LearningEstimator, str] = _D["estimator"],
                 naive_rays_per_point: int = _D["naive_rays_per_point"],
                 alpha: float = _D["alpha"],
                 pool_points: float = _D["pool_points"],
                 min_points: int = _D["min_points"],
                 rays_per_cell: int = _D["rays_per_cell"],
                 min_gain: float = _D["min_gain"],
                 num_threads: int = _D["num_threads"],
                 mis_compensation: Union[bool, int] = bool(_D["mis_compensation"]),
                 min_reports: int = _D["min_reports"],
                 unoccluded_reports: int = _D["unoccluded_reports"],
                 adaptive_cost: float = _D["adaptive_cost"],
                 split_tiles: int = _D["split_tiles"],
                 split_size: int = _D["split_size"]) -> None:
        if not isinstance(sampler, Sampler):
            raise TypeError(f"sampler: expected an adaptenv.Sampler, got {type(sampler).__name__}")
        cfg = c.new_config("ae_light_grid_config", lib.ae_light_grid_config_init, {
            "camera_position": camera_position, "world_to_camera": world_to_camera,
            "cells_x": cells_x, "cells_y": cells_y, "estimator": _estimator(estimator),
            "naive_rays_per_point": naive_rays_per_point, "alpha": alpha,
            "pool_points": pool_points, "min_points": min_points,
            "rays_per_cell": rays_per_cell, "min_gain": min_gain,
            "num_threads": num_threads,
            "mis_compensation": int(mis_compensation) if mis_compensation else 0,
            "min_reports": min_reports, "unoccluded_reports": unoccluded_reports,
            "adaptive_cost": adaptive_cost, "split_tiles": split_tiles,
            "split_size": split_size})
        sampler_h = sampler._h()
        out = ffi.new("ae_light_grid **")
        c.check(lib.ae_light_grid_create(sampler_h, cfg, out))
        self._cdata = c.gc_handle(out[0], lib.ae_light_grid_release, sampler_h)
        self._sampler = sampler
        info = self.info
        self._num_cells = int(info.num_cells)
        self._num_tiles = int(info.num_tiles)
        self._rays_per_point = int(info.rays_per_point)

    # ---- information ---------------------------------------------------------

    @property
    def sampler(self) -> Sampler:
        """The sampler this grid was built on."""
        return self._sampler

    @property
    def info(self) -> Any:
        """A :class:`LightGridInfo` (ae_light_grid_get_info): statistics."""
        p = c.sized_struct("ae_light_grid_info")
        c.check(lib.ae_light_grid_get_info(self._h(), p))
        return c.record(LightGridInfo, p)

    @property
    def num_cells(self) -> int:
        return self._num_cells

    @property
    def num_tiles(self) -> int:
        return self._num_tiles

    @property
    def rays_per_point(self) -> int:
        """At most this many learning rays per learning point."""
        return self._rays_per_point

    def cell_info(self, cell: int) -> Any:
        """A :class:`CellInfo` of one cell."""
        p = c.sized_struct("ae_light_grid_cell_info")
        c.check(lib.ae_light_grid_get_cell_info(self._h(), c.uint32(cell, "cell"), p))
        return c.record(CellInfo, p)

    def cell_states(self) -> np.ndarray:
        """The state of every cell (int array of CellState values, (num_cells,))."""
        h, p, f = self._h(), c.sized_struct("ae_light_grid_cell_info"), lib.ae_light_grid_get_cell_info
        out = np.empty(self._num_cells, np.intc)
        for cell in range(self._num_cells):
            c.check(f(h, cell, p))
            out[cell] = p.state
        return out

    def __repr__(self) -> str:
        if self.closed:
            return "<adaptenv.LightGrid (closed)>"
        i = self.info
        return (f"<adaptenv.LightGrid {i.cells_x}x{i.cells_y} cells, {i.num_tiles} tiles, "
                f"{i.cells_adaptive} adaptive{'' if i.committed else ', uncommitted'}>")

    # ---- cells ------------------------------------------------------------------

    def _cell_loop(self, fn: Any, vectors: Any, what: str, check: Callable[..., np.ndarray]) -> Any:
        v = c.float_rows(check(vectors, what), 3, np.float32, what)
        out = np.empty(v.shape[:-1], np.uint32)
        if out.size:
            h, vp, op = self._h(), c.ptr("float *", v), c.ptr("uint32_t *", out)
            for i in range(out.size):
                st = fn(h, vp + 3 * i, op + i)
                if st:
                    raise c.make_error(st, i if out.ndim else None)
        return int(out) if out.ndim == 0 else out

    def _cell_batch(self, batch_fn: Any, fn: Any, vectors: Any, what: str, isa: Any,
                    out: Optional[np.ndarray], check: Callable[..., np.ndarray]) -> Any:
        if batch_fn is None or (np.ndim(vectors) < 2 and out is None):
            res = self._cell_loop(fn, vectors, what, check)
            if out is None:
                return res
            out_array(out, np.shape(res), np.uint32)[0][...] = res
            return out
        flat, rs, cs = _strided_rows(check(vectors, what), 3, what)
        res, oflat, ostride = out_array(out, np.shape(vectors)[:-1], np.uint32)
        n = flat.shape[0]
        if n:
            base = ffi.cast("float *", flat.ctypes.data)
            db = ffi.new("ae_batch_directions *")
            db.x, db.y, db.z, db.stride = base, base + cs, base + 2 * cs, rs
            c.check(batch_fn(self._h(), n, db, ffi.cast("uint32_t *", oflat.ctypes.data), ostride,
                             _batch_options(isa)))
        del flat
        return res

    def cell_of_point(self, points: Any, *, isa: Any = _DEFAULT_ISA,
                      out: Optional[np.ndarray] = None) -> Any:
        """Cell index (uint32 array of shape points.shape[:-1], an int for one
        point) of world-space points (..., 3). Arrays go through
        ``ae_light_grid_cell_of_point_batch`` (`isa`, and `out`: a uint32
        array of that shape to write into and return)."""
        return self._cell_batch(getattr(lib, "ae_light_grid_cell_of_point_batch", None),
                                lib.ae_light_grid_cell_of_point, points, "points", isa, out,
                                c.point_rows)

    def cell_of_direction(self, directions: Any, *, isa: Any = _DEFAULT_ISA,
                          out: Optional[np.ndarray] = None) -> Any:
        """Cell index of camera-space directions (..., 3), as cell_of_point
        (``ae_light_grid_cell_of_direction_batch``)."""
        return self._cell_batch(getattr(lib, "ae_light_grid_cell_of_direction_batch", None),
                                lib.ae_light_grid_cell_of_direction, directions, "directions",
                                isa, out, c.direction_rows)

    # ---- learning ------------------------------------------------------------

    def learning_rays(self, seed: int, cell: Optional[int] = None, *,
                      normal: Any = None) -> np.ndarray:
        """The shadow rays of one learning point, drawn from `seed` alone
        (same seed, same rays, on any thread): a LEARNING_RAY_DTYPE array of
        at most rays_per_point rays. With `cell`, a progressive pass: the rays
        are drawn from that cell's committed distribution
        (ae_light_grid_learning_rays_in_cell). With `normal` (a surface
        point's, 3 floats), the same rays less those of tiles wholly behind
        the surface (ae_light_grid_learning_rays_facing)."""
        out = np.empty(self._rays_per_point, LEARNING_RAY_DTYPE)
        count = ffi.new("uint32_t *")
        rp = ffi.cast("ae_learning_ray *", ffi.from_buffer(out, require_writable=True))
        s = c.integer(seed, "seed") & 0xFFFFFFFFFFFFFFFF
        if cell is not None and normal is not None:
            raise c.invalid_argument("learning_rays: cell and normal do not go together")
        if normal is not None:
            if not hasattr(lib, "ae_light_grid_learning_rays_facing"):
                raise c.UnsupportedError(lib.AE_ERROR_UNSUPPORTED,
                                         "this library has no ae_light_grid_learning_rays_facing")
            n = c.float_rows(c.direction_rows(normal, "normal"), 3, np.float32, "normal")
            if n.shape != (3,):
                raise c.invalid_argument(f"normal: expected 3 values, got shape {n.shape}")
            c.check(lib.ae_light_grid_learning_rays_facing(self._h(), s, c.ptr("float *", n), rp,
                                                           out.size, count))
        elif cell is None:
            c.check(lib.ae_light_grid_learning_rays(self._h(), s, rp, out.size, count))
        else:
            if not hasattr(lib, "ae_light_grid_learning_rays_in_cell"):
                raise c.UnsupportedError(lib.AE_ERROR_UNSUPPORTED,
                                         "this library has no ae_light_grid_learning_rays_in_cell")
            c.check(lib.ae_light_grid_learning_rays_in_cell(self._h(), c.uint32(cell, "cell"), s,
                                                            rp, out.size, count))
        return out[:count[0]]

    def report(self, cell: int, rays: np.ndarray, values: Any) -> None:
        """Reports one learning point of `cell`: its rays (as learning_rays
        returned them, or a subset) and per ray V * max(0, cos) (volume
        points: V), clamped to [0, 1] by the library; NaN is refused.
        Thread-safe and lock-free."""
        if not isinstance(rays, np.ndarray) or rays.dtype != LEARNING_RAY_DTYPE:
            raise c.invalid_argument("rays: expected an array from LightGrid.learning_rays "
                                     "(dtype LEARNING_RAY_DTYPE)")
        r = np.ascontiguousarray(rays.reshape(-1))
        v = np.ascontiguousarray(c.real_array(values, "values"), dtype=np.float32).reshape(-1)
        if v.size != r.size:
            raise c.invalid_argument(f"values: {v.size} values for {r.size} rays")
        if r.size > 0xFFFFFFFF:
            raise c.TooLargeError(lib.AE_ERROR_TOO_LARGE, "too many rays in one report")
        rp = ffi.cast("ae_learning_ray *", ffi.from_buffer(r)) if r.size else ffi.NULL
        vp = c.ptr("float *", v) if v.size else ffi.NULL
        c.check(lib.ae_light_grid_report(self._h(), c.uint32(cell, "cell"), rp, vp, r.size))

    def learn_point(self, cell: int, seed: int,
                    visibility: Callable[[np.ndarray], Any], *, progressive: bool = False) -> int:
        """One learning point in one call: draws its rays from `seed`, calls
        ``visibility(directions)`` (an (n, 3) float32 array of world-space
        directions; return n values V * max(0, cos) in [0, 1]) and reports
        them. With `progressive`, the rays come from the cell's committed
        distribution. Returns the number of rays."""
        rays = self.learning_rays(seed, cell if progressive else None)
        self.report(cell, rays, visibility(rays["direction"]))
        return int(rays.size)

    def report_samples(self, reports: np.ndarray) -> None:
        """Reports next-event samples drawn from the committed distributions
        (a :data:`LIGHT_REPORT_DTYPE` array, e.g. from :func:`light_reports`),
        in one call without a copy when contiguous. Thread-safe, lock-free; a
        refused batch adds nothing."""
        if not isinstance(reports, np.ndarray) or reports.dtype != LIGHT_REPORT_DTYPE:
            raise c.invalid_argument("reports: expected an array of dtype LIGHT_REPORT_DTYPE "
                                     "(see light_reports)")
        r = np.ascontiguousarray(reports.reshape(-1))
        rp = ffi.cast("ae_light_report *", ffi.from_buffer(r)) if r.size else ffi.NULL
        c.check(lib.ae_light_grid_report_samples(self._h(), rp, r.size))

    def commit(self) -> None:
        """Builds the per-cell distributions from everything reported so far.
        Learning may go on afterwards and be committed again. Call it while no
        other call on this grid runs."""
        c.check(lib.ae_light_grid_commit(self._h()))

    def reset(self) -> None:
        """Forgets everything learned and committed (every cell classical)."""
        c.check(lib.ae_light_grid_reset(self._h()))

    def drop_learning(self) -> None:
        """Frees the learning accumulators, keeping the committed distributions
        (call it once learning is over). Later reports start afresh."""
        c.check(lib.ae_light_grid_drop_learning(self._h()))

    # ---- rendering -------------------------------------------------------------

    def _cells(self, cell: Any, shape: Tuple[int, ...]) -> Tuple[np.ndarray, int]:
        """The cell indices broadcast to `shape`, as a 1-D uint32 run and its
        stride (no copy for a uint32 array of that shape with a usable layout)."""
        cells = np.broadcast_to(c.index_array(cell, "cell"), shape)
        run = flat_run(cells)
        if run is None:
            run = np.ascontiguousarray(cells.reshape(-1)), 1
        return run

    def sample(self, cell: Any, u: Any, *, isa: Any = _DEFAULT_ISA,
               out: Optional[np.ndarray] = None) -> np.ndarray:
        """Draws directions for shading points: `cell` an int or an array that
        broadcasts against u.shape[:-1]; u (..., 2) in [0, 1]. Returns a
        SAMPLE_DTYPE array (or fills and returns `out`, a SAMPLE_DTYPE array
        of shape u.shape[:-1]). Cells without their own distribution sample
        exactly like Sampler.sample. One u row: ``ae_light_grid_sample``;
        arrays: ``ae_light_grid_sample_batch`` (`isa` as in Sampler.sample)."""
        shape = np.shape(u)[:-1]
        h = self._h()
        if shape == ():
            uu = c.float_rows(c.unit_rows(u, 2, "u"), 2, np.float32, "u")
            cl = int(np.broadcast_to(c.index_array(cell, "cell"), ()))
            res, oflat, _ = out_array(out, (), SAMPLE_DTYPE)
            c.check(lib.ae_light_grid_sample(h, cl, c.ptr("float *", uu),
                                             ffi.cast("ae_sample *", oflat.ctypes.data)))
            return res
        if not HAS_BATCH:
            uu = c.float_rows(c.unit_rows(u, 2, "u"), 2, np.float32, "u")
            cells = np.broadcast_to(c.index_array(cell, "cell"), shape).reshape(-1)
            res, _, _ = out_array(out, shape, SAMPLE_DTYPE)
            tmp = np.empty(shape, SAMPLE_DTYPE)
            up = c.ptr("float *", uu)
            op = ffi.cast("ae_sample *", ffi.from_buffer(tmp, require_writable=True))
            for i, cl in enumerate(cells.tolist()):
                st = lib.ae_light_grid_sample(h, cl, up + 2 * i, op + i)
                if st:
                    raise c.make_error(st, i)
            res[...] = tmp
            return res
        flat, rs, cs = _strided_rows(c.unit_rows(u, 2, "u"), 2, "u")
        cl, cstride = self._cells(cell, shape)
        res, oflat, ostride = out_array(out, shape, SAMPLE_DTYPE)
        n = flat.shape[0]
        if n:
            base = ffi.cast("float *", flat.ctypes.data)
            ub = ffi.new("ae_batch_uniforms *")
            ub.u0, ub.u1, ub.stride = base, base + cs, rs
            c.check(lib.ae_light_grid_sample_batch(h, n, ffi.cast("uint32_t *", cl.ctypes.data),
                                                   cstride, ub, _samples_struct(oflat, ostride),
                                                   _batch_options(isa)))
        del flat, cl
        return res

    def prefetch(self, cell: int, u: Any) -> None:
        """``ae_light_grid_prefetch``: a hint that starts loading what
        sample(cell, u) reads first; changes no answer, ignores a cell out of
        range or a u[0] outside [0, 1]. For parity with the C API: a Python
        call costs more than the cache miss it hides."""
        cell = int(cell)
        if 0 <= cell < 1 << 32:
            uu = c.float_rows(u, 2, np.float32, "u")
            lib.ae_light_grid_prefetch(self._h(), cell, c.ptr("float *", uu))

    def pdf(self, cell: Any, directions: Any, *, isa: Any = _DEFAULT_ISA,
            out: Optional[np.ndarray] = None) -> np.ndarray:
        """Solid-angle pdf (float32) of each cell's distribution for
        world-space directions (..., 3); `cell` broadcasts against
        directions.shape[:-1]. pdf(cell, s["direction"]) == s["pdf"] (the
        field view is passed without a copy). `out`: a float32 array of shape
        directions.shape[:-1] to fill and return (strided views included).
        One direction: ``ae_light_grid_pdf``; arrays: ``ae_light_grid_pdf_batch``."""
        shape = np.shape(directions)[:-1]
        h = self._h()
        if shape == () or not HAS_BATCH:
            d = c.float_rows(c.direction_rows(directions, "directions"), 3, np.float32, "directions")
            cells = np.broadcast_to(c.index_array(cell, "cell"), shape).reshape(-1)
            res, _, _ = out_array(out, shape, np.float32)
            tmp = np.empty(shape, np.float32)
            dp, op, f = c.ptr("float *", d), c.ptr("float *", tmp), lib.ae_light_grid_pdf
            for i, cl in enumerate(cells.tolist()):
                st = f(h, cl, dp + 3 * i, op + i)
                if st:
                    raise c.make_error(st, i if shape else None)
            res[...] = tmp
            return res
        flat, rs, cs = _strided_rows(c.direction_rows(directions, "directions"), 3, "directions")
        cl, cstride = self._cells(cell, shape)
        res, oflat, ostride = out_array(out, shape, np.float32)
        n = flat.shape[0]
        if n:
            base = ffi.cast("float *", flat.ctypes.data)
            db = ffi.new("ae_batch_directions *")
            db.x, db.y, db.z, db.stride = base, base + cs, base + 2 * cs, rs
            c.check(lib.ae_light_grid_pdf_batch(h, n, ffi.cast("uint32_t *", cl.ctypes.data), cstride,
                                                db, ffi.cast("float *", oflat.ctypes.data), ostride,
                                                _batch_options(isa)))
        del flat, cl
        return res

    def tile_probabilities(self, cell: int) -> np.ndarray:
        """The cell's tile probabilities exactly as sampled (float64, (num_tiles,))."""
        out = np.empty(self._num_tiles, np.float64)
        c.check(lib.ae_light_grid_tile_probabilities(self._h(), c.uint32(cell, "cell"),
                                                     c.ptr("double *", out), out.size))
        return out

    # ---- persistence -------------------------------------------------------------

    def save(self) -> bytes:
        """The committed grid as a versioned, checksummed blob."""
        h = self._h()
        size = ffi.new("size_t *")
        c.check(lib.ae_light_grid_save(h, ffi.NULL, 0, size))
        buf = bytearray(size[0])
        c.check(lib.ae_light_grid_save(h, ffi.from_buffer(buf, require_writable=True), len(buf), size))
        return bytes(buf[:size[0]])

    def load(self, blob: Union[bytes, bytearray, memoryview]) -> None:
        """Replaces the committed distributions with a blob's (from save() of
        a grid with the same map, tiling, grid and camera). The grid is
        unchanged on failure; learning accumulators are kept.

        Raises:
            CorruptDataError: a broken or truncated blob.
            MismatchError: a blob made for another map, tiling, grid, camera
                or format version.
        """
        try:
            buf = ffi.from_buffer(blob)
        except TypeError:
            raise c.invalid_argument(f"blob: expected a bytes-like object, got {type(blob).__name__}") from None
        c.check(lib.ae_light_grid_load(self._h(), buf, len(buf)))
