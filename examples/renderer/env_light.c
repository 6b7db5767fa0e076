#define _DEFAULT_SOURCE
/* Uniform and classical environment light on the core sampler API, and the
   dispatch to the adaptive module. */
#include "env_light.h"

#include <adaptenv/batch.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

ae_batch_samples env_batch_samples(float *dirs, float *pdf, uint32_t *tiles) {
  ae_batch_samples out;
  memset(&out, 0, sizeof out);
  out.dir_x = dirs;
  out.dir_y = dirs + 1;
  out.dir_z = dirs + 2;
  out.dir_stride = 3;
  out.pdf = pdf;
  out.tile = tiles;
  out.stride = 1;
  return out;
}

struct env_light {
  env_light_config cfg;
  const ae_envmap *map;       /* radiance */
  ae_envmap *sampling_map;    /* compensated copy (NULL: map itself) */
  ae_sampler *sampler;
  env_adaptive *adaptive;
  /* adaptive without MIS compensation, committed with no cell adaptive: the
     grid samples every cell with e->sampler, so the batches go to it directly */
  int all_classical;
  int learning_done; /* all_classical, and every reached cell stopped learning */
  double build_seconds;
};

void env_light_config_init(env_light_config *c) {
  memset(c, 0, sizeof *c);
  c->mode = ENV_CLASSICAL;
  c->alpha = -1.0f;
  c->pool_points = -1.0f;
  c->split_tiles = UINT32_MAX;
  c->estimator = -1;
  c->world_to_camera[0] = c->world_to_camera[4] = c->world_to_camera[8] = 1.0f;
}

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* One-channel map of max(0, I - mean I), I the importance the map uses. */
static ae_status make_compensated(const ae_envmap *map, ae_envmap **out, int *all_zero) {
  ae_envmap_info info;
  ae_status st = ae_envmap_get_info(map, &info);
  if (st != AE_SUCCESS) return st;
  float *img = (float *)malloc((size_t)info.width * info.height * sizeof(float));
  if (!img) return AE_ERROR_OUT_OF_MEMORY;
  double mean = info.total_weight / (4.0 * 3.14159265358979323846);
  uint64_t positive = 0;
  for (uint32_t y = 0; y < info.height && st == AE_SUCCESS; ++y) {
    double omega;
    st = ae_envmap_row_solid_angle(map, y, &omega);
    for (uint32_t x = 0; x < info.width && st == AE_SUCCESS; ++x) {
      double w;
      st = ae_envmap_pixel_weight(map, x, y, &w);
      double v = omega > 0.0 ? w / omega - mean : 0.0;
      /* keep exact zeros where the compensated value is not clearly positive */
      img[(size_t)y * info.width + x] = v > 1e-6 * mean ? (float)v : 0.0f;
      positive += v > 1e-6 * mean;
    }
  }
  *all_zero = positive == 0;
  if (st == AE_SUCCESS && positive) {
    ae_image_view view = {img, info.width, info.height, 1, 0};
    st = ae_envmap_create(&view, NULL, out);
  }
  free(img);
  return st;
}

env_light *env_light_create(const ae_envmap *map, const env_light_config *c, char *err, size_t err_size) {
  env_light *e = (env_light *)calloc(1, sizeof *e);
  if (!e) return NULL;
  e->cfg = *c;
  e->map = map;
  double t0 = now_s();
  if (c->mode == ENV_UNIFORM) return e;
  const ae_envmap *smap = map;
  /* classical-comp: a compensated copy of the map under a classical sampler;
     adaptive-comp: the light grid's own MIS compensation over the plain
     sampler (ae_light_grid_config.mis_compensation) */
  if (c->mis_compensation && c->mode == ENV_CLASSICAL) {
    int all_zero = 0;
    ae_status st = make_compensated(map, &e->sampling_map, &all_zero);
    if (st != AE_SUCCESS) {
      snprintf(err, err_size, "compensated map: %s %s", ae_status_string(st), ae_last_error_message());
      env_light_release(e);
      return NULL;
    }
    /* a constant map compensates to nothing: BSDF sampling alone would do,
       but keep the plain distribution so that NEE still runs */
    if (!all_zero) smap = e->sampling_map;
  }
  ae_sampler_config sc;
  ae_sampler_config_init(&sc);
  if (c->tile_rows) {
    sc.tile_rows = c->tile_rows;
    sc.tile_cols = 2 * c->tile_rows;
  }
  sc.num_threads = c->threads;
  ae_status st = ae_sampler_create(smap, &sc, &e->sampler);
  if (st != AE_SUCCESS) {
    snprintf(err, err_size, "ae_sampler_create: %s %s", ae_status_string(st), ae_last_error_message());
    env_light_release(e);
    return NULL;
  }
  if (c->mode == ENV_ADAPTIVE) {
    e->adaptive = env_adaptive_create(e->sampler, c, err, err_size);
    if (!e->adaptive) {
      env_light_release(e);
      return NULL;
    }
  }
  e->build_seconds = now_s() - t0;
  return e;
}

