/* The classical tiled sampler: creation and every query. All choices are
   integer searches on the tables' exact units, so sampling terminates, always
   returns a pixel with units > 0, and the pdf reads the very same integers. */
#include "batch/batch_kernels.h"
#include "common/config_struct.h"
#include "common/cpu_features.h"
#include "sampler/sampler_internal.h"
#include "sampler/sampler_kernels.h"
#include "tables/quantize.h"

#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

void ae_sampler_config_init(ae_sampler_config *config) {
  if (!config)
    return;
  memset(config, 0, sizeof *config);
  config->struct_size = sizeof *config;
  config->table_bits = 32;
}

void ae_sampler_release(ae_sampler *sampler) {
  if (!sampler)
    return;
  ae__tables_release(&sampler->tables);
  free(sampler->pdf_cols);
  free(sampler->pdf_rows);
  free(sampler->pdf_tiles);
  free(sampler->batch_pdf_tiles);
  free(sampler->batch_inv_omega);
  free(sampler);
}

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static ae_status choose_tiles(const ae_envmap *m, const ae_sampler_config *c, uint32_t *rows,
                              uint32_t *cols) {
  uint32_t r = c->tile_rows, k = c->tile_cols;
  if (r == 0)
    r = m->height < AE_DEFAULT_TILE_ROWS ? m->height : AE_DEFAULT_TILE_ROWS;
  if (k == 0)
    k = m->width < AE_DEFAULT_TILE_COLS ? m->width : AE_DEFAULT_TILE_COLS;
  if (r > m->height || k > m->width)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_sampler_create: %ux%u tiles do not fit a %ux%u map (at most "
                           "height x width)",
                           r, k, m->width, m->height);
  if ((uint64_t)r * k > AE_MAX_QUANTIZE_COUNT)
    return ae_report_error(AE_ERROR_TOO_LARGE, "ae_sampler_create: %ux%u tiles exceed 2^31", r,
                           k);
  *rows = r;
  *cols = k;
  return AE_SUCCESS;
}

/* The pdf's lookups of a 32-bit, non-constant table (see sampler_internal.h);
   returns the bytes they take, or 0 if there was no memory for them (the pdf
   then takes the divisions and the tile structs, as it does for 64-bit). */
static size_t build_pdf_lookups(ae_sampler *s) {
  const ae__tables *tb = &s->tables;
  const ae_envmap *m = tb->map;
  if (tb->constant || tb->wide)
    return 0;
  const size_t bytes_tiles = sizeof(ae__pdf_tile) * tb->num_tiles;
  s->pdf_cols = (ae__pdf_col *)malloc(sizeof(ae__pdf_col) * m->width);
  s->pdf_rows = (ae__pdf_row *)malloc(sizeof(ae__pdf_row) * m->height);
  /* 32-byte records on 32-byte boundaries: one cache line each */
  s->pdf_tiles = (ae__pdf_tile *)aligned_alloc(32, bytes_tiles);
  if (!s->pdf_cols || !s->pdf_rows || !s->pdf_tiles) {
    free(s->pdf_cols);
    free(s->pdf_rows);
    free(s->pdf_tiles);
    s->pdf_cols = NULL;
    s->pdf_rows = NULL;
    s->pdf_tiles = NULL;
    return 0;
  }
  for (uint32_t x = 0; x < m->width; ++x) {
    uint32_t tile = ae__tile_of(tb, x, 0);
    s->pdf_cols[x].tile = tile;
    s->pdf_cols[x].local = x - tb->tiles[tile].x0;
  }
  for (uint32_t y = 0; y < m->height; ++y) {
    uint32_t tile = ae__tile_of(tb, 0, y);
    s->pdf_rows[y].tile = tile;
    s->pdf_rows[y].local = y - tb->tiles[tile].y0;
    s->pdf_rows[y].omega = m->row_omega[y];
  }
  for (uint32_t i = 0; i < tb->num_tiles; ++i) {
    const ae__tile *t = &tb->tiles[i];
    ae__pdf_tile *p = &s->pdf_tiles[i];
    p->offset = t->units ? t->offset : 0;
    p->w = t->w;
    p->pad = 0;
    p->units = ae__units_d(t->units);
    p->tile_p = (double)(tb->tile_cdf[i + 1] - tb->tile_cdf[i]) / (double)tb->tile_total;
  }
  return sizeof(ae__pdf_col) * m->width + sizeof(ae__pdf_row) * m->height + bytes_tiles;
}

