/* adaptenv_opencl against the C core: identical SAT contents, tile CDFs,
   tiles, pixels and cells; bit-identical sample pdfs; directions within the
   stated bound; light-grid learning on the device merged into the CPU grid
   gives the same committed distributions, and next-event reports summed on
   the device the same committed state as the CPU's reports; clear errors on
   OpenCL failures.
   Exits 77 (ctest SKIP_RETURN_CODE) only when no OpenCL platform exists. */
#include <adaptenv/adaptenv.h>
#include <adaptenv/opencl.h>

#include "grid/light_grid_internal.h"
#include "sampler/sampler_internal.h"
#include "testmaps.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int failures = 0;
#define CHECK(c, ...)                                                        \
  do {                                                                       \
    if (!(c)) {                                                              \
      ++failures;                                                            \
      fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__);                  \
      fprintf(stderr, __VA_ARGS__);                                          \
      fprintf(stderr, " [%s]\n", ae_last_error_message());                  \
    }                                                                        \
  } while (0)

static uint32_t fbits(float f) {
  uint32_t b;
  memcpy(&b, &f, 4);
  return b;
}

/* 1 float ulp, or 2^-40 absolute. */
static int dir_close(const float *a, const float *b) {
  for (int i = 0; i < 3; ++i) {
    float d = fabsf(a[i] - b[i]);
    if (d == 0.0f || d <= 0x1p-40f)
      continue;
    if (d > fabsf(nextafterf(a[i], 2.0f * a[i] + 1.0f) - a[i]) * 1.0001f &&
        d > fabsf(a[i] - nextafterf(a[i], 0.0f)) * 1.0001f)
      return 0;
  }
  return 1;
}

static double max_ulps = 0.0;
static void track_ulps(const float *a, const float *b) {
  for (int i = 0; i < 3; ++i) {
    double d = fabs((double)a[i] - (double)b[i]);
    double ulp = fabs((double)nextafterf(fabsf(a[i]), 2.0f) - fabs((double)a[i]));
    if (fabsf(a[i]) > 0x1p-40f && d / ulp > max_ulps)
      max_ulps = d / ulp;
  }
}

typedef struct {
  const char *name;
  float *rgb;
  uint32_t w, h;
  int rotate;
  uint32_t rows, cols; /* 0: default */
} map_case;

static ae_opencl *g_cl;
static uint32_t g_cells_by_reports;

static void read_buf(cl_mem m, size_t bytes, void *p) {
  cl_int e = clEnqueueReadBuffer(ae_opencl_queue(g_cl), m, CL_TRUE, 0, bytes, p, 0, NULL, NULL);
  if (e != CL_SUCCESS) {
    fprintf(stderr, "clEnqueueReadBuffer: %d\n", (int)e);
    exit(1);
  }
}

/* Device-built tables against the CPU's, integer for integer. */
static void compare_tables(const char *name, const ae_sampler *sampler, ae_opencl_sampler *d) {
  const ae__tables *s = &sampler->tables;
  ae_opencl_sampler_buffers b;
  CHECK(ae_opencl_sampler_buffers_get(d, &b) == AE_SUCCESS, "buffers");
  uint32_t nt = s->num_tiles;
  CHECK(b.num_tiles == nt, "%s: tiles %u vs %u", name, b.num_tiles, nt);
  uint32_t *cdf = malloc(sizeof(uint32_t) * (nt + 1));
  ae_cl_tile *tiles = malloc(sizeof(ae_cl_tile) * nt);
  read_buf(b.tile_cdf, sizeof(uint32_t) * (nt + 1), cdf);
  read_buf(b.tiles, sizeof(ae_cl_tile) * nt, tiles);
  uint32_t bad_cdf = 0;
  for (uint32_t i = 0; i <= nt; ++i)
    bad_cdf += cdf[i] != s->tile_cdf[i];
  CHECK(bad_cdf == 0, "%s: %u tile CDF entries differ", name, bad_cdf);
  uint64_t bad = 0, compared = 0, bad_rows = 0;
  if (!s->constant) {
    uint32_t *table = malloc(sizeof(uint32_t) * (b.table_entries ? b.table_entries : 1));
    uint32_t *rows = malloc(sizeof(uint32_t) * (b.row_entries ? b.row_entries : 1));
    read_buf(b.table, sizeof(uint32_t) * b.table_entries, table);
    read_buf(b.row_cdf, sizeof(uint32_t) * b.row_entries, rows);
    for (uint32_t i = 0; i < nt; ++i) {
      const ae__tile *t = &s->tiles[i];
      CHECK(tiles[i].x0 == t->x0 && tiles[i].y0 == t->y0 && tiles[i].w == t->w &&
                tiles[i].h == t->h,
            "%s: tile %u geometry", name, i);
      CHECK(tiles[i].units == t->units, "%s: tile %u units %u vs %llu", name, i, tiles[i].units,
            (unsigned long long)t->units);
      if (t->units == 0)
        continue;
      uint64_t n = (uint64_t)t->w * t->h;
      for (uint64_t k = 0; k < n; ++k) {
        bad += table[tiles[i].offset + k] != s->table[t->offset + k];
        ++compared;
      }
      for (uint32_t y = 0; y < t->h; ++y)
        bad_rows += rows[tiles[i].row_offset + y] != s->row_cdf[t->row_offset + y];
    }
    free(table);
    free(rows);
  }
  CHECK(bad == 0 && bad_rows == 0, "%s: %llu of %llu SAT entries and %llu row sums differ", name,
        (unsigned long long)bad, (unsigned long long)compared, (unsigned long long)bad_rows);
  printf("  %s: SAT %llu entries identical, tile CDF identical (%u tiles)\n", name,
         (unsigned long long)compared, nt);
  free(cdf);
  free(tiles);
}

