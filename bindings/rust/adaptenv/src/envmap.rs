//! The environment map: pixels, orientation, importance weights.

use crate::error::{Result, check, invalid};
use adaptenv_sys as sys;
use std::ptr::{self, NonNull};

/// A caller's lat-long image in memory: `f32` pixels, top row first.
///
/// Only borrowed: [`EnvMap::new`] copies the pixels, so the slice may be
/// dropped afterwards.
#[derive(Debug, Clone, Copy)]
pub struct Image<'a> {
    pixels: &'a [f32],
    width: u32,
    height: u32,
    channels: u32,
    row_stride: usize,
}

impl<'a> Image<'a> {
    /// A packed image: `width * height * channels` floats, `channels` 1
    /// (luminance), 3 (RGB) or 4 (RGBA, alpha ignored).
    pub fn new(pixels: &'a [f32], width: u32, height: u32, channels: u32) -> Image<'a> {
        Image { pixels, width, height, channels, row_stride: 0 }
    }

    /// Rows `row_stride` floats apart (0: packed, `width * channels`).
    pub fn with_row_stride(mut self, row_stride: usize) -> Image<'a> {
        self.row_stride = row_stride;
        self
    }

    pub fn pixels(&self) -> &'a [f32] {
        self.pixels
    }
    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }
    pub fn channels(&self) -> u32 {
        self.channels
    }
    /// Floats between rows (0: packed).
    pub fn row_stride(&self) -> usize {
        self.row_stride
    }

    /// The C view, after checking that the slice holds every float the
    /// library will read (the one thing the C side cannot check).
    fn raw_view(&self) -> Result<sys::ae_image_view> {
        let row = (self.width as usize)
            .checked_mul(self.channels as usize)
            .ok_or_else(|| invalid("adaptenv::Image: width * channels overflows"))?;
        let stride = if self.row_stride == 0 { row } else { self.row_stride };
        let needed = if self.width == 0 || self.height == 0 {
            0
        } else {
            (self.height as usize - 1)
                .checked_mul(stride)
                .and_then(|n| n.checked_add(row))
                .ok_or_else(|| invalid("adaptenv::Image: image size overflows"))?
        };
        if self.pixels.len() < needed {
            return Err(invalid(format!(
                "adaptenv::Image: {}x{}x{} image (row stride {stride} floats) needs {needed} floats, \
                 the slice has {}",
                self.width,
                self.height,
                self.channels,
                self.pixels.len()
            )));
        }
        let row_stride = self
            .row_stride
            .checked_mul(4)
            .ok_or_else(|| invalid("adaptenv::Image: row stride overflows"))?;
        Ok(sys::ae_image_view {
            pixels: self.pixels.as_ptr(),
            width: self.width,
            height: self.height,
            channels: self.channels,
            row_stride,
        })
    }
}

/// What the importance of a pixel is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Importance {
    /// Rec.709 luminance of RGB; the value itself for one channel (the default).
    Luminance,
    /// One channel alone (see [`EnvMapOptions::importance_channel`]).
    Channel,
}

/// What to do with NaN and ±Inf pixels (negative values are always clamped to 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NonFinite {
    /// Refuse the map with [`Status::InvalidPixel`](crate::Status::InvalidPixel) (the default).
    Error,
    /// Replace the channel by 0 and count it in [`EnvMapInfo::nonfinite_zeroed`].
    Zero,
}

/// Options of [`EnvMap::with_options`], builder style. [`EnvMapOptions::new`]
/// starts from the C library's defaults (`ae_envmap_options_init`).
#[derive(Debug, Clone, Copy)]
pub struct EnvMapOptions {
    raw: sys::ae_envmap_options,
}

impl Default for EnvMapOptions {
    fn default() -> Self {
        Self::new()
    }
}

impl EnvMapOptions {
    /// The library's defaults.
    pub fn new() -> EnvMapOptions {
        let mut raw = std::mem::MaybeUninit::<sys::ae_envmap_options>::zeroed();
        // SAFETY: init fills every field (and struct_size) of a valid pointer.
        unsafe { sys::ae_envmap_options_init(raw.as_mut_ptr()) };
        // SAFETY: zeroed then initialised; every field is plain data.
        EnvMapOptions { raw: unsafe { raw.assume_init() } }
    }

