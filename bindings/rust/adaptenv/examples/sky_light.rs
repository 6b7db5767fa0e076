//! Builds a procedural sky with a sun, samples it, and learns a light grid
//! for a scene whose ground blocks everything below the horizon and a wall
//! that blocks the sun for half of the camera's view; prints how the learned
//! cells shift probability away from the blocked sun.
//!
//! Run: `cargo run --example sky_light -- [--samples N] [--width W]`
//! (from bindings/rust/).

use adaptenv::{EnvMap, Image, LearningRay, LightGrid, LightGridConfig, Sample, Sampler, SamplerConfig};

fn parse_args() -> (usize, u32) {
    let (mut samples, mut width) = (100_000usize, 512u32);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().and_then(|v| v.parse().ok());
        match a.as_str() {
            "--samples" => samples = value().expect("--samples N"),
            "--width" => width = value().expect("--width W") as u32,
            "--help" | "-h" => {
                println!("usage: sky_light [--samples N] [--width W]");
                std::process::exit(0);
            }
            other => panic!("unknown argument {other} (try --help)"),
        }
    }
    (samples, width.max(8) & !1)
}

/// A lat-long RGB sky: blue gradient, a small bright sun, dark ground.
fn sky(w: u32, h: u32) -> Vec<f32> {
    let sun = [0.3f32, 0.6, 0.742]; // elevation about 37 degrees
    let norm = (sun[0] * sun[0] + sun[1] * sun[1] + sun[2] * sun[2]).sqrt();
    let sun = sun.map(|c| c / norm);
    let mut px = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        let theta = std::f32::consts::PI * (y as f32 + 0.5) / h as f32;
        for x in 0..w {
            let phi = std::f32::consts::PI * (1.0 - 2.0 * (x as f32 + 0.5) / w as f32);
            let d = [theta.sin() * phi.sin(), theta.cos(), theta.sin() * phi.cos()];
            let rgb = if d[1] < 0.0 {
                [0.05, 0.04, 0.03]
            } else {
                let t = d[1];
                [0.4 + 0.2 * (1.0 - t), 0.6 + 0.2 * (1.0 - t), 1.0]
            };
            let cos_sun = d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2];
            let boost = if cos_sun > 0.9995 { 5000.0 } else { 0.0 };
            px.extend(rgb.iter().map(|c| c + boost));
        }
    }
    px
}

/// The example scene's visibility of `dir` seen from the camera cell's
/// column: the ground blocks y < 0, and for the left half of the grid's
/// columns (camera directions with x > 0) a wall blocks x > 0, the sun's side. Returns V * cos with a +Y normal.
fn visibility(column: u32, columns: u32, dir: [f32; 3]) -> f32 {
    if dir[1] <= 0.0 || (column < columns / 2 && dir[0] > 0.0) { 0.0 } else { dir[1] }
}

fn main() -> Result<(), adaptenv::Error> {
    let (samples, width) = parse_args();
    let height = width / 2;
    println!("adaptenv {} (headers {})", adaptenv::version_string(), adaptenv::HEADER_VERSION);

    let pixels = sky(width, height);
    let map = EnvMap::new(&Image::new(&pixels, width, height, 3))?;
    let info = map.info()?;
    println!("map {}x{}: total weight {:.3}, {} bytes", info.width, info.height, info.total_weight, info.bytes);

    let sampler = Sampler::with_config(&map, &SamplerConfig::new())?;
    let si = sampler.info()?;
    println!(
        "sampler: {}x{} tiles, {} with energy, table {} bytes, built in {:.2} ms",
        si.tile_rows,
        si.tile_cols,
        si.tiles_with_energy,
        si.table_bytes,
        si.build_seconds * 1e3
    );

    // Draw a batch; estimate the map's total luminance-weighted radiance
    // (the integral of Y(L) over the sphere) by importance sampling.
    let mut state = 0x1234_5678u32;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        (state >> 8) as f32 / 16_777_216.0
    };
    let u: Vec<[f32; 2]> = (0..samples).map(|_| [next(), next()]).collect();
    let mut out = vec![Sample::default(); samples];
    let t0 = std::time::Instant::now();
    sampler.sample_batch(&u, &mut out)?;
    let dt = t0.elapsed().as_secs_f64();
    let mut estimate = 0.0f64;
    let mut sun_hits = 0usize;
    for s in &out {
        let l = map.eval(s.direction)?;
        let y = 0.2126 * l[0] + 0.7152 * l[1] + 0.0722 * l[2];
        estimate += y as f64 / s.pdf as f64;
        sun_hits += (y > 100.0) as usize;
    }
    estimate /= samples as f64;
    println!(
        "{samples} samples in {:.1} ms ({} ISA): {:.1}% hit the sun; integral estimate {:.4} (exact {:.4})",
        dt * 1e3,
        adaptenv::Isa::current().name(),
        100.0 * sun_hits as f64 / samples as f64,
        estimate,
        info.total_weight
    );

    // Learn a small light grid with the fake scene and commit it.
    let config = LightGridConfig::new().cells(16, 8);
    let mut grid = LightGrid::with_config(&sampler, &config)?;
    let gi = grid.info()?;
    let mut rays = vec![LearningRay::default(); gi.rays_per_point as usize];
    let mut values = Vec::new();
    for cell in 0..gi.num_cells {
        for p in 0..8u64 {
            let n = grid.learning_rays(((cell as u64) << 32) | p, &mut rays)?;
            values.clear();
            values.extend(rays[..n].iter().map(|r| visibility(cell % gi.cells_x, gi.cells_x, r.direction())));
            grid.report(cell, &rays[..n], &values)?;
        }
    }
    grid.commit()?;
    let gi = grid.info()?;
    println!(
        "light grid {}x{}: {} learning rays, {} adaptive cells, {} occluded, {} no gain; {} bytes; blob {} bytes",
        gi.cells_x,
        gi.cells_y,
        gi.learning_rays,
        gi.cells_adaptive,
        gi.cells_occluded,
        gi.cells_no_gain,
        gi.bytes,
        grid.save()?.len()
    );

    // The sun's share in a cell behind the wall versus one in the open.
    let sun_tile = out.iter().max_by(|a, b| a.pdf.total_cmp(&b.pdf)).map(|s| s.tile).unwrap_or(0);
    // Camera directions with x > 0 lie in the left half of the grid's columns.
    let behind = grid.cell_of_direction([0.5, 0.0, 0.5])?;
    let open = grid.cell_of_direction([-0.5, 0.0, 0.5])?;
    println!(
        "P(sun tile): classical {:.3}, cell {behind} (wall) {:.3}, cell {open} (open) {:.3}",
        sampler.tile_info(sun_tile)?.probability,
        grid.tile_probabilities(behind)?[sun_tile as usize],
        grid.tile_probabilities(open)?[sun_tile as usize]
    );
    Ok(())
}