/* Batch sample and pdf of a device sampler against the CPU's single calls. */
static void compare_sampling(const char *name, const ae_sampler *s, ae_opencl_sampler *d,
                             uint32_t n, uint64_t seed) {
  float *u = malloc(sizeof(float) * 2 * n), *dir = malloc(sizeof(float) * 3 * n);
  float *pdf = malloc(sizeof(float) * n), *pdf2 = malloc(sizeof(float) * n);
  float *rnd = malloc(sizeof(float) * 3 * n);
  uint32_t *tile = malloc(sizeof(uint32_t) * n), *pix = malloc(sizeof(uint32_t) * 2 * n);
  uint32_t *pix2 = malloc(sizeof(uint32_t) * 2 * n);
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  const float edge[6] = {0.0f, 1.0f, 0x1.fffffep-1f, 0.5f, 0x1p-24f, 0.25f};
  for (uint32_t i = 0; i < n; ++i) {
    u[2 * i] = i < 36 ? edge[i % 6] : aet_rng_float(&rng);
    u[2 * i + 1] = i < 36 ? edge[i / 6] : aet_rng_float(&rng);
  }
  CHECK(ae_opencl_sample_batch(d, n, u, dir, pdf, tile, pix) == AE_SUCCESS, "%s: sample", name);
  uint32_t bad_int = 0, bad_pdf = 0, bad_dir = 0;
  for (uint32_t i = 0; i < n; ++i) {
    ae_sample c;
    ae_sampler_sample(s, u + 2 * i, &c);
    if (c.tile != tile[i] || c.pixel_x != pix[2 * i] || c.pixel_y != pix[2 * i + 1])
      ++bad_int;
    if (fbits(c.pdf) != fbits(pdf[i]))
      ++bad_pdf;
    if (!dir_close(c.direction, dir + 3 * i))
      ++bad_dir;
    else
      track_ulps(c.direction, dir + 3 * i);
  }
  CHECK(bad_int == 0, "%s: %u of %u samples differ in tile or pixel", name, bad_int, n);
  CHECK(bad_pdf == 0, "%s: %u sample pdfs differ", name, bad_pdf);
  /* A direction may be pulled to its pixel centre on one side only (device
     atan2 vs libm on a pixel edge): allow one in 10^5. */
  CHECK(bad_dir <= n / 100000, "%s: %u directions outside 1 ulp", name, bad_dir);
  /* pdf of the sampled directions and of random ones. */
  CHECK(ae_opencl_pdf_batch(d, n, dir, pdf2, pix2) == AE_SUCCESS, "%s: pdf", name);
  uint32_t bad_p = 0;
  for (uint32_t i = 0; i < n; ++i) {
    float c;
    ae_sampler_pdf(s, dir + 3 * i, &c);
    bad_p += fbits(c) != fbits(pdf2[i]);
  }
  CHECK(bad_p == 0, "%s: %u pdfs of sampled directions differ", name, bad_p);
  for (uint32_t i = 0; i < n; ++i) {
    double z = 2.0 * aet_rng_double(&rng) - 1.0, phi = 2.0 * AE_PI * aet_rng_double(&rng);
    double r = sqrt(fmax(0.0, 1.0 - z * z));
    rnd[3 * i] = (float)(r * cos(phi));
    rnd[3 * i + 1] = (float)z;
    rnd[3 * i + 2] = (float)(r * sin(phi));
  }
  rnd[0] = 0.0f; rnd[1] = 1.0f; rnd[2] = 0.0f;   /* pole */
  rnd[3] = 0.0f; rnd[4] = -1.0f; rnd[5] = 0.0f;  /* other pole */
  rnd[6] = 0.0f; rnd[7] = 0.0f; rnd[8] = -1.0f;  /* seam */
  CHECK(ae_opencl_pdf_batch(d, n, rnd, pdf2, pix2) == AE_SUCCESS, "%s: pdf", name);
  uint32_t bad_px = 0, bad_rp = 0;
  for (uint32_t i = 0; i < n; ++i) {
    float c;
    uint32_t x, y;
    ae_sampler_pdf(s, rnd + 3 * i, &c);
    ae_envmap_direction_to_pixel(s->tables.map, rnd + 3 * i, &x, &y);
    if (x != pix2[2 * i] || y != pix2[2 * i + 1])
      ++bad_px;
    else
      bad_rp += fbits(c) != fbits(pdf2[i]);
  }
  CHECK(bad_px <= n / 100000 && bad_rp == 0, "%s: random directions: %u pixels, %u pdfs differ",
        name, bad_px, bad_rp);
  printf("  %s: %u samples: tiles/pixels/pdfs identical, %u dirs off; pdf of %u random dirs: %u "
         "pixel differences\n",
         name, n, bad_dir, n, bad_px);
  free(u); free(dir); free(pdf); free(pdf2); free(rnd); free(tile); free(pix); free(pix2);
}

/* variant 1: no pooling, variant 2: a higher min_gain and alpha (the device
   commit's parameters). */