ae_status ae_sampler_create(const ae_envmap *map, const ae_sampler_config *config,
                            ae_sampler **out_sampler) {
  if (!out_sampler)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_sampler_create: out_sampler is NULL");
  *out_sampler = NULL;
  if (!map)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_sampler_create: map is NULL");
  ae_sampler_config cfg;
  ae_sampler_config_init(&cfg);
  if (config) {
    /* Callers built before table_bits existed pass the shorter struct. */
    ae_status st = ae__read_config(&cfg, sizeof cfg, config,
                                   offsetof(ae_sampler_config, table_bits), "ae_sampler_create",
                                   "ae_sampler_config");
    if (st != AE_SUCCESS)
      return st;
  }
  if (cfg.table_bits == 0) /* a zeroed struct of a caller built before the field */
    cfg.table_bits = 32;
  if (cfg.table_bits != 32 && cfg.table_bits != 64)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_sampler_create: table_bits is %u; it must be 32 or 64 "
                           "(ae_sampler_config_init sets 32)",
                           cfg.table_bits);
  if (map->info.positive_pixels == 0)
    return ae_report_error(AE_ERROR_ZERO_ENERGY,
                           "ae_sampler_create: the %ux%u map has no pixel with positive "
                           "importance; there is nothing to sample",
                           map->width, map->height);
  ae_isa isa = AE_ISA_SCALAR;
  ae_status st = ae__resolve_isa(cfg.isa, "ae_sampler_create", &isa);
  if (st != AE_SUCCESS)
    return st;
  uint32_t rows = 0, cols = 0;
  st = choose_tiles(map, &cfg, &rows, &cols);
  if (st != AE_SUCCESS)
    return st;
  ae_sampler *s = (ae_sampler *)calloc(1, sizeof *s);
  if (!s)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "ae_sampler_create: out of memory");
  const ae__tables *tb = &s->tables;
  double start = now();
  st = ae__tables_build(&s->tables, map, rows, cols, cfg.table_bits, cfg.num_threads, isa);
  if (st != AE_SUCCESS) {
    ae_sampler_release(s);
    return st;
  }
  ae_sampler_info *info = &s->info;
  info->build_seconds = now() - start;
  info->tile_rows = rows;
  info->tile_cols = cols;
  for (uint32_t i = 0; i < tb->num_tiles; ++i) {
    int has = tb->tile_cdf[i + 1] > tb->tile_cdf[i];
    info->tiles_with_energy += has;
    info->tiles_skipped += !has;
  }
  info->table_skipped = tb->constant;
  info->table_bits = cfg.table_bits;
  info->table_bytes = (tb->wide ? sizeof(uint64_t) : sizeof(uint32_t)) *
                      (tb->table_entries + tb->row_entries);
  info->bytes = sizeof *s + sizeof(ae__tile) * tb->num_tiles +
                sizeof(uint32_t) * ((size_t)tb->num_tiles + 1) + info->table_bytes;
  info->bytes += build_pdf_lookups(s);
  s->isa = isa;
  s->batch = ae__batch_kernels_for(isa);
  s->batch_reads_tables = ae__batch_can_read(tb);
  if (s->batch_reads_tables) {
    s->batch_pdf_tiles = (ae__batch_pdf_tile *)malloc(sizeof(ae__batch_pdf_tile) * tb->num_tiles);
    s->batch_inv_omega = (double *)malloc(sizeof(double) * map->height);
    if (!s->batch_pdf_tiles || !s->batch_inv_omega) {
      ae_sampler_release(s);
      return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "ae_sampler_create: out of memory");
    }
    for (uint32_t i = 0; i < tb->num_tiles; ++i) {
      const ae__tile *t = &tb->tiles[i];
      ae__batch_pdf_tile *r = &s->batch_pdf_tiles[i];
      const double tile_p =
          (double)(tb->tile_cdf[i + 1] - tb->tile_cdf[i]) / (double)tb->tile_total;
      r->offset = t->units ? (uint32_t)t->offset : AE_PDF_NO_TABLE;
      r->pad = 0;
      r->p_per_unit = t->units ? tile_p / ae__units_d(t->units) : 0.0;
    }
    for (uint32_t y = 0; y < map->height; ++y)
      s->batch_inv_omega[y] = 1.0 / map->row_omega[y];
    info->bytes += sizeof(ae__batch_pdf_tile) * tb->num_tiles + sizeof(double) * map->height;
  }
  *out_sampler = s;
  return AE_SUCCESS;
}

ae_status ae_sampler_get_info(const ae_sampler *sampler, ae_sampler_info *out_info) {
  if (!sampler || !out_info)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_sampler_get_info: NULL argument");
  *out_info = sampler->info;
  return AE_SUCCESS;
}

