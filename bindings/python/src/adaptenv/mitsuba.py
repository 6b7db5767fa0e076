"""Mitsuba 3 integration (the ``mitsuba`` extra): an environment emitter
backed by an adaptenv sampler, and the adaptive light grid learned from the
Mitsuba scene itself.

::

    import mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    import adaptenv.mitsuba as aem          # registers the "adaptenv" emitter

    scene = mi.load_dict({..., "sky": {"type": "adaptenv", "filename": "sky.exr",
                                       "scale": 2.0, "to_world": T}})
    img = aem.render(scene, spp=64)          # classical sampler
    aem.emitter_of(scene).learn(scene)       # learning pass (scene.ray_test)
    img = aem.render(scene, spp=64)          # adaptive light grid

The plugin takes the properties of Mitsuba's ``envmap`` (``filename``,
``scale``, ``to_world``; the pixels are read by Mitsuba's own image loader),
so a scene names it like ``envmap``. A pixel appears in the same direction
as in ``envmap``; the radiance between pixel centres differs: ``envmap``
interpolates bilinearly between texels placed at rows y / (H - 1), this
emitter is constant over each pixel, exactly the distribution its sampler
draws from (so its pdf is exact and its estimates unbiased). ``to_world``
must be a rotation (orthonormal, determinant +1), as adaptenv's maps require.
Further properties: ``tile_rows``, ``tile_cols`` (the sampler's tiling),
``cells_x``, ``cells_y``, ``alpha``, ``pool_points``, ``min_points``,
``rays_per_cell``, ``estimator`` (the light grid's, see LightGrid).

The emitter's methods convert Mitsuba's arrays to numpy and call the batch
API once per call, so Mitsuba must run in wavefront mode (every array
evaluated between kernels): :func:`render` and :func:`wavefront` set Dr.Jit's
flags for it; called inside a symbolic loop, the emitter raises. Dr.Jit's
symbolic calls trace every live emitter of the process, so while an adaptenv
emitter exists, render other scenes in wavefront mode too (or before).
Dr.Jit compiles the kernels that scatter an evaluated call's results back
into the wavefront for each new lane count, a few tenths of a second per
render that its kernel cache does not save.

The light grid's cells are looked up from the shading point Mitsuba passes
to ``sample_direction`` / ``pdf_direction`` (``it.p``), in the camera space
of the scene's sensor; :meth:`AdaptenvEmitter.learn` traces the learning
rays with ``scene.ray_test`` from the points the sensor's rays hit.
"""
from __future__ import annotations

import contextlib
from typing import Any, Dict, Iterator, Optional

import numpy as np

try:
    import drjit as dr
    import mitsuba as mi
except ImportError as e:  # pragma: no cover - depends on the environment
    raise ImportError("adaptenv.mitsuba needs Mitsuba 3 (pip install 'adaptenv[mitsuba]', or "
                      f"pip install mitsuba): {e}") from e

from . import _common as c
from .envmap import EnvMap
from .light_grid import LightGrid
from .sampler import Sampler

__all__ = ["AdaptenvEmitter", "PLUGIN_NAME", "register", "wavefront", "render", "emitter_of"]

#: The name scenes give the plugin ("type": "adaptenv").
PLUGIN_NAME = "adaptenv"

_FLAGS = ("SymbolicLoops", "SymbolicCalls", "SymbolicConditionals")


@contextlib.contextmanager
def wavefront() -> Iterator[None]:
    """Runs the block with Dr.Jit's symbolic loops, calls and conditionals
    off (wavefront mode), so that the emitter sees evaluated arrays; the
    previous flags are restored afterwards."""
    flags = [getattr(dr.JitFlag, f) for f in _FLAGS]
    old = [dr.flag(f) for f in flags]
    try:
        for f in flags:
            dr.set_flag(f, False)
        yield
    finally:
        for f, v in zip(flags, old):
            dr.set_flag(f, v)


def render(scene: Any, *args: Any, **kwargs: Any) -> Any:
    """``mi.render`` in wavefront mode (same arguments); the image is evaluated."""
    with wavefront():
        img = mi.render(scene, *args, **kwargs)
        dr.eval(img)
    return img


def emitter_of(scene: Any) -> "AdaptenvEmitter":
    """The scene's adaptenv emitter (its environment)."""
    env = scene.environment()
    if not isinstance(env, AdaptenvEmitter):
        raise ValueError(f"the scene's environment is not an adaptenv emitter: {env!r}")
    return env


