/* adaptenv: the adaptive light grid. Visibility is learned per camera-space
   cell, and each cell samples its own unbiased tile distribution; the
   estimator is described in docs/design.md sections 3 and 4.

   Cells: a cells_x x cells_y latitude-longitude grid of camera-space
   directions (default 100 x 50). A camera-space direction d (camera =
   world_to_camera * (world - camera_position)) lies in
     column floor(cells_x * (0.5 - atan2(d.x, d.z) / (2 pi)))   (seam: column 0)
     row    floor(cells_y * theta / pi), theta = atan2(hypot(d.x, d.z), d.y)
   (the envmap's cell mapping with camera +Y up and camera +Z at the centre);
   cell index = row * cells_x + column. A point at the camera position belongs
   to the cell of camera +Z. Tiles are the sampler's.

   Learning: for each learning point the library hands out shadow rays
   (ae_light_grid_learning_rays); the renderer traces them and reports, per
   ray, V * max(0, n . omega) (volume points: V), clamped to [0, 1]. Commit
   turns the reports into one integer tile CDF per cell that gains; the other
   cells share the classical distribution. A cell's pdf is
   P_c(t) * q(pixel) / Q_t / Omega(pixel), exactly as sampled.

   Learning from the renderer: ae_light_grid_report_samples takes its
   next-event samples; commits between progressive passes rebuild the
   changed cells (docs/design.md section 4.9).

   Thread safety: learning-ray generation, reports, sampling, pdf and every
   query may run from any number of threads at once. commit, reset, load and
   drop_learning change the grid: call them while no other call on the grid
   is running. */
#ifndef ADAPTENV_LIGHT_GRID_H
#define ADAPTENV_LIGHT_GRID_H

#include <adaptenv/export.h>
#include <adaptenv/sampler.h>
#include <adaptenv/status.h>
#include <stddef.h>
#include <stdint.h>

AE_EXTERN_C_BEGIN

typedef struct ae_light_grid ae_light_grid;

#define AE_DEFAULT_GRID_CELLS_X 100u
#define AE_DEFAULT_GRID_CELLS_Y 50u
#define AE_MAX_GRID_CELLS (1u << 24)

/* config.mis_compensation. AE_MIS_CELL_MEAN: each adaptive cell's learned
   part subtracts the cell's own visible mean instead of the map's (tile by
   tile, the in-tile choice follows the map); its defensive part stays
   classical, so every direction with radiance keeps pdf > 0. */
#define AE_MIS_GLOBAL_MEAN 1
#define AE_MIS_CELL_MEAN 2

typedef enum ae_learning_estimator {
  AE_LEARN_PER_TILE_BLOCKS = 0, /* one ray into one tile of each 2 x 4 block */
  AE_LEARN_PER_TILE_ALL = 1,    /* one ray into every tile with energy (default) */
  AE_LEARN_NAIVE = 2            /* rays from the classical distribution (comparison only) */
} ae_learning_estimator;