void env_light_release(env_light *e) {
  if (!e) return;
  env_adaptive_release(e->adaptive);
  ae_sampler_release(e->sampler);
  ae_envmap_release(e->sampling_map);
  free(e);
}

vec3 env_light_eval(const env_light *e, vec3 dir) {
  float d[3] = {dir.x, dir.y, dir.z}, rgb[3] = {0, 0, 0};
  if (ae_envmap_eval(e->map, d, rgb) != AE_SUCCESS) return v3(0, 0, 0);
  return v3(rgb[0], rgb[1], rgb[2]);
}

uint32_t env_light_cell(const env_light *e, vec3 p) {
  return e->adaptive ? env_adaptive_cell(e->adaptive, p) : 0u;
}

int env_light_sample(const env_light *e, uint32_t cell, float u0, float u1, vec3 *dir, float *pdf) {
  if (e->cfg.mode == ENV_UNIFORM) {
    float z = 1.0f - 2.0f * u0, r = sqrtf(fmaxf(0.0f, 1.0f - z * z)), phi = 2.0f * RT_PI * u1;
    *dir = v3(r * cosf(phi), z, r * sinf(phi));
    *pdf = 1.0f / (4.0f * RT_PI);
    return 1;
  }
  float u[2] = {u0, u1};
  if (e->adaptive) return env_adaptive_sample(e->adaptive, cell, u, dir, pdf);
  ae_sample s;
  if (ae_sampler_sample(e->sampler, u, &s) != AE_SUCCESS || !(s.pdf > 0.0f)) return 0;
  *dir = v3(s.direction[0], s.direction[1], s.direction[2]);
  *pdf = s.pdf;
  return 1;
}

float env_light_pdf(const env_light *e, uint32_t cell, vec3 dir) {
  if (e->cfg.mode == ENV_UNIFORM) return 1.0f / (4.0f * RT_PI);
  if (e->adaptive) return env_adaptive_pdf(e->adaptive, cell, dir);
  float d[3] = {dir.x, dir.y, dir.z}, pdf = 0.0f;
  if (ae_sampler_pdf(e->sampler, d, &pdf) != AE_SUCCESS) return 0.0f;
  return pdf;
}

void env_light_cell_batch(const env_light *e, uint32_t n, const float *points, uint32_t *cells) {
  if (!e->adaptive) {
    memset(cells, 0, n * sizeof *cells);
    return;
  }
  if (env_adaptive_cell_batch(e->adaptive, n, points, cells) == 0) return;
  /* a refused batch (a non-finite point): element by element, as before */
  for (uint32_t i = 0; i < n; ++i) cells[i] = env_adaptive_cell(e->adaptive, v3(points[3 * i], points[3 * i + 1], points[3 * i + 2]));
}

