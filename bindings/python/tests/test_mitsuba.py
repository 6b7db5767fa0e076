"""adaptenv inside Mitsuba 3 (adaptenv.mitsuba, variant llvm_ad_rgb): the
plugin against Mitsuba's own envmap on the same EXR, Mitsuba's chi-square
test on sample_direction / pdf_direction, renders against envmap's, and the
light grid learned through scene.ray_test.

Needs `pip install mitsuba` and a libLLVM >= 16 (Dr.Jit aborts on LLVM 15):
$DRJIT_LIBLLVM_PATH, or the repository's scripts/find-libllvm.sh, which
finds one or fetches Debian's libllvm19 (apt-get download, dpkg -x).
With ADAPTENV_REQUIRE_MITSUBA=1 (scripts/test.sh sets it) a missing
Mitsuba or LLVM fails instead of skipping."""
from __future__ import annotations

import importlib.util
import os
import subprocess

import numpy as np
import pytest


def _unavailable(reason: str) -> None:
    if os.environ.get("ADAPTENV_REQUIRE_MITSUBA") == "1":
        pytest.fail(reason, pytrace=False)
    pytest.skip(reason, allow_module_level=True)


if importlib.util.find_spec("mitsuba") is None:
    _unavailable("Mitsuba 3 is not installed (pip install mitsuba)")

_SCRIPT = os.path.join(os.path.dirname(__file__), "..", "..", "..", "scripts", "find-libllvm.sh")


def _llvm() -> str:
    """A libLLVM for Dr.Jit, or a skip with the reason."""
    path = os.environ.get("DRJIT_LIBLLVM_PATH")
    if path and os.path.isfile(path):
        return path
    if not os.path.isfile(_SCRIPT):
        _unavailable("no DRJIT_LIBLLVM_PATH and no scripts/find-libllvm.sh beside these tests")
    r = subprocess.run(["bash", _SCRIPT], capture_output=True, text=True)
    if r.returncode != 0 or not r.stdout.strip():
        _unavailable("Mitsuba's LLVM variant needs libLLVM >= 16, none found or fetched: "
                     + " / ".join(r.stderr.strip().splitlines()[-3:] or ["?"]))
    return r.stdout.strip()


# Before Dr.Jit is imported: it loads libLLVM when it starts (without the
# variable, the system's, which may be LLVM 15).
os.environ["DRJIT_LIBLLVM_PATH"] = _llvm()
import mitsuba as mi  # noqa: E402

try:
    mi.set_variant("llvm_ad_rgb")
except Exception as e:  # Dr.Jit could not start its LLVM backend
    _unavailable(f"Mitsuba variant llvm_ad_rgb unavailable: {e}")

import drjit as dr  # noqa: E402
from mitsuba.chi2 import ChiSquareTest, SphericalDomain  # noqa: E402

import adaptenv as ae  # noqa: E402
import adaptenv.mitsuba as aem  # noqa: E402

T = mi.ScalarTransform4f


