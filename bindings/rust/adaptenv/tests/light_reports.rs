//! Next-event reports (`LightGrid::report_samples`): progressive commits from
//! several threads give the same committed grid as one thread, the new cell
//! states, refused input.

mod common;

use adaptenv::{CellState, LightGrid, LightGridConfig, LightReport, Sampler, SamplerConfig, Status};
use common::{Rng, sky_map};

fn nee_reports(grid: &LightGrid<'_>, map: &adaptenv::EnvMap, cell: u32, n: usize, seed: u64) -> Vec<LightReport> {
    let mut rng = Rng::new(seed);
    let threshold = -0.6 + 0.15 * (cell % 9) as f32;
    (0..n)
        .map(|_| {
            let s = grid.sample(cell, rng.u2()).unwrap();
            let rgb = map.eval(s.direction).unwrap();
            let y = 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2];
            let v = if s.direction[0] < threshold { 0.0 } else { 1.0 };
            LightReport::new(cell, s.direction, s.pdf, v, s.direction[1], y, Some(s.tile))
        })
        .collect()
}

fn progressive(sampler: &Sampler<'_>, map: &adaptenv::EnvMap, threads: usize) -> Vec<u8> {
    let cfg = LightGridConfig::new().cells(8, 4).num_threads(1);
    let mut grid = LightGrid::with_config(sampler, &cfg).unwrap();
    for (k, per) in [300usize, 600, 1200].into_iter().enumerate() {
        let reports: Vec<LightReport> =
            (0..32).flat_map(|c| nee_reports(&grid, map, c, per, 100 * k as u64 + c as u64)).collect();
        let chunk = reports.len().div_ceil(threads);
        std::thread::scope(|s| {
            for part in reports.chunks(chunk) {
                let g = &grid;
                s.spawn(move || {
                    for batch in part.chunks(53) {
                        g.report_samples(batch).unwrap();
                    }
                });
            }
        });
        grid.commit().unwrap();
    }
    let info = grid.info().unwrap();
    assert_eq!(info.reports, 32 * 2100);
    assert!(info.cells_adaptive > 0, "{info:?}");
    grid.save().unwrap()
}

#[test]
fn reports_from_threads_commit_the_same_grid() {
    let map = sky_map(128, 64);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new()).unwrap();
    let one = progressive(&sampler, &map, 1);
    assert_eq!(one, progressive(&sampler, &map, 4));
}

#[test]
fn states_and_refused_reports() {
    let map = sky_map(128, 64);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new()).unwrap();
    let cfg = LightGridConfig::new().cells(8, 4).min_reports(64);
    assert_eq!(cfg.get_min_reports(), 64);
    let mut grid = LightGrid::with_config(&sampler, &cfg).unwrap();
    let few = nee_reports(&grid, &map, 3, 10, 1);
    grid.report_samples(&few).unwrap();
    let clear: Vec<LightReport> = nee_reports(&grid, &map, 5, 100, 2)
        .iter()
        .map(|r| LightReport::new(5, r.direction(), r.pdf(), 1.0, 0.5, 1.0, None))
        .collect();
    grid.report_samples(&clear).unwrap();
    grid.commit().unwrap();
    assert_eq!(grid.cell_info(3).unwrap().state, CellState::FewReports);
    assert_eq!(grid.cell_info(3).unwrap().reports, 10);
    assert_eq!(grid.cell_info(5).unwrap().state, CellState::Unoccluded);
    grid.report_samples(&clear).unwrap();
    assert_eq!(grid.cell_info(5).unwrap().reports_skipped, 100);

    let good = few[0];
    let d = good.direction();
    for (bad, status) in [
        (LightReport::new(1, d, f32::NAN, 1.0, 1.0, 1.0, None), Status::InvalidArgument),
        (LightReport::new(1, d, -1.0, 1.0, 1.0, 1.0, None), Status::InvalidArgument),
        (LightReport::new(32, d, 1.0, 1.0, 1.0, 1.0, None), Status::OutOfRange),
        (LightReport::new(1, d, 1.0, 1.0, 1.0, -1.0, None), Status::InvalidArgument),
    ] {
        let err = grid.report_samples(&[good, bad]).unwrap_err();
        assert_eq!(err.status(), status, "{err}");
    }
    assert_eq!(grid.cell_info(1).unwrap().reports, 0);
    grid.report_samples(&[]).unwrap();
}

#[test]
fn cell_mean_keeps_every_tile() {
    let map = sky_map(128, 64);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new()).unwrap();
    let mut grid = LightGrid::with_config(&sampler, &LightGridConfig::new().cells(8, 4).mis_cell_mean()).unwrap();
    assert!(grid.info().unwrap().mis_cell_mean);
    for k in 0..3 {
        let r = nee_reports(&grid, &map, 12, 3000, 50 + k);
        grid.report_samples(&r).unwrap();
        grid.commit().unwrap();
    }
    assert_eq!(grid.cell_info(12).unwrap().state, CellState::Adaptive);
    let plain = LightGrid::with_config(&sampler, &LightGridConfig::new().cells(8, 4)).unwrap();
    let (p, q) = (grid.tile_probabilities(12).unwrap(), plain.tile_probabilities(12).unwrap());
    assert!(p.iter().zip(&q).all(|(a, b)| (*a > 0.0) == (*b > 0.0)));
}
