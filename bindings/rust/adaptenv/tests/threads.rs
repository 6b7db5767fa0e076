//! Concurrent use: sampling from several threads gives exactly the
//! sequential results; light-grid reports from several threads give the same
//! committed grid as one thread (the sums do not depend on their order).

mod common;

use adaptenv::{EnvMap, LightGrid, LightGridConfig, Sample, Sampler, SamplerConfig};
use common::{Rng, learn, sky_map};
use std::sync::Arc;

fn assert_send_sync<T: Send + Sync>() {}

#[test]
fn handles_are_send_and_sync() {
    assert_send_sync::<EnvMap>();
    assert_send_sync::<Sampler<'static>>();
    assert_send_sync::<LightGrid<'static>>();
    assert_send_sync::<adaptenv::Error>();
}

fn draws(sampler: &Sampler<'_>, seed: u64, n: usize) -> Vec<Sample> {
    let mut rng = Rng::new(seed);
    (0..n).map(|_| sampler.sample(rng.u2()).unwrap()).collect()
}

#[test]
fn concurrent_sampling_matches_sequential() {
    let map = sky_map(128, 64);
    let sampler = Sampler::new(&map).unwrap();
    let expected: Vec<Vec<Sample>> = (0..4).map(|t| draws(&sampler, 100 + t, 20_000)).collect();
    let got: Vec<Vec<Sample>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..4)
            .map(|t| {
                let sampler = &sampler;
                scope.spawn(move || {
                    let v = draws(sampler, 100 + t, 20_000);
                    for s in &v {
                        assert_eq!(sampler.pdf(s.direction).unwrap(), s.pdf);
                    }
                    // Batch calls from several threads at once too.
                    let mut rng = Rng::new(100 + t);
                    let u: Vec<[f32; 2]> = (0..20_000).map(|_| rng.u2()).collect();
                    let mut out = vec![Sample::default(); u.len()];
                    sampler.sample_batch(&u, &mut out).unwrap();
                    for (a, b) in v.iter().zip(&out) {
                        assert_eq!((a.tile, a.pixel_x, a.pixel_y, a.pdf), (b.tile, b.pixel_x, b.pixel_y, b.pdf));
                    }
                    v
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(got, expected);
}

#[test]
fn shared_sampler_moves_to_threads() {
    // Arc-shared map and sampler: no borrow, 'static, so plain thread::spawn works.
    let map = Arc::new(sky_map(64, 32));
    let sampler = Arc::new(Sampler::new_shared(map, &SamplerConfig::new()).unwrap());
    let expected = draws(&sampler, 7, 5000);
    let handles: Vec<_> = (0..3)
        .map(|_| {
            let s = Arc::clone(&sampler);
            std::thread::spawn(move || draws(&s, 7, 5000))
        })
        .collect();
    for h in handles {
        assert_eq!(h.join().unwrap(), expected);
    }
    // Errors are reported per thread.
    let s = Arc::clone(&sampler);
    let e = std::thread::spawn(move || s.sample([2.0, 0.0]).unwrap_err()).join().unwrap();
    assert_eq!(e.status(), adaptenv::Status::OutOfRange);
    assert!(!e.message().is_empty());
}

#[test]
fn concurrent_learning_gives_the_serial_grid() {
    let map = sky_map(64, 32);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let config = LightGridConfig::new().cells(8, 4).num_threads(2);
    let cells: Vec<u32> = (0..32).collect();

    let mut serial = LightGrid::with_config(&sampler, &config).unwrap();
    learn(&serial, &cells, 12);

    let mut parallel = LightGrid::with_config(&sampler, &config).unwrap();
    std::thread::scope(|scope| {
        let grid = &parallel;
        for part in cells.chunks(5) {
            // Every thread reports into shared cells too (cell 0 from all).
            scope.spawn(move || {
                learn(grid, part, 12);
            });
        }
        for _ in 0..3 {
            scope.spawn(move || learn(grid, &[0], 4));
        }
    });
    for _ in 0..3 {
        learn(&serial, &[0], 4); // the same extra points of cell 0, serially
    }
    serial.commit().unwrap();
    parallel.commit().unwrap();
    assert_eq!(parallel.info().unwrap().learning_points, serial.info().unwrap().learning_points);
    // Same committed distributions (order-independent fixed-point sums).
    for cell in 0..32 {
        assert_eq!(parallel.tile_probabilities(cell).unwrap(), serial.tile_probabilities(cell).unwrap());
    }

    // Concurrent sampling from the committed grid.
    let parallel = &parallel;
    std::thread::scope(|scope| {
        for t in 0..4u64 {
            scope.spawn(move || {
                let mut rng = Rng::new(t);
                for i in 0..5000u32 {
                    let cell = i % 32;
                    let s = parallel.sample(cell, rng.u2()).unwrap();
                    assert_eq!(parallel.pdf(cell, s.direction).unwrap().to_bits(), s.pdf.to_bits());
                }
            });
        }
    });
}
