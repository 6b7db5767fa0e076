//! The light grid's cell-lookup batch calls and batch options, progressive
//! learning passes, MIS compensation, the ISA-forced table build
//! (`SamplerConfig::isa`), and `report_error`.

mod common;

use adaptenv::{
    BatchOptions, CellState, EnvMap, Image, Isa, LightGrid, LightGridConfig, Sample, Sampler, SamplerConfig, Status,
};
use common::{Rng, fake_visibility, learn, sky_map};

fn isas() -> Vec<Isa> {
    [Isa::Auto, Isa::Scalar, Isa::Avx2, Isa::Avx512].into_iter().filter(|i| i.is_supported()).collect()
}

fn random_vectors(rng: &mut Rng, n: usize) -> Vec<[f32; 3]> {
    (0..n).map(|_| [rng.next_f32() * 2.0 - 1.0, rng.next_f32() * 2.0 - 1.0, rng.next_f32() * 2.0 - 1.0]).collect()
}

#[test]
fn cell_lookup_batches_match_single_calls() {
    let map = sky_map(64, 32);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let config = LightGridConfig::new()
        .cells(16, 8)
        .camera_position([0.5, -1.0, 2.0])
        .world_to_camera([0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    let grid = LightGrid::with_config(&sampler, &config).unwrap();
    let mut rng = Rng::new(21);
    let v = random_vectors(&mut rng, 3001);
    for isa in isas() {
        let opts = BatchOptions::new().isa(isa);
        let mut by_point = vec![u32::MAX; v.len()];
        grid.cell_of_point_batch_with(&v, &mut by_point, &opts).unwrap();
        let mut by_dir = vec![u32::MAX; v.len()];
        grid.cell_of_direction_batch_with(&v, &mut by_dir, &opts).unwrap();
        for i in 0..v.len() {
            assert_eq!(by_point[i], grid.cell_of_point(v[i]).unwrap(), "{} point {i}", isa.name());
            assert_eq!(by_dir[i], grid.cell_of_direction(v[i]).unwrap(), "{} dir {i}", isa.name());
        }
    }
    let mut out = vec![0u32; 2];
    grid.cell_of_point_batch(&v[..2], &mut out).unwrap();
    grid.cell_of_point_batch(&[], &mut []).unwrap();
    // Bad input: refused, nothing written.
    let mut out = [7u32; 3];
    let e = grid.cell_of_point_batch(&[[0.0; 3], [f32::NAN, 0.0, 0.0], [1.0; 3]], &mut out).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
    assert_eq!(out, [7; 3]);
    let e = grid.cell_of_direction_batch(&[[1.0; 3], [0.0; 3], [1.0; 3]], &mut out).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
    assert!(!e.message().is_empty());
    assert_eq!(out, [7; 3]);
    let e = grid.cell_of_direction_batch(&v[..2], &mut out).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
}

#[test]
fn grid_batch_options_force_the_isa() {
    let map = sky_map(64, 32);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let mut grid = LightGrid::with_config(&sampler, &LightGridConfig::new().cells(8, 4).num_threads(2)).unwrap();
    learn(&grid, &(0..32).collect::<Vec<_>>(), 12);
    grid.commit().unwrap();
    let mut rng = Rng::new(22);
    let n = 2000;
    let cells: Vec<u32> = (0..n as u32).map(|i| i % 32).collect();
    let u: Vec<[f32; 2]> = (0..n).map(|_| rng.u2()).collect();
    let mut reference = vec![Sample::default(); n];
    grid.sample_batch_with(&cells, &u, &mut reference, &BatchOptions::new().isa(Isa::Scalar)).unwrap();
    for isa in isas() {
        let opts = BatchOptions::new().isa(isa);
        let mut out = vec![Sample::default(); n];
        grid.sample_batch_with(&cells, &u, &mut out, &opts).unwrap();
        let dirs: Vec<[f32; 3]> = out.iter().map(|s| s.direction).collect();
        let mut pdf = vec![0.0f32; n];
        grid.pdf_batch_with(&cells, &dirs, &mut pdf, &opts).unwrap();
        for i in 0..n {
            let (a, b) = (&out[i], &reference[i]);
            assert_eq!((a.tile, a.pixel_x, a.pixel_y, a.pdf.to_bits()), (b.tile, b.pixel_x, b.pixel_y, b.pdf.to_bits()));
            assert_eq!(pdf[i].to_bits(), a.pdf.to_bits(), "{}", isa.name());
        }
    }
    for isa in [Isa::Avx2, Isa::Avx512].into_iter().filter(|i| !i.is_supported()) {
        let mut out = vec![Sample::default(); n];
        let e = grid.sample_batch_with(&cells, &u, &mut out, &BatchOptions::new().isa(isa)).unwrap_err();
        assert_eq!(e.status(), Status::Unsupported);
    }
}

#[test]
fn progressive_pass_learns_from_the_committed_distribution() {
    let map = sky_map(64, 32);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let mut grid = LightGrid::with_config(&sampler, &LightGridConfig::new().cells(8, 4).num_threads(2)).unwrap();
    learn(&grid, &[9, 10], 10);
    grid.commit().unwrap();
    let before = grid.tile_probabilities(9).unwrap();
    let info = grid.info().unwrap();
    let rays = grid.learning_rays_in_cell_vec(9, 900).unwrap();
    assert!(!rays.is_empty() && rays.len() <= info.rays_per_point as usize);
    // Same seed, same rays.
    let again = grid.learning_rays_in_cell_vec(9, 900).unwrap();
    assert!(rays.iter().zip(&again).all(|(a, b)| a.direction() == b.direction() && a.tile() == b.tile()));
    for p in 0..10u64 {
        let rays = grid.learning_rays_in_cell_vec(9, 900 + p).unwrap();
        let values: Vec<f32> = rays.iter().map(|r| fake_visibility(8, 9, r.direction())).collect();
        grid.report(9, &rays, &values).unwrap();
    }
    grid.commit().unwrap();
    assert_eq!(grid.info().unwrap().learning_points, 30);
    let after = grid.tile_probabilities(9).unwrap();
    assert!((after.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    assert_ne!(before, after);
    // Into a caller's buffer; too small a buffer and a bad cell are refused.
    let mut buf = vec![adaptenv::LearningRay::default(); info.rays_per_point as usize];
    assert_eq!(grid.learning_rays_in_cell(9, 900, &mut buf).unwrap(), rays.len());
    let mut small = vec![adaptenv::LearningRay::default(); 1];
    assert_eq!(grid.learning_rays_in_cell(9, 900, &mut small).unwrap_err().status(), Status::InvalidArgument);
    assert_eq!(grid.learning_rays_in_cell(32, 900, &mut buf).unwrap_err().status(), Status::OutOfRange);
}

#[test]
fn mis_compensation() {
    let (w, h) = (64u32, 32u32);
    let map = sky_map(w, h);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let config = LightGridConfig::new().cells(8, 4).num_threads(2).mis_compensation(true);
    assert!(config.get_mis_compensation() && !LightGridConfig::new().get_mis_compensation());
    let mut grid = LightGrid::with_config(&sampler, &config).unwrap();
    let info = grid.info().unwrap();
    assert!(info.mis_compensated && !info.mis_skipped);
    // The black band is below the mean: compensated pdf 0.
    let down = map.pixel_to_direction(10.5, (h - 1) as f64 + 0.5).unwrap();
    assert_eq!(grid.pdf(5, down).unwrap(), 0.0);
    learn(&grid, &(8..16).collect::<Vec<_>>(), 10);
    grid.commit().unwrap();
    for cell in [10u32, 30] {
        let mut integral = 0.0f64;
        for y in 0..h {
            let omega = map.row_solid_angle(y).unwrap();
            for x in 0..w {
                let d = map.pixel_to_direction(x as f64 + 0.5, y as f64 + 0.5).unwrap();
                integral += grid.pdf(cell, d).unwrap() as f64 * omega;
            }
        }
        assert!((integral - 1.0).abs() < 2e-4, "cell {cell}: {integral}");
        let mut rng = Rng::new(23);
        for _ in 0..2000 {
            let s = grid.sample(cell, rng.u2()).unwrap();
            assert!(s.pdf > 0.0);
            assert_eq!(grid.pdf(cell, s.direction).unwrap().to_bits(), s.pdf.to_bits());
        }
    }
    // A constant map has nothing above its mean: the plain distribution.
    let px = vec![2.0f32; 32 * 16];
    let flat = EnvMap::new(&Image::new(&px, 32, 16, 1)).unwrap();
    let flat_sampler = Sampler::new(&flat).unwrap();
    let g = LightGrid::with_config(&flat_sampler, &LightGridConfig::new().cells(4, 2).mis_compensation(true)).unwrap();
    let i = g.info().unwrap();
    assert!(i.mis_skipped && !i.mis_compensated);
    assert_eq!(g.cell_info(3).unwrap().state, CellState::Uncommitted);
    let mut rng = Rng::new(24);
    for _ in 0..200 {
        let u = rng.u2();
        assert_eq!(g.sample(3, u).unwrap(), flat_sampler.sample(u).unwrap());
    }
}

#[test]
fn forced_isa_table_builds_are_identical() {
    let (w, h) = (64u32, 32u32);
    let map = sky_map(w, h);
    for bits in [32u32, 64] {
        let cfg = SamplerConfig::new().tile_rows(4).tile_cols(8).table_bits(bits);
        let reference = Sampler::with_config(&map, &cfg).unwrap();
        for isa in isas() {
            let s = Sampler::with_config(&map, &cfg.isa(isa)).unwrap();
            assert_eq!(s.info().unwrap().table_bytes, reference.info().unwrap().table_bytes);
            assert_eq!(s.info().unwrap().table_bits, bits);
            for t in 0..32 {
                assert_eq!(s.tile_info(t).unwrap(), reference.tile_info(t).unwrap());
            }
            for y in 0..h {
                for x in 0..w {
                    let (a, b) = (s.pixel_probability(x, y).unwrap(), reference.pixel_probability(x, y).unwrap());
                    assert_eq!(a.to_bits(), b.to_bits(), "{} ({x}, {y})", isa.name());
                }
            }
            let mut rng = Rng::new(25);
            for _ in 0..500 {
                let u = rng.u2();
                assert_eq!(s.sample(u).unwrap(), reference.sample(u).unwrap());
            }
        }
    }
    let cfg = SamplerConfig::new();
    for isa in [Isa::Avx2, Isa::Avx512].into_iter().filter(|i| !i.is_supported()) {
        assert_eq!(Sampler::with_config(&map, &cfg.isa(isa)).unwrap_err().status(), Status::Unsupported);
    }
    assert_eq!(Isa::Avx2.name(), "avx2");
}

#[test]
fn report_error_sets_this_threads_message() {
    assert_eq!(adaptenv::report_error(Status::Io, "my layer: 100% failed"), Status::Io);
    assert_eq!(adaptenv::last_error_message(), "my layer: 100% failed");
    // Other threads keep their own message.
    std::thread::spawn(|| assert_ne!(adaptenv::last_error_message(), "my layer: 100% failed")).join().unwrap();
    assert_eq!(adaptenv::report_error(Status::Unknown(42), "cut\0here"), Status::Unknown(42));
    assert_eq!(adaptenv::last_error_message(), "cut");
}