ae_status ae_sampler_get_tile_info(const ae_sampler *sampler, uint32_t tile,
                                   ae_tile_info *out_info) {
  if (!sampler || !out_info)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_sampler_get_tile_info: NULL argument");
  const ae__tables *tb = &sampler->tables;
  if (tile >= tb->num_tiles)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_sampler_get_tile_info: tile %u >= %u",
                           tile, tb->num_tiles);
  const ae__tile *t = &tb->tiles[tile];
  ae_tile_info info;
  info.rect.x0 = t->x0;
  info.rect.y0 = t->y0;
  info.rect.x1 = t->x0 + t->w;
  info.rect.y1 = t->y0 + t->h;
  info.energy = t->energy;
  info.units = t->units > UINT32_MAX ? UINT32_MAX : (uint32_t)t->units; /* see sampler.h */
  info.solid_angle = ae__tile_solid_angle(tb->map, t);
  info.probability = tb->constant
                         ? info.solid_angle * AE_INV_4PI
                         : (double)(tb->tile_cdf[tile + 1] - tb->tile_cdf[tile]) /
                               (double)tb->tile_total;
  *out_info = info;
  return AE_SUCCESS;
}

/* ---- sampling ---------------------------------------------------------- */

ae_status ae_sampler_sample(const ae_sampler *sampler, const float u[2], ae_sample *out_sample) {
  if (!sampler || !u || !out_sample)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_sampler_sample: NULL argument");
  uint32_t U[2] = {0, 0};
  ae_status st = ae__read_u(u, U, "ae_sampler_sample");
  if (st != AE_SUCCESS)
    return st;
  ae__sample_bits(sampler, U[0], U[1], out_sample);
  return AE_SUCCESS;
}

ae_status ae_sampler_pdf(const ae_sampler *sampler, const float dir[3], float *out_pdf) {
  if (!sampler || !dir || !out_pdf)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_sampler_pdf: NULL argument");
  if (!ae__direction_ok(dir))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_sampler_pdf: direction (%g, %g, %g) is zero or not finite",
                           (double)dir[0], (double)dir[1], (double)dir[2]);
  *out_pdf = ae__pdf_of(sampler, dir);
  return AE_SUCCESS;
}

ae_status ae_sampler_sample_tile(const ae_sampler *sampler, uint32_t tile, const float u[2],
                                 ae_sample *out_sample) {
  if (!sampler || !u || !out_sample)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_sampler_sample_tile: NULL argument");
  const ae__tables *tb = &sampler->tables;
  if (tile >= tb->num_tiles)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_sampler_sample_tile: tile %u >= %u", tile,
                           tb->num_tiles);
  uint32_t U[2] = {0, 0};
  ae_status st = ae__read_u(u, U, "ae_sampler_sample_tile");
  if (st != AE_SUCCESS)
    return st;
  const ae_envmap *m = tb->map;
  const ae__tile *t = &tb->tiles[tile];
  if (tb->constant) {
    ae__band_sample(tb, t->x0, t->y0, t->x0 + t->w, t->y0 + t->h, U, out_sample);
    out_sample->pdf = (float)(1.0 / ae__tile_solid_angle(m, t));
    return AE_SUCCESS;
  }
  if (t->units == 0)
    return ae_report_error(AE_ERROR_ZERO_ENERGY, "ae_sampler_sample_tile: tile %u has no energy",
                           tile);
  ae__pick p;
  ae__pick_pixel(tb, t, 0, 0, t->w, t->h, t->units, U[0], U[1], &p);
  uint32_t x = t->x0 + p.x, y = t->y0 + p.y;
  ae__pixel_direction(m, x, y, p.ua, p.ub, out_sample->direction);
  out_sample->pdf =
      (float)ae__pixel_density(ae__units_d(p.q), ae__units_d(t->units), m->row_omega[y]);
  out_sample->tile = tile;
  out_sample->pixel_x = x;
  out_sample->pixel_y = y;
  return AE_SUCCESS;
}

/* ---- rectangles -------------------------------------------------------- */

static ae_status check_rect(const ae_sampler *s, const ae_rect *r, const char *function) {
  const ae_envmap *m = s->tables.map;
  if (!(r->x0 <= r->x1 && r->y0 <= r->y1 && r->x1 <= m->width && r->y1 <= m->height))
    return ae_report_error(AE_ERROR_OUT_OF_RANGE,
                           "%s: rectangle [%u, %u) x [%u, %u) is inverted or outside the %ux%u map",
                           function, r->x0, r->x1, r->y0, r->y1, m->width, m->height);
  return AE_SUCCESS;
}

