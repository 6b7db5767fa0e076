"""LightGrid.report_samples: next-event samples reported as numpy batches,
progressive commits, refused input, and the same committed grid whatever the
order or batching of the reports."""
from __future__ import annotations

import numpy as np
import pytest

import adaptenv as ae
from conftest import luminance, uniforms

CELLS_X, CELLS_Y = 8, 4


def nee_reports(grid: ae.LightGrid, env: ae.EnvMap, cell: int, n: int, seed: int) -> np.ndarray:
    """n next-event samples of shading points in `cell` (normal +Y, a wall
    hiding x below a per-cell threshold), drawn from the grid's commit."""
    s = grid.sample(cell, uniforms(n, seed))
    d = s["direction"]
    visible = (d[:, 0] >= -0.6 + 0.15 * (cell % 9)).astype(np.float32)
    y = luminance(env.eval(d)).astype(np.float32)
    return ae.light_reports(cell, d, s["pdf"], visible, d[:, 1], y, tiles=s["tile"])


def progressive(sampler: ae.Sampler, env: ae.EnvMap, batch: int) -> bytes:
    g = ae.LightGrid(sampler, cells_x=CELLS_X, cells_y=CELLS_Y, num_threads=1)
    for k, per in enumerate((300, 600, 1200)):
        r = np.concatenate([nee_reports(g, env, c, per, 100 * k + c) for c in range(8, 24)])
        for i in range(0, r.size, batch):
            g.report_samples(r[i:i + batch])
        g.commit()
    info = g.info
    assert info.reports == 16 * 2100
    assert info.cells_adaptive > 0
    return g.save()


def test_progressive_same_whatever_the_batches(sky_sampler, sky_map):
    assert progressive(sky_sampler, sky_map, 1 << 30) == progressive(sky_sampler, sky_map, 97)


def test_cell_info_and_states(sky_sampler, sky_map):
    g = ae.LightGrid(sky_sampler, cells_x=CELLS_X, cells_y=CELLS_Y, min_reports=64)
    r = nee_reports(g, sky_map, 3, 10, 1)
    g.report_samples(r)
    r = nee_reports(g, sky_map, 5, 100, 2)
    r["visibility"] = 1.0
    r["cosine"] = 0.5
    g.report_samples(r)
    g.commit()
    assert g.cell_info(3).state == ae.CellState.FEW_REPORTS
    assert g.cell_info(3).reports == 10
    assert g.cell_info(5).state == ae.CellState.UNOCCLUDED
    g.report_samples(r)
    assert g.cell_info(5).reports_skipped == 100
    assert g.info.cells_unoccluded == 1
    assert ae.LIGHT_GRID_DEFAULTS["adaptive_cost"] == pytest.approx(1.05)


def test_split_config(sky_sampler):
    assert ae.LIGHT_GRID_DEFAULTS["split_tiles"] == 0
    assert ae.LIGHT_GRID_DEFAULTS["split_size"] == 2
    ae.LightGrid(sky_sampler, split_tiles=0)
    ae.LightGrid(sky_sampler, split_tiles=16, split_size=4)
    with pytest.raises(ae.InvalidArgumentError):
        ae.LightGrid(sky_sampler, split_size=3)
    with pytest.raises(ae.InvalidArgumentError):
        ae.LightGrid(sky_sampler, split_tiles=17)


def test_tile_from_direction_same_as_given(sky_sampler, sky_map):
    blobs = []
    for given in (True, False):
        g = ae.LightGrid(sky_sampler, cells_x=CELLS_X, cells_y=CELLS_Y)
        r = nee_reports(g, sky_map, 9, 500, 3)
        if not given:
            r["tile"] = ae.REPORT_TILE_UNKNOWN
        g.report_samples(r)
        g.commit()
        blobs.append(g.save())
    assert blobs[0] == blobs[1]


def test_cell_mean_keeps_every_tile(sky_sampler, sky_map):
    g = ae.LightGrid(sky_sampler, cells_x=CELLS_X, cells_y=CELLS_Y, mis_compensation=ae.MIS_CELL_MEAN)
    assert g.info.mis_cell_mean and not g.info.mis_compensated
    for k in range(3):
        g.report_samples(nee_reports(g, sky_map, 12, 3000, 50 + k))
        g.commit()
    assert g.cell_info(12).state == ae.CellState.ADAPTIVE
    plain = ae.LightGrid(sky_sampler, cells_x=CELLS_X, cells_y=CELLS_Y).tile_probabilities(12)
    assert ((g.tile_probabilities(12) > 0) == (plain > 0)).all()
    s = g.sample(12, uniforms(20000, 9))
    assert (g.pdf(12, s["direction"]) == s["pdf"]).all()


def test_refused(sky_sampler, sky_map):
    g = ae.LightGrid(sky_sampler, cells_x=CELLS_X, cells_y=CELLS_Y)
    r = nee_reports(g, sky_map, 1, 4, 4)
    for field, value, err in (("pdf", np.nan, ae.InvalidArgumentError),
                              ("pdf", -1.0, ae.InvalidArgumentError),
                              ("cell", CELLS_X * CELLS_Y, ae.OutOfRangeError),
                              ("visibility", 2.0, ae.InvalidArgumentError),
                              ("contribution", -1.0, ae.InvalidArgumentError)):
        bad = r.copy()
        bad[field][2] = value
        with pytest.raises(err):
            g.report_samples(bad)
    assert g.cell_info(1).reports == 0
    with pytest.raises(ae.InvalidArgumentError):
        g.report_samples(np.zeros(3, np.float32))
    g.report_samples(r[:0])
