"""LightGrid: cells, learning from synthetic occluders, commit, sampling and
pdf per cell, statistics, save/load, refused input."""
from __future__ import annotations

import math

import numpy as np
import pytest

import adaptenv as ae
from conftest import chi2_z, luminance, map_directions, uniforms

CELLS_X, CELLS_Y = 8, 4
LEARNED = range(8, 24)  # rows 1-2 of the 8 x 4 grid
POINTS = 40


def visibility(cell: int, d: np.ndarray) -> np.ndarray:
    """Synthetic occluder of a learning point in `cell` (normal +Y): a wall
    hides every direction with x below a per-cell threshold."""
    threshold = -0.6 + 0.15 * (cell % 9)
    return np.where(d[:, 0] < threshold, 0.0, np.maximum(d[:, 1], 0.0)).astype(np.float32)


def learn(grid: ae.LightGrid, cells=LEARNED, points=POINTS, seed_base=7) -> None:
    for cell in cells:
        for p in range(points):
            grid.learn_point(cell, seed_base + cell * 1000003 + p, lambda d, c=cell: visibility(c, d))


def make_grid(sampler, **kw) -> ae.LightGrid:
    return ae.LightGrid(sampler, cells_x=CELLS_X, cells_y=CELLS_Y, num_threads=2, **kw)


@pytest.fixture(scope="module")
def learned(sky_sampler) -> ae.LightGrid:
    g = make_grid(sky_sampler)
    learn(g)
    learn(g, cells=[0], points=1)  # fewer than min_points
    g.commit()
    return g


def test_defaults_come_from_c(sky_sampler):
    d = ae.LIGHT_GRID_DEFAULTS
    assert d["cells_x"] == ae.lib.AE_DEFAULT_GRID_CELLS_X and d["cells_y"] == ae.lib.AE_DEFAULT_GRID_CELLS_Y
    assert d["estimator"] == ae.LearningEstimator.PER_TILE_ALL
    g = ae.LightGrid(sky_sampler)
    info = g.info
    assert (info.cells_x, info.cells_y) == (d["cells_x"], d["cells_y"])
    assert info.num_cells == g.num_cells == d["cells_x"] * d["cells_y"]
    assert info.num_tiles == sky_sampler.num_tiles and not info.committed
    assert info.cells_unvisited == g.num_cells
    assert g.cell_info(0).state == ae.CellState.UNCOMMITTED


