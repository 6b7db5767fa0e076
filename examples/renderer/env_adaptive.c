/* The adaptive environment light: the only file of the renderer that uses the
   light grid (include/adaptenv/light_grid.h). It hands out the library's
   learning rays, passes the renderer's visibility back, and samples and
   evaluates the committed per-cell distributions. No learning logic here. */
#include <adaptenv/batch.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "env_light.h"

struct env_adaptive {
  ae_light_grid *grid;
  uint32_t rays_per_point;
};

env_adaptive *env_adaptive_create(const ae_sampler *sampler, const env_light_config *c, char *err, size_t err_size) {
  env_adaptive *a = (env_adaptive *)calloc(1, sizeof *a);
  if (!a) return NULL;
  ae_light_grid_config gc;
  ae_light_grid_config_init(&gc);
  gc.camera_position[0] = c->camera_position.x;
  gc.camera_position[1] = c->camera_position.y;
  gc.camera_position[2] = c->camera_position.z;
  memcpy(gc.world_to_camera, c->world_to_camera, sizeof gc.world_to_camera);
  if (c->grid_rows) {
    gc.cells_y = c->grid_rows;
    gc.cells_x = 2 * c->grid_rows;
  }
  if (c->alpha >= 0.0f) gc.alpha = c->alpha;
  if (c->pool_points >= 0.0f) gc.pool_points = c->pool_points;
  if (c->split_tiles != UINT32_MAX) gc.split_tiles = c->split_tiles;
  if (c->estimator >= 0) gc.estimator = (ae_learning_estimator)c->estimator;
  gc.num_threads = c->threads;
  gc.mis_compensation = c->mis_compensation;
  ae_status st = ae_light_grid_create(sampler, &gc, &a->grid);
  if (st != AE_SUCCESS) {
    snprintf(err, err_size, "ae_light_grid_create: %s %s", ae_status_string(st), ae_last_error_message());
    free(a);
    return NULL;
  }
  ae_light_grid_info info = {.struct_size = sizeof info};
  ae_light_grid_get_info(a->grid, &info);
  a->rays_per_point = info.rays_per_point;
  return a;
}

void env_adaptive_release(env_adaptive *a) {
  if (!a) return;
  ae_light_grid_release(a->grid);
  free(a);
}

uint32_t env_adaptive_cell(const env_adaptive *a, vec3 p) {
  float q[3] = {p.x, p.y, p.z};
  uint32_t cell = 0;
  if (ae_light_grid_cell_of_point(a->grid, q, &cell) != AE_SUCCESS) return 0;
  return cell;
}

int env_adaptive_sample(const env_adaptive *a, uint32_t cell, const float u[2], vec3 *dir, float *pdf) {
  ae_sample s;
  if (ae_light_grid_sample(a->grid, cell, u, &s) != AE_SUCCESS || !(s.pdf > 0.0f)) return 0;
  *dir = v3(s.direction[0], s.direction[1], s.direction[2]);
  *pdf = s.pdf;
  return 1;
}

int env_adaptive_cell_batch(const env_adaptive *a, uint32_t n, const float *points, uint32_t *cells) {
  ae_batch_directions p = {points, points + 1, points + 2, 3};
  return ae_light_grid_cell_of_point_batch(a->grid, n, &p, cells, 1, NULL) == AE_SUCCESS ? 0 : -1;
}

int env_adaptive_sample_batch(const env_adaptive *a, uint32_t n, const uint32_t *cells, const float *u, float *dirs,
                              float *pdf, uint32_t *tiles) {
  ae_batch_uniforms bu = {u, u + 1, 2};
  ae_batch_samples out = env_batch_samples(dirs, pdf, tiles);
  return ae_light_grid_sample_batch(a->grid, n, cells, 1, &bu, &out, NULL) == AE_SUCCESS ? 0 : -1;
}

int env_adaptive_pdf_batch(const env_adaptive *a, uint32_t n, const uint32_t *cells, const float *dirs, float *pdf) {
  ae_batch_directions d = {dirs, dirs + 1, dirs + 2, 3};
  return ae_light_grid_pdf_batch(a->grid, n, cells, 1, &d, pdf, 1, NULL) == AE_SUCCESS ? 0 : -1;
}