typedef struct ae_light_grid_config {
  size_t struct_size;          /* sizeof(ae_light_grid_config); set by ae_light_grid_config_init */
  float camera_position[3];    /* world space; default (0, 0, 0) */
  /* Rotation from world to camera space, row-major (camera = R * world).
     Orthonormal with determinant +1 (tolerance 1e-4). Default identity. */
  float world_to_camera[9];
  uint32_t cells_x, cells_y;   /* default 100 x 50; each >= 1, product <= AE_MAX_GRID_CELLS */
  /* Default AE_LEARN_PER_TILE_ALL. */
  ae_learning_estimator estimator;
  uint32_t naive_rays_per_point;   /* AE_LEARN_NAIVE only; default 64 */
  /* Defensive share of the classical distribution, in (0, 1]; default 0.25. */
  float alpha;
  /* Pseudo-points k of 3 x 3 neighbour pooling; 0 disables it. Default 12. */
  float pool_points;
  /* Learning points a cell needs of its own to adapt. Default 2. */
  uint32_t min_points;
  /* Advice only: the learning budget in traced rays per active cell, from
     which info.points_per_cell is derived. Default 8192. */
  uint32_t rays_per_cell;
  /* A learned distribution is kept only when its estimated second moment is
     at most (1 - min_gain) times the classical one's. Default 0.02; in [0, 1). */
  float min_gain;
  /* Threads used by commit; 0 = all online cores. */
  uint32_t num_threads;
  /* MIS compensation (Karlik et al. 2019): sample the map's importance minus
     its mean, clamped at 0, through the grid's own copy of the map and tables.
     Directions below the mean get pdf 0 (AE_MIS_GLOBAL_MEAN; not with
     AE_MIS_CELL_MEAN): use it only with MIS. Default 0. */
  int mis_compensation;   /* AE_MIS_GLOBAL_MEAN (or any other nonzero), AE_MIS_CELL_MEAN */
  /* ---- learning from the renderer's own next-event samples
     (ae_light_grid_report_samples) ---- */
  /* Reports a cell needs before they decide its distribution; with fewer,
     the cell is decided by its learning points alone. Default 64, >= 2. */
  uint32_t min_reports;
  /* A cell whose first this many reports (all drawn classically) saw
     neither occlusion nor a back-facing direction stops learning and samples
     classically (AE_CELL_UNOCCLUDED). 0 disables it. Default 64. */
  uint32_t unoccluded_reports;
  /* Cost of one next-event sample of a learned cell relative to a classical
     one, the caller's shadow ray included; a cell commits a learned
     distribution only when its estimated variance reduction exceeds it.
     In [1, 100]. Default 1.05. */
  float adaptive_cost;
  /* ---- sub-rectangles of a tile ---- */
  /* Tiles per adaptive cell that may be sampled through a distribution over
     split_size^2 sub-rectangles learned from next-event reports (0: off,
     the default; at most 16). A grid with split tiles is neither saved nor
     uploaded to a device (AE_ERROR_UNSUPPORTED). */
  uint32_t split_tiles;
  /* Sub-rectangles per side of a split tile: 2 (default) or 4. */
  uint32_t split_size;
} ae_light_grid_config;

AE_API void ae_light_grid_config_init(ae_light_grid_config *config);

/* One shadow ray of a learning point. Pass it back unchanged to report. */
typedef struct ae_learning_ray {
  float direction[3]; /* world space, unit length */
  uint32_t tile;      /* tile the direction was drawn in */
  float weight;       /* the library's contribution scale of this ray */
} ae_learning_ray;

/* Why a cell uses the classical distribution (or that it does not). */
typedef enum ae_cell_state {
  AE_CELL_ADAPTIVE = 0,    /* its own learned distribution */
  AE_CELL_UNVISITED = 1,   /* no learning point */
  AE_CELL_FEW_POINTS = 2,  /* fewer than min_points */
  AE_CELL_OCCLUDED = 3,    /* learning found no visible energy (even pooled) */
  AE_CELL_NO_GAIN = 4,     /* learned distribution not better than the classical one */
  AE_CELL_UNCOMMITTED = 5,  /* learning not committed yet */
  AE_CELL_UNOCCLUDED = 6,   /* reports saw no occlusion: learning stopped */
  AE_CELL_FEW_REPORTS = 7,  /* some reports, fewer than min_reports, and no learning points */
  AE_CELL_NO_PAYOFF = 8     /* learned distribution better, but not by adaptive_cost */
} ae_cell_state;

/* The info structs carry their size: the caller sets struct_size to
   sizeof(the struct) it was compiled with; the library writes only that
   many bytes (an older, shorter struct gets the fields it has) and sets
   struct_size to the bytes written. A struct_size too small to hold the
   first field after it gives AE_ERROR_INVALID_ARGUMENT. */
typedef struct ae_light_grid_cell_info {
  size_t struct_size;       /* sizeof(ae_light_grid_cell_info); set by the caller */
  ae_cell_state state;
  uint64_t points;          /* learning points reported for the cell */
  uint64_t rays;            /* rays reported for the cell */
  double estimated_gain;    /* classical / learned estimated second moment (1 if none);
                               cells decided by reports: estimated variance ratio, held out */
  /* appended: learning from next-event samples */
  uint64_t reports;         /* next-event samples reported (ae_light_grid_report_samples) */
  uint64_t reports_skipped; /* reports dropped because the cell stopped learning */
  double alpha;             /* defensive share of its committed distribution (0: classical,
                               or loaded from a version 1 blob) */
} ae_light_grid_cell_info;

