//! The classical tiled sampler over an integer summed-area table, and its
//! batch (SIMD) queries.

use crate::envmap::EnvMap;
use crate::error::{Result, check, invalid};
use adaptenv_sys as sys;
use std::ffi::CStr;
use std::mem::MaybeUninit;
use std::ptr::{self, NonNull};
use std::sync::Arc;

/// Configuration of [`Sampler::with_config`], builder style.
/// [`SamplerConfig::new`] starts from the C library's defaults (`ae_sampler_config_init`).
#[derive(Debug, Clone, Copy)]
pub struct SamplerConfig {
    raw: sys::ae_sampler_config,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        Self::new()
    }
}

impl SamplerConfig {
    /// The library's defaults.
    pub fn new() -> SamplerConfig {
        let mut raw = MaybeUninit::<sys::ae_sampler_config>::zeroed();
        // SAFETY: init fills the struct behind a valid pointer.
        unsafe { sys::ae_sampler_config_init(raw.as_mut_ptr()) };
        // SAFETY: zeroed, then initialised plain data.
        SamplerConfig { raw: unsafe { raw.assume_init() } }
    }
    /// Tile rows; 0 = default (16), reduced to the map's height when smaller.
    pub fn tile_rows(mut self, rows: u32) -> Self {
        self.raw.tile_rows = rows;
        self
    }
    /// Tile columns; 0 = default (32), reduced to the map's width when smaller.
    pub fn tile_cols(mut self, cols: u32) -> Self {
        self.raw.tile_cols = cols;
        self
    }
    /// Threads used to build the table; 0 = all online cores.
    pub fn num_threads(mut self, threads: u32) -> Self {
        self.raw.num_threads = threads;
        self
    }
    pub fn get_tile_rows(&self) -> u32 {
        self.raw.tile_rows
    }
    pub fn get_tile_cols(&self) -> u32 {
        self.raw.tile_cols
    }
    /// Width of the table entries: 32 (the default, 4 bytes per pixel) or 64
    /// (8 bytes per pixel: each tile's exact fixed-point weights, for tiles
    /// holding a very bright source next to dim pixels, e.g. a 1e8 sun; the
    /// batch calls then take the scalar path and OpenCL refuses the sampler).
    /// Other values make [`Sampler::with_config`] fail with an invalid-argument error.
    pub fn table_bits(mut self, bits: u32) -> Self {
        self.raw.table_bits = bits;
        self
    }
    pub fn get_num_threads(&self) -> u32 {
        self.raw.num_threads
    }
    pub fn get_table_bits(&self) -> u32 {
        self.raw.table_bits
    }
    /// The ISA of the table build and of the batch calls that do not force
    /// one (default [`Isa::Auto`]: the process-wide choice). Tables and
    /// answers are identical on every ISA; one this CPU or build lacks makes
    /// [`Sampler::with_config`] fail with
    /// [`Status::Unsupported`](crate::Status::Unsupported).
    pub fn isa(mut self, isa: Isa) -> Self {
        self.raw.isa = isa.to_raw();
        self
    }
    pub fn get_isa(&self) -> Isa {
        Isa::from_raw(self.raw.isa)
    }
    /// The C struct.
    pub fn as_raw(&self) -> &sys::ae_sampler_config {
        &self.raw
    }
}

/// Half-open pixel rectangle `[x0, x1) x [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Rect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Rect {
    pub fn new(x0: u32, y0: u32, x1: u32, y1: u32) -> Rect {
        Rect { x0, y0, x1, y1 }
    }
    fn to_raw(self) -> sys::ae_rect {
        sys::ae_rect { x0: self.x0, y0: self.y0, x1: self.x1, y1: self.y1 }
    }
    fn from_raw(r: sys::ae_rect) -> Rect {
        Rect { x0: r.x0, y0: r.y0, x1: r.x1, y1: r.y1 }
    }
}

/// A drawn direction. Same layout as the C `ae_sample`, so slices of it are
/// filled in place by the batch calls.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// World space, unit length.
    pub direction: [f32; 3],
    /// Solid-angle density of the distribution sampled.
    pub pdf: f32,
    /// Row-major tile index: `tile_row * tile_cols + tile_col`.
    pub tile: u32,
    pub pixel_x: u32,
    pub pixel_y: u32,
}