static void test_grid(const char *name, const ae_sampler *s, int rotated_camera, int mis,
                      int variant) {
  ae_light_grid_config gc;
  ae_light_grid_config_init(&gc);
  if (variant == 1)
    gc.pool_points = 0.0f;
  if (variant == 2) {
    gc.min_gain = 0.1f;
    gc.alpha = 0.4f;
  }
  gc.cells_x = 20;
  gc.cells_y = 10;
  gc.camera_position[0] = 0.5f;
  gc.camera_position[1] = 1.0f;
  gc.mis_compensation = mis;
  if (rotated_camera) {
    const float c = 0.8f, sn = 0.6f; /* rotation about Y */
    const float r[9] = {c, 0, -sn, 0, 1, 0, sn, 0, c};
    memcpy(gc.world_to_camera, r, sizeof r);
  }
  ae_light_grid *a = NULL, *b = NULL;
  CHECK(ae_light_grid_create(s, &gc, &a) == AE_SUCCESS, "%s: grid", name);
  CHECK(ae_light_grid_create(s, &gc, &b) == AE_SUCCESS, "%s: grid", name);
  if (!a || !b)
    return;
  ae_opencl_grid *dg = NULL;
  CHECK(ae_opencl_grid_create(g_cl, b, &dg) == AE_SUCCESS, "%s: device grid", name);
  if (!dg) {
    ae_light_grid_release(a);
    ae_light_grid_release(b);
    return;
  }
  ae_light_grid_info gi = {.struct_size = sizeof gi};
  ae_light_grid_get_info(a, &gi);
  const uint32_t rpp = gi.rays_per_point, points = 3000;
  ae_learning_ray *rays = malloc(sizeof *rays * rpp);
  float *vals = malloc(sizeof(float) * rpp * points), *w = malloc(sizeof(float) * rpp * points);
  uint32_t *tiles = malloc(sizeof(uint32_t) * rpp * points), *cells = malloc(sizeof(uint32_t) * points);
  float *pts = malloc(sizeof(float) * 3 * points);
  uint64_t *seeds = malloc(sizeof(uint64_t) * points);
  aet_rng rng;
  aet_rng_seed(&rng, 99);
  for (uint32_t p = 0; p < points; ++p) {
    for (int i = 0; i < 3; ++i)
      pts[3 * p + i] = 10.0f * aet_rng_float(&rng) - 5.0f;
    if (p == 0)
      memcpy(pts, gc.camera_position, sizeof(float) * 3);
    seeds[p] = aet_rng_next_u64(&rng);
  }
  uint32_t *dcells = malloc(sizeof(uint32_t) * points);
  CHECK(ae_opencl_grid_cell_of_point_batch(dg, points, pts, dcells) == AE_SUCCESS, "cells");
  uint32_t bad_cells = 0;
  for (uint32_t p = 0; p < points; ++p) {
    ae_light_grid_cell_of_point(a, pts + 3 * p, &cells[p]);
    bad_cells += cells[p] != dcells[p];
  }
  CHECK(bad_cells == 0, "%s: %u cells differ", name, bad_cells);
  /* Learning: the same reports on the CPU grid a and, through the device, on b. */
  ae_opencl_grid_buffers gb;
  ae_opencl_grid_buffers_get(dg, &gb);
  float *ddir = gb.rays_per_point ? malloc(sizeof(float) * 3 * rpp * points) : NULL;
  if (ddir)
    CHECK(ae_opencl_grid_learning_rays_batch(dg, points, seeds, ddir) == AE_SUCCESS, "rays");
  uint32_t bad_rays = 0;
  for (uint32_t p = 0; p < points; ++p) {
    uint32_t n = 0;
    ae_light_grid_learning_rays(a, seeds[p], rays, rpp, &n);
    CHECK(n == rpp, "%s: %u rays", name, n);
    for (uint32_t k = 0; k < n; ++k) {
      /* a made-up visibility: the upper hemisphere of the camera's frame is open */
      float v = rays[k].direction[1] > 0.2f ? 1.0f : (rays[k].direction[0] > 0.5f ? 0.3f : 0.0f);
      vals[p * rpp + k] = v;
      tiles[p * rpp + k] = rays[k].tile;
      w[p * rpp + k] = rays[k].weight;
      if (ddir && !dir_close(rays[k].direction, ddir + 3 * ((size_t)p * rpp + k)))
        ++bad_rays;
    }
    ae_light_grid_report(a, cells[p], rays, vals + (size_t)p * rpp, n);
  }
  CHECK(bad_rays <= rpp * points / 100000, "%s: %u learning ray directions differ", name, bad_rays);
  CHECK(ae_opencl_grid_report_batch(dg, points, rpp, cells, tiles, w, vals) == AE_SUCCESS,
        "report");
  /* The commit on the device against the CPU's on the same reports: the
     same slots and the same integers in every CDF. */
  CHECK(ae_light_grid_commit(a) == AE_SUCCESS, "commit");
  uint32_t dactive = 0;
  CHECK(ae_opencl_grid_commit(dg, &dactive) == AE_SUCCESS, "%s: device commit", name);
  ae_opencl_grid_buffers_get(dg, &gb);
  CHECK(dactive == a->num_active, "%s: device commit: %u active cells, CPU %u", name, dactive,
        a->num_active);
  if (dactive == a->num_active) {
    uint32_t *dslot = malloc(sizeof(uint32_t) * a->num_cells);
    size_t ncdf = (size_t)a->num_active * a->num_tiles;
    uint32_t *dcdf = malloc(sizeof(uint32_t) * (ncdf ? ncdf : 1));
    read_buf(gb.slot, sizeof(uint32_t) * a->num_cells, dslot);
    if (ncdf)
      read_buf(gb.cell_cdf, sizeof(uint32_t) * ncdf, dcdf);
    CHECK(memcmp(dslot, a->slot, sizeof(uint32_t) * a->num_cells) == 0, "%s: device slots differ",
          name);
    size_t bad_cdf = 0;
    const uint32_t nt = a->num_tiles;
    for (size_t k = 0; k < ncdf; ++k) /* the host's layouts have lines between them */
      bad_cdf += dcdf[k] != a->cdf[ae__lg_layout_offset(nt, (uint32_t)(k / nt)) + k % nt];
    CHECK(bad_cdf == 0, "%s: device commit: %zu of %zu CDF entries differ", name, bad_cdf, ncdf);
    free(dslot);
    free(dcdf);
  }
  CHECK(ae_opencl_grid_merge_learning(dg, b) == AE_SUCCESS, "merge");
  CHECK(ae_light_grid_commit(b) == AE_SUCCESS, "commit");
  ae_light_grid_info ia = {.struct_size = sizeof ia}, ib = {.struct_size = sizeof ib};
  ae_light_grid_get_info(a, &ia);
  ae_light_grid_get_info(b, &ib);
  CHECK(ia.cells_adaptive == ib.cells_adaptive && ia.learning_points == ib.learning_points &&
            ia.learning_rays == ib.learning_rays,
        "%s: info differs (%u vs %u adaptive)", name, ia.cells_adaptive, ib.cells_adaptive);
  double *pa = malloc(sizeof(double) * ia.num_tiles), *pb = malloc(sizeof(double) * ia.num_tiles);
  uint32_t bad_prob = 0;
  for (uint32_t c = 0; c < ia.num_cells; ++c) {
    ae_light_grid_tile_probabilities(a, c, pa, ia.num_tiles);
    ae_light_grid_tile_probabilities(b, c, pb, ia.num_tiles);
    bad_prob += memcmp(pa, pb, sizeof(double) * ia.num_tiles) != 0;
  }
  CHECK(bad_prob == 0, "%s: %u cells' distributions differ after device learning", name, bad_prob);
  /* Two progressive passes of next-event reports on b (the host's own
     learning: per-cell defensive shares, a commit of the changed cells),
     uploaded: the device must sample exactly what the host commits. */
  uint32_t by_reports = 0;
  {
    const uint32_t per = 200;
    ae_light_report *rep = malloc(sizeof *rep * per);
    for (int pass = 0; pass < 2 && rep; ++pass) {
      for (uint32_t c = 0; c < ib.num_cells; c += 1 + (uint32_t)pass) {
        for (uint32_t i = 0; i < per; ++i) {
          float uu[2] = {aet_rng_float(&rng), aet_rng_float(&rng)}, rgb[3];
          ae_sample sm;
          ae_light_grid_sample(b, c, uu, &sm);
          ae_envmap_eval(s->tables.map, sm.direction, rgb);
          memset(&rep[i], 0, sizeof rep[i]);
          memcpy(rep[i].direction, sm.direction, sizeof rep[i].direction);
          rep[i].pdf = sm.pdf;
          rep[i].visibility =
              sm.direction[1] > 0.2f ? 1.0f : (sm.direction[0] > 0.5f ? 0.3f : 0.0f);
          rep[i].cosine = 1.0f;
          rep[i].contribution = 0.2126f * rgb[0] + 0.7152f * rgb[1] + 0.0722f * rgb[2];
          rep[i].cell = c;
          rep[i].tile = sm.tile;
        }
        CHECK(ae_light_grid_report_samples(b, rep, per) == AE_SUCCESS, "%s: reports", name);
      }
      CHECK(ae_light_grid_commit(b) == AE_SUCCESS, "%s: progressive commit", name);
    }
    free(rep);
    for (uint32_t c = 0; c < ib.num_cells; ++c) {
      ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
      ae_light_grid_get_cell_info(b, c, &ci);
      by_reports += ci.state == AE_CELL_ADAPTIVE && ci.reports >= gc.min_reports;
    }
    g_cells_by_reports += by_reports; /* checked over every grid (maps differ) */
  }
  CHECK(ae_opencl_grid_update(dg, b) == AE_SUCCESS, "update");
  /* Sampling and pdf per cell. */
  const uint32_t n = 50005; /* not a multiple of the 8 queries a work-item */
  float *u = malloc(sizeof(float) * 2 * n), *dir = malloc(sizeof(float) * 3 * n);
  float *pdf = malloc(sizeof(float) * n), *pdf2 = malloc(sizeof(float) * n);
  uint32_t *tile = malloc(sizeof(uint32_t) * n), *pix = malloc(sizeof(uint32_t) * 2 * n);
  uint32_t *qc = malloc(sizeof(uint32_t) * n);
  for (uint32_t i = 0; i < n; ++i) {
    u[2 * i] = aet_rng_float(&rng);
    u[2 * i + 1] = aet_rng_float(&rng);
    qc[i] = (uint32_t)(aet_rng_next_u64(&rng) % ia.num_cells);
  }
  CHECK(ae_opencl_grid_sample_batch(dg, n, qc, u, dir, pdf, tile, pix) == AE_SUCCESS, "gsample");
  CHECK(ae_opencl_grid_pdf_batch(dg, n, qc, dir, pdf2) == AE_SUCCESS, "gpdf");
  uint32_t bad_int = 0, bad_pdf = 0, bad_dir = 0, bad_p2 = 0;
  for (uint32_t i = 0; i < n; ++i) {
    ae_sample c;
    ae_light_grid_sample(b, qc[i], u + 2 * i, &c);
    bad_int += c.tile != tile[i] || c.pixel_x != pix[2 * i] || c.pixel_y != pix[2 * i + 1];
    bad_pdf += fbits(c.pdf) != fbits(pdf[i]);
    bad_dir += !dir_close(c.direction, dir + 3 * i);
    float p;
    ae_light_grid_pdf(b, qc[i], dir + 3 * i, &p);
    bad_p2 += fbits(p) != fbits(pdf2[i]);
  }
  CHECK(bad_int == 0 && bad_pdf == 0 && bad_p2 == 0 && bad_dir <= n / 100000,
        "%s: grid sampling: %u int, %u pdf, %u dir, %u pdf-of-dir differ", name, bad_int, bad_pdf,
        bad_dir, bad_p2);
  /* Grid pdf of random directions, and of directions on pixel edges (the
     equator of an even-height map, the axes, the poles, the seam), which the
     fast mapping leaves to the fallback kernel with the builtin atan2. */
  uint32_t edge = 0;
  for (uint32_t i = 0; i < n; ++i) {
    double z = 2.0 * aet_rng_double(&rng) - 1.0, phi = 2.0 * AE_PI * aet_rng_double(&rng);
    double r = sqrt(fmax(0.0, 1.0 - z * z));
    dir[3 * i] = (float)(r * cos(phi));
    dir[3 * i + 1] = i % 8 == 0 ? 0.0f : (float)z;
    dir[3 * i + 2] = (float)(r * sin(phi));
  }
  const float axes[8][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 0, 1}, {0, 0, -1},
                            {0, 1, 0}, {0, -1, 0}, {1, 0, 1}, {-1, 0.5f, 1}};
  memcpy(dir, axes, sizeof axes);
  CHECK(ae_opencl_grid_pdf_batch(dg, n, qc, dir, pdf2) == AE_SUCCESS, "gpdf random");
  uint32_t bad_rp = 0;
  for (uint32_t i = 0; i < n; ++i) {
    float p;
    ae_light_grid_pdf(b, qc[i], dir + 3 * i, &p);
    bad_rp += fbits(p) != fbits(pdf2[i]);
    edge += dir[3 * i + 1] == 0.0f;
  }
  CHECK(bad_rp <= n / 100000, "%s: grid pdf of %u random directions (%u on the equator): %u "
        "differ", name, n, edge, bad_rp);
  printf("  %s grid%s%s%s: %u cells identical, %u adaptive cells identical after device learning "
         "and after the device commit, %u grid samples identical (%u dirs off) after progressive "
         "reports (%u cells adaptive from them), grid pdf of %u random directions (%u on the "
         "equator) identical\n",
         name, rotated_camera ? " (rotated camera)" : "", mis ? " (MIS)" : "",
         variant == 1 ? " (no pooling)" : (variant == 2 ? " (min_gain 0.1, alpha 0.4)" : ""),
         points, ia.cells_adaptive, n, bad_dir, by_reports, n, edge);
  free(u); free(dir); free(pdf); free(pdf2); free(tile); free(pix); free(qc);
  free(pa); free(pb); free(rays); free(vals); free(w); free(tiles); free(cells); free(pts);
  free(seeds); free(dcells); free(ddir);
  ae_opencl_grid_release(dg);
  ae_light_grid_release(a);
  ae_light_grid_release(b);
}