void env_light_sample_batch(const env_light *e, uint32_t n, const uint32_t *cells, const float *u, float *dirs,
                            float *pdf, uint32_t *tiles) {
  int ok = -1;
  if (e->cfg.mode != ENV_UNIFORM) {
    if (e->adaptive && !e->all_classical) {
      ok = env_adaptive_sample_batch(e->adaptive, n, cells, u, dirs, pdf, tiles);
    } else {
      ae_batch_uniforms bu = {u, u + 1, 2};
      ae_batch_samples out = env_batch_samples(dirs, pdf, tiles);
      ok = ae_sampler_sample_batch(e->sampler, n, &bu, &out, NULL) == AE_SUCCESS ? 0 : -1;
    }
  }
  if (ok == 0) {
    for (uint32_t i = 0; i < n; ++i)
      if (!(pdf[i] > 0.0f)) pdf[i] = 0.0f;
    return;
  }
  for (uint32_t i = 0; i < n; ++i) {
    vec3 d = v3(0, 0, 1);
    float p = 0.0f;
    if (!env_light_sample(e, cells[i], u[2 * i], u[2 * i + 1], &d, &p)) p = 0.0f;
    dirs[3 * i] = d.x;
    dirs[3 * i + 1] = d.y;
    dirs[3 * i + 2] = d.z;
    pdf[i] = p;
    if (tiles) tiles[i] = AE_REPORT_TILE_UNKNOWN;
  }
}

void env_light_pdf_batch(const env_light *e, uint32_t n, const uint32_t *cells, const float *dirs, float *pdf) {
  int ok = -1;
  if (e->cfg.mode != ENV_UNIFORM) {
    if (e->adaptive && !e->all_classical) {
      ok = env_adaptive_pdf_batch(e->adaptive, n, cells, dirs, pdf);
    } else {
      ae_batch_directions d = {dirs, dirs + 1, dirs + 2, 3};
      ok = ae_sampler_pdf_batch(e->sampler, n, &d, pdf, 1, NULL) == AE_SUCCESS ? 0 : -1;
    }
  }
  if (ok == 0) return;
  for (uint32_t i = 0; i < n; ++i)
    pdf[i] = env_light_pdf(e, cells[i], v3(dirs[3 * i], dirs[3 * i + 1], dirs[3 * i + 2]));
}

int env_light_wants_learning(const env_light *e) { return e->adaptive != NULL; }

uint32_t env_light_learn_point(env_light *e, uint32_t cell, uint64_t seed, const vec3 *normal, env_visibility_fn vis,
                               void *ctx) {
  return e->adaptive ? env_adaptive_learn_point(e->adaptive, cell, seed, normal, vis, ctx) : 0u;
}

int env_light_commit(env_light *e, char *err, size_t err_size) {
  if (!e->adaptive) return 0;
  if (env_adaptive_commit(e->adaptive, err, err_size)) return -1;
  env_light_stats st;
  env_adaptive_get_stats(e->adaptive, &st);
  e->all_classical = !e->cfg.mis_compensation && st.cells_adaptive == 0;
  e->learning_done = e->all_classical && st.cells_unoccluded == st.cells_total - st.cells_unvisited;
  return 0;
}

int env_light_all_classical(const env_light *e) { return e->adaptive == NULL || e->all_classical; }

int env_light_learning_done(const env_light *e) { return e->adaptive == NULL || e->learning_done; }

void env_light_report(env_light *e, env_report_buf *b, uint32_t cell, uint32_t tile, vec3 dir, float pdf,
                      float vis, float cosine, vec3 Le) {
  if (!e->adaptive) return;
  ae_light_report *r = &b->r[b->n++];
  r->direction[0] = dir.x;
  r->direction[1] = dir.y;
  r->direction[2] = dir.z;
  r->pdf = pdf;
  r->visibility = vis < 0.0f ? 0.0f : (vis > 1.0f ? 1.0f : vis);
  r->cosine = cosine;
  /* the importance the map samples by (its luminance) */
  r->contribution = vis > 0.0f ? 0.2126f * Le.x + 0.7152f * Le.y + 0.0722f * Le.z : 0.0f;
  r->cell = cell;
  r->tile = tile;
  r->reserved = 0;
}

void env_light_flush_reports(env_light *e, env_report_buf *b) {
  if (e->adaptive && b->n) env_adaptive_report_samples(e->adaptive, b->r, b->n);
  b->n = 0;
}

void env_light_get_stats(const env_light *e, env_light_stats *out) {
  memset(out, 0, sizeof *out);
  if (e->adaptive) env_adaptive_get_stats(e->adaptive, out);
  out->build_seconds = e->build_seconds;
}