def _sky(w: int, h: int, seed: int = 0) -> np.ndarray:
    """Coarse random radiance with a bright block, every pixel different."""
    rng = np.random.default_rng(seed)
    img = (0.2 + rng.random((h, w, 3))).astype(np.float32)
    img[h // 4:h // 4 + 2, w // 3:w // 3 + 3] *= 40.0
    return img


def _exr(tmp_path, img: np.ndarray, name: str = "sky.exr") -> str:
    p = str(tmp_path / name)
    mi.Bitmap(img).write(p)
    return p


def _rot(axis, angle) -> "mi.ScalarTransform4f":
    return T().rotate(axis, angle)


def _mitsuba_texel_dirs(w: int, h: int, to_world: np.ndarray) -> np.ndarray:
    """World directions where Mitsuba's envmap shows texel (x, y) exactly:
    u = (x + 0.5) / W, v = y / (H - 1) (its rows span pole to pole); the pole
    rows a hair inside. (H, W, 3)."""
    u = (np.arange(w) + 0.5) / w
    v = np.clip(np.arange(h) / (h - 1), 1e-6, 1 - 1e-6)
    th, ph = np.pi * v[:, None], 2 * np.pi * u[None, :]
    local = np.stack([np.sin(ph) * np.sin(th), np.broadcast_to(np.cos(th), (h, w)),
                      -np.cos(ph) * np.sin(th)], axis=-1)  # u = atan2(x, -z) / 2pi
    return local @ to_world.T


def _eval(emitter, d: np.ndarray) -> np.ndarray:
    si = dr.zeros(mi.SurfaceInteraction3f, d.shape[0])
    si.wi = mi.Vector3f(np.ascontiguousarray(-d.T, np.float32))
    with aem.wavefront():
        return np.asarray(emitter.eval(si)).T


_AXIS = [float(v) for v in np.array([0.3, 1, -0.2]) / np.linalg.norm([0.3, 1, -0.2])]
TO_WORLDS = {"identity": T(), "rotated": _rot(_AXIS, 73.0) @ _rot([1, 0, 0], -20)}


@pytest.mark.parametrize("which", sorted(TO_WORLDS))
def test_same_pixels_in_the_same_directions_as_envmap(tmp_path, which):
    w, h = 24, 12
    img = _sky(w, h)
    path = _exr(tmp_path, img)
    props = {"filename": path, "scale": 1.7, "to_world": TO_WORLDS[which]}
    theirs = mi.load_dict({"type": "envmap", **props})
    ours = mi.load_dict({"type": "adaptenv", **props})
    assert isinstance(ours, aem.AdaptenvEmitter)
    r = np.asarray(TO_WORLDS[which].matrix, np.float64)[:3, :3]
    d = _mitsuba_texel_dirs(w, h, r).reshape(-1, 3)
    want = (img * np.float32(1.7)).reshape(-1, 3)
    # Mitsuba's envmap shows pixel (x, y) of the file there (its texel
    # centre), and so does the adaptenv emitter, for every pixel off the
    # poles (where envmap's first and last rows shrink to a point).
    inner = slice(w, (h - 1) * w)
    np.testing.assert_allclose(_eval(theirs, d)[inner], want[inner], rtol=2e-3)
    np.testing.assert_array_equal(_eval(ours, d)[inner], want[inner])
    # The adaptenv emitter is constant over each of its pixels: at its own
    # pixel centres, and at any point inside, it is that pixel.
    yy, xx = np.meshgrid(np.arange(h) + 0.5, np.arange(w) + 0.5, indexing="ij")
    centres = ours.map.pixel_to_direction(xx, yy).reshape(-1, 3)
    np.testing.assert_array_equal(_eval(ours, centres), want)
    # Mirror or shift checks: a map flipped left-right or up-down is not equal.
    assert not np.allclose(_eval(ours, d), (img[:, ::-1] * 1.7).reshape(-1, 3))
    assert not np.allclose(_eval(ours, d), (img[::-1] * 1.7).reshape(-1, 3))


def test_radiance_lookup_is_the_librarys_pixel_mapping(tmp_path):
    w, h = 40, 20
    ours = mi.load_dict({"type": "adaptenv", "filename": _exr(tmp_path, _sky(w, h)),
                         "to_world": TO_WORLDS["rotated"]})
    d = np.random.default_rng(3).normal(size=(20000, 3)).astype(np.float32)
    d[:100] = [[0, 1, 0], [0, -1, 0], [1, 0, 0], [0, 0, -1]] * 25  # poles and the seam
    x, y = ours._pixel_of(d)
    cx, cy = ours.map.direction_to_pixel(d)
    assert np.mean((x == cx) & (y == cy)) > 0.9995
    np.testing.assert_array_equal(_eval(ours, d), ours.map.eval(d) * np.float32(1.0))


def test_to_world_must_be_a_rotation(tmp_path):
    path = _exr(tmp_path, _sky(8, 4))
    with pytest.raises(Exception, match="rotation"):
        mi.load_dict({"type": "adaptenv", "filename": path, "to_world": T().scale([1, 2, 1])})


def _interaction(p=(0.0, 0.0, 0.0)):
    it = dr.zeros(mi.Interaction3f, 1)
    it.p = mi.Point3f(*(float(v) for v in p))
    return it


def _chi2(emitter, it) -> ChiSquareTest:
    def sample(u):
        ds, _ = emitter.sample_direction(it, mi.Point2f(u))
        return ds.d

    def pdf(d):
        ds = dr.zeros(mi.DirectionSample3f, dr.width(d))
        ds.d = d
        return emitter.pdf_direction(it, ds)

    with aem.wavefront():
        test = ChiSquareTest(domain=SphericalDomain(), sample_func=sample, pdf_func=pdf,
                             sample_dim=2, sample_count=1_000_000, res=31, ires=64)
        ok = test.run()
    assert ok, test.messages
    return test


@pytest.mark.parametrize("which", sorted(TO_WORLDS))
def test_chi2_classical(tmp_path, which):
    ours = mi.load_dict({"type": "adaptenv", "filename": _exr(tmp_path, _sky(32, 16)),
                         "to_world": TO_WORLDS[which], "scale": 3.0})
    _chi2(ours, _interaction())


def test_chi2_rejects_a_wrong_pdf(tmp_path, monkeypatch):
    """The chi-square setup has power: a pdf of another map is rejected."""
    monkeypatch.chdir(tmp_path)  # where a failing ChiSquareTest writes chi2_data.py
    ours = mi.load_dict({"type": "adaptenv", "filename": _exr(tmp_path, _sky(32, 16))})
    other = ae.Sampler(ae.EnvMap(_sky(32, 16, seed=5)))

    def sample(u):
        return ours.sample_direction(_interaction(), mi.Point2f(u))[0].d

    def pdf(d):
        return mi.Float(other.pdf(np.ascontiguousarray(np.asarray(d).T, np.float32)))

    with aem.wavefront():
        test = ChiSquareTest(domain=SphericalDomain(), sample_func=sample, pdf_func=pdf,
                             sample_dim=2, sample_count=1_000_000, res=31, ires=64)
        assert not test.run()


def room_obj(path: str, windows=((1, 0.8, 2.0, -0.5, 1.0), (2, -1.0, 0.5, 0.6, 1.8))) -> str:
    """An OBJ file of a closed box room [-2, 2] x [0, 2.5] x [-2, 2] (one
    mesh: Mitsuba 3.9 merges separate shapes of one BSDF into a mesh whose
    bounding box is invalid, which breaks envmap's bounding sphere) with
    window holes: (wall, a0, a1, b0, b1) cuts [a0, a1] x [b0, b1] out of
    wall 0..5 = -x, +x, -z, +z, floor, ceiling (a: the wall's first free
    axis, b: its second)."""
    n = 16
    lo, hi = np.array([-2.0, 0.0, -2.0]), np.array([2.0, 2.5, 2.0])
    walls = [(0, lo[0]), (0, hi[0]), (2, lo[2]), (2, hi[2]), (1, lo[1]), (1, hi[1])]
    verts, faces = [], []
    for wi, (axis, c) in enumerate(walls):
        a_ax, b_ax = [k for k in range(3) if k != axis]
        for i in range(n):
            for j in range(n):
                a0 = lo[a_ax] + (hi[a_ax] - lo[a_ax]) * i / n
                a1 = lo[a_ax] + (hi[a_ax] - lo[a_ax]) * (i + 1) / n
                b0 = lo[b_ax] + (hi[b_ax] - lo[b_ax]) * j / n
                b1 = lo[b_ax] + (hi[b_ax] - lo[b_ax]) * (j + 1) / n
                am, bm = (a0 + a1) / 2, (b0 + b1) / 2
                if any(w[0] == wi and w[1] <= am <= w[2] and w[3] <= bm <= w[4] for w in windows):
                    continue
                base = len(verts) + 1
                for aa, bb in ((a0, b0), (a1, b0), (a1, b1), (a0, b1)):
                    v = [0.0, 0.0, 0.0]
                    v[axis], v[a_ax], v[b_ax] = c, aa, bb
                    verts.append(v)
                faces.append((base, base + 1, base + 2))
                faces.append((base, base + 2, base + 3))
    with open(path, "w") as f:
        f.writelines(f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in verts)
        f.writelines(f"f {a} {b} {c}\n" for a, b, c in faces)
    return path


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return room_obj(str(tmp_path_factory.mktemp("room") / "room.obj"))


def _window_box(room: str, env: dict, width=32, height=24, max_depth=3) -> dict:
    """The room (window in the +z wall) around the camera, a ball inside:
    most of the sky is hidden from most points."""
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth},
        "sensor": {"type": "perspective", "fov": 70,
                   "to_world": T().look_at(origin=[0, 1.2, -1.5], target=[0, 0.8, 1], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": width, "height": height,
                            "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent"}},
        "room": {"type": "obj", "filename": room, "face_normals": True,
                 "bsdf": {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance":
                                                       {"type": "rgb", "value": 0.6}}}},
        "ball": {"type": "sphere", "radius": 0.35, "center": [0.3, 0.35, 0.8],
                 "bsdf": {"type": "diffuse"}},
        "env": env,
    }


