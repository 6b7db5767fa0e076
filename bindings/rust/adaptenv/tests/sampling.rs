//! Sampling/pdf consistency, batch calls, and a chi-square test of the
//! sampled distribution against the library's exact pixel probabilities.

mod common;

use adaptenv::{BatchOptions, EnvMap, Image, Isa, Rect, Sample, Sampler, SamplerConfig};
use common::{Rng, chi2, chi2_bound, sky_map};

#[test]
fn version_matches_headers() {
    assert_eq!(adaptenv::version(), adaptenv::HEADER_VERSION);
    assert!(!adaptenv::version_string().is_empty());
}

#[test]
fn configs_start_from_the_c_defaults() {
    let c = SamplerConfig::new();
    assert_eq!((c.get_tile_rows(), c.get_tile_cols(), c.get_num_threads()), (0, 0, 0));
    assert_eq!(c.as_raw().struct_size, size_of::<adaptenv::sys::ae_sampler_config>());
    let o = adaptenv::EnvMapOptions::new();
    assert_eq!(o.get_world_to_map(), [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    assert_eq!(o.get_nonfinite(), adaptenv::NonFinite::Error);
    let g = adaptenv::LightGridConfig::new();
    assert_eq!(g.get_cells(), (adaptenv::sys::AE_DEFAULT_GRID_CELLS_X, adaptenv::sys::AE_DEFAULT_GRID_CELLS_Y));
    assert!(g.get_alpha() > 0.0 && g.get_alpha() <= 1.0);
    assert_eq!(g.get_estimator(), adaptenv::Estimator::PerTileAll);
}

#[test]
fn pdf_matches_samples_bit_for_bit() {
    let map = sky_map(96, 48);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(8).tile_cols(12)).unwrap();
    let info = map.info().unwrap();
    assert_eq!((info.width, info.height, info.channels), (96, 48, 3));
    assert!(sampler.info().unwrap().tiles_skipped > 0, "the black band gives zero-energy tiles");

    let mut rng = Rng::new(1);
    for _ in 0..20_000 {
        let s = sampler.sample(rng.u2()).unwrap();
        assert!(s.pdf > 0.0);
        assert_eq!(sampler.pdf(s.direction).unwrap().to_bits(), s.pdf.to_bits());
        let len = s.direction.iter().map(|c| c * c).sum::<f32>().sqrt();
        assert!((len - 1.0).abs() < 1e-5);
        assert_eq!(map.direction_to_pixel(s.direction).unwrap(), (s.pixel_x, s.pixel_y));
        // pdf = P(pixel) / Omega(pixel)
        let p = sampler.pixel_probability(s.pixel_x, s.pixel_y).unwrap();
        let omega = map.row_solid_angle(s.pixel_y).unwrap();
        assert!(((p / omega) / s.pdf as f64 - 1.0).abs() < 1e-5);
        assert!(map.pixel_weight(s.pixel_x, s.pixel_y).unwrap() > 0.0);
    }
    // Pixel probabilities sum to 1; zero where the map is black.
    let mut total = 0.0;
    for y in 0..48 {
        for x in 0..96 {
            total += sampler.pixel_probability(x, y).unwrap();
        }
    }
    assert!((total - 1.0).abs() < 1e-9, "total {total}");
    let down = map.pixel_to_direction(10.5, 47.5).unwrap();
    assert_eq!(sampler.pdf(down).unwrap(), 0.0);
    assert_eq!(map.eval(down).unwrap(), [0.0; 3]);
}

#[test]
fn tile_and_rect_sampling() {
    let map = sky_map(64, 32);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let tile = sampler.tile_info(9).unwrap();
    assert!(tile.energy > 0.0 && tile.units > 0);
    let mut rng = Rng::new(2);
    for _ in 0..1000 {
        let s = sampler.sample_tile(9, rng.u2()).unwrap();
        assert_eq!(s.tile, 9);
        let r = tile.rect;
        assert!(s.pixel_x >= r.x0 && s.pixel_x < r.x1 && s.pixel_y >= r.y0 && s.pixel_y < r.y1);
    }
    let rect = Rect::new(5, 3, 37, 20); // spans tiles
    assert!(sampler.rect_weight(rect).unwrap() > 0.0);
    for _ in 0..1000 {
        let s = sampler.sample_rect(rect, rng.u2()).unwrap();
        assert!(s.pixel_x >= 5 && s.pixel_x < 37 && s.pixel_y >= 3 && s.pixel_y < 20);
    }
    let units = sampler.tile_rect_units(9, tile.rect).unwrap();
    assert_eq!(units, tile.units as u64);
}

#[test]
fn batch_calls_match_single_calls() {
    let map = sky_map(128, 64);
    let sampler = Sampler::new(&map).unwrap();
    let mut rng = Rng::new(3);
    let u: Vec<[f32; 2]> = (0..4099).map(|_| rng.u2()).collect();
    let mut isas = vec![Isa::Auto, Isa::Scalar];
    isas.extend([Isa::Avx2, Isa::Avx512].into_iter().filter(|i| i.is_supported()));
    assert_ne!(Isa::current(), Isa::Auto);
    for isa in isas {
        let opts = BatchOptions::new().isa(isa);
        let mut out = vec![Sample::default(); u.len()];
        sampler.sample_batch_with(&u, &mut out, &opts).unwrap();
        let dirs: Vec<[f32; 3]> = out.iter().map(|s| s.direction).collect();
        let mut pdfs = vec![0.0f32; u.len()];
        sampler.pdf_batch_with(&dirs, &mut pdfs, &opts).unwrap();
        for ((ui, b), pb) in u.iter().zip(&out).zip(&pdfs) {
            let s = sampler.sample(*ui).unwrap();
            assert_eq!((b.tile, b.pixel_x, b.pixel_y), (s.tile, s.pixel_x, s.pixel_y), "{}", isa.name());
            assert_eq!(b.pdf.to_bits(), s.pdf.to_bits());
            for k in 0..3 {
                // batch.h: within 1 ulp, or 2^-44 absolute for tiny components.
                let d = (b.direction[k] - s.direction[k]).abs();
                let m = s.direction[k].abs().max(b.direction[k].abs());
                assert!(d <= m * f32::EPSILON || d <= 2f32.powi(-44), "{} {d}", isa.name());
            }
            assert_eq!(pb.to_bits(), sampler.pdf(b.direction).unwrap().to_bits());
        }
    }
    // Empty batches are fine.
    sampler.sample_batch(&[], &mut []).unwrap();
    sampler.pdf_batch(&[], &mut []).unwrap();
}

/// Samples per pixel follow pixel_probability (Pearson's chi-square).
#[test]
fn chi_square_pixels() {
    let (w, h) = (32u32, 16u32);
    let map = sky_map(w, h);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let mut probs = Vec::new();
    for y in 0..h {
        for x in 0..w {
            probs.push(sampler.pixel_probability(x, y).unwrap());
        }
    }
    let n = 400_000u64;
    let mut rng = Rng::new(4);
    let mut counts = vec![0u64; probs.len()];
    let u: Vec<[f32; 2]> = (0..n).map(|_| rng.u2()).collect();
    let mut out = vec![Sample::default(); u.len()];
    sampler.sample_batch(&u, &mut out).unwrap();
    for s in &out {
        counts[(s.pixel_y * w + s.pixel_x) as usize] += 1;
    }
    let (stat, dof) = chi2(&counts, &probs, n);
    let bound = chi2_bound(dof, 4.5);
    assert!(dof > 100, "dof {dof}");
    assert!(stat < bound, "chi2 {stat:.1} >= {bound:.1} with {dof} dof");

    // The test has power: the same counts against the pixel weights without
    // the sun's share (a plainly wrong distribution) are rejected.
    let uniform: Vec<f64> = probs.iter().map(|&p| if p > 0.0 { 1.0 } else { 0.0 }).collect();
    let nz = uniform.iter().sum::<f64>();
    let uniform: Vec<f64> = uniform.iter().map(|p| p / nz).collect();
    let (bad, bad_dof) = chi2(&counts, &uniform, n);
    assert!(bad > chi2_bound(bad_dof, 4.5) * 10.0);
}

/// Directions are uniform in solid angle inside a pixel: the fraction in the
/// upper half of the pixel's cos(theta) band is 1/2.
#[test]
fn uniform_inside_pixels() {
    let pixels = vec![1.0f32; 8 * 4];
    let map = EnvMap::new(&Image::new(&pixels, 8, 4, 1)).unwrap();
    assert!(map.info().unwrap().is_constant);
    let sampler = Sampler::new(&map).unwrap();
    assert!(sampler.info().unwrap().table_skipped);
    let mut rng = Rng::new(5);
    let n = 100_000;
    let mut upper = 0;
    for _ in 0..n {
        let s = sampler.sample(rng.u2()).unwrap();
        assert!((s.pdf - 1.0 / (4.0 * std::f32::consts::PI)).abs() < 1e-6);
        let top = map.pixel_to_direction(0.0, s.pixel_y as f64).unwrap()[1];
        let bottom = map.pixel_to_direction(0.0, s.pixel_y as f64 + 1.0).unwrap()[1];
        if s.direction[1] > 0.5 * (top + bottom) {
            upper += 1;
        }
    }
    let frac = upper as f64 / n as f64;
    assert!((frac - 0.5).abs() < 4.5 * (0.25 / n as f64).sqrt(), "{frac}");
}
