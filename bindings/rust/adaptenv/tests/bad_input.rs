//! Bad input gives an Error with the right status and a message, never a crash.

mod common;

use adaptenv::{
    EnvMap, EnvMapOptions, Image, LearningRay, LightGrid, LightGridConfig, NonFinite, Rect, Sample, Sampler,
    SamplerConfig, Status,
};
use common::{sky_map, sky_pixels};

#[test]
fn image_slices_too_short_are_refused_before_the_c_call() {
    let px = vec![1.0f32; 10];
    let e = EnvMap::new(&Image::new(&px, 4, 2, 3)).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
    assert!(e.message().contains("needs 24 floats"), "{e}");
    // A row stride longer than the slice allows.
    let px = vec![1.0f32; 4 * 2 * 3];
    let e = EnvMap::new(&Image::new(&px, 4, 2, 3).with_row_stride(16)).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
    // A padded image that is long enough works.
    let px = vec![1.0f32; 16 + 12];
    let map = EnvMap::new(&Image::new(&px, 4, 2, 3).with_row_stride(16)).unwrap();
    assert_eq!(map.info().unwrap().width, 4);
}

#[test]
fn the_library_refuses_bad_images() {
    let px = vec![1.0f32; 64];
    // Two channels are not supported.
    let e = EnvMap::new(&Image::new(&px, 4, 4, 2)).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
    assert!(!e.message().is_empty());
    // Empty image.
    assert!(EnvMap::new(&Image::new(&[], 0, 0, 3)).is_err());
    // NaN pixel: refused by default, zeroed on request.
    let mut px = sky_pixels(8, 4);
    px[7] = f32::NAN;
    let e = EnvMap::new(&Image::new(&px, 8, 4, 3)).unwrap_err();
    assert_eq!(e.status(), Status::InvalidPixel);
    assert!(e.message().contains("NaN"), "{}", e.message());
    assert!(e.to_string().starts_with("AE_ERROR_INVALID_PIXEL"), "{e}");
    let map = EnvMap::with_options(&Image::new(&px, 8, 4, 3), &EnvMapOptions::new().nonfinite(NonFinite::Zero)).unwrap();
    assert_eq!(map.info().unwrap().nonfinite_zeroed, 1);
    // Not a rotation.
    let e = EnvMap::with_options(
        &Image::new(&px, 8, 4, 3),
        &EnvMapOptions::new().nonfinite(NonFinite::Zero).world_to_map([2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
    )
    .unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
}

#[test]
fn zero_energy_and_bad_configs() {
    let px = vec![0.0f32; 8 * 4];
    let map = EnvMap::new(&Image::new(&px, 8, 4, 1)).unwrap();
    assert_eq!(Sampler::new(&map).unwrap_err().status(), Status::ZeroEnergy);
    let map = sky_map(8, 4);
    let e = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(5)).unwrap_err();
    assert!(matches!(e.status(), Status::InvalidArgument | Status::OutOfRange), "{e}");
}

#[test]
fn queries_out_of_range() {
    let map = sky_map(16, 8);
    let sampler = Sampler::new(&map).unwrap();
    for u in [[-0.1, 0.5], [0.5, 1.5], [f32::NAN, 0.0], [0.0, f32::INFINITY]] {
        assert_eq!(sampler.sample(u).unwrap_err().status(), Status::OutOfRange, "{u:?}");
    }
    // u = 1 is accepted (treated as the largest float below 1).
    assert_eq!(sampler.sample([1.0, 1.0]).unwrap(), sampler.sample([1.0 - 2f32.powi(-24); 2]).unwrap());
    assert_eq!(sampler.pixel_probability(16, 0).unwrap_err().status(), Status::OutOfRange);
    assert!(sampler.tile_info(1 << 20).is_err());
    assert!(sampler.pdf([0.0, 0.0, 0.0]).is_err());
    assert!(sampler.pdf([f32::NAN, 1.0, 0.0]).is_err());
    assert!(map.pixel_weight(0, 8).is_err());
    assert_eq!(sampler.rect_weight(Rect::new(3, 0, 2, 1)).unwrap_err().status(), Status::OutOfRange);
    assert_eq!(sampler.sample_rect(Rect::new(2, 7, 2, 8), [0.5, 0.5]).unwrap_err().status(), Status::ZeroEnergy);
    // The black band of the sky has no energy.
    let black = sampler.info().unwrap().tile_rows * sampler.info().unwrap().tile_cols - 1;
    assert_eq!(sampler.sample_tile(black, [0.5, 0.5]).unwrap_err().status(), Status::ZeroEnergy);
}

/// The values nearest to [0, 1] from outside, as f32 (the crate's u type: what
/// the caller passes is what C checks, nothing is rounded into range on the way).
const JUST_OUTSIDE: [f32; 6] = [1.0 + f32::EPSILON, -f32::MIN_POSITIVE, -1e-45, f32::NAN, f32::INFINITY, -0.5];

#[test]
fn u_just_outside_the_unit_interval() {
    let map = sky_map(16, 8);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    let mut grid = LightGrid::with_config(&sampler, &LightGridConfig::new().cells(8, 4)).unwrap();
    grid.commit().unwrap();
    let tile = (0..32).find(|&t| sampler.sample_tile(t, [0.5, 0.5]).is_ok()).unwrap();
    for v in JUST_OUTSIDE {
        for u in [[0.5, v], [v, 0.5]] {
            assert_eq!(sampler.sample(u).unwrap_err().status(), Status::OutOfRange, "{u:?}");
            assert_eq!(grid.sample(3, u).unwrap_err().status(), Status::OutOfRange, "{u:?}");
            assert_eq!(sampler.sample_tile(tile, u).unwrap_err().status(), Status::OutOfRange, "{u:?}");
            let e = sampler.sample_rect(Rect::new(0, 0, 16, 8), u).unwrap_err();
            assert_eq!(e.status(), Status::OutOfRange, "{u:?}");
            let mut out = vec![Sample::default(); 3];
            let us = [[0.5, 0.5], [0.25, 0.75], u];
            assert_eq!(sampler.sample_batch(&us, &mut out).unwrap_err().status(), Status::OutOfRange);
            assert_eq!(grid.sample_batch(&[1, 2, 3], &us, &mut out).unwrap_err().status(), Status::OutOfRange);
            assert_eq!(out, vec![Sample::default(); 3], "nothing written for {u:?}");
        }
    }
    // The ends themselves (and -0.0) are inside.
    for u in [[0.0, 1.0], [1.0, 0.0], [-0.0, 0.5]] {
        sampler.sample(u).unwrap();
        grid.sample(3, u).unwrap();
    }
}

#[test]
fn batch_misuse() {
    let map = sky_map(16, 8);
    let sampler = Sampler::new(&map).unwrap();
    let mut out = vec![Sample::default(); 3];
    let e = sampler.sample_batch(&[[0.5, 0.5]; 2], &mut out).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
    // One bad u: nothing written.
    let e = sampler.sample_batch(&[[0.5, 0.5], [0.5, 2.0], [0.1, 0.1]], &mut out).unwrap_err();
    assert_eq!(e.status(), Status::OutOfRange);
    assert_eq!(out, vec![Sample::default(); 3]);
    let mut pdf = [7.0f32; 2];
    let e = sampler.pdf_batch(&[[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]], &mut pdf).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
    assert_eq!(pdf, [7.0; 2]);
}

#[test]
fn light_grid_misuse() {
    let map = sky_map(32, 16);
    let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8)).unwrap();
    assert!(LightGrid::with_config(&sampler, &LightGridConfig::new().cells(0, 4)).is_err());
    assert!(LightGrid::with_config(&sampler, &LightGridConfig::new().alpha(0.0)).is_err());
    assert!(LightGrid::with_config(&sampler, &LightGridConfig::new().split_size(3)).is_err());
    assert!(LightGrid::with_config(&sampler, &LightGridConfig::new().split_tiles(17)).is_err());
    let split = LightGridConfig::new();
    assert_eq!((split.get_split_tiles(), split.get_split_size()), (0, 2));
    assert!(LightGrid::with_config(&sampler, &split.split_tiles(16).split_size(4)).is_ok());
    let mut grid = LightGrid::with_config(&sampler, &LightGridConfig::new().cells(8, 4)).unwrap();
    let rays = grid.learning_rays_vec(1).unwrap();
    assert!(!rays.is_empty());
    // Too little room for the rays.
    let mut small = vec![LearningRay::default(); 1];
    assert_eq!(grid.learning_rays(1, &mut small).unwrap_err().status(), Status::InvalidArgument);
    // Facing a normal: the same rays less some wholly behind it; a zero normal refused.
    let mut facing = vec![LearningRay::default(); rays.len()];
    let n = grid.learning_rays_facing(1, [0.0, 1.0, 0.0], &mut facing).unwrap();
    assert!(n > 0 && n < rays.len());
    let mut j = 0;
    for r in &rays {
        if j < n && r.tile() == facing[j].tile() && r.direction() == facing[j].direction() {
            j += 1;
        } else {
            assert!(r.direction()[1] < 0.0, "a ray left out is behind the surface");
        }
    }
    assert_eq!(j, n);
    let e = grid.learning_rays_facing(1, [0.0; 3], &mut facing).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
    let mut values = vec![0.5f32; rays.len()];
    assert_eq!(grid.report(0, &rays, &values[1..]).unwrap_err().status(), Status::InvalidArgument);
    assert_eq!(grid.report(32, &rays, &values).unwrap_err().status(), Status::OutOfRange);
    values[0] = f32::NAN;
    let e = grid.report(0, &rays, &values).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument);
    assert!(e.message().contains("NaN"), "{e}");
    assert!(grid.sample(32, [0.5, 0.5]).is_err());
    assert!(grid.cell_of_point([f32::NAN, 0.0, 0.0]).is_err());
    assert!(grid.cell_of_direction([0.0, 0.0, 0.0]).is_err());
    // Blobs: garbage, truncated, and one made for another grid.
    assert_eq!(grid.load(b"not a light grid blob").unwrap_err().status(), Status::CorruptData);
    grid.commit().unwrap();
    let blob = grid.save().unwrap();
    assert_eq!(grid.load(&blob[..blob.len() - 1]).unwrap_err().status(), Status::CorruptData);
    let mut flipped = blob.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x40;
    assert_eq!(grid.load(&flipped).unwrap_err().status(), Status::CorruptData);
    let mut other = LightGrid::with_config(&sampler, &LightGridConfig::new().cells(16, 8)).unwrap();
    assert_eq!(other.load(&blob).unwrap_err().status(), Status::Mismatch);
    grid.load(&blob).unwrap();
}

#[test]
fn status_codes_round_trip() {
    for code in 1..=10u32 {
        let s = Status::from_raw(adaptenv::sys::ae_status(code)).unwrap();
        assert_eq!(s.to_raw().0, code);
        assert!(s.name().starts_with("AE_ERROR_"), "{}", s.name());
    }
    assert_eq!(Status::from_raw(adaptenv::sys::ae_status::AE_SUCCESS), None);
    assert_eq!(Status::from_raw(adaptenv::sys::ae_status(99)), Some(Status::Unknown(99)));
}