    pub fn importance(mut self, importance: Importance) -> Self {
        self.raw.importance = match importance {
            Importance::Luminance => sys::ae_importance::AE_IMPORTANCE_LUMINANCE,
            Importance::Channel => sys::ae_importance::AE_IMPORTANCE_CHANNEL,
        };
        self
    }
    /// The channel used with [`Importance::Channel`].
    pub fn importance_channel(mut self, channel: u32) -> Self {
        self.raw.importance_channel = channel;
        self
    }
    pub fn nonfinite(mut self, policy: NonFinite) -> Self {
        self.raw.nonfinite = match policy {
            NonFinite::Error => sys::ae_nonfinite_policy::AE_NONFINITE_ERROR,
            NonFinite::Zero => sys::ae_nonfinite_policy::AE_NONFINITE_ZERO,
        };
        self
    }
    /// Rotation from world to map space, row-major (map = R * world);
    /// orthonormal with determinant +1.
    pub fn world_to_map(mut self, rotation: [f32; 9]) -> Self {
        self.raw.world_to_map = rotation;
        self
    }
    /// Threads used to copy and check the pixels; 0 = all online cores.
    pub fn num_threads(mut self, threads: u32) -> Self {
        self.raw.num_threads = threads;
        self
    }

    pub fn get_importance(&self) -> Importance {
        if self.raw.importance == sys::ae_importance::AE_IMPORTANCE_CHANNEL {
            Importance::Channel
        } else {
            Importance::Luminance
        }
    }
    pub fn get_importance_channel(&self) -> u32 {
        self.raw.importance_channel
    }
    pub fn get_nonfinite(&self) -> NonFinite {
        if self.raw.nonfinite == sys::ae_nonfinite_policy::AE_NONFINITE_ZERO {
            NonFinite::Zero
        } else {
            NonFinite::Error
        }
    }
    pub fn get_world_to_map(&self) -> [f32; 9] {
        self.raw.world_to_map
    }
    pub fn get_num_threads(&self) -> u32 {
        self.raw.num_threads
    }
    /// The C struct.
    pub fn as_raw(&self) -> &sys::ae_envmap_options {
        &self.raw
    }
}

/// What [`EnvMap::info`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvMapInfo {
    pub width: u32,
    pub height: u32,
    /// Channels kept: 1 or 3.
    pub channels: u32,
    /// Channel values < 0 that were set to 0.
    pub negative_clamped: u64,
    /// NaN/Inf channel values set to 0 ([`NonFinite::Zero`]).
    pub nonfinite_zeroed: u64,
    /// Pixels with importance > 0.
    pub positive_pixels: u64,
    /// Every pixel has the same importance > 0.
    pub is_constant: bool,
    /// Sum of the importance weights (importance x solid angle).
    pub total_weight: f64,
    /// Memory held by the map.
    pub bytes: usize,
}

/// An environment map (`ae_envmap`), owned; released on drop.
///
/// Samplers borrow it ([`Sampler::new`](crate::Sampler::new)) or share it
/// through an `Arc` ([`Sampler::new_shared`](crate::Sampler::new_shared)),
/// so a map always outlives its samplers.
#[derive(Debug)]
pub struct EnvMap {
    raw: NonNull<sys::ae_envmap>,
}

// SAFETY (Send): the handle has no thread affinity: the library keeps no
// per-thread or global state tied to objects (its only per-thread state is the
// last error message), so a map may be created on one thread and used or
// released on another.
unsafe impl Send for EnvMap {}
// SAFETY (Sync): a map is immutable after ae_envmap_create: every query in
// envmap.h takes `const ae_envmap *` and only reads, and the library has no
// global state (README "Thread safety"). sampler.h documents its queries as
// safe from any number of threads at once, and they all read the map, which
// relies on the same property.
unsafe impl Sync for EnvMap {}

impl Drop for EnvMap {
    fn drop(&mut self) {
        // SAFETY: we own the handle; samplers that reference it hold a borrow
        // or an Arc, so none is alive any more.
        unsafe { sys::ae_envmap_release(self.raw.as_ptr()) }
    }
}

fn map_from_out(out: *mut sys::ae_envmap) -> EnvMap {
    EnvMap { raw: NonNull::new(out).expect("ae_envmap_create succeeded with a NULL map") }
}

impl EnvMap {
    /// A map from `image` with the default options (the pixels are copied).
    pub fn new(image: &Image<'_>) -> Result<EnvMap> {
        Self::with_options(image, &EnvMapOptions::new())
    }