static int rect_empty(const ae_rect *r) { return r->x0 == r->x1 || r->y0 == r->y1; }

/* Part of rect inside tile t, tile-local; returns 0 if they do not overlap. */
static int clip_to_tile(const ae__tile *t, const ae_rect *r, uint32_t *x0, uint32_t *y0,
                        uint32_t *x1, uint32_t *y1) {
  uint32_t a = r->x0 > t->x0 ? r->x0 : t->x0, b = r->y0 > t->y0 ? r->y0 : t->y0;
  uint32_t c = r->x1 < t->x0 + t->w ? r->x1 : t->x0 + t->w;
  uint32_t d = r->y1 < t->y0 + t->h ? r->y1 : t->y0 + t->h;
  if (a >= c || b >= d)
    return 0;
  *x0 = a - t->x0;
  *y0 = b - t->y0;
  *x1 = c - t->x0;
  *y1 = d - t->y0;
  return 1;
}

/* Weight of the part of rect inside tile `index` (units * E_t / Q_t). */
static double piece_weight(const ae_sampler *s, uint32_t index, const ae_rect *r,
                           uint64_t *units) {
  const ae__tables *tb = &s->tables;
  const ae__tile *t = &tb->tiles[index];
  uint32_t x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  *units = 0;
  if (t->units == 0 || !clip_to_tile(t, r, &x0, &y0, &x1, &y1))
    return 0.0;
  *units = ae__rect_units(tb, t, x0, y0, x1, y1);
  return ae__units_d(*units) * (t->energy / ae__units_d(t->units));
}

static void rect_tiles(const ae_sampler *s, const ae_rect *r, uint32_t *t0, uint32_t *t1) {
  *t0 = ae__tile_of(&s->tables, r->x0, r->y0);
  *t1 = ae__tile_of(&s->tables, r->x1 - 1, r->y1 - 1);
}

static double rect_solid_angle(const ae_envmap *m, const ae_rect *r) {
  return ae__band_solid_angle(m->cos_edge[r->y0], m->cos_edge[r->y1], r->x1 - r->x0, m->width);
}

ae_status ae_sampler_rect_weight(const ae_sampler *sampler, const ae_rect *rect,
                                 double *out_weight) {
  if (!sampler || !rect || !out_weight)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_sampler_rect_weight: NULL argument");
  const ae__tables *tb = &sampler->tables;
  ae_status st = check_rect(sampler, rect, "ae_sampler_rect_weight");
  if (st != AE_SUCCESS)
    return st;
  if (rect_empty(rect)) {
    *out_weight = 0.0;
    return AE_SUCCESS;
  }
  if (tb->constant) {
    *out_weight = ae__importance(tb->map, tb->map->pixels) *
                  rect_solid_angle(tb->map, rect);
    return AE_SUCCESS;
  }
  uint32_t t0, t1;
  uint64_t units;
  rect_tiles(sampler, rect, &t0, &t1);
  double total = 0.0;
  for (uint32_t r = t0 / tb->tile_cols; r <= t1 / tb->tile_cols; ++r)
    for (uint32_t c = t0 % tb->tile_cols; c <= t1 % tb->tile_cols; ++c)
      total += piece_weight(sampler, r * tb->tile_cols + c, rect, &units);
  *out_weight = total;
  return AE_SUCCESS;
}