# ---- conversions between Dr.Jit and numpy -------------------------------------

def _np(x: Any, n: int) -> np.ndarray:
    """A Dr.Jit array (Float, Vector2f/3f, Bool) as numpy, (n,) or (n, k)
    (width-1 arrays broadcast to n lanes). Vectors go one component at a
    time: each is a flat buffer numpy reads in place, while a whole vector
    would be interleaved by a kernel compiled for its lane count."""
    if dr.depth_v(x) > 1:
        return np.stack([_np(x[i], n) for i in range(dr.size_v(x))], axis=1)
    a = np.asarray(x.numpy() if hasattr(x, "numpy") else x)
    if a.ndim == 0 or a.shape[0] != n:
        return np.broadcast_to(a.reshape(-1)[:1] if a.size else a, (n,))
    return a


def _lanes(*xs: Any) -> int:
    return max(dr.width(x) for x in xs)


def _guard() -> None:
    if dr.flag(dr.JitFlag.SymbolicScope):
        raise RuntimeError("the adaptenv emitter reads its arrays' values: run Mitsuba in "
                           "wavefront mode (adaptenv.mitsuba.render, or mi.render inside "
                           "`with adaptenv.mitsuba.wavefront():`)")


def _vec3(a: np.ndarray) -> Any:
    return mi.Vector3f(*(mi.Float(np.ascontiguousarray(a[:, i], np.float32)) for i in range(3)))


def _color(a: np.ndarray) -> Any:
    return mi.Color3f(*(mi.Float(np.ascontiguousarray(a[:, i], np.float32)) for i in range(3)))


def _rotation(to_world: Any) -> np.ndarray:
    """The 3x3 rotation of a Mitsuba transform (world = R @ local)."""
    m = np.asarray(to_world.matrix, np.float64)
    if m.ndim == 3:
        m = m[..., 0]
    r = m[:3, :3]
    if not (np.allclose(r @ r.T, np.eye(3), atol=1e-4) and np.linalg.det(r) > 0
            and np.allclose(m[3], [0, 0, 0, 1])):
        raise ValueError(f"adaptenv emitter: to_world must be a rotation, got\n{m}")
    return r


def _has(props: Any, name: str) -> bool:
    try:
        return name in props
    except TypeError:  # Mitsuba before `in` on Properties
        return bool(props.has_property(name))


def _prop(props: Any, name: str, default: Any) -> Any:
    return props[name] if _has(props, name) else default