static unsigned char *save_blob(const ae_light_grid *g, size_t *size) {
  *size = 0;
  if (ae_light_grid_save(g, NULL, 0, size) != AE_SUCCESS)
    return NULL;
  unsigned char *b = malloc(*size);
  if (b && ae_light_grid_save(g, b, *size, size) != AE_SUCCESS) {
    free(b);
    return NULL;
  }
  return b;
}

/* Next-event reports on the device (ae_opencl_grid_report_samples and its
   _mem form) against the CPU's ae_light_grid_report_samples: host grid h
   and grid d get the same learning points and, pass after pass, the same
   reports (drawn from their committed distributions; some of unknown tile,
   back-facing, or in cells that see everything and stop learning), d's
   through the device in another order, merged before each commit. Both
   must commit the same state: identical blobs and cell infos. */
static void test_device_reports(const char *name, const ae_sampler *s, int rotated_camera,
                                int mis) {
  ae_light_grid_config gc;
  ae_light_grid_config_init(&gc);
  gc.cells_x = 8;
  gc.cells_y = 4;
  gc.min_reports = 32;
  gc.unoccluded_reports = 48;
  gc.camera_position[1] = 0.5f;
  gc.mis_compensation = mis;
  if (rotated_camera) {
    const float c = 0.8f, sn = 0.6f;
    const float r[9] = {c, 0, -sn, 0, 1, 0, sn, 0, c};
    memcpy(gc.world_to_camera, r, sizeof r);
  }
  ae_light_grid *h = NULL, *d = NULL;
  ae_opencl_grid *dg = NULL;
  CHECK(ae_light_grid_create(s, &gc, &h) == AE_SUCCESS, "%s: grid", name);
  CHECK(ae_light_grid_create(s, &gc, &d) == AE_SUCCESS, "%s: grid", name);
  if (h && d)
    CHECK(ae_opencl_grid_create(g_cl, d, &dg) == AE_SUCCESS, "%s: device grid", name);
  const uint32_t nc = gc.cells_x * gc.cells_y, per = 160, n = nc * per;
  ae_learning_ray *rays = malloc(sizeof *rays * h->rays_per_point);
  float *vals = malloc(sizeof(float) * h->rays_per_point);
  ae_light_report *rep = malloc(sizeof *rep * n), *rev = malloc(sizeof *rev * n);
  if (!h || !d || !dg || !rays || !vals || !rep || !rev)
    goto done;
  aet_rng rng;
  aet_rng_seed(&rng, 4242);
  /* learning points in the cells that do not see everything */
  for (uint32_t c = 0; c < nc; ++c) {
    if (c % 5 == 0)
      continue;
    for (int p = 0; p < 3; ++p) {
      uint32_t k = 0;
      ae_light_grid_learning_rays(h, aet_rng_next_u64(&rng), rays, h->rays_per_point, &k);
      for (uint32_t i = 0; i < k; ++i)
        vals[i] = rays[i].direction[1] > 0.1f ? 1.0f : (rays[i].direction[2] > 0.3f ? 0.5f : 0.0f);
      CHECK(ae_light_grid_report(h, c, rays, vals, k) == AE_SUCCESS, "%s: learning", name);
      CHECK(ae_light_grid_report(d, c, rays, vals, k) == AE_SUCCESS, "%s: learning", name);
    }
  }
  CHECK(ae_light_grid_commit(h) == AE_SUCCESS && ae_light_grid_commit(d) == AE_SUCCESS,
        "%s: commit", name);
  CHECK(ae_opencl_grid_update(dg, d) == AE_SUCCESS, "%s: update", name);
  cl_int e;
  cl_mem mrep = clCreateBuffer(ae_opencl_context(g_cl), CL_MEM_READ_ONLY, sizeof *rep * n, NULL, &e);
  CHECK(e == CL_SUCCESS, "%s: buffer", name);
  uint32_t same_blobs = 0, passes = 4, skipped = 0, unknown = 0;
  for (uint32_t pass = 0; pass < passes; ++pass) {
    for (uint32_t c = 0, i = 0; c < nc; ++c)
      for (uint32_t k = 0; k < per; ++k, ++i) {
        float uu[2] = {aet_rng_float(&rng), aet_rng_float(&rng)}, rgb[3];
        ae_sample sm;
        ae_light_grid_sample(h, c, uu, &sm);
        ae_envmap_eval(s->tables.map, sm.direction, rgb);
        ae_light_report *r = &rep[i];
        memset(r, 0, sizeof *r);
        memcpy(r->direction, sm.direction, sizeof r->direction);
        r->pdf = sm.pdf;
        r->visibility = c % 5 == 0 ? 1.0f
                                   : (sm.direction[1] > 0.1f ? 1.0f
                                                             : (sm.direction[2] > 0.3f ? 0.5f : 0.0f));
        r->cosine = c % 5 == 0 ? 0.75f : (k % 11 == 0 ? -0.25f : (k % 13 == 0 ? 1.5f : 0.6f));
        r->contribution = (0.2126f * rgb[0] + 0.7152f * rgb[1] + 0.0722f * rgb[2]) * (1.0f + (float)(k % 3));
        r->cell = c;
        r->tile = k % 7 == 0 ? AE_REPORT_TILE_UNKNOWN : sm.tile;
        unknown += k % 7 == 0;
      }
    /* the host in cell order, in pieces; the device reversed, half from host
       memory and half from a device buffer */
    for (uint32_t i = 0; i < n; i += 1000)
      CHECK(ae_light_grid_report_samples(h, rep + i, n - i < 1000 ? n - i : 1000) == AE_SUCCESS,
            "%s: host reports", name);
    for (uint32_t i = 0; i < n; ++i)
      rev[i] = rep[n - 1 - i];
    CHECK(ae_opencl_grid_report_samples(dg, rev, n / 2) == AE_SUCCESS, "%s: device reports", name);
    e = clEnqueueWriteBuffer(ae_opencl_queue(g_cl), mrep, CL_TRUE, 0, sizeof *rev * (n - n / 2),
                             rev + n / 2, 0, NULL, NULL);
    CHECK(e == CL_SUCCESS, "%s: write", name);
    CHECK(ae_opencl_grid_report_samples_mem(dg, n - n / 2, mrep) == AE_SUCCESS,
          "%s: device reports from a device buffer", name);
    if (pass == 1) {
      /* a bad report anywhere: refused, nothing added (the host's blob
         below would differ) */
      ae_light_report bad[3] = {rev[0], rev[1], rev[2]};
      bad[2].visibility = 2.0f;
      CHECK(ae_opencl_grid_report_samples(dg, bad, 3) == AE_ERROR_INVALID_ARGUMENT &&
                strstr(ae_last_error_message(), "report 2") != NULL,
            "%s: bad report from host memory", name);
      bad[2] = rev[2];
      bad[1].cell = nc;
      e = clEnqueueWriteBuffer(ae_opencl_queue(g_cl), mrep, CL_TRUE, 0, sizeof bad, bad, 0, NULL,
                               NULL);
      CHECK(ae_opencl_grid_report_samples_mem(dg, 3, mrep) == AE_ERROR_OUT_OF_RANGE &&
                strstr(ae_last_error_message(), "report 1: cell") != NULL,
            "%s: bad report in a device buffer", name);
      CHECK(ae_opencl_grid_report_samples_mem(dg, n + 1, mrep) == AE_ERROR_INVALID_ARGUMENT,
            "%s: a buffer too small", name);
    }
    CHECK(ae_opencl_grid_merge_learning(dg, d) == AE_SUCCESS, "%s: merge", name);
    CHECK(ae_light_grid_commit(h) == AE_SUCCESS && ae_light_grid_commit(d) == AE_SUCCESS,
          "%s: progressive commit", name);
    CHECK(ae_opencl_grid_update(dg, d) == AE_SUCCESS, "%s: update", name);
    size_t sh = 0, sd = 0;
    unsigned char *bh = save_blob(h, &sh), *bd = save_blob(d, &sd);
    const int same = bh && bd && sh == sd && memcmp(bh, bd, sh) == 0;
    CHECK(same, "%s: pass %u: the committed grids differ (blobs of %zu and %zu bytes)", name, pass,
          sh, sd);
    same_blobs += same;
    free(bh);
    free(bd);
    uint32_t bad_info = 0;
    for (uint32_t c = 0; c < nc; ++c) {
      ae_light_grid_cell_info ih = {.struct_size = sizeof ih}, id = {.struct_size = sizeof id};
      ae_light_grid_get_cell_info(h, c, &ih);
      ae_light_grid_get_cell_info(d, c, &id);
      bad_info += memcmp(&ih, &id, sizeof ih) != 0;
      skipped += pass + 1 == passes ? (uint32_t)ih.reports_skipped : 0;
    }
    CHECK(bad_info == 0, "%s: pass %u: %u cell infos differ", name, pass, bad_info);
    ae_light_grid_info gh = {.struct_size = sizeof gh}, gd = {.struct_size = sizeof gd};
    ae_light_grid_get_info(h, &gh);
    ae_light_grid_get_info(d, &gd);
    CHECK(gh.reports == gd.reports && gh.reports_skipped == gd.reports_skipped &&
              gh.cells_rebuilt == gd.cells_rebuilt && gh.cells_adaptive == gd.cells_adaptive &&
              gh.cells_unoccluded == gd.cells_unoccluded,
          "%s: pass %u: infos differ", name, pass);
    if (pass + 1 == passes)
      printf("  %s%s%s device reports: %u passes of %u reports (%u of unknown tile), committed "
             "state identical after %u: %u adaptive, %u unoccluded (%u reports skipped), %u "
             "rebuilt by the last commit\n",
             name, rotated_camera ? " (rotated camera)" : "", mis ? " (MIS cell mean)" : "",
             passes, n, unknown / passes, same_blobs, gh.cells_adaptive, gh.cells_unoccluded,
             skipped, gh.cells_rebuilt);
  }
  CHECK(skipped > 0, "%s: no cell stopped learning", name);
  clReleaseMemObject(mrep);
done:
  free(rays);
  free(vals);
  free(rep);
  free(rev);
  ae_opencl_grid_release(dg);
  ae_light_grid_release(h);
  ae_light_grid_release(d);
}