typedef struct ae_light_grid_info {
  size_t struct_size;          /* sizeof(ae_light_grid_info); set by the caller */
  uint32_t cells_x, cells_y, num_cells, num_tiles;
  uint32_t rays_per_point;     /* at most this many rays per learning point */
  uint32_t points_per_cell;    /* learning points per active cell for config.rays_per_cell */
  int committed;               /* a commit (or load) has happened since the last reset */
  uint32_t cells_adaptive;     /* cells with their own distribution */
  uint32_t cells_unvisited, cells_few_points, cells_occluded, cells_no_gain;
  uint32_t tiles_skipped;      /* zero-energy tiles: never handed out, never sampled */
  uint64_t learning_points, learning_rays;
  size_t committed_bytes;      /* per-cell CDFs and their index */
  size_t learning_bytes;       /* learning accumulators (visited cells only) */
  size_t bytes;                /* everything the grid holds (sampler and map not included) */
  double commit_seconds;
  int mis_compensated;         /* the grid samples the MIS-compensated distribution */
  int mis_skipped;             /* compensation requested, map has nothing above its mean */
  /* appended: learning from next-event samples */
  uint32_t cells_unoccluded, cells_few_reports, cells_no_payoff;
  uint32_t cells_rebuilt;      /* cells the last commit recomputed (the others were unchanged) */
  uint64_t reports, reports_skipped;
  int mis_cell_mean;           /* AE_MIS_CELL_MEAN: adaptive cells subtract their own mean */
} ae_light_grid_info;

/* The grid keeps a reference to `sampler` (and so its map), which must
   outlive it. config may be NULL for defaults. */
AE_API ae_status ae_light_grid_create(const ae_sampler *sampler, const ae_light_grid_config *config,
                                      ae_light_grid **out_grid);
/* Accepts NULL. */
AE_API void ae_light_grid_release(ae_light_grid *grid);

AE_API ae_status ae_light_grid_get_info(const ae_light_grid *grid, ae_light_grid_info *out_info);
AE_API ae_status ae_light_grid_get_cell_info(const ae_light_grid *grid, uint32_t cell,
                                             ae_light_grid_cell_info *out_info);

/* Cell of a world-space point (finite). */
AE_API ae_status ae_light_grid_cell_of_point(const ae_light_grid *grid, const float point[3],
                                             uint32_t *out_cell);
/* Cell of a camera-space direction (finite, non-zero). */
AE_API ae_status ae_light_grid_cell_of_direction(const ae_light_grid *grid, const float dir[3],
                                                 uint32_t *out_cell);

/* The shadow rays of one learning point, drawn from `seed` alone (a
   counter-based hash: the same seed gives the same rays on any thread).
   Writes at most `capacity` rays (capacity >= rays_per_point never truncates;
   less gives AE_ERROR_INVALID_ARGUMENT) and their number to *out_count. */
AE_API ae_status ae_light_grid_learning_rays(const ae_light_grid *grid, uint64_t seed,
                                             ae_learning_ray *out_rays, uint32_t capacity,
                                             uint32_t *out_count);

/* ae_light_grid_learning_rays for a surface point with this normal (world
   space, non-zero): the same rays less those of tiles wholly behind the
   surface (their values would be 0, so the sums are the same). */
AE_API ae_status ae_light_grid_learning_rays_facing(const ae_light_grid *grid, uint64_t seed,
                                                    const float normal[3],
                                                    ae_learning_ray *out_rays, uint32_t capacity,
                                                    uint32_t *out_count);

/* Progressive passes: the shadow rays of one learning point of `cell`, drawn
   from the cell's committed distribution and weighted so that their reports
   mix with the estimator's (docs/design.md section 4.6). Same seed, same rays. */
AE_API ae_status ae_light_grid_learning_rays_in_cell(const ae_light_grid *grid, uint32_t cell,
                                                     uint64_t seed, ae_learning_ray *out_rays,
                                                     uint32_t capacity, uint32_t *out_count);

/* Reports one learning point of `cell`: its rays and, per ray, V * max(0, cos)
   (volume points: V), clamped to [0, 1]; NaN is refused. count may be 0 (a
   point whose rays were all skipped still counts as a point). Lock-free. */
AE_API ae_status ae_light_grid_report(ae_light_grid *grid, uint32_t cell,
                                      const ae_learning_ray *rays, const float *values,
                                      uint32_t count);

