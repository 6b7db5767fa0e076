//! The adaptive light grid: visibility learned per camera-space cell.

use crate::error::{Result, check, count_u32, invalid};
use crate::sampler::{BatchOptions, Sample, Sampler, samples_descriptor};
use adaptenv_sys as sys;
use std::mem::MaybeUninit;
use std::ptr::{self, NonNull};
use std::sync::Arc;

/// How learning rays are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimator {
    /// One ray into one tile of each 2 x 4 block of tiles.
    PerTileBlocks,
    /// One ray into every tile with energy (the library's default).
    PerTileAll,
    /// Rays from the classical distribution (for comparison only).
    Naive,
}

/// Configuration of [`LightGrid::with_config`], builder style.
/// [`LightGridConfig::new`] starts from the C library's defaults
/// (`ae_light_grid_config_init`); see `light_grid.h` for each field.
#[derive(Debug, Clone, Copy)]
pub struct LightGridConfig {
    raw: sys::ae_light_grid_config,
}

impl Default for LightGridConfig {
    fn default() -> Self {
        Self::new()
    }
}

impl LightGridConfig {
    /// The library's defaults.
    pub fn new() -> LightGridConfig {
        let mut raw = MaybeUninit::<sys::ae_light_grid_config>::zeroed();
        // SAFETY: init fills the struct behind a valid pointer.
        unsafe { sys::ae_light_grid_config_init(raw.as_mut_ptr()) };
        // SAFETY: zeroed, then initialised plain data.
        LightGridConfig { raw: unsafe { raw.assume_init() } }
    }
    /// Camera position, world space.
    pub fn camera_position(mut self, p: [f32; 3]) -> Self {
        self.raw.camera_position = p;
        self
    }
    /// Rotation from world to camera space, row-major (camera = R * world).
    pub fn world_to_camera(mut self, r: [f32; 9]) -> Self {
        self.raw.world_to_camera = r;
        self
    }
    /// Grid size in cells (columns x rows).
    pub fn cells(mut self, cells_x: u32, cells_y: u32) -> Self {
        self.raw.cells_x = cells_x;
        self.raw.cells_y = cells_y;
        self
    }
    pub fn estimator(mut self, e: Estimator) -> Self {
        self.raw.estimator = match e {
            Estimator::PerTileBlocks => sys::ae_learning_estimator::AE_LEARN_PER_TILE_BLOCKS,
            Estimator::PerTileAll => sys::ae_learning_estimator::AE_LEARN_PER_TILE_ALL,
            Estimator::Naive => sys::ae_learning_estimator::AE_LEARN_NAIVE,
        };
        self
    }
    /// Rays per learning point of [`Estimator::Naive`].
    pub fn naive_rays_per_point(mut self, n: u32) -> Self {
        self.raw.naive_rays_per_point = n;
        self
    }
    /// Defensive share of the classical distribution, in (0, 1].
    pub fn alpha(mut self, alpha: f32) -> Self {
        self.raw.alpha = alpha;
        self
    }
    /// Pseudo-points of 3 x 3 neighbour pooling; 0 disables it.
    pub fn pool_points(mut self, k: f32) -> Self {
        self.raw.pool_points = k;
        self
    }
    /// Learning points a cell needs of its own to adapt.
    pub fn min_points(mut self, n: u32) -> Self {
        self.raw.min_points = n;
        self
    }
    /// Advice: learning budget in rays per active cell.
    pub fn rays_per_cell(mut self, n: u32) -> Self {
        self.raw.rays_per_cell = n;
        self
    }
    /// Keep a learned distribution only when it is estimated this much better, in [0, 1).
    pub fn min_gain(mut self, g: f32) -> Self {
        self.raw.min_gain = g;
        self
    }
    /// Threads used by commit; 0 = all online cores.
    pub fn num_threads(mut self, n: u32) -> Self {
        self.raw.num_threads = n;
        self
    }
    /// MIS compensation (use only with MIS: directions below the mean get pdf 0).
    pub fn mis_compensation(mut self, on: bool) -> Self {
        self.raw.mis_compensation = on as i32;
        self
    }
    /// MIS compensation by each adaptive cell's own visible mean (`AE_MIS_CELL_MEAN`):
    /// every direction with radiance keeps pdf > 0.
    pub fn mis_cell_mean(mut self) -> Self {
        self.raw.mis_compensation = sys::AE_MIS_CELL_MEAN as i32;
        self
    }
    /// Next-event reports a cell needs before they decide it (>= 2).
    pub fn min_reports(mut self, n: u32) -> Self {
        self.raw.min_reports = n;
        self
    }
    /// Reports without occlusion after which a cell stops learning (0: never).
    pub fn unoccluded_reports(mut self, n: u32) -> Self {
        self.raw.unoccluded_reports = n;
        self
    }
    /// Cost of a learned cell's next-event sample relative to a classical one, in [1, 100].
    pub fn adaptive_cost(mut self, c: f32) -> Self {
        self.raw.adaptive_cost = c;
        self
    }
    /// Tiles per adaptive cell that may split into learned sub-rectangles (0: off; <= 16).
    pub fn split_tiles(mut self, n: u32) -> Self {
        self.raw.split_tiles = n;
        self
    }
    /// Sub-rectangles per side of a split tile (2 or 4).
    pub fn split_size(mut self, n: u32) -> Self {
        self.raw.split_size = n;
        self
    }

