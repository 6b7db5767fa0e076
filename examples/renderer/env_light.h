/* The renderer's environment light: one interface for every sampling mode.
   Uniform and classical modes live in env_light.c on the core sampler API
   (ae_sampler_*); the adaptive mode (the light grid, ae_light_grid_*) lives
   in env_adaptive.c and is the only file that knows about the light grid. */
#ifndef AE_RT_ENV_LIGHT_H
#define AE_RT_ENV_LIGHT_H

#include <adaptenv/adaptenv.h>
#include <stddef.h>
#include <stdint.h>

#include "rt_math.h"

typedef enum env_mode {
  ENV_UNIFORM = 0,   /* uniform sphere (sanity check) */
  ENV_CLASSICAL = 1, /* the paper's Baseline: ae_sampler */
  ENV_ADAPTIVE = 2   /* learned per camera-space cell: ae_light_grid */
} env_mode;

typedef struct env_light_config {
  env_mode mode;
  /* MIS compensation (Karlik et al. 2019): sample max(0, I - mean I) instead
     of I (mean over solid angle); only valid with MIS against BSDF sampling. */
  int mis_compensation;
  uint32_t tile_rows;   /* T_u; 0 = library default (16); T_v = 2 T_u */
  uint32_t grid_rows;   /* G_y; 0 = library default (50); G_x = 2 G_y */
  float alpha;          /* < 0: library default */
  float pool_points;    /* < 0: library default */
  uint32_t split_tiles; /* UINT32_MAX: library default; else ae_light_grid_config.split_tiles */
  int estimator;        /* < 0: library default; else ae_learning_estimator */
  uint32_t threads;     /* 0: all cores */
  vec3 camera_position;
  float world_to_camera[9]; /* row-major, det +1 */
} env_light_config;

void env_light_config_init(env_light_config *c);

typedef struct env_light env_light;

/* Visibility callback of a learning ray: returns V (times cosine for surface
   points) in [0, 1] for direction dir from the learning point. */
typedef float (*env_visibility_fn)(void *ctx, const float dir[3]);

typedef struct env_light_stats {
  int adaptive;
  uint32_t rays_per_point;
  uint32_t cells_total, cells_visited, cells_adaptive;
  uint32_t cells_few_points, cells_occluded, cells_no_gain;
  uint64_t learning_points, learning_rays;
  uint64_t reports;              /* next-event samples reported (progressive learning) */
  uint32_t cells_unoccluded, cells_no_payoff;
  uint32_t cells_unvisited;      /* no learning point and no report */
  double rays_per_visited_cell;  /* learning rays / visited cells */
  double rays_per_adaptive_cell; /* learning rays of adaptive cells / adaptive cells */
  size_t bytes;
  double commit_seconds;
  double build_seconds; /* sampler (and grid) creation */
} env_light_stats;

/* map must outlive the light. On failure returns NULL and writes err. */
env_light *env_light_create(const ae_envmap *map, const env_light_config *c, char *err, size_t err_size);
void env_light_release(env_light *e);

/* Radiance of the map in a direction (the original map, also when the
   sampling map is compensated). */
vec3 env_light_eval(const env_light *e, vec3 dir);
/* Cell of a shading point (0 for non-adaptive modes). */
uint32_t env_light_cell(const env_light *e, vec3 point);
/* Draws a direction for a shading point in `cell`; returns 0 if none. */
int env_light_sample(const env_light *e, uint32_t cell, float u0, float u1, vec3 *dir, float *pdf);
/* Solid-angle pdf of the direction for that cell (0 where never sampled). */
float env_light_pdf(const env_light *e, uint32_t cell, vec3 dir);

/* Batches of the three calls above, through the library's batch API (one
   call per batch, SIMD inside); element i is exactly the single call's.
   points and dirs: packed xyz triples; u: packed (u0, u1) pairs; a sample
   that yields none gets pdf 0. tiles (may be NULL): each sample's tile of
   the sampler, AE_REPORT_TILE_UNKNOWN where there is none. */