const _: () = {
    assert!(size_of::<Sample>() == size_of::<sys::ae_sample>());
    assert!(align_of::<Sample>() == align_of::<sys::ae_sample>());
    assert!(std::mem::offset_of!(Sample, direction) == std::mem::offset_of!(sys::ae_sample, direction));
    assert!(std::mem::offset_of!(Sample, pdf) == std::mem::offset_of!(sys::ae_sample, pdf));
    assert!(std::mem::offset_of!(Sample, tile) == std::mem::offset_of!(sys::ae_sample, tile));
    assert!(std::mem::offset_of!(Sample, pixel_x) == std::mem::offset_of!(sys::ae_sample, pixel_x));
    assert!(std::mem::offset_of!(Sample, pixel_y) == std::mem::offset_of!(sys::ae_sample, pixel_y));
    // The batch calls fill a Sample slice as strided arrays of 4-byte elements.
    assert!(size_of::<Sample>() % 4 == 0);
};

impl Sample {
    pub(crate) fn as_raw_mut(&mut self) -> *mut sys::ae_sample {
        (self as *mut Sample).cast()
    }
}

/// What [`Sampler::info`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplerInfo {
    pub tile_rows: u32,
    pub tile_cols: u32,
    /// Tiles that can be sampled.
    pub tiles_with_energy: u32,
    /// Zero-energy tiles: never sampled, hold no table.
    pub tiles_skipped: u32,
    /// A constant map: uniform sphere, no table.
    pub table_skipped: bool,
    pub table_bytes: usize,
    /// Everything the sampler holds (map not included).
    pub bytes: usize,
    pub build_seconds: f64,
    /// Width of the table entries: 32 or 64 ([`SamplerConfig::table_bits`]).
    pub table_bits: u32,
}

/// What [`Sampler::tile_info`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TileInfo {
    pub rect: Rect,
    /// E_t: sum of the tile's importance weights.
    pub energy: f64,
    /// P(tile) of the classical sampler, exactly as sampled.
    pub probability: f64,
    /// Q_t: integer total of the tile's table (0: no energy, or a constant map).
    /// A 64-bit table's total exceeds 32 bits: `u32::MAX` here, and
    /// [`Sampler::tile_rect_units`] over `rect` gives it.
    pub units: u32,
    pub solid_angle: f64,
}

/// Instruction set of the batch calls.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Isa {
    /// The process-wide choice (CPU features, environment variable `AE_ISA`).
    Auto,
    Scalar,
    Avx2,
    Avx512,
}

impl Isa {
    fn to_raw(self) -> sys::ae_isa {
        match self {
            Isa::Auto => sys::ae_isa::AE_ISA_AUTO,
            Isa::Scalar => sys::ae_isa::AE_ISA_SCALAR,
            Isa::Avx2 => sys::ae_isa::AE_ISA_AVX2,
            Isa::Avx512 => sys::ae_isa::AE_ISA_AVX512,
        }
    }
    fn from_raw(raw: sys::ae_isa) -> Isa {
        match raw {
            sys::ae_isa::AE_ISA_SCALAR => Isa::Scalar,
            sys::ae_isa::AE_ISA_AVX2 => Isa::Avx2,
            sys::ae_isa::AE_ISA_AVX512 => Isa::Avx512,
            _ => Isa::Auto,
        }
    }
    /// The ISA the batch calls use by default in this process (never `Auto`).
    pub fn current() -> Isa {
        // SAFETY: no arguments.
        Isa::from_raw(unsafe { sys::ae_batch_isa() })
    }
    /// Whether this build and CPU can run it.
    pub fn is_supported(self) -> bool {
        // SAFETY: any value is accepted.
        unsafe { sys::ae_isa_supported(self.to_raw()) != 0 }
    }
    /// `"auto"`, `"scalar"`, `"avx2"`, `"avx512"`.
    pub fn name(self) -> &'static str {
        // SAFETY: returns a static NUL-terminated string for any value.
        unsafe { CStr::from_ptr(sys::ae_isa_name(self.to_raw())) }.to_str().unwrap_or("unknown")
    }
}

/// Options of the batch calls, builder style, from `ae_batch_options_init`.
#[derive(Debug, Clone, Copy)]
pub struct BatchOptions {
    pub(crate) raw: sys::ae_batch_options,
}

impl Default for BatchOptions {
    fn default() -> Self {
        Self::new()
    }
}