ae_status ae_sampler_sample_rect(const ae_sampler *sampler, const ae_rect *rect, const float u[2],
                                 ae_sample *out_sample) {
  if (!sampler || !rect || !u || !out_sample)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_sampler_sample_rect: NULL argument");
  const ae__tables *tb = &sampler->tables;
  ae_status st = check_rect(sampler, rect, "ae_sampler_sample_rect");
  if (st != AE_SUCCESS)
    return st;
  uint32_t U[2] = {0, 0};
  st = ae__read_u(u, U, "ae_sampler_sample_rect");
  if (st != AE_SUCCESS)
    return st;
  const ae_envmap *m = tb->map;
  if (rect_empty(rect))
    return ae_report_error(AE_ERROR_ZERO_ENERGY,
                           "ae_sampler_sample_rect: rectangle [%u, %u) x [%u, %u) is empty",
                           rect->x0, rect->x1, rect->y0, rect->y1);
  if (tb->constant) {
    ae__band_sample(tb, rect->x0, rect->y0, rect->x1, rect->y1, U, out_sample);
    out_sample->pdf = (float)(1.0 / rect_solid_angle(m, rect));
    return AE_SUCCESS;
  }
  double total = 0.0;
  ae_sampler_rect_weight(sampler, rect, &total);
  if (!(total > 0.0))
    return ae_report_error(AE_ERROR_ZERO_ENERGY,
                           "ae_sampler_sample_rect: rectangle [%u, %u) x [%u, %u) has no weight",
                           rect->x0, rect->x1, rect->y0, rect->y1);
  /* The piece (tile part) by weight, in double: the pieces' units are in
     different tile-local scales. A rounding shortfall at the end keeps the
     last piece with weight. */
  uint32_t t0, t1, chosen = UINT32_MAX;
  uint64_t units = 0, chosen_units = 0;
  rect_tiles(sampler, rect, &t0, &t1);
  const double target = ae__unit(U[0]) * total;
  double before = 0.0, chosen_w = 0.0, chosen_before = 0.0;
  int done = 0;
  for (uint32_t r = t0 / tb->tile_cols; !done && r <= t1 / tb->tile_cols; ++r)
    for (uint32_t c = t0 % tb->tile_cols; !done && c <= t1 % tb->tile_cols; ++c) {
      uint32_t i = r * tb->tile_cols + c;
      double w = piece_weight(sampler, i, rect, &units);
      if (!(w > 0.0))
        continue;
      chosen = i;
      chosen_units = units;
      chosen_w = w;
      chosen_before = before;
      done = before + w > target;
      before += w;
    }
  double rest = (target - chosen_before) / chosen_w;
  rest = rest < 0.0 ? 0.0 : rest;
  uint32_t U0 = rest >= 1.0 ? UINT32_MAX : (uint32_t)(rest * AE_TWO_POW_32);
  const ae__tile *t = &tb->tiles[chosen];
  uint32_t x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  clip_to_tile(t, rect, &x0, &y0, &x1, &y1);
  ae__pick p;
  ae__pick_pixel(tb, t, x0, y0, x1, y1, chosen_units, U0, U[1], &p);
  uint32_t x = t->x0 + p.x, y = t->y0 + p.y;
  ae__pixel_direction(m, x, y, p.ua, p.ub, out_sample->direction);
  double pixel_w = ae__units_d(p.q) * (t->energy / ae__units_d(t->units));
  out_sample->pdf = (float)((pixel_w / total) / m->row_omega[y]);
  out_sample->tile = chosen;
  out_sample->pixel_x = x;
  out_sample->pixel_y = y;
  return AE_SUCCESS;
}

ae_status ae_sampler_pixel_probability(const ae_sampler *sampler, uint32_t x, uint32_t y,
                                       double *out_probability) {
  if (!sampler || !out_probability)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_sampler_pixel_probability: NULL argument");
  const ae__tables *tb = &sampler->tables;
  const ae_envmap *m = tb->map;
  if (x >= m->width || y >= m->height)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE,
                           "ae_sampler_pixel_probability: pixel (%u, %u) outside %ux%u", x, y,
                           m->width, m->height);
  if (tb->constant) {
    *out_probability = m->row_omega[y] * AE_INV_4PI;
    return AE_SUCCESS;
  }
  uint32_t tile = ae__tile_of(tb, x, y);
  const ae__tile *t = &tb->tiles[tile];
  if (t->units == 0) {
    *out_probability = 0.0;
    return AE_SUCCESS;
  }
  uint32_t lx = x - t->x0, ly = y - t->y0;
  *out_probability =
      ae__pixel_probability_of(tb, tile, ae__rect_units(tb, t, lx, ly, lx + 1, ly + 1));
  return AE_SUCCESS;
}

ae_status ae_sampler_tile_rect_units(const ae_sampler *sampler, uint32_t tile, const ae_rect *rect,
                                     uint64_t *out_units) {
  if (!sampler || !rect || !out_units)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_sampler_tile_rect_units: NULL argument");
  const ae__tables *tb = &sampler->tables;
  if (tile >= tb->num_tiles)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_sampler_tile_rect_units: tile %u >= %u",
                           tile, tb->num_tiles);
  ae_status st = check_rect(sampler, rect, "ae_sampler_tile_rect_units");
  if (st != AE_SUCCESS)
    return st;
  if (tb->constant)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "ae_sampler_tile_rect_units: a constant map has no table");
  uint64_t units = 0;
  if (rect_empty(rect)) {
    *out_units = 0;
    return AE_SUCCESS;
  }
  piece_weight(sampler, tile, rect, &units);
  *out_units = units;
  return AE_SUCCESS;
}