def _renders(scene, spp: int, seeds) -> np.ndarray:
    return np.stack([np.asarray(aem.render(scene, spp=spp, seed=s))[..., :3] for s in seeds])


def _blocks(imgs: np.ndarray, b: int) -> np.ndarray:
    n, h, w, ch = imgs.shape
    return imgs[:, :h // b * b, :w // b * b].reshape(n, h // b, b, w // b, b, ch).mean(axis=(2, 4))


def _z(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-scores of the difference of the means of two sets of renders."""
    va, vb = a.var(axis=0, ddof=1) / a.shape[0], b.var(axis=0, ddof=1) / b.shape[0]
    return (a.mean(axis=0) - b.mean(axis=0)) / np.sqrt(va + vb + 1e-30)


@pytest.fixture(scope="module")
def sky_file(tmp_path_factory):
    # A coarse map made fine by repetition: envmap's bilinear texels and
    # adaptenv's constant pixels then describe (nearly) the same sky.
    coarse = _sky(32, 16, seed=1)
    fine = np.repeat(np.repeat(coarse, 8, axis=0), 8, axis=1)
    return _exr(tmp_path_factory.mktemp("sky"), fine)


def test_render_matches_envmap_within_noise(sky_file, room):
    to_world = _rot([0, 1, 0], 35.0)
    seeds = range(6)
    env = {"filename": sky_file, "scale": 1.5, "to_world": to_world}
    a = _renders(mi.load_dict(_window_box(room, {"type": "envmap", **env})), 32, seeds)
    b = _renders(mi.load_dict(_window_box(room, {"type": "adaptenv", **env})), 32, seeds)
    assert np.isfinite(b).all() and b.mean() > 0
    za = _z(_blocks(a, 8), _blocks(b, 8))
    assert np.abs(za).max() < 4.5, za
    assert abs(_z(a.mean(axis=(1, 2)), b.mean(axis=(1, 2)))).max() < 4.5
    # The comparison has power: the map turned by 90 degrees is told apart.
    c = _renders(mi.load_dict(_window_box(room, {"type": "adaptenv", **env,
                                           "to_world": _rot([0, 1, 0], 125.0)})), 32, seeds)
    assert np.abs(_z(_blocks(a, 8), _blocks(c, 8))).max() > 8


def test_learning_through_ray_test_and_adaptive_render(sky_file, room):
    env = {"type": "adaptenv", "filename": sky_file, "cells_x": 16, "cells_y": 8,
           "tile_rows": 8, "tile_cols": 16}
    scene = mi.load_dict(_window_box(room, env))
    em = aem.emitter_of(scene)
    seeds = range(6)
    classical = _renders(scene, 32, seeds)
    grid = em.learn(scene, points_per_cell=64)
    info = grid.info
    assert info.committed and info.learning_points > 0
    assert info.cells_adaptive > 0, info
    adaptive = _renders(scene, 32, seeds)
    # Unbiased: the same image within noise; and less noise per pixel.
    z = _z(_blocks(classical, 8), _blocks(adaptive, 8))
    assert np.abs(z).max() < 4.5, z
    assert adaptive.var(axis=0).mean() < classical.var(axis=0).mean()
    # The chi-square test on an adaptive cell, looked up from the shading point.
    ray = scene.sensors()[0].sample_ray(0.0, 0.5, mi.Point2f(0.5, 0.6), mi.Point2f(0.5))[0]
    with aem.wavefront():
        p = np.asarray(scene.ray_intersect(ray).p).ravel()
    cell = grid.cell_of_point(p.astype(np.float32))
    assert grid.cell_info(cell).state == ae.CellState.ADAPTIVE
    _chi2(em, _interaction(p))
    # Back to classical sampling.
    em.use_grid(None)
    assert em.grid is None


def test_symbolic_mode_is_refused_with_a_reason(sky_file, room, capfd):
    scene = mi.load_dict(_window_box(room, {"type": "adaptenv", "filename": sky_file}, 8, 6))
    with pytest.raises(Exception) as e:
        dr.eval(mi.render(scene, spp=1))  # symbolic loops: the Dr.Jit default
    # Dr.Jit wraps the emitter's exception (as the cause, or printed).
    chain, x = [], e.value
    while x is not None:
        chain.append(str(x) + " ".join(getattr(x, "__notes__", [])))
        x = x.__cause__ or x.__context__
    assert "wavefront" in " ".join(chain) + capfd.readouterr().err, chain


def test_named_in_xml_like_envmap(tmp_path):
    path = _exr(tmp_path, _sky(16, 8))
    xml = """<scene version="3.0.0">
      <emitter type="{t}">
        <string name="filename" value="{p}"/>
        <float name="scale" value="2.5"/>
        <transform name="to_world"><rotate y="1" angle="40"/></transform>
      </emitter>
    </scene>"""
    ours = mi.load_string(xml.format(t="adaptenv", p=path)).environment()
    theirs = mi.load_string(xml.format(t="envmap", p=path)).environment()
    assert isinstance(ours, aem.AdaptenvEmitter)
    r = np.asarray(_rot([0, 1, 0], 40).matrix, np.float64)[:3, :3]
    d = _mitsuba_texel_dirs(16, 8, r).reshape(-1, 3)[16:-16]
    want = (_sky(16, 8) * np.float32(2.5)).reshape(-1, 3)[16:-16]
    np.testing.assert_array_equal(_eval(ours, d), want)
    np.testing.assert_allclose(_eval(theirs, d), _eval(ours, d), rtol=2e-3)


def test_progressive_learning_passes(sky_file, room):
    env = {"type": "adaptenv", "filename": sky_file, "cells_x": 16, "cells_y": 8,
           "tile_rows": 8, "tile_cols": 16}
    one = mi.load_dict(_window_box(room, env))
    g1 = aem.emitter_of(one).learn(one, points_per_cell=32)
    two = mi.load_dict(_window_box(room, env))
    g2 = aem.emitter_of(two).learn(two, points_per_cell=32, passes=2)
    assert g2.info.learning_points > g1.info.learning_points
    assert g2.info.committed and g2.info.cells_adaptive > 0
    ray = two.sensors()[0].sample_ray(0.0, 0.5, mi.Point2f(0.5, 0.6), mi.Point2f(0.5))[0]
    with aem.wavefront():
        p = np.asarray(two.ray_intersect(ray).p).ravel()
    assert g2.cell_info(g2.cell_of_point(p.astype(np.float32))).state == ae.CellState.ADAPTIVE
    _chi2(aem.emitter_of(two), _interaction(p))