/* One next-event sample of the renderer, for ae_light_grid_report_samples.
   Layout fixed (40 bytes, ten 4-byte fields, no padding). */
typedef struct ae_light_report {
  float direction[3];  /* world space, as sampled */
  float pdf;           /* solid-angle density it was drawn from (ae_sample.pdf), > 0 */
  float visibility;    /* V in [0, 1] */
  float cosine;        /* n . omega at the shading point (< 0 counts as 0); volume points: 1 */
  float contribution;  /* >= 0: the map's importance (luminance) of the unshadowed radiance,
                          optionally times the caller's weight of the vertex */
  uint32_t cell;
  uint32_t tile;       /* ae_sample.tile, or AE_REPORT_TILE_UNKNOWN: found from direction */
  uint32_t reserved;   /* 0 */
} ae_light_report;

#define AE_REPORT_TILE_UNKNOWN 0xFFFFFFFFu

/* Reports next-event samples drawn from the grid's committed distribution of
   their cell (ae_light_grid_sample or the batch calls since the last
   commit). Each adds V * cos * contribution / (pdf * sum E) to its cell's
   tile, the same estimate a learning point makes, plus what estimates the
   second moment of candidate distributions. Any number of threads, lock-free;
   integer sums, so the result does not depend on order or thread count.
   The whole batch is checked first: a batch with a bad report adds nothing. */
AE_API ae_status ae_light_grid_report_samples(ae_light_grid *grid, const ae_light_report *reports,
                                              size_t count);

/* Builds the per-cell distributions from everything reported so far
   (learning may continue afterwards and be committed again). Only cells
   whose data (or, with pooling, a neighbour's) changed since the last commit
   are recomputed; the result equals a rebuild of every cell. Cells decided by
   reports choose their defensive share from held-out second-moment
   estimates. */
AE_API ae_status ae_light_grid_commit(ae_light_grid *grid);

/* Forgets everything learned and committed: every cell is classical again. */
AE_API ae_status ae_light_grid_reset(ae_light_grid *grid);

/* Frees the learning accumulators (8 B per tile of every visited cell) and
   keeps the committed distributions; later reports start new accumulators. */
AE_API ae_status ae_light_grid_drop_learning(ae_light_grid *grid);

/* A hint: starts loading what ae_light_grid_sample(grid, cell, u) reads first
   and returns at once; changes no answer, ignores arguments it cannot use. */
AE_API void ae_light_grid_prefetch(const ae_light_grid *grid, uint32_t cell, const float u[2]);

/* Draws a direction for a shading point in `cell`; u as in ae_sampler_sample
   (u[0] picks tile and row, u[1] column). Cells without their own distribution
   sample exactly like ae_sampler_sample. */
AE_API ae_status ae_light_grid_sample(const ae_light_grid *grid, uint32_t cell, const float u[2],
                                      ae_sample *out_sample);

/* Solid-angle pdf of the cell's distribution for any world-space direction;
   pdf(sample.direction) == sample.pdf bit for bit. */
AE_API ae_status ae_light_grid_pdf(const ae_light_grid *grid, uint32_t cell, const float dir[3],
                                   float *out_pdf);

/* The cell's tile probabilities exactly as sampled (count >= num_tiles). */
AE_API ae_status ae_light_grid_tile_probabilities(const ae_light_grid *grid, uint32_t cell,
                                                  double *out_probabilities, uint32_t count);

/* Versioned, checksummed blob of the committed grid. buffer NULL (or capacity
   too small, AE_ERROR_INVALID_ARGUMENT) only reports the size in *out_size. */
AE_API ae_status ae_light_grid_save(const ae_light_grid *grid, void *buffer, size_t capacity,
                                    size_t *out_size);

/* Replaces the committed distributions (states, gains, defensive shares)
   with a blob's. A broken or truncated blob gives AE_ERROR_CORRUPT_DATA; one
   made for another map, tiling, grid or camera, or of an unknown format
   version, gives AE_ERROR_MISMATCH (version 1 blobs load, their cells'
   defensive shares unknown: 0). The grid is unchanged on
   failure. Learning accumulators are not part of the blob and are kept. */
AE_API ae_status ae_light_grid_load(ae_light_grid *grid, const void *blob, size_t size);

AE_EXTERN_C_END

#endif