impl BatchOptions {
    pub fn new() -> BatchOptions {
        let mut raw = MaybeUninit::<sys::ae_batch_options>::zeroed();
        // SAFETY: init fills the struct behind a valid pointer.
        unsafe { sys::ae_batch_options_init(raw.as_mut_ptr()) };
        // SAFETY: zeroed, then initialised plain data.
        BatchOptions { raw: unsafe { raw.assume_init() } }
    }
    /// Force an ISA ([`Status::Unsupported`](crate::Status::Unsupported) if
    /// this CPU or build lacks it).
    pub fn isa(mut self, isa: Isa) -> Self {
        self.raw.isa = isa.to_raw();
        self
    }
    pub fn get_isa(&self) -> Isa {
        Isa::from_raw(self.raw.isa)
    }
}

/// Keeps a sampler's map alive: borrowed or shared.
#[derive(Debug)]
enum MapRef<'m> {
    Borrowed(&'m EnvMap),
    Shared(Arc<EnvMap>),
}

/// The classical sampler (`ae_sampler`), owned; released on drop. It
/// references its map, which the lifetime `'m` (or an `Arc`) keeps alive:
///
/// ```
/// # use adaptenv::{EnvMap, Image, Sampler};
/// let map = EnvMap::new(&Image::new(&[1.0; 8], 4, 2, 1)).unwrap();
/// let sampler = Sampler::new(&map).unwrap();
/// sampler.sample([0.5, 0.5]).unwrap();
/// ```
///
/// but not past it:
///
/// ```compile_fail
/// # use adaptenv::{EnvMap, Image, Sampler};
/// let sampler;
/// {
///     let map = EnvMap::new(&Image::new(&[1.0; 8], 4, 2, 1)).unwrap();
///     sampler = Sampler::new(&map).unwrap();
/// } // error: `map` does not live long enough
/// sampler.sample([0.5, 0.5]).unwrap();
/// ```
#[derive(Debug)]
pub struct Sampler<'m> {
    raw: NonNull<sys::ae_sampler>,
    map: MapRef<'m>,
}

// SAFETY (Send): no thread affinity (the library has no per-object thread
// state); the map it references is Send + Sync and kept alive by `map`.
unsafe impl Send for Sampler<'_> {}
// SAFETY (Sync): sampler.h: "a sampler is immutable after creation; every
// query may be called from any number of threads at once", and batch.h says
// the same of the batch calls. Every method here takes &self and only queries.
unsafe impl Sync for Sampler<'_> {}

impl Drop for Sampler<'_> {
    fn drop(&mut self) {
        // SAFETY: we own the handle; light grids referencing it borrow it or
        // hold an Arc, so none is alive. The map is released after this (the
        // field drops after Drop::drop).
        unsafe { sys::ae_sampler_release(self.raw.as_ptr()) }
    }
}