static void test_errors(void) {
  /* compile error: the build log comes back */
  ae_opencl_config cfg;
  ae_opencl_config_init(&cfg);
  char log[4096] = "";
  cfg.extra_source = "__kernel void broken(void) { this is not OpenCL C; }\n";
  cfg.build_log = log;
  cfg.build_log_capacity = sizeof log;
  ae_opencl *cl = NULL;
  ae_status st = ae_opencl_create(&cfg, &cl);
  CHECK(st == AE_ERROR_UNSUPPORTED && cl == NULL, "broken source: status %d", (int)st);
  CHECK(strstr(ae_last_error_message(), "clBuildProgram") &&
            strstr(ae_last_error_message(), "build log"),
        "build failure message");
  CHECK(strlen(log) > 0, "build log empty");
  /* no such platform / device */
  ae_opencl_config_init(&cfg);
  cfg.platform_index = 1000;
  st = ae_opencl_create(&cfg, &cl);
  CHECK(st == AE_ERROR_UNSUPPORTED && strstr(ae_last_error_message(), "platform"),
        "bad platform: %d", (int)st);
  /* out of device memory (a cap below the table size) */
  ae_opencl_config_init(&cfg);
  cfg.max_device_bytes = 4096;
  st = ae_opencl_create(&cfg, &cl);
  CHECK(st == AE_SUCCESS, "capped context");
  float *rgb = aet_make_sky(256, 128);
  ae_image_view iv = {rgb, 256, 128, 3, 0};
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  ae_envmap_create(&iv, NULL, &m);
  ae_sampler_create(m, NULL, &s);
  ae_opencl_sampler *d = NULL;
  st = ae_opencl_sampler_upload(cl, s, &d);
  CHECK(st == AE_ERROR_OUT_OF_MEMORY && d == NULL &&
            strstr(ae_last_error_message(), "out of device memory"),
        "oom upload: %d", (int)st);
  st = ae_opencl_sampler_build(cl, m, NULL, &d);
  CHECK(st == AE_ERROR_OUT_OF_MEMORY && d == NULL, "oom build: %d", (int)st);
  ae_opencl_release(cl);
  /* bad input */
  ae_opencl_sampler_upload(g_cl, s, &d);
  float u[4] = {0.5f, 1.5f, 0.f, 0.f}, out[6];
  CHECK(ae_opencl_sample_batch(d, 2, u, out, NULL, NULL, NULL) == AE_ERROR_OUT_OF_RANGE, "bad u");
  float zero[3] = {0, 0, 0}, p;
  CHECK(ae_opencl_pdf_batch(d, 1, zero, &p, NULL) == AE_ERROR_INVALID_ARGUMENT, "zero dir");
  ae_opencl_sampler_release(d);
  ae_sampler_release(s);
  ae_envmap_release(m);
  free(rgb);
  printf("  errors: build log, missing platform, out of device memory, bad input reported\n");
}