float env_adaptive_pdf(const env_adaptive *a, uint32_t cell, vec3 dir) {
  float d[3] = {dir.x, dir.y, dir.z}, pdf = 0.0f;
  if (ae_light_grid_pdf(a->grid, cell, d, &pdf) != AE_SUCCESS) return 0.0f;
  return pdf;
}

uint32_t env_adaptive_learn_point(env_adaptive *a, uint32_t cell, uint64_t seed, const vec3 *normal,
                                  env_visibility_fn vis, void *ctx) {
  /* one small allocation per learning point (a few thousand per frame) */
  ae_learning_ray *rays = (ae_learning_ray *)malloc(a->rays_per_point * sizeof *rays);
  float *values = (float *)malloc(a->rays_per_point * sizeof *values);
  uint32_t n = 0;
  /* a surface's rays: none of the tiles wholly behind it (their values are 0) */
  const float nf[3] = {normal ? normal->x : 0.0f, normal ? normal->y : 0.0f, normal ? normal->z : 0.0f};
  ae_status st = AE_ERROR_OUT_OF_MEMORY;
  if (rays && values)
    st = normal ? ae_light_grid_learning_rays_facing(a->grid, seed, nf, rays, a->rays_per_point, &n)
                : ae_light_grid_learning_rays(a->grid, seed, rays, a->rays_per_point, &n);
  if (st == AE_SUCCESS) {
    for (uint32_t i = 0; i < n; ++i) {
      float v = vis(ctx, rays[i].direction);
      values[i] = v < 0.0f ? 0.0f : v > 1.0f ? 1.0f : v;
    }
    ae_light_grid_report(a->grid, cell, rays, values, n);
  } else {
    n = 0;
  }
  free(rays);
  free(values);
  return n;
}

int env_adaptive_commit(env_adaptive *a, char *err, size_t err_size) {
  ae_status st = ae_light_grid_commit(a->grid);
  if (st != AE_SUCCESS) {
    snprintf(err, err_size, "ae_light_grid_commit: %s %s", ae_status_string(st), ae_last_error_message());
    return -1;
  }
  return 0;
}

void env_adaptive_report_samples(env_adaptive *a, const ae_light_report *r, uint32_t n) {
  /* a refused batch (NaN from the integrator) only loses its learning */
  ae_light_grid_report_samples(a->grid, r, n);
}

void env_adaptive_get_stats(const env_adaptive *a, env_light_stats *out) {
  ae_light_grid_info info = {.struct_size = sizeof info};
  memset(out, 0, sizeof *out);
  out->adaptive = 1;
  if (ae_light_grid_get_info(a->grid, &info) != AE_SUCCESS) return;
  out->rays_per_point = info.rays_per_point;
  out->cells_total = info.num_cells;
  out->cells_adaptive = info.cells_adaptive;
  out->cells_few_points = info.cells_few_points;
  out->cells_occluded = info.cells_occluded;
  out->cells_no_gain = info.cells_no_gain;
  out->learning_points = info.learning_points;
  out->learning_rays = info.learning_rays;
  out->reports = info.reports;
  out->cells_unoccluded = info.cells_unoccluded;
  out->cells_unvisited = info.cells_unvisited;
  out->cells_no_payoff = info.cells_no_payoff;
  out->bytes = info.bytes;
  out->commit_seconds = info.commit_seconds;
  uint64_t arays = 0;
  for (uint32_t c = 0; c < info.num_cells; ++c) {
    ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
    if (ae_light_grid_get_cell_info(a->grid, c, &ci) != AE_SUCCESS) continue;
    out->cells_visited += ci.points > 0;
    if (info.committed && ci.state == AE_CELL_ADAPTIVE) arays += ci.rays;
  }
  out->rays_per_visited_cell = out->cells_visited ? (double)info.learning_rays / out->cells_visited : 0.0;
  out->rays_per_adaptive_cell = info.cells_adaptive ? (double)arays / info.cells_adaptive : 0.0;
}
