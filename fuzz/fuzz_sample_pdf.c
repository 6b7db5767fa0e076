/* libFuzzer target: the sample / pdf calls with arbitrary arguments (u and
   directions as raw float bits, tile indices, rectangles, light-grid cells)
   on a few fixed maps (sky with a sun, FLT_MAX beside denormals, a 1xN
   column, a constant map, a rotated map) and a committed light grid.
   Checks: documented statuses for bad arguments, and on success finite
   results, pdf > 0 on positive pixels, pdf(sample.direction) == sample.pdf.

   Input: a sequence of operations, one opcode byte then its arguments. */
#include "fuzz_common.h"

#define NMAPS 5

typedef struct {
  ae_envmap *map;
  ae_sampler *sampler;
  uint32_t w, h, tiles;
} fz_env;

static fz_env g_env[NMAPS];
static ae_light_grid *g_grid; /* on map 0 */
static uint32_t g_cells;
static int g_ready;

static void make_env(fz_env *e, const float *px, uint32_t w, uint32_t h, uint32_t ch,
                     uint32_t tr, uint32_t tc, const float *rot) {
  ae_image_view v = {px, w, h, ch, 0};
  ae_envmap_options o;
  ae_envmap_options_init(&o);
  if (rot)
    memcpy(o.world_to_map, rot, sizeof o.world_to_map);
  ae_sampler_config c;
  ae_sampler_config_init(&c);
  c.tile_rows = tr;
  c.tile_cols = tc;
  c.num_threads = 1;
  FZ_CHECK(ae_envmap_create(&v, &o, &e->map) == AE_SUCCESS, "%s", ae_last_error_message());
  FZ_CHECK(ae_sampler_create(e->map, &c, &e->sampler) == AE_SUCCESS, "%s",
           ae_last_error_message());
  ae_sampler_info si;
  ae_sampler_get_info(e->sampler, &si);
  e->w = w;
  e->h = h;
  e->tiles = si.tile_rows * si.tile_cols;
}

static void init(void) {
  float *sky = fz_make_sky(64, 32, 1e6f);
  make_env(&g_env[0], sky, 64, 32, 3, 0, 0, NULL);
  static const float odd[9] = {0.36f, 0.48f, -0.8f, -0.8f, 0.6f, 0.0f, 0.48f, 0.64f, 0.6f};
  make_env(&g_env[4], sky, 64, 32, 3, 5, 7, odd);
  free(sky);
  float ext[37 * 19];
  for (uint32_t i = 0; i < 37 * 19; ++i)
    ext[i] = (i * 2654435761u) % 11 == 0 ? 3.4e38f : (i % 3 ? 1.4e-45f : 0.0f);
  make_env(&g_env[1], ext, 37, 19, 1, 5, 7, NULL);
  float col[9] = {0, 1, 0, 2, 0, 0, 4, 1e-30f, 0};
  make_env(&g_env[2], col, 1, 9, 1, 0, 0, NULL);
  float flat[8 * 4];
  for (int i = 0; i < 32; ++i)
    flat[i] = 0.5f;
  make_env(&g_env[3], flat, 8, 4, 1, 0, 0, NULL);

  ae_light_grid_config gc;
  ae_light_grid_config_init(&gc);
  gc.cells_x = 8;
  gc.cells_y = 4;
  gc.num_threads = 1;
  FZ_CHECK(ae_light_grid_create(g_env[0].sampler, &gc, &g_grid) == AE_SUCCESS, "%s",
           ae_last_error_message());
  ae_light_grid_info gi = {.struct_size = sizeof gi};
  ae_light_grid_get_info(g_grid, &gi);
  g_cells = gi.num_cells;
  ae_learning_ray *rays = (ae_learning_ray *)malloc(sizeof *rays * gi.rays_per_point);
  float *vals = (float *)malloc(sizeof(float) * gi.rays_per_point);
  for (uint32_t cell = 0; cell < g_cells; ++cell)
    for (uint32_t k = 0; k < 4; ++k) {
      uint32_t n = 0;
      FZ_CHECK(ae_light_grid_learning_rays(g_grid, cell * 16u + k, rays, gi.rays_per_point, &n) ==
                   AE_SUCCESS, "rays");
      for (uint32_t i = 0; i < n; ++i)
        vals[i] = rays[i].direction[1] > 0.2f * (float)(cell % 5) - 0.4f ? 1.0f : 0.0f;
      FZ_CHECK(ae_light_grid_report(g_grid, cell, rays, vals, n) == AE_SUCCESS, "report");
    }
  FZ_CHECK(ae_light_grid_commit(g_grid) == AE_SUCCESS, "commit: %s", ae_last_error_message());
  free(rays);
  free(vals);
  g_ready = 1;
}

static int u_ok(const float u[2]) {
  return u[0] >= 0.0f && u[0] <= 1.0f && u[1] >= 0.0f && u[1] <= 1.0f;
}

static int dir_ok(const float d[3]) {
  return isfinite(d[0]) && isfinite(d[1]) && isfinite(d[2]) &&
         (d[0] != 0.0f || d[1] != 0.0f || d[2] != 0.0f);
}

