//! 64-bit table entries (`SamplerConfig::table_bits`): the C default, the
//! info figures, refused widths, the sampled distribution, pdf and batch
//! consistency on a 64-bit sampler.

mod common;

use adaptenv::{BatchOptions, Isa, Rect, Sample, Sampler, SamplerConfig, Status};
use common::{Rng, chi2, chi2_bound, sky_map};

#[test]
fn table_bits_defaults_to_32() {
    assert_eq!(SamplerConfig::new().get_table_bits(), 32);
    assert_eq!(SamplerConfig::new().table_bits(64).get_table_bits(), 64);
    let map = sky_map(32, 16);
    let s = Sampler::new(&map).unwrap();
    assert_eq!(s.info().unwrap().table_bits, 32);
}

#[test]
fn other_widths_are_refused() {
    let map = sky_map(32, 16);
    // 0 means 32 (the field was padding: zeroed older structs get 32)
    let s = Sampler::with_config(&map, &SamplerConfig::new().table_bits(0)).unwrap();
    assert_eq!(s.info().unwrap().table_bits, 32);
    for bits in [8u32, 16, 31, 33, 63, 65, 128] {
        let e = Sampler::with_config(&map, &SamplerConfig::new().table_bits(bits)).unwrap_err();
        assert_eq!(e.status(), Status::InvalidArgument, "table_bits {bits}");
        assert!(e.to_string().contains("table_bits"), "{e}");
    }
}

#[test]
fn info_reports_eight_bytes_per_pixel() {
    let (w, h) = (64u32, 32u32);
    let map = sky_map(w, h);
    let cfg = SamplerConfig::new().tile_rows(4).tile_cols(8);
    let s32 = Sampler::with_config(&map, &cfg).unwrap();
    let s64 = Sampler::with_config(&map, &cfg.table_bits(64)).unwrap();
    let (i32_, i64_) = (s32.info().unwrap(), s64.info().unwrap());
    assert_eq!(i64_.table_bits, 64);
    assert_eq!(i32_.tiles_with_energy, i64_.tiles_with_energy);
    // the table of tiles with energy plus one row sum per tile row, 8 B each
    let tiles_px: u64 = (0..32)
        .map(|t| s64.tile_info(t).unwrap())
        .filter(|t| t.energy > 0.0)
        .map(|t| ((t.rect.x1 - t.rect.x0) * (t.rect.y1 - t.rect.y0)) as u64)
        .sum();
    assert_eq!(i64_.table_bytes as u64, 8 * (tiles_px + (h * 8) as u64));
    assert_eq!(i64_.table_bytes, 2 * i32_.table_bytes);
    // a 64-bit tile total is above 2^32: units saturate, the rect call has it
    let t = s64.tile_info(2).unwrap();
    assert!(t.energy > 0.0);
    assert_eq!(t.units, u32::MAX);
    assert!(s64.tile_rect_units(2, t.rect).unwrap() > u32::MAX as u64);
}

#[test]
fn chi_square_pdf_and_batch_on_64_bits() {
    let (w, h) = (32u32, 16u32);
    let map = sky_map(w, h);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8).table_bits(64)).unwrap();
    let mut probs = Vec::new();
    for y in 0..h {
        for x in 0..w {
            probs.push(sampler.pixel_probability(x, y).unwrap());
        }
    }
    assert!((probs.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    let n = 300_000u64;
    let mut rng = Rng::new(64);
    let u: Vec<[f32; 2]> = (0..n).map(|_| rng.u2()).collect();
    let mut out = vec![Sample::default(); u.len()];
    sampler.sample_batch(&u, &mut out).unwrap();
    let mut counts = vec![0u64; probs.len()];
    for (s, uu) in out.iter().zip(&u).take(2000) {
        let single = sampler.sample(*uu).unwrap();
        assert_eq!(*s, single, "batch == single call");
        assert_eq!(sampler.pdf(s.direction).unwrap().to_bits(), s.pdf.to_bits());
    }
    for s in &out {
        counts[(s.pixel_y * w + s.pixel_x) as usize] += 1;
    }
    let (stat, dof) = chi2(&counts, &probs, n);
    let bound = chi2_bound(dof, 4.5);
    assert!(dof > 100, "dof {dof}");
    assert!(stat < bound, "chi2 {stat:.1} >= {bound:.1} with {dof} dof");
    // every ISA gives the single calls' answers (64-bit tables: the scalar kernels)
    let dirs: Vec<[f32; 3]> = out.iter().take(5000).map(|s| s.direction).collect();
    for isa in [Isa::Auto, Isa::Scalar, Isa::Avx2, Isa::Avx512] {
        if !isa.is_supported() {
            continue;
        }
        let mut o = vec![Sample::default(); 5000];
        sampler.sample_batch_with(&u[..5000], &mut o, &BatchOptions::new().isa(isa)).unwrap();
        assert!(o.iter().zip(&out).all(|(a, b)| a == b), "{isa:?}");
        let mut p = vec![0f32; dirs.len()];
        sampler.pdf_batch_with(&dirs, &mut p, &BatchOptions::new().isa(isa)).unwrap();
        assert!(p.iter().zip(&out).all(|(a, b)| a.to_bits() == b.pdf.to_bits()), "{isa:?}");
    }
    // a rectangle across tiles
    let r = Rect::new(5, 2, 21, 11);
    let s = sampler.sample_rect(r, [0.3, 0.7]).unwrap();
    assert!(s.pixel_x >= 5 && s.pixel_x < 21 && s.pixel_y >= 2 && s.pixel_y < 11 && s.pdf > 0.0);
}