def test_cell_mapping(sky_sampler):
    g = make_grid(sky_sampler)
    d = map_directions(CELLS_X, CELLS_Y).reshape(-1, 3)  # cell centres, in cell order
    np.testing.assert_array_equal(g.cell_of_direction(d), np.arange(CELLS_X * CELLS_Y))
    assert g.cell_of_direction([0.0, 0.0, 1.0]) == (CELLS_Y // 2) * CELLS_X + CELLS_X // 2
    cam = np.array([1.0, 2.0, 3.0])
    g2 = make_grid(sky_sampler, camera_position=cam)
    np.testing.assert_array_equal(g2.cell_of_point(cam + 5 * d), g.cell_of_direction(d))
    assert g2.cell_of_point(cam) == g.cell_of_direction([0, 0, 1])  # the camera itself: +Z
    with pytest.raises(ae.AdaptenvError):
        g.cell_of_direction([[0.0, 0.0, 0.0]])
    with pytest.raises(ae.AdaptenvError):
        g.cell_of_point([[np.nan, 0.0, 0.0]])


def test_learning_rays(sky_sampler):
    g = make_grid(sky_sampler)
    r = g.learning_rays(42)
    assert r.dtype == ae.LEARNING_RAY_DTYPE and 0 < r.size <= g.rays_per_point
    np.testing.assert_array_equal(r, g.learning_rays(42))  # same seed, same rays
    assert not np.array_equal(r["direction"], g.learning_rays(43)["direction"])
    np.testing.assert_allclose(np.linalg.norm(r["direction"], axis=1), 1, atol=1e-6)
    # the default estimator sends one ray into every tile with energy
    assert sorted(r["tile"].tolist()) == list(range(sky_sampler.info.tiles_with_energy))


def test_learning_rays_facing(sky_sampler):
    g = make_grid(sky_sampler)
    r = g.learning_rays(42)
    n = np.array([0.2, 1.0, -0.3])
    f = g.learning_rays(42, normal=n)
    # the same rays in order, less some wholly behind the surface
    assert 0 < f.size < r.size
    kept = np.isin(r["tile"], f["tile"])
    np.testing.assert_array_equal(r[kept], f)
    assert np.all(r["direction"][~kept] @ n.astype(np.float32) < 0)
    with pytest.raises(ae.InvalidArgumentError):
        g.learning_rays(42, normal=[0.0, 0.0, 0.0])
    with pytest.raises(ae.InvalidArgumentError):
        g.learning_rays(42, cell=0, normal=n)


def test_learn_commit_statistics(sky_sampler, learned):
    info = learned.info
    assert info.committed
    assert info.cells_adaptive >= 12, info
    assert info.cells_unvisited == CELLS_X * CELLS_Y - len(LEARNED) - 1 and info.cells_few_points == 1
    assert info.learning_points == len(LEARNED) * POINTS + 1
    assert info.committed_bytes > 0 and info.bytes >= info.committed_bytes
    ci = learned.cell_info(0)
    assert ci.state == ae.CellState.FEW_POINTS and ci.points == 1
    assert learned.cell_info(30).state == ae.CellState.UNVISITED
    states = learned.cell_states()
    assert np.count_nonzero(states == ae.CellState.ADAPTIVE) == info.cells_adaptive
    assert "adaptive" in repr(learned)


def adaptive_cells(grid):
    return [c for c in LEARNED if grid.cell_info(c).state == ae.CellState.ADAPTIVE]


def test_cell_distributions(sky_sampler, learned):
    classical = sky_sampler.tile_probabilities()
    energy = np.array([t.energy for t in sky_sampler.tile_infos()])
    centres = np.array([[(r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2] for r in (t.rect for t in sky_sampler.tile_infos())])
    tile_dir = sky_sampler.envmap.pixel_to_direction(centres[:, 0], centres[:, 1])
    for cell in adaptive_cells(learned)[:4]:
        tp = learned.tile_probabilities(cell)
        assert tp.sum() == pytest.approx(1.0, abs=1e-9)
        assert np.all(tp[energy > 0] > 0), "defensive share keeps every tile with energy"
        assert np.max(np.abs(tp - classical) / classical) > 0.1, "learned something"
        hidden = (visibility(cell, tile_dir) == 0) & (tile_dir[:, 1] > 0.2)
        if hidden.any():
            assert tp[hidden].sum() < classical[hidden].sum(), "occluded tiles lose probability"
    for cell in (0, 30):  # fallbacks share the classical distribution
        np.testing.assert_array_equal(learned.tile_probabilities(cell), classical)


def test_sample_pdf_consistency_and_chi_square(sky_map, sky_sampler, learned):
    cell = adaptive_cells(learned)[0]
    n = 100_000
    s = learned.sample(cell, uniforms(n, 21))
    np.testing.assert_array_equal(learned.pdf(cell, s["direction"]), s["pdf"])
    # per-element cells
    cells = np.array([cell, 0, 30, cell] * 5)
    s2 = learned.sample(cells, uniforms(20, 22))
    np.testing.assert_array_equal(learned.pdf(cells, s2["direction"]), s2["pdf"])
    # tile frequencies against the cell's distribution
    counts = np.bincount(s["tile"], minlength=learned.num_tiles)
    z = chi2_z(counts, learned.tile_probabilities(cell) * n)
    assert abs(z) < 4.5, f"tile chi-square z = {z:.2f}"
    # the pdf integrates to 1
    h, w = sky_map.shape
    pdf = learned.pdf(cell, map_directions(w, h)).reshape(h, w)
    omega = sky_map.row_solid_angle(np.arange(h))[:, None]
    assert float((pdf * omega).sum()) == pytest.approx(1.0, abs=2e-4)


def test_arrays_match_single_calls(sky_sampler, learned):
    """The array calls (C batch API) give what one call per element gives."""
    rng = np.random.default_rng(5)
    u = rng.random((3000, 2), dtype=np.float32)
    cells = rng.integers(0, learned.num_cells, 3000).astype(np.uint32)
    s = learned.sample(cells, u)
    for i in range(0, 3000, 97):
        learned.prefetch(int(cells[i]), u[i])  # a hint: the same answer after it
        one = learned.sample(int(cells[i]), u[i])
        assert one["tile"] == s["tile"][i] and one["pdf"] == s["pdf"][i]
        assert one["pixel_x"] == s["pixel_x"][i] and one["pixel_y"] == s["pixel_y"][i]
    p = learned.pdf(cells, s["direction"])
    assert (p == s["pdf"]).all()
    for i in range(0, 3000, 97):
        assert learned.pdf(int(cells[i]), s["direction"][i]) == p[i]
    pts = rng.normal(size=(500, 3)).astype(np.float32)
    got = learned.cell_of_point(pts)
    assert all(learned.cell_of_point(pts[i]) == got[i] for i in range(500))
    with pytest.raises(ae.OutOfRangeError):
        learned.sample(np.full(4, learned.num_cells, np.uint32), u[:4])
    learned.prefetch(learned.num_cells, [0.5, 0.5])  # ignored, as in C
    learned.prefetch(0, [np.nan, 0.5])
    learned.prefetch(-1, [0.5, 0.5])


def test_unbiased_and_better_than_classical(sky_map, sky_sampler, learned):
    """Both distributions estimate the same occluded, cosine-weighted
    integral; the learned one with less variance."""
    cell = max(adaptive_cells(learned), key=lambda c: learned.cell_info(c).estimated_gain)
    assert learned.cell_info(cell).estimated_gain > 1.0
    n = 100_000

    def estimate(s):
        f = luminance(sky_map.eval(s["direction"]).astype(np.float64)) * visibility(cell, s["direction"])
        return f / s["pdf"]

    a = estimate(learned.sample(cell, uniforms(n, 23)))
    b = estimate(sky_sampler.sample(uniforms(n, 24)))
    sigma = math.sqrt(a.var() / n + b.var() / n)
    assert abs(a.mean() - b.mean()) < 4.5 * sigma
    assert a.var() < b.var()


def test_unvisited_cell_samples_like_classical(sky_sampler, learned):
    u = uniforms(2000, 25)
    a, b = learned.sample(30, u), sky_sampler.sample(u)
    np.testing.assert_array_equal(a["pdf"], b["pdf"])
    np.testing.assert_array_equal(a["pixel_x"], b["pixel_x"])
    np.testing.assert_array_equal(a["tile"], b["tile"])


def test_progressive_pass(sky_sampler):
    g = make_grid(sky_sampler)
    learn(g, cells=[9, 10], points=10)
    g.commit()
    before = g.tile_probabilities(9)
    for p in range(10):
        g.learn_point(9, 900 + p, lambda d: visibility(9, d), progressive=True)
    g.commit()
    assert g.info.learning_points == 30
    assert g.tile_probabilities(9).sum() == pytest.approx(1.0, abs=1e-9)
    assert not np.array_equal(before, g.tile_probabilities(9))


def test_save_load_round_trip(sky_sampler, learned):
    blob = learned.save()
    assert isinstance(blob, bytes) and len(blob) > 0
    g = make_grid(sky_sampler)
    g.load(blob)
    assert g.info.committed and g.info.cells_adaptive == learned.info.cells_adaptive
    u = uniforms(1000, 26)
    for cell in (0, 9, 15, 30):
        np.testing.assert_array_equal(g.tile_probabilities(cell), learned.tile_probabilities(cell))
        np.testing.assert_array_equal(g.sample(cell, u), learned.sample(cell, u))
    for cell in range(g.num_cells):  # the committed part of each cell, defensive share included
        a, b = learned.cell_info(cell), g.cell_info(cell)
        assert (a.state, a.estimated_gain, a.alpha) == (b.state, b.estimated_gain, b.alpha)
    assert any(learned.cell_info(c).alpha > 0 for c in range(g.num_cells))
    assert g.save() == blob
    g.load(bytearray(blob))
    g.load(memoryview(blob))


def test_corrupt_and_mismatched_blobs(sky_sampler, learned):
    blob = learned.save()
    g = make_grid(sky_sampler)
    flipped = bytearray(blob)
    flipped[len(blob) // 2] ^= 0x40
    for bad in (bytes(flipped), blob[:-7], blob[: len(blob) // 3], b"", b"\0" * 64):
        with pytest.raises(ae.CorruptDataError) as e:
            g.load(bad)
        assert e.value.status == ae.Status.CORRUPT_DATA and e.value.message
    assert not g.info.committed, "a failed load leaves the grid unchanged"
    other = ae.LightGrid(sky_sampler, cells_x=16, cells_y=8)
    with pytest.raises(ae.MismatchError):
        other.load(blob)
    with pytest.raises(ae.InvalidArgumentError):
        g.load("not bytes")


def test_reset(sky_sampler):
    g = make_grid(sky_sampler)
    learn(g, cells=[9], points=5)
    g.commit()
    g.reset()
    info = g.info
    assert not info.committed and info.learning_points == 0 and info.learning_bytes == 0
    assert g.cell_info(9).state == ae.CellState.UNCOMMITTED


def test_drop_learning(sky_sampler):
    g = make_grid(sky_sampler)
    learn(g, cells=[9], points=5)
    g.commit()
    blob = g.save()
    assert g.info.learning_bytes > 0
    g.drop_learning()
    info = g.info
    assert info.committed and info.learning_bytes == 0
    assert g.save() == blob


def test_bad_reports(sky_sampler):
    g = make_grid(sky_sampler)
    rays = g.learning_rays(1)
    values = np.full(rays.size, 0.5, np.float32)
    with pytest.raises(ae.OutOfRangeError):
        g.report(g.num_cells, rays, values)
    bad = values.copy()
    bad[3] = np.nan
    with pytest.raises(ae.AdaptenvError):
        g.report(1, rays, bad)
    with pytest.raises(ae.InvalidArgumentError):
        g.report(1, rays, values[:-1])
    with pytest.raises(ae.InvalidArgumentError):
        g.report(1, rays["direction"], values)
    g.report(1, rays[:0], values[:0])  # a point whose rays were all skipped
    assert g.info.learning_points == 1
    with pytest.raises(ae.OutOfRangeError):
        g.sample(g.num_cells, [[0.5, 0.5]])
    with pytest.raises(ae.OutOfRangeError):
        g.tile_probabilities(-1)
    with pytest.raises(ae.InvalidArgumentError):
        ae.LightGrid(sky_sampler, alpha=0.0)
    with pytest.raises(ae.InvalidArgumentError):
        ae.LightGrid(sky_sampler, estimator="psychic")
    with pytest.raises(ae.AdaptenvError):
        ae.LightGrid(sky_sampler, cells_x=0)


def test_mis_compensation(sky_map, sky_sampler):
    """MIS compensation: the grid samples max(0, I - mean I): pdf 0 below the
    mean (the dim ground), pdf(sample) == sample.pdf > 0, the pdf integrates
    to 1 before and after learning; a constant map keeps the classical one."""
    g = make_grid(sky_sampler, mis_compensation=True)
    info = g.info
    assert info.mis_compensated and not info.mis_skipped
    assert not make_grid(sky_sampler).info.mis_compensated
    ground = np.array([[0.3, -0.9, 0.1]], np.float32)
    assert g.pdf(5, ground)[0] == 0.0 and sky_sampler.pdf(ground)[0] > 0
    learn(g, cells=range(8, 16), points=10)
    g.commit()
    h, w = sky_map.shape
    omega = sky_map.row_solid_angle(np.arange(h))[:, None]
    for cell in (10, 30):
        s = g.sample(cell, uniforms(5000, 27))
        assert np.all(s["pdf"] > 0)
        np.testing.assert_array_equal(g.pdf(cell, s["direction"]), s["pdf"])
        pdf = g.pdf(cell, map_directions(w, h)).reshape(h, w)
        assert float((pdf * omega).sum()) == pytest.approx(1.0, abs=2e-4)
    const = ae.Sampler(ae.EnvMap(np.full((16, 32, 3), 2.0, np.float32)))
    gc = ae.LightGrid(const, cells_x=4, cells_y=2, mis_compensation=True)
    assert gc.info.mis_skipped and not gc.info.mis_compensated
    u = uniforms(500, 28)
    np.testing.assert_array_equal(gc.sample(3, u)["pdf"], const.sample(u)["pdf"])
