//! Shared helpers of the integration tests: a deterministic RNG, test maps
//! and a chi-square bound.
#![allow(dead_code)]

use adaptenv::{EnvMap, Image, LearningRay, LightGrid};

/// SplitMix64: small, deterministic, good enough for test uniforms.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1) with 24 random bits.
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / 16_777_216.0)
    }
    pub fn u2(&mut self) -> [f32; 2] {
        [self.next_f32(), self.next_f32()]
    }
}

/// A W x H RGB sky: a gradient, a bright sun near (0.65 W, 0.2 H), and a
/// black band over the bottom eighth (zero-energy pixels and tiles).
pub fn sky_pixels(w: u32, h: u32) -> Vec<f32> {
    let mut px = Vec::with_capacity((w * h * 3) as usize);
    let (sx, sy) = (0.65 * w as f32, 0.2 * h as f32);
    for y in 0..h {
        for x in 0..w {
            let v = y as f32 / h as f32;
            let mut rgb = if y >= h - h / 8 {
                [0.0, 0.0, 0.0]
            } else {
                [0.3 + 0.7 * (1.0 - v), 0.4 + 0.5 * (1.0 - v), 0.9 - 0.3 * v]
            };
            let d2 = (x as f32 + 0.5 - sx).powi(2) + (y as f32 + 0.5 - sy).powi(2);
            if d2 < 4.0 {
                rgb = [60.0, 55.0, 40.0];
            }
            // A little texture so that pixel weights differ.
            let t = 1.0 + 0.25 * (((x * 7 + y * 13) % 5) as f32 / 5.0);
            px.extend(rgb.iter().map(|c| c * t));
        }
    }
    px
}

pub fn sky_map(w: u32, h: u32) -> EnvMap {
    EnvMap::new(&Image::new(&sky_pixels(w, h), w, h, 3)).expect("sky map")
}

/// Upper bound of a chi-square variable with `dof` degrees of freedom at
/// z standard deviations (Wilson-Hilferty); z = 4.5 is a p-value near 3e-6.
pub fn chi2_bound(dof: usize, z: f64) -> f64 {
    let k = dof as f64;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// Pearson's statistic of `counts` against `probs` (same length, summing
/// to 1) over `n` draws; bins expecting fewer than 5 are pooled into one.
/// Returns (chi2, degrees of freedom).
pub fn chi2(counts: &[u64], probs: &[f64], n: u64) -> (f64, usize) {
    let (mut stat, mut bins) = (0.0, 0usize);
    let (mut rest_obs, mut rest_exp) = (0.0, 0.0);
    for (&c, &p) in counts.iter().zip(probs) {
        let e = p * n as f64;
        if e < 5.0 {
            rest_obs += c as f64;
            rest_exp += e;
        } else {
            stat += (c as f64 - e).powi(2) / e;
            bins += 1;
        }
    }
    if rest_exp > 0.0 {
        stat += (rest_obs - rest_exp).powi(2) / rest_exp;
        bins += 1;
    } else {
        assert_eq!(rest_obs, 0.0, "samples fell where the probability is 0");
    }
    (stat, bins.saturating_sub(1))
}

/// Fake scene for learning: everything below the horizon (y < 0) and, for
/// cells in the left half of the grid, everything with x > 0 is blocked.
/// Returns V * max(0, cos) with the shading normal +Y.
pub fn fake_visibility(grid_cells_x: u32, cell: u32, dir: [f32; 3]) -> f32 {
    let col = cell % grid_cells_x;
    if dir[1] <= 0.0 || (col < grid_cells_x / 2 && dir[0] > 0.0) {
        0.0
    } else {
        dir[1].min(1.0)
    }
}

/// Reports `points` learning points into each of `cells`, seeds derived from
/// (cell, point) so that any split over threads reports the same points.
pub fn learn(grid: &LightGrid<'_>, cells: &[u32], points: u32) {
    let cells_x = grid.info().unwrap().cells_x;
    let mut rays: Vec<LearningRay> = vec![LearningRay::default(); grid.info().unwrap().rays_per_point as usize];
    let mut values = Vec::with_capacity(rays.len());
    for &cell in cells {
        for p in 0..points {
            let seed = ((cell as u64) << 32) | p as u64;
            let n = grid.learning_rays(seed, &mut rays).unwrap();
            values.clear();
            values.extend(rays[..n].iter().map(|r| fake_visibility(cells_x, cell, r.direction())));
            grid.report(cell, &rays[..n], &values).unwrap();
        }
    }
}