    pub fn get_camera_position(&self) -> [f32; 3] {
        self.raw.camera_position
    }
    pub fn get_world_to_camera(&self) -> [f32; 9] {
        self.raw.world_to_camera
    }
    pub fn get_cells(&self) -> (u32, u32) {
        (self.raw.cells_x, self.raw.cells_y)
    }
    pub fn get_estimator(&self) -> Estimator {
        match self.raw.estimator {
            sys::ae_learning_estimator::AE_LEARN_PER_TILE_BLOCKS => Estimator::PerTileBlocks,
            sys::ae_learning_estimator::AE_LEARN_NAIVE => Estimator::Naive,
            _ => Estimator::PerTileAll,
        }
    }
    pub fn get_naive_rays_per_point(&self) -> u32 {
        self.raw.naive_rays_per_point
    }
    pub fn get_alpha(&self) -> f32 {
        self.raw.alpha
    }
    pub fn get_pool_points(&self) -> f32 {
        self.raw.pool_points
    }
    pub fn get_min_points(&self) -> u32 {
        self.raw.min_points
    }
    pub fn get_rays_per_cell(&self) -> u32 {
        self.raw.rays_per_cell
    }
    pub fn get_min_gain(&self) -> f32 {
        self.raw.min_gain
    }
    pub fn get_num_threads(&self) -> u32 {
        self.raw.num_threads
    }
    pub fn get_mis_compensation(&self) -> bool {
        self.raw.mis_compensation != 0
    }
    pub fn get_min_reports(&self) -> u32 {
        self.raw.min_reports
    }
    pub fn get_unoccluded_reports(&self) -> u32 {
        self.raw.unoccluded_reports
    }
    pub fn get_adaptive_cost(&self) -> f32 {
        self.raw.adaptive_cost
    }
    pub fn get_split_tiles(&self) -> u32 {
        self.raw.split_tiles
    }
    pub fn get_split_size(&self) -> u32 {
        self.raw.split_size
    }
    /// The C struct.
    pub fn as_raw(&self) -> &sys::ae_light_grid_config {
        &self.raw
    }
}

/// One shadow ray of a learning point, as the library handed it out. Pass it
/// back unchanged to [`LightGrid::report`]. Same layout as `ae_learning_ray`.
#[repr(transparent)]
#[derive(Debug, Clone, Copy)]
pub struct LearningRay(sys::ae_learning_ray);

impl Default for LearningRay {
    /// A placeholder for output buffers (tile 0, weight 0).
    fn default() -> Self {
        LearningRay(sys::ae_learning_ray { direction: [0.0; 3], tile: 0, weight: 0.0 })
    }
}

impl LearningRay {
    /// World space, unit length.
    pub fn direction(&self) -> [f32; 3] {
        self.0.direction
    }
    /// Tile the direction was drawn in.
    pub fn tile(&self) -> u32 {
        self.0.tile
    }
    /// The library's contribution scale of this ray.
    pub fn weight(&self) -> f32 {
        self.0.weight
    }
}

/// One next-event sample for [`LightGrid::report_samples`], drawn from the
/// grid's committed distribution of its cell. Same layout as `ae_light_report`.
#[repr(transparent)]
#[derive(Debug, Clone, Copy)]
pub struct LightReport(sys::ae_light_report);