/* A grid whose cells split tiles into sub-rectangles (learned from reports
   behind slits) is not uploaded: the device code samples whole tiles. */
static void test_split_refused(void) {
  const uint32_t w = 128, h = 64;
  float *rgb = aet_make_sun_sky(w, h, 200.0, 0.35, 0.9, 0.08);
  ae_image_view iv = {rgb, w, h, 3, 0};
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  ae_sampler_config sc;
  ae_sampler_config_init(&sc);
  sc.tile_rows = 4;
  sc.tile_cols = 8;
  ae_envmap_create(&iv, NULL, &m);
  ae_sampler_create(m, &sc, &s);
  ae_light_grid_config gc;
  ae_light_grid_config_init(&gc);
  gc.cells_x = 1;
  gc.cells_y = 1;
  gc.split_tiles = 4;
  ae_light_grid *g = NULL, *plain = NULL;
  CHECK(s && ae_light_grid_create(s, &gc, &g) == AE_SUCCESS, "split: grid");
  gc.split_tiles = 0;
  CHECK(s && ae_light_grid_create(s, &gc, &plain) == AE_SUCCESS, "split: plain grid");
  ae_light_report *r = (ae_light_report *)malloc(sizeof *r * 16000);
  for (uint32_t pass = 0; g && plain && r && pass < 4; ++pass) {
    for (int k = 0; k < 2; ++k) {
      ae_light_grid *x = k ? plain : g;
      const uint32_t n = 2000u << pass;
      for (uint32_t i = 0; i < n; ++i) {
        const float u[2] = {(float)((i * 2654435761u + pass) % 65536u) / 65536.0f,
                            (float)((i * 40503u + 7u * pass) % 65536u) / 65536.0f};
        ae_sample sm;
        float c[3];
        ae_light_grid_sample(x, 0, u, &sm);
        ae_envmap_eval(m, sm.direction, c);
        const double phi = atan2((double)sm.direction[0], (double)sm.direction[2]) / 6.283185307179586 + 0.5;
        memset(&r[i], 0, sizeof r[i]);
        memcpy(r[i].direction, sm.direction, 12);
        r[i].pdf = sm.pdf;
        r[i].visibility = sm.direction[1] > 0.0f && phi * 16.0 - floor(phi * 16.0) < 0.5 ? 1.0f : 0.0f;
        r[i].cosine = sm.direction[1];
        r[i].contribution = 0.2126f * c[0] + 0.7152f * c[1] + 0.0722f * c[2];
        r[i].tile = sm.tile;
      }
      CHECK(ae_light_grid_report_samples(x, r, n) == AE_SUCCESS, "split: reports");
      CHECK(ae_light_grid_commit(x) == AE_SUCCESS, "split: commit");
    }
  }
  CHECK(g && g->num_splits > 0, "split: the grid learned split tiles");
  ae_opencl_grid *dg = NULL;
  ae_status st = g ? ae_opencl_grid_create(g_cl, g, &dg) : AE_ERROR_INVALID_ARGUMENT;
  CHECK(st == AE_ERROR_UNSUPPORTED && dg == NULL && strstr(ae_last_error_message(), "split"),
        "split grid upload: status %d", (int)st);
  /* the same grid without splits uploads; updating it with the split one is refused */
  st = plain ? ae_opencl_grid_create(g_cl, plain, &dg) : AE_ERROR_INVALID_ARGUMENT;
  CHECK(st == AE_SUCCESS && plain->num_splits == 0, "plain grid upload: status %d", (int)st);
  if (dg) {
    st = ae_opencl_grid_update(dg, g);
    CHECK(st == AE_ERROR_UNSUPPORTED && strstr(ae_last_error_message(), "split"),
          "split grid update: status %d", (int)st);
  }
  ae_opencl_grid_release(dg);
  free(r);
  ae_light_grid_release(g);
  ae_light_grid_release(plain);
  ae_sampler_release(s);
  ae_envmap_release(m);
  free(rgb);
  printf("  split tiles: upload and update refused\n");
}