void env_light_cell_batch(const env_light *e, uint32_t n, const float *points, uint32_t *cells);
void env_light_sample_batch(const env_light *e, uint32_t n, const uint32_t *cells, const float *u, float *dirs,
                            float *pdf, uint32_t *tiles);
void env_light_pdf_batch(const env_light *e, uint32_t n, const uint32_t *cells, const float *dirs, float *pdf);

/* ---- learning (adaptive mode; the others ignore it) ---- */
int env_light_wants_learning(const env_light *e);
/* One learning point in `cell`: the light hands out its shadow rays (drawn
   from seed; normal: a surface point's, which skips the rays wholly behind
   it; NULL for a medium point), the callback traces each, the values go back
   to the light. Returns the number of rays handed out. Thread-safe. */
uint32_t env_light_learn_point(env_light *e, uint32_t cell, uint64_t seed, const vec3 *normal, env_visibility_fn vis,
                               void *ctx);
/* Builds the learned distributions; call with no other call running. */
int env_light_commit(env_light *e, char *err, size_t err_size);
/* 1 when every cell samples the classical distribution (non-adaptive modes,
   or a commit that kept no cell adaptive): cells then matter only to reports. */
int env_light_all_classical(const env_light *e);
/* 1 when reports can change nothing any more: non-adaptive modes, or a commit
   that kept no cell adaptive and found every reached cell unoccluded (each
   stopped learning). */
int env_light_learning_done(const env_light *e);

/* ---- next-event reports (adaptive mode: progressive learning from the
   render's own light samples) ---- */
#define ENV_REPORT_BATCH 512
typedef struct env_report_buf {
  uint32_t n;
  ae_light_report r[ENV_REPORT_BATCH];
} env_report_buf;
/* Appends one light sample of a vertex in `cell` (its tile as sampled,
   visibility or transmittance vis, cosine at the vertex, 1 for volumes; Le
   the unshadowed radiance). The caller hands a full buffer (n ==
   ENV_REPORT_BATCH) to the light with env_light_flush_reports before the
   next report. One buffer per thread. */
void env_light_report(env_light *e, env_report_buf *b, uint32_t cell, uint32_t tile, vec3 dir, float pdf,
                      float vis, float cosine, vec3 Le);
void env_light_flush_reports(env_light *e, env_report_buf *b);
void env_light_get_stats(const env_light *e, env_light_stats *out);

/* ---- the adaptive module's entry points (env_adaptive.c) ---- */
typedef struct env_adaptive env_adaptive;
/* The batch output of n packed (x, y, z) directions, pdfs and tiles, for both lights. */
ae_batch_samples env_batch_samples(float *dirs, float *pdf, uint32_t *tiles);
env_adaptive *env_adaptive_create(const ae_sampler *sampler, const env_light_config *c, char *err, size_t err_size);
void env_adaptive_release(env_adaptive *a);
uint32_t env_adaptive_cell(const env_adaptive *a, vec3 point);
int env_adaptive_sample(const env_adaptive *a, uint32_t cell, const float u[2], vec3 *dir, float *pdf);
int env_adaptive_cell_batch(const env_adaptive *a, uint32_t n, const float *points, uint32_t *cells);
int env_adaptive_sample_batch(const env_adaptive *a, uint32_t n, const uint32_t *cells, const float *u, float *dirs,
                              float *pdf, uint32_t *tiles);
int env_adaptive_pdf_batch(const env_adaptive *a, uint32_t n, const uint32_t *cells, const float *dirs, float *pdf);
float env_adaptive_pdf(const env_adaptive *a, uint32_t cell, vec3 dir);
uint32_t env_adaptive_learn_point(env_adaptive *a, uint32_t cell, uint64_t seed, const vec3 *normal,
                                  env_visibility_fn vis, void *ctx);
int env_adaptive_commit(env_adaptive *a, char *err, size_t err_size);
void env_adaptive_report_samples(env_adaptive *a, const ae_light_report *r, uint32_t n);
void env_adaptive_get_stats(const env_adaptive *a, env_light_stats *out);

#endif