class AdaptenvEmitter(mi.Emitter):
    """Mitsuba environment emitter sampled by adaptenv (plugin "adaptenv").

    Built by Mitsuba from a scene's properties (see the module: "filename"
    or an in-memory "bitmap", as ``envmap``), or with
    ``AdaptenvEmitter.from_array(pixels, scale=..., to_world=...)``.
    Classical sampling until :meth:`learn` (or :meth:`use_grid`) installs a
    light grid.
    """

    def __init__(self, props: Any) -> None:
        super().__init__(props)
        if "rgb" not in mi.variant():
            raise c.UnsupportedError(c.lib.AE_ERROR_UNSUPPORTED,
                                     f"adaptenv emitter: RGB variants only, not {mi.variant()}")
        self.m_flags = mi.EmitterFlags.Infinite | mi.EmitterFlags.SpatiallyVarying
        if _has(props, "bitmap"):  # an in-memory image, as envmap's "bitmap"
            bmp = props["bitmap"]
        else:
            bmp = mi.Bitmap(str(mi.file_resolver().resolve(str(props["filename"]))))
        bmp = bmp.convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, srgb_gamma=False)
        pixels = np.array(bmp, np.float32)
        # Negative values are clamped to 0, as the library does for its map.
        self._pixels = np.ascontiguousarray(np.maximum(pixels, 0), np.float32)
        self._scale = float(_prop(props, "scale", 1.0))
        to_world = _prop(props, "to_world", mi.ScalarTransform4f())
        self._to_world = np.asarray(_rotation(to_world), np.float32)  # world = R @ map
        self._world_to_map = np.ascontiguousarray(self._to_world.T)
        self.map = EnvMap(self._pixels, world_to_map=self._world_to_map)
        self.sampler = Sampler(self.map, tile_rows=int(_prop(props, "tile_rows", 0)),
                               tile_cols=int(_prop(props, "tile_cols", 0)))
        self._grid_options: Dict[str, Any] = {}
        for k in ("cells_x", "cells_y", "min_points", "rays_per_cell"):
            if _has(props, k):
                self._grid_options[k] = int(props[k])
        for k in ("alpha", "pool_points", "min_gain"):
            if _has(props, k):
                self._grid_options[k] = float(props[k])
        if _has(props, "estimator"):
            self._grid_options["estimator"] = str(props["estimator"])
        self.grid: Optional[LightGrid] = None
        self._camera = np.zeros(3, np.float32)
        self.radius = 1e6  # beyond any scene until bind() measures the scene
        self._centre = np.zeros(3)
        h, w = self._pixels.shape[:2]
        self._wh = (w, h)

    @classmethod
    def from_array(cls, pixels: Any, **props: Any) -> "AdaptenvEmitter":
        """An emitter of an H x W x 3 float array (rows top first, as in an
        EXR), with the plugin's other properties as keywords (scale=,
        to_world=, tile_rows=, ...)."""
        bmp = mi.Bitmap(np.ascontiguousarray(pixels, np.float32))
        return mi.load_dict({"type": PLUGIN_NAME, "bitmap": bmp, **props})

    # ---- scene -----------------------------------------------------------------

    def bind(self, scene: Any) -> None:
        """Takes the scene's bounding sphere (where sampled directions put
        their emitter point, beyond every shape)."""
        b = scene.bbox()
        lo, hi = np.asarray(b.min, np.float64).ravel(), np.asarray(b.max, np.float64).ravel()
        if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi >= lo):
            self._centre = (lo + hi) / 2
            self.radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3) * 1.01

    # ---- radiance ----------------------------------------------------------------

    def _pixel_of(self, d: np.ndarray) -> tuple:
        """The map's pixel of world directions (n, 3): ae_envmap_direction_to_pixel's
        mapping (world_to_map in double, the seam in column 0), vectorised."""
        r = self._world_to_map.astype(np.float64)
        d = d.astype(np.float64)
        m = d @ r.T
        phi = np.arctan2(m[:, 0], m[:, 2])
        theta = np.arctan2(np.sqrt(m[:, 0] * m[:, 0] + m[:, 2] * m[:, 2]), m[:, 1])
        w, h = self._wh
        fx = np.floor((0.5 - phi / (2.0 * np.pi)) * w)
        fy = np.floor(theta / np.pi * h)
        x = np.clip(fx, 0, w).astype(np.int64)
        y = np.clip(fy, 0, h - 1).astype(np.int64)
        x[x >= w] = 0
        return x, y

    def _radiance(self, d: np.ndarray, ok: np.ndarray) -> np.ndarray:
        out = np.zeros((d.shape[0], 3), np.float32)
        if ok.any():
            x, y = self._pixel_of(d[ok])
            out[ok] = self._pixels[y, x] * np.float32(self._scale)
        return out

    def eval(self, si: Any, active: Any = True) -> Any:
        _guard()
        n = _lanes(si.wi, active)
        d = -_np(si.wi, n)
        ok = _np(active, n).astype(bool) & _valid(d)
        return _color(self._radiance(d, ok))

    def eval_direction(self, it: Any, ds: Any, active: Any = True) -> Any:
        _guard()
        n = _lanes(ds.d, active)
        d = _np(ds.d, n)
        ok = _np(active, n).astype(bool) & _valid(d)
        return _color(self._radiance(d, ok))

    # ---- sampling ------------------------------------------------------------------

    def _cells(self, p: np.ndarray, ok: np.ndarray) -> np.ndarray:
        pts = np.where(ok[:, None] & np.all(np.isfinite(p), axis=1)[:, None], p,
                       self._camera[None, :]).astype(np.float32)
        return self.grid.cell_of_point(pts)

    def sample_direction(self, it: Any, sample: Any, active: Any = True) -> Any:
        _guard()
        n = _lanes(it.p, sample, active)
        u = np.array(_np(sample, n), np.float32)
        ok = _np(active, n).astype(bool) & np.all((u >= 0) & (u <= 1), axis=1)
        u[~ok] = 0.5
        if self.grid is not None:
            p = _np(it.p, n)
            s = self.grid.sample(self._cells(p, ok), u)
        else:
            s = self.sampler.sample(u)
        pdf = np.where(ok, s["pdf"], 0).astype(np.float32)
        rad = self._pixels[s["pixel_y"], s["pixel_x"]] * np.float32(self._scale)
        with np.errstate(divide="ignore", invalid="ignore"):
            weight = np.where((pdf > 0)[:, None], rad / pdf[:, None], 0).astype(np.float32)
        d = _vec3(np.asarray(s["direction"]))
        ds = dr.zeros(mi.DirectionSample3f, n)
        ds.d = d
        ds.p = dr.fma(d, mi.Float(2 * self.radius), it.p)
        ds.n = -d
        ds.pdf = mi.Float(pdf)
        ds.dist = mi.Float(np.inf)
        ds.delta = mi.Bool(False)
        ds.time = it.time
        ds.emitter = mi.EmitterPtr(self)
        w = _color(weight)
        # Evaluated, not literal, fields: Dr.Jit would compile the kernels
        # that scatter literals back into the wavefront anew for every lane
        # count (a new count each render).
        dr.make_opaque(ds, w)
        return ds, w

    def pdf_direction(self, it: Any, ds: Any, active: Any = True) -> Any:
        _guard()
        n = _lanes(it.p, ds.d, active)
        d = np.array(_np(ds.d, n), np.float32)
        ok = _np(active, n).astype(bool) & _valid(d)
        d[~ok] = (0.0, 1.0, 0.0)
        if self.grid is not None:
            pdf = self.grid.pdf(self._cells(_np(it.p, n), ok), d)
        else:
            pdf = self.sampler.pdf(d)
        return mi.Float(np.where(ok, pdf, 0).astype(np.float32))

    def sample_ray(self, time: Any, sample1: Any, sample2: Any, sample3: Any,
                   active: Any = True) -> Any:
        raise NotImplementedError("adaptenv emitter: sample_ray (light tracing) is not provided")

    def sample_position(self, time: Any, sample: Any, active: Any = True) -> Any:
        raise NotImplementedError("adaptenv emitter: sample_position is not provided")

    def pdf_position(self, ps: Any, active: Any = True) -> Any:
        return dr.zeros(mi.Float, dr.width(ps.p))

    def sample_wavelengths(self, si: Any, sample: Any, active: Any = True) -> Any:
        return dr.zeros(mi.Spectrum, dr.width(sample)), mi.Spectrum(1.0)

    def bbox(self) -> Any:
        return mi.ScalarBoundingBox3f()

    def traverse(self, callback: Any) -> None:
        pass

    def parameters_changed(self, keys: Any = None) -> None:
        pass

    def to_string(self) -> str:
        w, h = self._wh
        mode = "adaptive" if self.grid is not None else "classical"
        return f"AdaptenvEmitter[{w}x{h}, scale={self._scale}, {mode}]"

    # ---- the adaptive light grid -------------------------------------------------------

    def use_grid(self, grid: Optional[LightGrid], camera_position: Any = None) -> None:
        """Samples from `grid` (a committed LightGrid of this emitter's sampler)
        from now on; None goes back to the classical sampler."""
        if grid is not None and grid.sampler is not self.sampler:
            raise ValueError("the grid must be built on this emitter's sampler")
        self.grid = grid
        if camera_position is not None:
            self._camera = np.asarray(camera_position, np.float32).reshape(3)

    def learn(self, scene: Any, *, sensor: int = 0, points_per_cell: Optional[int] = None,
              max_points: int = 1 << 18, seed: int = 0, passes: int = 1,
              **grid_options: Any) -> LightGrid:
        """The learning pass: builds a light grid in the camera space of the
        scene's sensor, traces the learning rays of points the sensor's rays
        hit with ``scene.ray_test`` (value = visibility * max(0, n . omega)),
        commits, and samples from it from then on. `points_per_cell`
        defaults to the grid's advice (info.points_per_cell) per cell the
        sensor sees, `passes` > 1 adds progressive passes whose rays follow
        each cell's committed distribution. Returns the grid."""
        self.bind(scene)
        cam = scene.sensors()[sensor]
        m = np.asarray(cam.world_transform().matrix, np.float64)
        if m.ndim == 3:
            m = m[..., 0]
        r = m[:3, :3] / np.linalg.norm(m[:3, :3], axis=0)  # perspective cameras may hold a scale
        opts = dict(self._grid_options)
        opts.update(grid_options)
        grid = LightGrid(self.sampler, camera_position=m[:3, 3], world_to_camera=r.T, **opts)
        self._camera = m[:3, 3].astype(np.float32)
        rng = np.random.default_rng(seed)
        film = cam.film().crop_size()
        fw, fh = int(film[0]), int(film[1])
        # Cells the sensor sees, from its rays over the film.
        with wavefront():
            probe = _sensor_rays(cam, rng.random((4096, 2)), rng)
            cells_seen = np.unique(grid.cell_of_direction(
                np.ascontiguousarray(probe @ r, np.float32)))  # camera space = R^T world
            ppc = points_per_cell or max(1, int(grid.info.points_per_cell))
            total = int(min(max_points, max(ppc * cells_seen.size, 1)))
            for p in range(max(1, passes)):
                self._learn_pass(scene, cam, grid, total, rng, fw, fh,
                                 progressive=p > 0, seed=seed * 1_000_003 + p * (1 << 40))
                grid.commit()
        self.use_grid(grid)
        return grid

    def _learn_pass(self, scene: Any, cam: Any, grid: LightGrid, total: int, rng: Any,
                    fw: int, fh: int, progressive: bool, seed: int) -> None:
        # Stratified film positions: a jittered grid with about `total` points.
        ny = max(1, int(round(np.sqrt(total * fh / fw))))
        nx = max(1, int(round(total / ny)))
        jj, ii = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
        pos = np.stack([(ii.ravel() + rng.random(ii.size)) / nx,
                        (jj.ravel() + rng.random(jj.size)) / ny], axis=1)
        ray = cam.sample_ray(0.0, 0.5, mi.Point2f(pos.T.astype(np.float32)),
                             mi.Point2f(0.5, 0.5))[0]
        si = scene.ray_intersect(ray)
        hit = _np(si.is_valid(), pos.shape[0]).astype(bool)
        idx = np.nonzero(hit)[0]
        if idx.size == 0:
            return
        si = dr.gather(type(si), si, mi.UInt32(idx.astype(np.uint32)))
        pts = _np(si.p, idx.size)
        nrm = _np(si.sh_frame.n, idx.size).astype(np.float64)
        wi = _np(si.to_world(si.wi), idx.size)
        nrm = np.where((np.sum(nrm * wi, axis=1) < 0)[:, None], -nrm, nrm)  # face the viewer
        cells = np.atleast_1d(grid.cell_of_point(np.ascontiguousarray(pts, np.float32)))
        ray_lists, owners = [], []
        for k in range(idx.size):
            rays = grid.learning_rays(seed + k, int(cells[k]) if progressive else None)
            ray_lists.append(rays)
            owners.append(np.full(rays.size, k, np.int64))
        rays_all = np.concatenate(ray_lists)
        owner = np.concatenate(owners)
        dirs = np.asarray(rays_all["direction"], np.float64)
        # Shadow rays leave each point as Interaction3f.spawn_ray does (origin
        # pushed off the surface, to the side of the direction), in numpy:
        # gathering whole interactions per ray would cost more than tracing.
        ng = _np(si.n, idx.size).astype(np.float64)
        off = (1.0 + np.max(np.abs(pts), axis=1)) * float(mi.math.RayEpsilon)
        side = np.where(np.sum(ng[owner] * dirs, axis=1) >= 0, 1.0, -1.0)
        origins = pts[owner] + (side * off[owner])[:, None] * ng[owner]
        shadow = mi.Ray3f(_vec3(origins), _vec3(dirs))
        occluded = _np(scene.ray_test(shadow), owner.size).astype(bool)
        cos = np.clip(np.sum(dirs * nrm[owner], axis=1), 0.0, 1.0)
        values = np.where(occluded, 0.0, cos).astype(np.float32)
        start = 0
        for k, rays in enumerate(ray_lists):
            grid.report(int(cells[k]), rays, values[start:start + rays.size])
            start += rays.size


def _sensor_rays(cam: Any, pos: np.ndarray, rng: Any) -> np.ndarray:
    ray = cam.sample_ray(0.0, 0.5, mi.Point2f(pos.T.astype(np.float32)), mi.Point2f(0.5, 0.5))[0]
    return np.asarray(_np(ray.d, pos.shape[0]), np.float64)


def _valid(d: np.ndarray) -> np.ndarray:
    return np.all(np.isfinite(d), axis=1) & np.any(d != 0, axis=1)


def register() -> None:
    """Registers the plugin "adaptenv" with the current Mitsuba variant
    (done on import when a variant is set; call it again after changing
    variant)."""
    mi.register_emitter(PLUGIN_NAME, lambda props: AdaptenvEmitter(props))


if mi.variant() is not None:
    register()