/* The caller's own context and queue. */
static void test_user_context(void) {
  cl_device_id dev = ae_opencl_device(g_cl);
  cl_int e;
  cl_context ctx = clCreateContext(NULL, 1, &dev, NULL, NULL, &e);
  CHECK(e == CL_SUCCESS, "clCreateContext");
  cl_command_queue q = clCreateCommandQueueWithProperties(ctx, dev, NULL, &e);
  CHECK(e == CL_SUCCESS, "queue");
  ae_opencl_config cfg;
  ae_opencl_config_init(&cfg);
  cfg.queue = q;
  ae_opencl *cl = NULL;
  CHECK(ae_opencl_create(&cfg, &cl) == AE_SUCCESS, "user queue");
  CHECK(cl && ae_opencl_context(cl) == ctx && ae_opencl_queue(cl) == q, "user objects used");
  ae_opencl_release(cl);
  clReleaseCommandQueue(q);
  clReleaseContext(ctx);
}

int main(void) {
  if (ae_opencl_platform_count() == 0) {
    printf("SKIP: no OpenCL platform\n");
    return 77;
  }
  ae_status st = ae_opencl_create(NULL, &g_cl);
  if (st != AE_SUCCESS) {
    fprintf(stderr, "FAIL: ae_opencl_create: %s: %s\n", ae_status_string(st),
            ae_last_error_message());
    return 1;
  }
  printf("device: %s\n", ae_opencl_device_name(g_cl));
  size_t len = 0;
  const char *src = ae_opencl_device_source(&len);
  CHECK(src && len == strlen(src) && strstr(src, "ae_cl_sample_bits"), "device source");

  map_case cases[] = {
      {"sun-sky 512x256", aet_make_sun_sky(512, 256, 1e4, 0.5, 1.0, 0.0), 512, 256, 0, 0, 0},
      {"sun-sky 1e6 999x333 rotated 7x13", aet_make_sun_sky(999, 333, 1e6, 0.2, -2.0, 0.0), 999,
       333, 1, 7, 13},
      {"hot pixel 300x151", aet_make_hot_pixel(300, 151, 17, 99, 50.0f), 300, 151, 0, 0, 0},
      {"noise 257x129 3x5", aet_make_noise(257, 129, 7, 0.0f, 2.0f), 257, 129, 0, 3, 5},
      {"sky 64x32 1x1", aet_make_sky(64, 32), 64, 32, 0, 1, 1},
      {"constant 128x64", aet_make_constant(128, 64, 0.7f), 128, 64, 0, 0, 0},
      {"half-constant 640x320", NULL, 640, 320, 0, 0, 0},
      /* tiles 6-7 pixels wide: narrower than the build's 8-wide passes */
      {"noise 200x90", aet_make_noise(200, 90, 3, 0.0f, 2.0f), 200, 90, 0, 0, 0},
      /* 1-pixel-wide tiles: the device's cumulative pass runs them alone */
      {"noise 40x24 4x40", aet_make_noise(40, 24, 5, 0.0f, 2.0f), 40, 24, 0, 4, 40},
  };
  const int ncases = (int)(sizeof cases / sizeof cases[0]);
  /* Large constant regions (ties in the largest-remainder rounding) and a
     1-channel map. */
  cases[6].rgb = aet_make_constant(640, 320, 0.25f);
  for (uint32_t y = 0; y < 320; ++y)
    for (uint32_t x = 320; x < 640; ++x)
      for (int c = 0; c < 3; ++c)
        cases[6].rgb[((size_t)y * 640 + x) * 3 + c] = (x / 40 + y / 40) % 2 ? 3.0f : 0.0f;
  for (int ci = 0; ci < ncases; ++ci) {
    map_case *mc = &cases[ci];
    printf("%s\n", mc->name);
    ae_envmap_options mo;
    ae_envmap_options_init(&mo);
    if (mc->rotate) {
      const float c = 0.6f, sn = 0.8f; /* about X */
      const float r[9] = {1, 0, 0, 0, c, -sn, 0, sn, c};
      memcpy(mo.world_to_map, r, sizeof r);
    }
    ae_image_view iv = {mc->rgb, mc->w, mc->h, 3, 0};
    float *one = NULL;
    if (ci == 3) { /* one channel */
      one = malloc(sizeof(float) * mc->w * mc->h);
      for (size_t k = 0; k < (size_t)mc->w * mc->h; ++k)
        one[k] = mc->rgb[3 * k];
      iv.pixels = one;
      iv.channels = 1;
    }
    ae_envmap *m = NULL;
    ae_sampler *s = NULL;
    ae_sampler_config sc;
    ae_sampler_config_init(&sc);
    sc.tile_rows = mc->rows;
    sc.tile_cols = mc->cols;
    CHECK(ae_envmap_create(&iv, &mo, &m) == AE_SUCCESS, "%s: map", mc->name);
    CHECK(ae_sampler_create(m, &sc, &s) == AE_SUCCESS, "%s: sampler", mc->name);
    ae_opencl_sampler *up = NULL, *built = NULL;
    CHECK(ae_opencl_sampler_upload(g_cl, s, &up) == AE_SUCCESS, "%s: upload", mc->name);
    CHECK(ae_opencl_sampler_build(g_cl, m, &sc, &built) == AE_SUCCESS, "%s: build", mc->name);
    if (s && up && built) {
      compare_tables(mc->name, s, built);
      /* From pixels already on the device (the stored pixels are the input's:
         no clamping here); a buffer one float short is refused. */
      const size_t pb = sizeof(float) * mc->w * mc->h * iv.channels;
      cl_int e;
      cl_mem dpx = clCreateBuffer(ae_opencl_context(g_cl), CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                  pb, (void *)iv.pixels, &e);
      cl_mem small = clCreateBuffer(ae_opencl_context(g_cl), CL_MEM_READ_ONLY, pb - 4, NULL, &e);
      ae_opencl_sampler *bm = NULL, *bad = NULL;
      CHECK(ae_opencl_sampler_build_mem(g_cl, m, &sc, dpx, &bm) == AE_SUCCESS, "%s: build_mem",
            mc->name);
      char label[128];
      snprintf(label, sizeof label, "%s, from device pixels", mc->name);
      if (bm)
        compare_tables(label, s, bm);
      /* (a constant map reads no pixel) */
      CHECK(m->info.is_constant || ae_opencl_sampler_build_mem(g_cl, m, &sc, small, &bad) ==
                                       AE_ERROR_INVALID_ARGUMENT,
            "%s: short pixel buffer accepted", mc->name);
      CHECK(bad == NULL, "short pixel buffer: no sampler");
      ae_opencl_sampler_release(bm);
      clReleaseMemObject(dpx);
      clReleaseMemObject(small);
      compare_sampling("uploaded", s, up, 200003, 1 + (uint64_t)ci); /* not a multiple of 8 */
      compare_sampling("device-built", s, built, 200000, 100 + (uint64_t)ci);
      if (ci == 0 || ci == 1 || ci == 5)
        test_grid(mc->name, s, ci == 1, 0, ci == 5 ? 1 : (ci == 1 ? 2 : 0));
      if (ci == 0)
        test_grid(mc->name, s, 0, 1, 0);
      if (ci == 0 || ci == 1 || ci == 5)
        test_device_reports(mc->name, s, ci == 1, 0);
      if (ci == 0)
        test_device_reports(mc->name, s, 0, AE_MIS_CELL_MEAN);
    }
    ae_opencl_sampler_release(up);
    ae_opencl_sampler_release(built);
    ae_sampler_release(s);
    ae_envmap_release(m);
    free(one);
    free(mc->rgb);
  }
  CHECK(g_cells_by_reports > 0, "no grid had a cell adaptive from its reports");
  test_errors();
  test_split_refused();
  test_user_context();
  ae_opencl_release(g_cl);
  printf("direction max difference: %.2f float ulp\n", max_ulps);
  if (failures) {
    printf("%d FAILURES\n", failures);
    return 1;
  }
  printf("all OpenCL checks passed\n");
  return 0;
}