impl LightReport {
    /// `direction`: world space, as sampled; `pdf`: the density it was drawn
    /// from (> 0); `visibility` in [0, 1]; `cosine` at the shading point
    /// (volume points: 1); `contribution`: the map's importance (luminance)
    /// of the unshadowed radiance; `tile`: the sample's tile, or `None` to
    /// let the library find it from the direction.
    pub fn new(
        cell: u32,
        direction: [f32; 3],
        pdf: f32,
        visibility: f32,
        cosine: f32,
        contribution: f32,
        tile: Option<u32>,
    ) -> Self {
        LightReport(sys::ae_light_report {
            direction,
            pdf,
            visibility,
            cosine,
            contribution,
            cell,
            tile: tile.unwrap_or(sys::AE_REPORT_TILE_UNKNOWN),
            reserved: 0,
        })
    }
    pub fn cell(&self) -> u32 {
        self.0.cell
    }
    pub fn direction(&self) -> [f32; 3] {
        self.0.direction
    }
    pub fn pdf(&self) -> f32 {
        self.0.pdf
    }
    /// The C struct.
    pub fn as_raw(&self) -> &sys::ae_light_report {
        &self.0
    }
}

/// Why a cell uses the classical distribution (or that it does not).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum CellState {
    Adaptive,
    Unvisited,
    FewPoints,
    Occluded,
    NoGain,
    Uncommitted,
    /// Reports saw no occlusion: learning stopped.
    Unoccluded,
    /// Fewer than `min_reports` reports and no learning points.
    FewReports,
    /// Learned distribution better, but not by `adaptive_cost`.
    NoPayoff,
    Unknown(u32),
}

/// What [`LightGrid::cell_info`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellInfo {
    pub state: CellState,
    pub points: u64,
    pub rays: u64,
    /// Classical / learned estimated second moment (1 if none); cells
    /// decided by reports: the held-out estimated variance ratio.
    pub estimated_gain: f64,
    /// Next-event samples reported.
    pub reports: u64,
    /// Reports dropped because the cell stopped learning.
    pub reports_skipped: u64,
    /// Defensive share of its committed distribution (0: classical, or loaded from a
    /// version 1 blob).
    pub alpha: f64,
}

/// What [`LightGrid::info`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightGridInfo {
    pub cells_x: u32,
    pub cells_y: u32,
    pub num_cells: u32,
    pub num_tiles: u32,
    /// At most this many rays per learning point.
    pub rays_per_point: u32,
    pub points_per_cell: u32,
    pub committed: bool,
    pub cells_adaptive: u32,
    pub cells_unvisited: u32,
    pub cells_few_points: u32,
    pub cells_occluded: u32,
    pub cells_no_gain: u32,
    pub tiles_skipped: u32,
    pub learning_points: u64,
    pub learning_rays: u64,
    pub committed_bytes: usize,
    pub learning_bytes: usize,
    pub bytes: usize,
    pub commit_seconds: f64,
    pub mis_compensated: bool,
    pub mis_skipped: bool,
    pub cells_unoccluded: u32,
    pub cells_few_reports: u32,
    pub cells_no_payoff: u32,
    /// Cells the last commit recomputed (the others were unchanged).
    pub cells_rebuilt: u32,
    pub reports: u64,
    pub reports_skipped: u64,
    /// Adaptive cells subtract their own mean (`AE_MIS_CELL_MEAN`).
    pub mis_cell_mean: bool,
}

#[derive(Debug)]
enum SamplerRef<'a> {
    Borrowed(&'a Sampler<'a>),
    Shared(Arc<Sampler<'a>>),
}

/// The adaptive light grid (`ae_light_grid`), owned; released on drop. It
/// references its sampler (and so its map), kept alive by `'a` or an `Arc`.
///
/// Learning ([`learning_rays`](Self::learning_rays), [`report`](Self::report)),
/// sampling and every query take `&self` and may run on many threads at once;
/// [`commit`](Self::commit), [`reset`](Self::reset), [`load`](Self::load) and
/// [`drop_learning`](Self::drop_learning) change the grid and take
/// `&mut self`, so the borrow checker enforces the
/// header's "while no other call on the grid is running".
#[derive(Debug)]
pub struct LightGrid<'a> {
    raw: NonNull<sys::ae_light_grid>,
    sampler: SamplerRef<'a>,
}