impl<'m> Sampler<'m> {
    /// Builds the tables of `map` with the default configuration.
    /// Fails with [`Status::ZeroEnergy`](crate::Status::ZeroEnergy) on a map
    /// with no positive pixel.
    pub fn new(map: &'m EnvMap) -> Result<Sampler<'m>> {
        Self::with_config(map, &SamplerConfig::new())
    }

    /// Builds the tables of `map` with `config`.
    pub fn with_config(map: &'m EnvMap, config: &SamplerConfig) -> Result<Sampler<'m>> {
        Self::create(MapRef::Borrowed(map), config)
    }

    fn create(map: MapRef<'m>, config: &SamplerConfig) -> Result<Sampler<'m>> {
        let map_ptr = match &map {
            MapRef::Borrowed(m) => m.as_raw(),
            MapRef::Shared(m) => m.as_raw(),
        };
        let mut out = ptr::null_mut();
        // SAFETY: valid map (kept alive by `map` for the sampler's life), config, out.
        check(unsafe { sys::ae_sampler_create(map_ptr, &config.raw, &mut out) })?;
        let raw = NonNull::new(out).expect("ae_sampler_create succeeded with a NULL sampler");
        Ok(Sampler { raw, map })
    }

    /// The map sampled.
    pub fn map(&self) -> &EnvMap {
        match &self.map {
            MapRef::Borrowed(m) => m,
            MapRef::Shared(m) => m,
        }
    }

    /// The C handle (still owned by `self`).
    pub fn as_raw(&self) -> *const sys::ae_sampler {
        self.raw.as_ptr()
    }

    pub fn info(&self) -> Result<SamplerInfo> {
        let mut i = MaybeUninit::<sys::ae_sampler_info>::zeroed();
        // SAFETY: valid handle and out pointer.
        check(unsafe { sys::ae_sampler_get_info(self.as_raw(), i.as_mut_ptr()) })?;
        // SAFETY: zeroed plain data, filled on success.
        let i = unsafe { i.assume_init() };
        Ok(SamplerInfo {
            tile_rows: i.tile_rows,
            tile_cols: i.tile_cols,
            tiles_with_energy: i.tiles_with_energy,
            tiles_skipped: i.tiles_skipped,
            table_skipped: i.table_skipped != 0,
            table_bytes: i.table_bytes,
            bytes: i.bytes,
            build_seconds: i.build_seconds,
            table_bits: i.table_bits,
        })
    }

    pub fn tile_info(&self, tile: u32) -> Result<TileInfo> {
        let mut i = MaybeUninit::<sys::ae_tile_info>::zeroed();
        // SAFETY: valid handle and out pointer; the tile index is checked by C.
        check(unsafe { sys::ae_sampler_get_tile_info(self.as_raw(), tile, i.as_mut_ptr()) })?;
        // SAFETY: zeroed plain data, filled on success.
        let i = unsafe { i.assume_init() };
        Ok(TileInfo {
            rect: Rect::from_raw(i.rect),
            energy: i.energy,
            probability: i.probability,
            units: i.units,
            solid_angle: i.solid_angle,
        })
    }

    /// Draws a direction from the whole map. `u` in `[0, 1]` (1 counts as the
    /// largest float below 1); anything else gives
    /// [`Status::OutOfRange`](crate::Status::OutOfRange).
    pub fn sample(&self, u: [f32; 2]) -> Result<Sample> {
        let mut s = Sample::default();
        // SAFETY: 2 floats in, one ae_sample-layout struct out.
        check(unsafe { sys::ae_sampler_sample(self.as_raw(), u.as_ptr(), s.as_raw_mut()) })?;
        Ok(s)
    }

    /// Solid-angle pdf of the classical distribution for any world-space
    /// direction (0 where the importance is 0); `pdf(s.direction) == s.pdf`
    /// bit for bit.
    pub fn pdf(&self, dir: [f32; 3]) -> Result<f32> {
        let mut pdf = 0.0f32;
        // SAFETY: 3 floats in, one float out.
        check(unsafe { sys::ae_sampler_pdf(self.as_raw(), dir.as_ptr(), &mut pdf) })?;
        Ok(pdf)
    }

    /// Draws a direction inside one tile; the pdf is conditional on the tile.
    pub fn sample_tile(&self, tile: u32, u: [f32; 2]) -> Result<Sample> {
        let mut s = Sample::default();
        // SAFETY: as in sample.
        check(unsafe { sys::ae_sampler_sample_tile(self.as_raw(), tile, u.as_ptr(), s.as_raw_mut()) })?;
        Ok(s)
    }

    /// Draws a direction from the map restricted to `rect`; the pdf is that
    /// of the restricted distribution.
    pub fn sample_rect(&self, rect: Rect, u: [f32; 2]) -> Result<Sample> {
        let r = rect.to_raw();
        let mut s = Sample::default();
        // SAFETY: as in sample, plus a valid rect.
        check(unsafe { sys::ae_sampler_sample_rect(self.as_raw(), &r, u.as_ptr(), s.as_raw_mut()) })?;
        Ok(s)
    }

    /// Exact probability of pixel `(x, y)` under the classical distribution.
    pub fn pixel_probability(&self, x: u32, y: u32) -> Result<f64> {
        let mut p = 0.0;
        // SAFETY: valid pointers.
        check(unsafe { sys::ae_sampler_pixel_probability(self.as_raw(), x, y, &mut p) })?;
        Ok(p)
    }

    /// Integer units of the part of `rect` inside one tile.
    pub fn tile_rect_units(&self, tile: u32, rect: Rect) -> Result<u64> {
        let r = rect.to_raw();
        let mut units = 0u64;
        // SAFETY: valid pointers.
        check(unsafe { sys::ae_sampler_tile_rect_units(self.as_raw(), tile, &r, &mut units) })?;
        Ok(units)
    }

    /// Importance weight of any rectangle.
    pub fn rect_weight(&self, rect: Rect) -> Result<f64> {
        let r = rect.to_raw();
        let mut w = 0.0;
        // SAFETY: valid pointers.
        check(unsafe { sys::ae_sampler_rect_weight(self.as_raw(), &r, &mut w) })?;
        Ok(w)
    }

    /// Batch of [`sample`](Self::sample) (`ae_sampler_sample_batch`, SIMD):
    /// `out[i]` is the sample of `u[i]`. The slices must have the same
    /// length. A `u` outside `[0, 1]`: [`Status::OutOfRange`](crate::Status::OutOfRange),
    /// nothing written.
    pub fn sample_batch(&self, u: &[[f32; 2]], out: &mut [Sample]) -> Result<()> {
        self.sample_batch_with(u, out, &BatchOptions::new())
    }

    /// [`sample_batch`](Self::sample_batch) with options (e.g. a forced ISA).
    pub fn sample_batch_with(&self, u: &[[f32; 2]], out: &mut [Sample], options: &BatchOptions) -> Result<()> {
        if u.len() != out.len() {
            return Err(invalid(format!(
                "adaptenv::Sampler::sample_batch: {} uniforms but {} output samples",
                u.len(),
                out.len()
            )));
        }
        if u.is_empty() {
            return Ok(());
        }
        let up = u.as_ptr().cast::<f32>();
        let uniforms = sys::ae_batch_uniforms {
            u0: up,
            // SAFETY: within the first pair.
            u1: unsafe { up.add(1) },
            stride: 2,
        };
        let samples = samples_descriptor(out);
        // SAFETY: the descriptors cover exactly u.len() == out.len() elements.
        check(unsafe { sys::ae_sampler_sample_batch(self.as_raw(), u.len(), &uniforms, &samples, &options.raw) })
    }

    /// Batch of [`pdf`](Self::pdf) (`ae_sampler_pdf_batch`, SIMD): `out[i]`
    /// is the pdf of `dirs[i]`. A zero or non-finite direction:
    /// [`Status::InvalidArgument`](crate::Status::InvalidArgument), nothing written.
    pub fn pdf_batch(&self, dirs: &[[f32; 3]], out: &mut [f32]) -> Result<()> {
        self.pdf_batch_with(dirs, out, &BatchOptions::new())
    }

    /// [`pdf_batch`](Self::pdf_batch) with options.
    pub fn pdf_batch_with(&self, dirs: &[[f32; 3]], out: &mut [f32], options: &BatchOptions) -> Result<()> {
        if dirs.len() != out.len() {
            return Err(invalid(format!(
                "adaptenv::Sampler::pdf_batch: {} directions but {} output pdfs",
                dirs.len(),
                out.len()
            )));
        }
        if dirs.is_empty() {
            return Ok(());
        }
        let d = dirs.as_ptr().cast::<f32>();
        // SAFETY: pointers into the first triple; stride 3 walks the slice.
        let directions = unsafe { sys::ae_batch_directions { x: d, y: d.add(1), z: d.add(2), stride: 3 } };
        // SAFETY: the descriptors cover exactly dirs.len() == out.len() elements.
        check(unsafe {
            sys::ae_sampler_pdf_batch(self.as_raw(), dirs.len(), &directions, out.as_mut_ptr(), 1, &options.raw)
        })
    }
}

/// An `ae_batch_samples` writing into `out`: every field of [`Sample`] is a
/// 4-byte element, so the outputs are strided arrays over the slice, one
/// element per field, `size_of::<Sample>() / 4` elements apart.
pub(crate) fn samples_descriptor(out: &mut [Sample]) -> sys::ae_batch_samples {
    const STRIDE: usize = size_of::<Sample>() / 4;
    let base = out.as_mut_ptr();
    // SAFETY: field pointers of the first element; the library writes
    // element i at i * STRIDE, i < out.len(), which stays inside `out`.
    unsafe {
        let f = base.cast::<u8>();
        sys::ae_batch_samples {
            dir_x: f.add(std::mem::offset_of!(Sample, direction)).cast(),
            dir_y: f.add(std::mem::offset_of!(Sample, direction) + 4).cast(),
            dir_z: f.add(std::mem::offset_of!(Sample, direction) + 8).cast(),
            dir_stride: STRIDE,
            pdf: f.add(std::mem::offset_of!(Sample, pdf)).cast(),
            tile: f.add(std::mem::offset_of!(Sample, tile)).cast(),
            pixel_x: f.add(std::mem::offset_of!(Sample, pixel_x)).cast(),
            pixel_y: f.add(std::mem::offset_of!(Sample, pixel_y)).cast(),
            stride: STRIDE,
        }
    }
}

impl Sampler<'static> {
    /// Like [`Sampler::with_config`], sharing the map through an `Arc`, so
    /// the sampler has no borrow (e.g. to keep it in a long-lived struct).
    pub fn new_shared(map: Arc<EnvMap>, config: &SamplerConfig) -> Result<Sampler<'static>> {
        Self::create(MapRef::Shared(map), config)
    }
}
