//! Safe Rust bindings of **adaptenv**, a C11 library that importance-samples
//! HDR environment maps (image-based lighting) for path tracers over a tiled
//! integer summed-area table, and learns visibility per camera-space cell
//! (the adaptive light grid).
//!
//! The C headers (`include/adaptenv/*.h`) are the reference for every
//! convention: orientation and cell mapping (`envmap.h`), the exact pdf
//! (`sampler.h`), batch queries (`batch.h`), learning and commit
//! (`light_grid.h`). Raw declarations are in the [`adaptenv_sys`] crate,
//! re-exported here as [`sys`].
//!
//! # Ownership
//!
//! Every C handle is an owned Rust value released on drop: [`EnvMap`],
//! [`Sampler`] and [`LightGrid`]. A sampler references its map and a light
//! grid its sampler; the lifetimes (or an `Arc`, with
//! [`Sampler::new_shared`] and [`LightGrid::new_shared`]) make sure the
//! referenced object outlives them.
//!
//! # Errors
//!
//! Every fallible call returns [`Result`]; an [`Error`] carries the
//! [`Status`] and the library's message (read from `ae_last_error_message()`
//! on the failing thread).
//!
//! # Threads
//!
//! `EnvMap` and `Sampler` are `Send + Sync` (immutable after creation; every
//! query may run on any number of threads at once). `LightGrid` is
//! `Send + Sync` too: learning, reports, sampling and queries take `&self`
//! and are documented thread-safe, while commit, reset, load and
//! drop_learning take `&mut self`. The reasons are written beside each
//! `unsafe impl`.
//!
//! # Example
//!
//! ```
//! use adaptenv::{EnvMap, Image, Sampler, SamplerConfig};
//!
//! // A 64 x 32 single-channel map, brighter towards the top.
//! let (w, h) = (64u32, 32u32);
//! let pixels: Vec<f32> = (0..w * h).map(|i| 1.0 + (h - i / w) as f32).collect();
//! let map = EnvMap::new(&Image::new(&pixels, w, h, 1))?;
//! let sampler = Sampler::with_config(&map, &SamplerConfig::new().tile_rows(4).tile_cols(8))?;
//! let s = sampler.sample([0.25, 0.75])?;
//! assert_eq!(sampler.pdf(s.direction)?, s.pdf); // bit for bit
//! # Ok::<(), adaptenv::Error>(())
//! ```

pub use adaptenv_sys as sys;

mod envmap;
mod error;
mod light_grid;
mod sampler;

pub use envmap::{EnvMap, EnvMapInfo, EnvMapOptions, Image, Importance, NonFinite};
pub use error::{Error, Result, Status, last_error_message, report_error};
pub use light_grid::{
    CellInfo, CellState, Estimator, LearningRay, LightGrid, LightGridConfig, LightGridInfo, LightReport,
};
pub use sampler::{BatchOptions, Isa, Rect, Sample, Sampler, SamplerConfig, SamplerInfo, TileInfo};

use std::ffi::CStr;

/// Version of the headers these bindings were generated from
/// (`major * 10000 + minor * 100 + patch`).
pub const HEADER_VERSION: u32 = sys::AE_VERSION;

/// Version of the library actually linked, encoded like [`HEADER_VERSION`].
pub fn version() -> u32 {
    // SAFETY: no arguments, no state.
    unsafe { sys::ae_version() }
}

/// Version string of the library actually linked (`"0.1.0"`).
pub fn version_string() -> &'static str {
    // SAFETY: returns a static NUL-terminated string.
    unsafe { CStr::from_ptr(sys::ae_version_string()) }.to_str().unwrap_or("")
}