// SAFETY (Send): no thread affinity; the referenced sampler is Send + Sync.
unsafe impl Send for LightGrid<'_> {}
// SAFETY (Sync): light_grid.h: "learning-ray generation, reports, sampling,
// pdf and every query may run from any number of threads at once" (reports
// use lock-free atomic adds). Those are exactly the &self methods. "commit,
// reset and load change the grid: call them while no other call on the grid
// is running" — they take &mut self, which excludes every other call, and so
// does drop_learning, of which the header says "like commit, call it while no
// other call on the grid is running".
unsafe impl Sync for LightGrid<'_> {}

impl Drop for LightGrid<'_> {
    fn drop(&mut self) {
        // SAFETY: we own the handle; the sampler is released after it.
        unsafe { sys::ae_light_grid_release(self.raw.as_ptr()) }
    }
}

impl<'a> LightGrid<'a> {
    /// A grid over `sampler`'s tiles with the default configuration.
    pub fn new(sampler: &'a Sampler<'a>) -> Result<LightGrid<'a>> {
        Self::with_config(sampler, &LightGridConfig::new())
    }

    pub fn with_config(sampler: &'a Sampler<'a>, config: &LightGridConfig) -> Result<LightGrid<'a>> {
        Self::create(SamplerRef::Borrowed(sampler), config)
    }

    /// Like [`LightGrid::with_config`], sharing the sampler through an `Arc`.
    pub fn new_shared(sampler: Arc<Sampler<'a>>, config: &LightGridConfig) -> Result<LightGrid<'a>> {
        Self::create(SamplerRef::Shared(sampler), config)
    }

    fn create(sampler: SamplerRef<'a>, config: &LightGridConfig) -> Result<LightGrid<'a>> {
        let sp = match &sampler {
            SamplerRef::Borrowed(s) => s.as_raw(),
            SamplerRef::Shared(s) => s.as_raw(),
        };
        let mut out = ptr::null_mut();
        // SAFETY: valid sampler (kept alive by `sampler`), config and out pointer.
        check(unsafe { sys::ae_light_grid_create(sp, &config.raw, &mut out) })?;
        let raw = NonNull::new(out).expect("ae_light_grid_create succeeded with a NULL grid");
        Ok(LightGrid { raw, sampler })
    }

    /// The sampler whose tiles the grid uses.
    pub fn sampler(&self) -> &Sampler<'a> {
        match &self.sampler {
            SamplerRef::Borrowed(s) => s,
            SamplerRef::Shared(s) => s,
        }
    }

    /// The C handle (still owned by `self`).
    pub fn as_raw(&self) -> *const sys::ae_light_grid {
        self.raw.as_ptr()
    }

    pub fn info(&self) -> Result<LightGridInfo> {
        // SAFETY: plain data, valid zeroed.
        let mut i: sys::ae_light_grid_info = unsafe { MaybeUninit::zeroed().assume_init() };
        i.struct_size = std::mem::size_of::<sys::ae_light_grid_info>();
        // SAFETY: valid handle and out pointer of struct_size bytes.
        check(unsafe { sys::ae_light_grid_get_info(self.as_raw(), &mut i) })?;
        Ok(LightGridInfo {
            cells_x: i.cells_x,
            cells_y: i.cells_y,
            num_cells: i.num_cells,
            num_tiles: i.num_tiles,
            rays_per_point: i.rays_per_point,
            points_per_cell: i.points_per_cell,
            committed: i.committed != 0,
            cells_adaptive: i.cells_adaptive,
            cells_unvisited: i.cells_unvisited,
            cells_few_points: i.cells_few_points,
            cells_occluded: i.cells_occluded,
            cells_no_gain: i.cells_no_gain,
            tiles_skipped: i.tiles_skipped,
            learning_points: i.learning_points,
            learning_rays: i.learning_rays,
            committed_bytes: i.committed_bytes,
            learning_bytes: i.learning_bytes,
            bytes: i.bytes,
            commit_seconds: i.commit_seconds,
            mis_compensated: i.mis_compensated != 0,
            mis_skipped: i.mis_skipped != 0,
            cells_unoccluded: i.cells_unoccluded,
            cells_few_reports: i.cells_few_reports,
            cells_no_payoff: i.cells_no_payoff,
            cells_rebuilt: i.cells_rebuilt,
            reports: i.reports,
            reports_skipped: i.reports_skipped,
            mis_cell_mean: i.mis_cell_mean != 0,
        })
    }

    pub fn cell_info(&self, cell: u32) -> Result<CellInfo> {
        // SAFETY: plain data, valid zeroed.
        let mut i: sys::ae_light_grid_cell_info = unsafe { MaybeUninit::zeroed().assume_init() };
        i.struct_size = std::mem::size_of::<sys::ae_light_grid_cell_info>();
        // SAFETY: valid handle and out pointer of struct_size bytes; the cell is checked by C.
        check(unsafe { sys::ae_light_grid_get_cell_info(self.as_raw(), cell, &mut i) })?;
        let state = match i.state {
            sys::ae_cell_state::AE_CELL_ADAPTIVE => CellState::Adaptive,
            sys::ae_cell_state::AE_CELL_UNVISITED => CellState::Unvisited,
            sys::ae_cell_state::AE_CELL_FEW_POINTS => CellState::FewPoints,
            sys::ae_cell_state::AE_CELL_OCCLUDED => CellState::Occluded,
            sys::ae_cell_state::AE_CELL_NO_GAIN => CellState::NoGain,
            sys::ae_cell_state::AE_CELL_UNCOMMITTED => CellState::Uncommitted,
            sys::ae_cell_state::AE_CELL_UNOCCLUDED => CellState::Unoccluded,
            sys::ae_cell_state::AE_CELL_FEW_REPORTS => CellState::FewReports,
            sys::ae_cell_state::AE_CELL_NO_PAYOFF => CellState::NoPayoff,
            sys::ae_cell_state(other) => CellState::Unknown(other),
        };
        Ok(CellInfo {
            state,
            points: i.points,
            rays: i.rays,
            estimated_gain: i.estimated_gain,
            reports: i.reports,
            reports_skipped: i.reports_skipped,
            alpha: i.alpha,
        })
    }

    /// Cell of a world-space point (finite).
    pub fn cell_of_point(&self, point: [f32; 3]) -> Result<u32> {
        let mut cell = 0u32;
        // SAFETY: valid pointers.
        check(unsafe { sys::ae_light_grid_cell_of_point(self.as_raw(), point.as_ptr(), &mut cell) })?;
        Ok(cell)
    }

    /// Cell of a camera-space direction (finite, non-zero).
    pub fn cell_of_direction(&self, dir: [f32; 3]) -> Result<u32> {
        let mut cell = 0u32;
        // SAFETY: valid pointers.
        check(unsafe { sys::ae_light_grid_cell_of_direction(self.as_raw(), dir.as_ptr(), &mut cell) })?;
        Ok(cell)
    }

    /// The shadow rays of one learning point, drawn from `seed` alone, into
    /// `out` (at least `info().rays_per_point` long, or
    /// [`Status::InvalidArgument`](crate::Status::InvalidArgument)). Returns how many were written.
    pub fn learning_rays(&self, seed: u64, out: &mut [LearningRay]) -> Result<usize> {
        let capacity = u32::try_from(out.len()).unwrap_or(u32::MAX);
        let mut count = 0u32;
        // SAFETY: LearningRay is repr(transparent) over ae_learning_ray; the
        // library writes at most `capacity` <= out.len() rays.
        check(unsafe {
            sys::ae_light_grid_learning_rays(self.as_raw(), seed, out.as_mut_ptr().cast(), capacity, &mut count)
        })?;
        Ok(count as usize)
    }

    /// [`learning_rays`](Self::learning_rays) into a new vector.
    pub fn learning_rays_vec(&self, seed: u64) -> Result<Vec<LearningRay>> {
        let n = self.info()?.rays_per_point as usize;
        let mut rays = vec![LearningRay::default(); n];
        let count = self.learning_rays(seed, &mut rays)?;
        rays.truncate(count);
        Ok(rays)
    }

    /// [`learning_rays`](Self::learning_rays) for a surface point with this
    /// normal (world space, non-zero; `ae_light_grid_learning_rays_facing`):
    /// the same rays less those of tiles wholly behind the surface, whose
    /// values would be 0. Returns how many were written.
    pub fn learning_rays_facing(&self, seed: u64, normal: [f32; 3], out: &mut [LearningRay]) -> Result<usize> {
        let capacity = u32::try_from(out.len()).unwrap_or(u32::MAX);
        let mut count = 0u32;
        // SAFETY: as in learning_rays; the normal is 3 floats read by C.
        check(unsafe {
            sys::ae_light_grid_learning_rays_facing(
                self.as_raw(),
                seed,
                normal.as_ptr(),
                out.as_mut_ptr().cast(),
                capacity,
                &mut count,
            )
        })?;
        Ok(count as usize)
    }

    /// Progressive passes (`ae_light_grid_learning_rays_in_cell`): the shadow
    /// rays of one learning point of `cell`, drawn from the cell's committed
    /// distribution (the classical one if it has none) and weighted so that
    /// they can be reported with [`report`](Self::report) beside the
    /// estimator's rays, then committed again. Same seed, same rays. `out` as
    /// in [`learning_rays`](Self::learning_rays); returns how many were written.
    pub fn learning_rays_in_cell(&self, cell: u32, seed: u64, out: &mut [LearningRay]) -> Result<usize> {
        let capacity = u32::try_from(out.len()).unwrap_or(u32::MAX);
        let mut count = 0u32;
        // SAFETY: as in learning_rays; the cell is checked by C.
        check(unsafe {
            sys::ae_light_grid_learning_rays_in_cell(
                self.as_raw(),
                cell,
                seed,
                out.as_mut_ptr().cast(),
                capacity,
                &mut count,
            )
        })?;
        Ok(count as usize)
    }

    /// [`learning_rays_in_cell`](Self::learning_rays_in_cell) into a new vector.
    pub fn learning_rays_in_cell_vec(&self, cell: u32, seed: u64) -> Result<Vec<LearningRay>> {
        let n = self.info()?.rays_per_point as usize;
        let mut rays = vec![LearningRay::default(); n];
        let count = self.learning_rays_in_cell(cell, seed, &mut rays)?;
        rays.truncate(count);
        Ok(rays)
    }

    /// Reports one learning point of `cell`: its rays and, per ray,
    /// `V * max(0, cos)` (volume points: `V`), clamped to `[0, 1]`; NaN is
    /// refused. Lock-free: call it from any number of threads.
    pub fn report(&self, cell: u32, rays: &[LearningRay], values: &[f32]) -> Result<()> {
        if rays.len() != values.len() {
            return Err(invalid(format!(
                "adaptenv::LightGrid::report: {} rays but {} values",
                rays.len(),
                values.len()
            )));
        }
        let count = count_u32(rays.len(), "adaptenv::LightGrid::report")?;
        // SAFETY: two arrays of `count` elements; LearningRay is transparent.
        check(unsafe {
            sys::ae_light_grid_report(self.raw.as_ptr(), cell, rays.as_ptr().cast(), values.as_ptr(), count)
        })
    }

    /// Reports next-event samples drawn from the committed distributions.
    /// Lock-free: call it from any number of threads; a refused batch adds
    /// nothing.
    pub fn report_samples(&self, reports: &[LightReport]) -> Result<()> {
        // SAFETY: an array of reports.len() elements; LightReport is transparent.
        check(unsafe {
            sys::ae_light_grid_report_samples(self.raw.as_ptr(), reports.as_ptr().cast(), reports.len())
        })
    }

    /// Builds the per-cell distributions from everything reported so far;
    /// only cells whose data changed since the last commit are recomputed.
    pub fn commit(&mut self) -> Result<()> {
        // SAFETY: &mut self: no other call on the grid runs.
        check(unsafe { sys::ae_light_grid_commit(self.raw.as_ptr()) })
    }

    /// Forgets everything learned and committed.
    pub fn reset(&mut self) -> Result<()> {
        // SAFETY: &mut self: no other call on the grid runs.
        check(unsafe { sys::ae_light_grid_reset(self.raw.as_ptr()) })
    }

    /// Frees the learning accumulators and keeps the committed distributions
    /// (call it once learning is over); later reports start afresh.
    pub fn drop_learning(&mut self) -> Result<()> {
        // SAFETY: &mut self: no other call on the grid runs.
        check(unsafe { sys::ae_light_grid_drop_learning(self.raw.as_ptr()) })
    }

    /// Draws a direction for a shading point in `cell`.
    pub fn sample(&self, cell: u32, u: [f32; 2]) -> Result<Sample> {
        let mut s = Sample::default();
        // SAFETY: 2 floats in, one ae_sample-layout struct out.
        check(unsafe { sys::ae_light_grid_sample(self.as_raw(), cell, u.as_ptr(), s.as_raw_mut()) })?;
        Ok(s)
    }

    /// A hint (`ae_light_grid_prefetch`): starts loading what
    /// [`sample`](Self::sample)`(cell, u)` reads first, so that a renderer that
    /// knows a vertex's cell and `u` before shading it does not wait on a
    /// random cell's cache miss later. Changes no answer; a cell out of range
    /// or a `u[0]` outside [0, 1] is ignored.
    pub fn prefetch(&self, cell: u32, u: [f32; 2]) {
        // SAFETY: 2 floats in; the call only reads.
        unsafe { sys::ae_light_grid_prefetch(self.as_raw(), cell, u.as_ptr()) }
    }

    /// Solid-angle pdf of the cell's distribution; `pdf(cell, s.direction) == s.pdf`.
    pub fn pdf(&self, cell: u32, dir: [f32; 3]) -> Result<f32> {
        let mut pdf = 0.0f32;
        // SAFETY: valid pointers.
        check(unsafe { sys::ae_light_grid_pdf(self.as_raw(), cell, dir.as_ptr(), &mut pdf) })?;
        Ok(pdf)
    }

    /// Batch of [`sample`](Self::sample) (`ae_light_grid_sample_batch`, SIMD):
    /// `out[i]` for `(cells[i], u[i])`, bit-identical to the single call
    /// (directions within 1 ulp). Bad input anywhere: an error, nothing written.
    pub fn sample_batch(&self, cells: &[u32], u: &[[f32; 2]], out: &mut [Sample]) -> Result<()> {
        self.sample_batch_with(cells, u, out, &BatchOptions::new())
    }

    /// [`sample_batch`](Self::sample_batch) with options (e.g. a forced ISA).
    pub fn sample_batch_with(
        &self,
        cells: &[u32],
        u: &[[f32; 2]],
        out: &mut [Sample],
        options: &BatchOptions,
    ) -> Result<()> {
        if cells.len() != u.len() || u.len() != out.len() {
            return Err(invalid(format!(
                "adaptenv::LightGrid::sample_batch: {} cells, {} uniforms, {} output samples",
                cells.len(),
                u.len(),
                out.len()
            )));
        }
        if u.is_empty() {
            return Ok(());
        }
        let up = u.as_ptr().cast::<f32>();
        // SAFETY: within the first pair; stride 2 walks the slice.
        let uniforms = sys::ae_batch_uniforms { u0: up, u1: unsafe { up.add(1) }, stride: 2 };
        let samples = samples_descriptor(out);
        // SAFETY: the descriptors cover exactly cells.len() == u.len() == out.len() elements.
        check(unsafe {
            sys::ae_light_grid_sample_batch(self.as_raw(), u.len(), cells.as_ptr(), 1, &uniforms, &samples,
                                            &options.raw)
        })
    }

    /// Batch of [`pdf`](Self::pdf) (`ae_light_grid_pdf_batch`, SIMD):
    /// `out[i]` for `(cells[i], dirs[i])`, bit-identical to the single call.
    pub fn pdf_batch(&self, cells: &[u32], dirs: &[[f32; 3]], out: &mut [f32]) -> Result<()> {
        self.pdf_batch_with(cells, dirs, out, &BatchOptions::new())
    }

    /// [`pdf_batch`](Self::pdf_batch) with options.
    pub fn pdf_batch_with(
        &self,
        cells: &[u32],
        dirs: &[[f32; 3]],
        out: &mut [f32],
        options: &BatchOptions,
    ) -> Result<()> {
        if cells.len() != dirs.len() || dirs.len() != out.len() {
            return Err(invalid(format!(
                "adaptenv::LightGrid::pdf_batch: {} cells, {} directions, {} output pdfs",
                cells.len(),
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
        // SAFETY: the descriptors cover exactly cells.len() == dirs.len() == out.len() elements.
        check(unsafe {
            sys::ae_light_grid_pdf_batch(self.as_raw(), dirs.len(), cells.as_ptr(), 1, &directions,
                                         out.as_mut_ptr(), 1, &options.raw)
        })
    }

    /// Batch of [`cell_of_point`](Self::cell_of_point)
    /// (`ae_light_grid_cell_of_point_batch`, SIMD): `out[i]` is the cell of
    /// world-space point `points[i]`, exactly as the single call. A
    /// non-finite point: an error, nothing written.
    pub fn cell_of_point_batch(&self, points: &[[f32; 3]], out: &mut [u32]) -> Result<()> {
        self.cell_of_point_batch_with(points, out, &BatchOptions::new())
    }

    /// [`cell_of_point_batch`](Self::cell_of_point_batch) with options.
    pub fn cell_of_point_batch_with(&self, points: &[[f32; 3]], out: &mut [u32], options: &BatchOptions) -> Result<()> {
        self.cells_batch(sys::ae_light_grid_cell_of_point_batch, "cell_of_point_batch", points, out, options)
    }

    /// Batch of [`cell_of_direction`](Self::cell_of_direction)
    /// (`ae_light_grid_cell_of_direction_batch`, SIMD): `out[i]` is the cell
    /// of camera-space direction `dirs[i]`. A zero or non-finite direction:
    /// an error, nothing written.
    pub fn cell_of_direction_batch(&self, dirs: &[[f32; 3]], out: &mut [u32]) -> Result<()> {
        self.cell_of_direction_batch_with(dirs, out, &BatchOptions::new())
    }

    /// [`cell_of_direction_batch`](Self::cell_of_direction_batch) with options.
    pub fn cell_of_direction_batch_with(&self, dirs: &[[f32; 3]], out: &mut [u32], options: &BatchOptions) -> Result<()> {
        self.cells_batch(sys::ae_light_grid_cell_of_direction_batch, "cell_of_direction_batch", dirs, out, options)
    }

    fn cells_batch(
        &self,
        f: unsafe extern "C" fn(
            *const sys::ae_light_grid,
            usize,
            *const sys::ae_batch_directions,
            *mut u32,
            usize,
            *const sys::ae_batch_options,
        ) -> sys::ae_status,
        what: &str,
        vectors: &[[f32; 3]],
        out: &mut [u32],
        options: &BatchOptions,
    ) -> Result<()> {
        if vectors.len() != out.len() {
            return Err(invalid(format!(
                "adaptenv::LightGrid::{what}: {} vectors but {} output cells",
                vectors.len(),
                out.len()
            )));
        }
        if vectors.is_empty() {
            return Ok(());
        }
        let v = vectors.as_ptr().cast::<f32>();
        // SAFETY: pointers into the first triple; stride 3 walks the slice.
        let descr = unsafe { sys::ae_batch_directions { x: v, y: v.add(1), z: v.add(2), stride: 3 } };
        // SAFETY: the descriptor and `out` cover exactly vectors.len() == out.len() elements.
        check(unsafe { f(self.as_raw(), vectors.len(), &descr, out.as_mut_ptr(), 1, &options.raw) })
    }

    /// The cell's tile probabilities exactly as sampled (one per tile).
    pub fn tile_probabilities(&self, cell: u32) -> Result<Vec<f64>> {
        let n = self.info()?.num_tiles;
        let mut p = vec![0.0f64; n as usize];
        // SAFETY: `n` doubles of room.
        check(unsafe { sys::ae_light_grid_tile_probabilities(self.as_raw(), cell, p.as_mut_ptr(), n) })?;
        Ok(p)
    }

    /// Versioned, checksummed blob of the committed grid.
    pub fn save(&self) -> Result<Vec<u8>> {
        let mut size = 0usize;
        // SAFETY: NULL buffer: only the size is reported.
        check(unsafe { sys::ae_light_grid_save(self.as_raw(), ptr::null_mut(), 0, &mut size) })?;
        let mut blob = vec![0u8; size];
        let mut written = 0usize;
        // SAFETY: `size` bytes of room.
        check(unsafe {
            sys::ae_light_grid_save(self.as_raw(), blob.as_mut_ptr().cast(), blob.len(), &mut written)
        })?;
        blob.truncate(written);
        Ok(blob)
    }

    /// Replaces the committed distributions with a blob's
    /// ([`Status::CorruptData`](crate::Status::CorruptData) for a broken one,
    /// [`Status::Mismatch`](crate::Status::Mismatch) for one made for another
    /// map, tiling, grid or camera). The grid is unchanged on failure.
    pub fn load(&mut self, blob: &[u8]) -> Result<()> {
        // SAFETY: &mut self: no other call on the grid runs; `blob` is readable.
        check(unsafe { sys::ae_light_grid_load(self.raw.as_ptr(), blob.as_ptr().cast(), blob.len()) })
    }
}