    /// A map from `image` with `options` (the pixels are copied).
    pub fn with_options(image: &Image<'_>, options: &EnvMapOptions) -> Result<EnvMap> {
        let view = image.raw_view()?;
        let mut out = ptr::null_mut();
        // SAFETY: `view` points at a slice holding every float it describes
        // (checked in raw_view), options is a valid struct, out is writable.
        check(unsafe { sys::ae_envmap_create(&view, &options.raw, &mut out) })?;
        Ok(map_from_out(out))
    }

    /// Loads an OpenEXR file (`adaptenv_exr`; see `exr.h` for what is read).
    #[cfg(feature = "exr")]
    pub fn load_exr(path: impl AsRef<std::path::Path>, options: &EnvMapOptions) -> Result<EnvMap> {
        use std::os::unix::ffi::OsStrExt;
        let path = std::ffi::CString::new(path.as_ref().as_os_str().as_bytes())
            .map_err(|_| invalid("adaptenv::EnvMap::load_exr: the path contains a NUL byte"))?;
        let mut out = ptr::null_mut();
        // SAFETY: NUL-terminated path, valid options and out pointer.
        check(unsafe { sys::ae_envmap_load_exr(path.as_ptr(), &options.raw, &mut out) })?;
        Ok(map_from_out(out))
    }

    /// The C handle (still owned by `self`).
    pub fn as_raw(&self) -> *const sys::ae_envmap {
        self.raw.as_ptr()
    }

    pub fn info(&self) -> Result<EnvMapInfo> {
        let mut i = std::mem::MaybeUninit::<sys::ae_envmap_info>::zeroed();
        // SAFETY: valid handle and out pointer.
        check(unsafe { sys::ae_envmap_get_info(self.as_raw(), i.as_mut_ptr()) })?;
        // SAFETY: zeroed plain data, filled on success.
        let i = unsafe { i.assume_init() };
        Ok(EnvMapInfo {
            width: i.width,
            height: i.height,
            channels: i.channels,
            negative_clamped: i.negative_clamped,
            nonfinite_zeroed: i.nonfinite_zeroed,
            positive_pixels: i.positive_pixels,
            is_constant: i.is_constant != 0,
            total_weight: i.total_weight,
            bytes: i.bytes,
        })
    }

    /// Radiance (RGB) of the pixel a world-space direction (finite, non-zero) falls in.
    pub fn eval(&self, dir: [f32; 3]) -> Result<[f32; 3]> {
        let mut rgb = [0.0f32; 3];
        // SAFETY: 3-float arrays in and out.
        check(unsafe { sys::ae_envmap_eval(self.as_raw(), dir.as_ptr(), rgb.as_mut_ptr()) })?;
        Ok(rgb)
    }

    /// Pixel `(x, y)` containing a world-space direction.
    pub fn direction_to_pixel(&self, dir: [f32; 3]) -> Result<(u32, u32)> {
        let (mut x, mut y) = (0u32, 0u32);
        // SAFETY: valid pointers.
        check(unsafe { sys::ae_envmap_direction_to_pixel(self.as_raw(), dir.as_ptr(), &mut x, &mut y) })?;
        Ok((x, y))
    }

    /// World-space unit direction at continuous map coordinates (pixel units;
    /// the centre of pixel `(x, y)` is `(x + 0.5, y + 0.5)`).
    pub fn pixel_to_direction(&self, px: f64, py: f64) -> Result<[f32; 3]> {
        let mut dir = [0.0f32; 3];
        // SAFETY: valid pointers.
        check(unsafe { sys::ae_envmap_pixel_to_direction(self.as_raw(), px, py, dir.as_mut_ptr()) })?;
        Ok(dir)
    }

    /// Solid angle of every pixel in row `y` (steradians).
    pub fn row_solid_angle(&self, y: u32) -> Result<f64> {
        let mut omega = 0.0;
        // SAFETY: valid pointers.
        check(unsafe { sys::ae_envmap_row_solid_angle(self.as_raw(), y, &mut omega) })?;
        Ok(omega)
    }

    /// Importance weight of pixel `(x, y)`: importance x solid angle.
    pub fn pixel_weight(&self, x: u32, y: u32) -> Result<f64> {
        let mut w = 0.0;
        // SAFETY: valid pointers.
        check(unsafe { sys::ae_envmap_pixel_weight(self.as_raw(), x, y, &mut w) })?;
        Ok(w)
    }
}
