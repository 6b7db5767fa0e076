//! The light grid: learning, commit, sampling/pdf consistency, a chi-square
//! test of the tile choice, and save/load of the committed blob.

mod common;

use adaptenv::{CellState, LightGrid, LightGridConfig, Sample, Sampler, SamplerConfig};
use common::{Rng, chi2, chi2_bound, learn, sky_map};

fn grid_config() -> LightGridConfig {
    LightGridConfig::new().cells(8, 4).num_threads(2)
}

#[test]
fn uncommitted_grid_samples_like_the_sampler() {
    let map = sky_map(64, 32);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let grid = LightGrid::with_config(&sampler, &grid_config()).unwrap();
    let info = grid.info().unwrap();
    assert_eq!((info.cells_x, info.cells_y, info.num_cells, info.num_tiles), (8, 4, 32, 32));
    assert!(!info.committed);
    assert_eq!(grid.cell_info(3).unwrap().state, CellState::Uncommitted);
    let mut rng = Rng::new(10);
    for _ in 0..2000 {
        let u = rng.u2();
        assert_eq!(grid.sample(5, u).unwrap(), sampler.sample(u).unwrap());
    }
    // Cells: camera +Z is the centre of the grid.
    let c = grid.cell_of_direction([0.0, 0.0, 1.0]).unwrap();
    assert_eq!(c, 2 * 8 + 4); // row 2 (theta = pi/2), column 4
    assert_eq!(grid.cell_of_point([0.0, 0.0, 5.0]).unwrap(), c);
}

#[test]
fn learned_cells_are_consistent_and_chi_square() {
    let map = sky_map(64, 32);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let mut grid = LightGrid::with_config(&sampler, &grid_config()).unwrap();
    let cells: Vec<u32> = (0..32).collect();
    learn(&grid, &cells, 24);
    grid.commit().unwrap();
    let info = grid.info().unwrap();
    assert!(info.committed);
    assert_eq!(info.learning_points, 32 * 24);
    assert!(info.cells_adaptive > 0, "{info:?}");
    let adaptive: Vec<u32> =
        cells.iter().copied().filter(|&c| grid.cell_info(c).unwrap().state == CellState::Adaptive).collect();
    assert!(!adaptive.is_empty());

    let mut rng = Rng::new(11);
    for &cell in &adaptive {
        let probs = grid.tile_probabilities(cell).unwrap();
        assert!((probs.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        let n = 60_000u64;
        let mut counts = vec![0u64; probs.len()];
        let cells_n = vec![cell; n as usize];
        let u: Vec<[f32; 2]> = (0..n).map(|_| rng.u2()).collect();
        let mut out = vec![Sample::default(); n as usize];
        grid.sample_batch(&cells_n, &u, &mut out).unwrap();
        let dirs: Vec<[f32; 3]> = out.iter().map(|s| s.direction).collect();
        let mut pdfs = vec![0.0f32; dirs.len()];
        grid.pdf_batch(&cells_n, &dirs, &mut pdfs).unwrap();
        for (s, p) in out.iter().zip(&pdfs) {
            assert!(s.pdf > 0.0);
            assert_eq!(p.to_bits(), s.pdf.to_bits());
            counts[s.tile as usize] += 1;
        }
        // The batch calls give what the single calls give.
        for i in (0..n as usize).step_by(997) {
            grid.prefetch(cell, u[i]); // a hint: the same answer after it
            let one = grid.sample(cell, u[i]).unwrap();
            assert_eq!((one.tile, one.pixel_x, one.pixel_y), (out[i].tile, out[i].pixel_x, out[i].pixel_y));
            assert_eq!(one.pdf.to_bits(), out[i].pdf.to_bits());
            assert_eq!(grid.pdf(cell, dirs[i]).unwrap().to_bits(), pdfs[i].to_bits());
        }
        let (stat, dof) = chi2(&counts, &probs, n);
        assert!(stat < chi2_bound(dof, 4.5), "cell {cell}: chi2 {stat:.1}, {dof} dof");
    }
    // Out-of-range hints are ignored.
    grid.prefetch(u32::MAX, [0.5, 0.5]);
    grid.prefetch(0, [f32::NAN, 0.5]);
    // The learned distributions moved probability away from what is blocked:
    // cells of the left half see nothing with x > 0.
    let left = *adaptive.iter().find(|&&c| c % 8 < 4).expect("an adaptive left cell");
    let mut blocked_grid = 0.0;
    let mut blocked_classical = 0.0;
    for t in 0..32 {
        let ti = sampler.tile_info(t).unwrap();
        let centre = map
            .pixel_to_direction((ti.rect.x0 + ti.rect.x1) as f64 / 2.0, (ti.rect.y0 + ti.rect.y1) as f64 / 2.0)
            .unwrap();
        if centre[0] > 0.0 || centre[1] <= 0.0 {
            blocked_grid += grid.tile_probabilities(left).unwrap()[t as usize];
            blocked_classical += ti.probability;
        }
    }
    assert!(blocked_grid < 0.6 * blocked_classical, "{blocked_grid} vs {blocked_classical}");
}

#[test]
fn save_and_load_round_trip() {
    let map = sky_map(64, 32);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let mut grid = LightGrid::with_config(&sampler, &grid_config()).unwrap();
    learn(&grid, &(0..32).collect::<Vec<_>>(), 16);
    grid.commit().unwrap();
    let blob = grid.save().unwrap();
    assert!(!blob.is_empty());

    let mut loaded = LightGrid::with_config(&sampler, &grid_config()).unwrap();
    loaded.load(&blob).unwrap();
    let (a, b) = (grid.info().unwrap(), loaded.info().unwrap());
    assert!(b.committed);
    assert_eq!(a.cells_adaptive, b.cells_adaptive);
    assert_eq!(loaded.save().unwrap(), blob, "a loaded grid saves the same blob");
    let mut rng = Rng::new(12);
    for cell in 0..32 {
        assert_eq!(grid.tile_probabilities(cell).unwrap(), loaded.tile_probabilities(cell).unwrap());
        let (ca, cb) = (grid.cell_info(cell).unwrap(), loaded.cell_info(cell).unwrap());
        // the committed part of the cell, its defensive share included
        assert_eq!((ca.state, ca.estimated_gain, ca.alpha), (cb.state, cb.estimated_gain, cb.alpha));
        for _ in 0..200 {
            let u = rng.u2();
            assert_eq!(grid.sample(cell, u).unwrap(), loaded.sample(cell, u).unwrap());
        }
    }
    // Dropping the accumulators keeps the committed grid.
    grid.drop_learning().unwrap();
    assert_eq!(grid.info().unwrap().learning_bytes, 0);
    assert_eq!(grid.save().unwrap(), blob, "drop_learning keeps the committed grid");
    // Reset forgets; loading again restores.
    loaded.reset().unwrap();
    assert!(!loaded.info().unwrap().committed);
    loaded.load(&blob).unwrap();
    assert_eq!(loaded.save().unwrap(), blob);
}