static void read_u(fz_reader *r, float u[2]) {
  int raw = fz_u8(r) & 1;
  for (int i = 0; i < 2; ++i)
    u[i] = raw ? fz_float_bits(r) : fz_unit(r);
}

static void check_found(const fz_env *e, const ae_sample *smp, const char *what) {
  FZ_CHECK(isfinite(smp->direction[0]) && isfinite(smp->direction[1]) &&
               isfinite(smp->direction[2]),
           "%s: direction", what);
  FZ_CHECK(isfinite(smp->pdf) && smp->pdf > 0.0f, "%s: pdf %g", what, (double)smp->pdf);
  FZ_CHECK(smp->pixel_x < e->w && smp->pixel_y < e->h, "%s: pixel", what);
  double w = 0.0;
  ae_envmap_pixel_weight(e->map, smp->pixel_x, smp->pixel_y, &w);
  FZ_CHECK(w > 0.0, "%s: pixel (%u, %u) weight %g", what, smp->pixel_x, smp->pixel_y, w);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (!g_ready)
    init();
  fz_reader r = {data, size, 0};
  for (int ops = 0; ops < 64 && r.at < size; ++ops) {
    const uint8_t op = fz_u8(&r);
    const fz_env *e = &g_env[fz_u8(&r) % NMAPS];
    float u[2], d[3], pdf = -1.0f;
    ae_sample smp;
    ae_status st;
    switch (op % 7) {
    case 0: /* sample */
      read_u(&r, u);
      st = ae_sampler_sample(e->sampler, u, &smp);
      if (!u_ok(u)) {
        FZ_CHECK(st == AE_ERROR_OUT_OF_RANGE, "u (%a, %a): %s", (double)u[0], (double)u[1],
                 ae_status_string(st));
        break;
      }
      FZ_CHECK(st == AE_SUCCESS, "sample: %s", ae_last_error_message());
      check_found(e, &smp, "sample");
      FZ_CHECK(ae_sampler_pdf(e->sampler, smp.direction, &pdf) == AE_SUCCESS, "pdf");
      FZ_CHECK(fz_same_float(pdf, smp.pdf), "pdf(sample) %a != %a at u (%a, %a)", (double)pdf,
               (double)smp.pdf, (double)u[0], (double)u[1]);
      break;
    case 1: /* pdf of any direction */
      for (int i = 0; i < 3; ++i)
        d[i] = fz_float_bits(&r);
      st = ae_sampler_pdf(e->sampler, d, &pdf);
      if (!dir_ok(d)) {
        FZ_CHECK(st == AE_ERROR_INVALID_ARGUMENT, "bad direction: %s", ae_status_string(st));
        break;
      }
      FZ_CHECK(st == AE_SUCCESS && isfinite(pdf) && pdf >= 0.0f, "pdf %g", (double)pdf);
      {
        uint32_t x, y;
        double w = 0.0;
        FZ_CHECK(ae_envmap_direction_to_pixel(e->map, d, &x, &y) == AE_SUCCESS && x < e->w &&
                     y < e->h, "direction_to_pixel");
        ae_envmap_pixel_weight(e->map, x, y, &w);
        FZ_CHECK(w > 0.0 ? pdf > 0.0f : pdf == 0.0f, "pixel (%u, %u) weight %g pdf %g", x, y, w,
                 (double)pdf);
        float rgb[3];
        FZ_CHECK(ae_envmap_eval(e->map, d, rgb) == AE_SUCCESS, "eval");
      }
      break;
    case 2: { /* sample one tile */
      uint32_t t = fz_u32(&r) % (e->tiles + 2);
      read_u(&r, u);
      st = ae_sampler_sample_tile(e->sampler, t, u, &smp);
      if (t >= e->tiles || !u_ok(u)) {
        FZ_CHECK(st == AE_ERROR_OUT_OF_RANGE, "tile %u: %s", t, ae_status_string(st));
        break;
      }
      ae_tile_info ti;
      ae_sampler_get_tile_info(e->sampler, t, &ti);
      if (st == AE_ERROR_ZERO_ENERGY) {
        FZ_CHECK(ti.energy == 0.0, "zero-energy status for tile %u with energy %g", t, ti.energy);
        break;
      }
      FZ_CHECK(st == AE_SUCCESS, "sample_tile: %s", ae_last_error_message());
      FZ_CHECK(smp.tile == t && smp.pixel_x >= ti.rect.x0 && smp.pixel_x < ti.rect.x1 &&
                   smp.pixel_y >= ti.rect.y0 && smp.pixel_y < ti.rect.y1,
               "sample_tile %u: pixel (%u, %u) tile %u", t, smp.pixel_x, smp.pixel_y, smp.tile);
      check_found(e, &smp, "sample_tile");
      break;
    }
    case 3: { /* sample a rectangle */
      ae_rect rc;
      rc.x0 = fz_u8(&r) % (e->w + 2);
      rc.x1 = fz_u8(&r) % (e->w + 2);
      rc.y0 = fz_u8(&r) % (e->h + 2);
      rc.y1 = fz_u8(&r) % (e->h + 2);
      read_u(&r, u);
      /* sampler.h: inverted or outside -> AE_ERROR_OUT_OF_RANGE; empty -> weight 0. */
      const int rect_ok = rc.x0 <= rc.x1 && rc.y0 <= rc.y1 && rc.x1 <= e->w && rc.y1 <= e->h;
      const int empty = rc.x0 == rc.x1 || rc.y0 == rc.y1;
      double rw = -1.0;
      st = ae_sampler_rect_weight(e->sampler, &rc, &rw);
      FZ_CHECK(rect_ok ? st == AE_SUCCESS && isfinite(rw) && rw >= 0.0 && (!empty || rw == 0.0)
                       : st == AE_ERROR_OUT_OF_RANGE,
               "rect_weight [%u,%u)x[%u,%u) of %ux%u: %s %g", rc.x0, rc.x1, rc.y0, rc.y1, e->w,
               e->h, ae_status_string(st), rw);
      st = ae_sampler_sample_rect(e->sampler, &rc, u, &smp);
      if (!rect_ok || !u_ok(u)) {
        FZ_CHECK(st == AE_ERROR_OUT_OF_RANGE || (rect_ok && empty && st == AE_ERROR_ZERO_ENERGY),
                 "rect [%u,%u)x[%u,%u): %s", rc.x0, rc.x1, rc.y0, rc.y1, ae_status_string(st));
        break;
      }
      if (st == AE_ERROR_ZERO_ENERGY) {
        FZ_CHECK(rw == 0.0, "zero-energy status for a rectangle of weight %g", rw);
        break;
      }
      FZ_CHECK(st == AE_SUCCESS, "sample_rect: %s", ae_last_error_message());
      FZ_CHECK(smp.pixel_x >= rc.x0 && smp.pixel_x < rc.x1 && smp.pixel_y >= rc.y0 &&
                   smp.pixel_y < rc.y1,
               "sample_rect: pixel (%u, %u) outside", smp.pixel_x, smp.pixel_y);
      check_found(e, &smp, "sample_rect");
      break;
    }
    case 4: { /* light grid sample and pdf */
      uint32_t cell = fz_u32(&r) % (g_cells + 2);
      read_u(&r, u);
      st = ae_light_grid_sample(g_grid, cell, u, &smp);
      if (cell >= g_cells || !u_ok(u)) {
        FZ_CHECK(st != AE_SUCCESS, "grid sample accepted cell %u u (%a, %a)", cell,
                 (double)u[0], (double)u[1]);
        break;
      }
      FZ_CHECK(st == AE_SUCCESS, "grid sample: %s", ae_last_error_message());
      check_found(&g_env[0], &smp, "grid sample");
      FZ_CHECK(ae_light_grid_pdf(g_grid, cell, smp.direction, &pdf) == AE_SUCCESS, "grid pdf");
      FZ_CHECK(fz_same_float(pdf, smp.pdf), "grid pdf(sample) %a != %a", (double)pdf,
               (double)smp.pdf);
      break;
    }
    case 5: { /* light grid cells and pdf of any direction */
      for (int i = 0; i < 3; ++i)
        d[i] = fz_float_bits(&r);
      uint32_t cell = 0;
      st = ae_light_grid_cell_of_direction(g_grid, d, &cell);
      if (dir_ok(d))
        FZ_CHECK(st == AE_SUCCESS && cell < g_cells, "cell_of_direction %s %u",
                 ae_status_string(st), cell);
      st = ae_light_grid_cell_of_point(g_grid, d, &cell);
      if (isfinite(d[0]) && isfinite(d[1]) && isfinite(d[2]))
        FZ_CHECK(st == AE_SUCCESS && cell < g_cells, "cell_of_point %s %u",
                 ae_status_string(st), cell);
      cell = fz_u32(&r) % g_cells;
      st = ae_light_grid_pdf(g_grid, cell, d, &pdf);
      if (dir_ok(d))
        FZ_CHECK(st == AE_SUCCESS && isfinite(pdf) && pdf >= 0.0f, "grid pdf %g", (double)pdf);
      break;
    }
    default: { /* pixel probability, tile units */
      uint32_t x = fz_u32(&r) % (e->w + 1), y = fz_u32(&r) % (e->h + 1);
      double p = -1.0;
      st = ae_sampler_pixel_probability(e->sampler, x, y, &p);
      if (x >= e->w || y >= e->h) {
        FZ_CHECK(st == AE_ERROR_OUT_OF_RANGE, "probability out of range: %s",
                 ae_status_string(st));
        break;
      }
      double w = 0.0;
      ae_envmap_pixel_weight(e->map, x, y, &w);
      FZ_CHECK(st == AE_SUCCESS && isfinite(p) && (w > 0.0 ? p > 0.0 : p == 0.0),
               "pixel (%u, %u) w %g p %g", x, y, w, p);
      break;
    }
    }
  }
  return 0;
}
