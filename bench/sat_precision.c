/* ae_sat_precision: the supplement's Table 2 and Figure 2, reproduced.

   For one procedural sun-and-sky map (tests/support/testmaps.h) it compares
   the per-pixel importance weights that several summed-area tables imply with
   the exact ones:

     float32      two-pass SAT (row sums, then column sums) in float; a
                  pixel is the four-corner difference, in float
     double       the same in double
     dbl->u32     the paper's literal reading: the double SAT, each entry
                  rounded to uint32 on its own (total -> 2^32 - 1); counts
                  the pixels whose four-corner difference is negative
     global-u32   ONE 32-bit range for the whole map: q_k = round(s C_k) -
                  round(s C_{k-1}) over a row-major double running sum C,
                  one unit to positive pixels that got 0
     tile-u32     THE LIBRARY's tile-local tables (ae_sampler_create; each
                  tile its own 32-bit range); pixel weight read back through
                  ae_sampler_rect_weight on a 1x1 rectangle = q * E_t / Q_t
     tile-u64     THE LIBRARY's 64-bit tables (ae_sampler_config.table_bits
                  = 64: each tile's exact fixed-point weights, up to 51 bits,
                  summed in uint64, 8 bytes per pixel); read back like
                  tile-u32

   The map is the sun-and-sky image's Rec.709 luminance as a 1-channel float
   map, so "exact" is w = Y * Omega(row) in double, Omega from the library.

   Error unit: |w' - w| * N / (4 pi), i.e. the weight error in radiance units
   for a pixel of the mean solid angle (Table 2's image-space units: a float
   SAT of a 10000x5000 map is off by a few units of radiance). MNE = max,
   MSE = mean of the squared error over all pixels. Also printed: the
   largest relative error of a positive pixel ("max rel"), and what the
   errors cost a sampler that draws pixels with p' = w' / sum(w'): the
   relative excess second moment of the one-sample estimator of the total,
   sum(w^2 / p') / sum(w)^2 - 1 ("var excess"; 0 for exact weights), or
   BIASED when a positive pixel gets w' <= 0 and can never be drawn.

   Difference images (like Figure 2), block-max downsampled to at most 1024
   columns, are written as PNG to the folder given with --out (never the
   repository): diff_<variant>.png on a common linear scale (white = the
   float32 MNE, sqrt tone curve), diff_<variant>_log.png (8 decades below the
   float32 MNE), original.png and recon_float32.png (Reinhard tone map).

   Usage: ae_sat_precision --size WxH --contrast C [--tiles RxC] [--out DIR]
                           [--elevation RAD] [--azimuth RAD] [--only-int]
   Streams the SATs two rows at a time: memory is the image (3 floats/px while
   it is generated, then 1), the library's copy and its two tables (4 and 8
   bytes per pixel). */
#define _POSIX_C_SOURCE 200809L
#include <adaptenv/adaptenv.h>

#include "testmaps.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#ifdef AE_HAVE_STB_IMAGE_WRITE
#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STB_IMAGE_WRITE_STATIC
#include <stb/stb_image_write.h>
#endif

#define PI 3.14159265358979323846

enum { V_FLOAT, V_DOUBLE, V_ROUNDED, V_GLOBAL, V_TILE32, V_TILE64, V_COUNT };
static const char *const variant_names[V_COUNT] = {"float32",    "double",   "dbl->u32",
                                                   "global-u32", "tile-u32", "tile-u64"};
static const char *const variant_files[V_COUNT] = {"float32",    "double",   "rounded_u32",
                                                   "global_u32", "tile_u32", "tile_u64"};

typedef struct {
  double max, sum_sq;
  uint32_t max_x, max_y;
  uint64_t negative; /* pixels with a negative reconstructed weight */
  uint64_t lost;     /* pixels with w > 0 but reconstructed w' <= 0: never sampled (bias) */
  double max_rel;    /* max |w' - w| / w over pixels with w > 0 */
  double sum_rec;    /* sum of max(w', 0) */
  double sum_w2_rec; /* sum of w^2 / w' over pixels with w, w' > 0 */
} err_stat;

static void err_add(err_stat *e, double err, double w, double rec, uint32_t x, uint32_t y) {
  if (w > 0.0) {
    if (rec > 0.0) {
      double rel = fabs(rec - w) / w;
      if (rel > e->max_rel)
        e->max_rel = rel;
      e->sum_w2_rec += w * (w / rec);
    } else {
      e->lost++;
    }
  }
  if (rec > 0.0)
    e->sum_rec += rec;
  if (err > e->max) {
    e->max = err;
    e->max_x = x;
    e->max_y = y;
  }
  e->sum_sq += err * err;
}

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void die(const char *what, ae_status st) {
  fprintf(stderr, "ae_sat_precision: %s: %s (%s)\n", what, ae_status_string(st),
          ae_last_error_message());
  exit(1);
}

typedef struct {
  uint32_t w, h;          /* output image size */
  uint32_t bx, by;        /* block size */
  float *diff[V_COUNT];   /* block max of the error */
  double *orig, *recon;   /* block mean of the luminance */
} pictures;

#ifdef AE_HAVE_STB_IMAGE_WRITE
static int write_gray(const char *dir, const char *name, const unsigned char *px, uint32_t w,
                      uint32_t h) {
  char path[4096];
  snprintf(path, sizeof path, "%s/%s", dir, name);
  if (!stbi_write_png(path, (int)w, (int)h, 1, px, (int)w)) {
    fprintf(stderr, "ae_sat_precision: cannot write %s\n", path);
    return 0;
  }
  printf("wrote %s\n", path);
  return 1;
}
#endif

static void write_pictures(const pictures *p, const err_stat *stats, const char *dir,
                           const char *prefix) {
#ifdef AE_HAVE_STB_IMAGE_WRITE
  size_t n = (size_t)p->w * p->h;
  unsigned char *px = (unsigned char *)malloc(n);
  if (!px)
    return;
  double scale = stats[V_FLOAT].max > 0.0 ? stats[V_FLOAT].max : 1.0;
  char name[512];
  for (int v = 0; v < V_COUNT; ++v) {
    if (!p->diff[v])
      continue;
    for (size_t i = 0; i < n; ++i) {
      double r = p->diff[v][i] / scale;
      px[i] = (unsigned char)lrint(255.0 * sqrt(r < 1.0 ? r : 1.0));
    }
    snprintf(name, sizeof name, "%s_diff_%s.png", prefix, variant_files[v]);
    write_gray(dir, name, px, p->w, p->h);
    for (size_t i = 0; i < n; ++i) {
      double e = p->diff[v][i];
      double l = e > 0.0 ? (log10(e / scale) + 8.0) / 8.0 : 0.0;
      l = l < 0.0 ? 0.0 : l > 1.0 ? 1.0 : l;
      px[i] = (unsigned char)lrint(255.0 * l);
    }
    snprintf(name, sizeof name, "%s_diff_%s_log.png", prefix, variant_files[v]);
    write_gray(dir, name, px, p->w, p->h);
  }
  const double *imgs[2] = {p->orig, p->recon};
  const char *names[2] = {"original", "recon_float32"};
  for (int k = 0; k < 2; ++k) {
    if (!imgs[k])
      continue;
    for (size_t i = 0; i < n; ++i) {
      double l = imgs[k][i];
      l = l > 0.0 ? l / (1.0 + l) : 0.0;
      px[i] = (unsigned char)lrint(255.0 * pow(l, 1.0 / 2.2));
    }
    snprintf(name, sizeof name, "%s_%s.png", prefix, names[k]);
    write_gray(dir, name, px, p->w, p->h);
  }
  free(px);
#else
  (void)p;
  (void)stats;
  (void)dir;
  (void)prefix;
  printf("(built without stb_image_write: no PNG written)\n");
#endif
}

static void usage(void) {
  fprintf(stderr,
          "usage: ae_sat_precision --size WxH --contrast C [--tiles RxC] [--out DIR]\n"
          "                        [--elevation RAD] [--azimuth RAD] [--only-int]\n");
  exit(2);
}

int main(int argc, char **argv) {
  uint32_t W = 1024, H = 512, tile_rows = 16, tile_cols = 32;
  double contrast = 1e4, elevation = 0.6, azimuth = 0.5;
  const char *out_dir = NULL;
  int only_int = 0;
  for (int i = 1; i < argc; ++i) {
    const char *a = argv[i];
    const char *val = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--size") && val) {
      if (sscanf(val, "%ux%u", &W, &H) != 2)
        usage();
      ++i;
    } else if (!strcmp(a, "--tiles") && val) {
      if (sscanf(val, "%ux%u", &tile_rows, &tile_cols) != 2)
        usage();
      ++i;
    } else if (!strcmp(a, "--contrast") && val) {
      contrast = atof(val);
      ++i;
    } else if (!strcmp(a, "--elevation") && val) {
      elevation = atof(val);
      ++i;
    } else if (!strcmp(a, "--azimuth") && val) {
      azimuth = atof(val);
      ++i;
    } else if (!strcmp(a, "--out") && val) {
      out_dir = val;
      ++i;
    } else if (!strcmp(a, "--only-int")) {
      only_int = 1;
    } else {
      usage();
    }
  }
  if (W == 0 || H == 0 || tile_rows == 0 || tile_cols == 0 || tile_rows > H || tile_cols > W)
    usage();
  if (out_dir && mkdir(out_dir, 0777) != 0 && errno != EEXIST) {
    fprintf(stderr, "ae_sat_precision: cannot create %s\n", out_dir);
    return 1;
  }

  double t0 = now_s();
  const size_t N = (size_t)W * H;
  float *lum;
  {
    float *rgb = aet_make_sun_sky(W, H, contrast, elevation, azimuth, 0.0);
    lum = (float *)malloc(sizeof(float) * N);
    if (!rgb || !lum) {
      fprintf(stderr, "ae_sat_precision: out of memory for a %ux%u map\n", W, H);
      return 1;
    }
    for (size_t i = 0; i < N; ++i)
      lum[i] = (float)((0.2126 * rgb[3 * i] + 0.7152 * rgb[3 * i + 1]) + 0.0722 * rgb[3 * i + 2]);
    free(rgb);
  }
  double t_map = now_s() - t0;

  ae_image_view view = {lum, W, H, 1, 0};
  ae_envmap *map = NULL;
  ae_sampler *sampler = NULL;
  ae_status st = ae_envmap_create(&view, NULL, &map);
  if (st != AE_SUCCESS)
    die("ae_envmap_create", st);
  ae_sampler_config cfg;
  ae_sampler_config_init(&cfg);
  cfg.tile_rows = tile_rows;
  cfg.tile_cols = tile_cols;
  st = ae_sampler_create(map, &cfg, &sampler);
  if (st != AE_SUCCESS)
    die("ae_sampler_create", st);
  ae_sampler_info sinfo;
  ae_sampler_get_info(sampler, &sinfo);
  ae_sampler *sampler64 = NULL;
  cfg.table_bits = 64;
  st = ae_sampler_create(map, &cfg, &sampler64);
  if (st != AE_SUCCESS)
    die("ae_sampler_create (table_bits 64)", st);
  ae_sampler_info sinfo64;
  ae_sampler_get_info(sampler64, &sinfo64);

  double *omega = (double *)malloc(sizeof(double) * H);
  for (uint32_t y = 0; y < H; ++y)
    ae_envmap_row_solid_angle(map, y, &omega[y]);

  /* Pre-pass: totals in the orders the variants use. */
  double running = 0.0, sat_total = 0.0, max_w = 0.0;
  uint64_t positive = 0;
  for (uint32_t y = 0; y < H; ++y) {
    double row_sum = 0.0;
    const float *L = lum + (size_t)y * W;
    for (uint32_t x = 0; x < W; ++x) {
      double w = (double)L[x] * omega[y];
      running += w;
      row_sum += w;
      positive += w > 0.0;
      if (w > max_w)
        max_w = w;
    }
    sat_total += row_sum; /* = S_double(W-1, H-1) of the two-pass SAT */
  }
  const double budget = 4294967295.0 - (double)positive;
  const double s_global = budget / running;
  const double s_rounded = 4294967295.0 / sat_total;

  /* Pictures. */
  pictures pic;
  memset(&pic, 0, sizeof pic);
  pic.w = W < 1024 ? W : 1024;
  pic.bx = (W + pic.w - 1) / pic.w;
  pic.w = (W + pic.bx - 1) / pic.bx;
  pic.by = pic.bx;
  pic.h = (H + pic.by - 1) / pic.by;
  const size_t pn = (size_t)pic.w * pic.h;
  if (out_dir) {
    for (int v = 0; v < V_COUNT; ++v)
      if (!only_int || v >= V_GLOBAL)
        pic.diff[v] = (float *)calloc(pn, sizeof(float));
    pic.orig = (double *)calloc(pn, sizeof(double));
    if (!only_int)
      pic.recon = (double *)calloc(pn, sizeof(double));
  }

  /* Main pass: two SAT rows of each kind. */
  float *sf[2] = {(float *)calloc(W, sizeof(float)), (float *)calloc(W, sizeof(float))};
  double *sd[2] = {(double *)calloc(W, sizeof(double)), (double *)calloc(W, sizeof(double))};
  int64_t *sr[2] = {(int64_t *)calloc(W, sizeof(int64_t)), (int64_t *)calloc(W, sizeof(int64_t))};
  err_stat stats[V_COUNT];
  memset(stats, 0, sizeof stats);
  const double norm = (double)N / (4.0 * PI);
  double C = 0.0;
  int64_t prev_round = 0;
  uint64_t global_sum = 0;
  double t1 = now_s();
  for (uint32_t y = 0; y < H; ++y) {
    float *cf = sf[y & 1], *pf = sf[(y & 1) ^ 1];
    double *cd = sd[y & 1], *pd = sd[(y & 1) ^ 1];
    int64_t *cr = sr[y & 1], *pr = sr[(y & 1) ^ 1];
    const float *L = lum + (size_t)y * W;
    const double om = omega[y];
    float run_f = 0.0f;
    double run_d = 0.0;
    const size_t prow = (size_t)(y / pic.by) * pic.w;
    for (uint32_t x = 0; x < W; ++x) {
      const double w = (double)L[x] * om;
      double rec[V_COUNT];
      if (!only_int) {
        run_f += (float)w;
        cf[x] = (y ? pf[x] : 0.0f) + run_f;
        run_d += w;
        cd[x] = (y ? pd[x] : 0.0) + run_d;
        cr[x] = llround(cd[x] * s_rounded);
        float f = cf[x];
        double d = cd[x];
        int64_t r = cr[x];
        if (x) {
          f -= cf[x - 1];
          d -= cd[x - 1];
          r -= cr[x - 1];
        }
        if (y) {
          f -= pf[x];
          d -= pd[x];
          r -= pr[x];
          if (x) {
            f += pf[x - 1];
            d += pd[x - 1];
            r += pr[x - 1];
          }
        }
        rec[V_FLOAT] = f;
        rec[V_DOUBLE] = d;
        rec[V_ROUNDED] = (double)r / s_rounded;
        if (r < 0)
          stats[V_ROUNDED].negative++;
        if (f < 0.0f)
          stats[V_FLOAT].negative++;
      }
      /* Global 32-bit range, running-sum construction. */
      C += w;
      int64_t rc = llround(s_global * C);
      int64_t q = rc - prev_round;
      prev_round = rc;
      if (q == 0 && w > 0.0)
        q = 1;
      global_sum += (uint64_t)q;
      rec[V_GLOBAL] = (double)q / s_global;
      /* The library's tile-local table. */
      ae_rect px = {x, y, x + 1, y + 1};
      double lw = 0.0;
      ae_sampler_rect_weight(sampler, &px, &lw);
      rec[V_TILE32] = lw;
      /* The library's 64-bit table, read back the same way. */
      ae_sampler_rect_weight(sampler64, &px, &lw);
      rec[V_TILE64] = lw;
      const size_t pi = prow + x / pic.bx;
      for (int v = only_int ? V_GLOBAL : 0; v < V_COUNT; ++v) {
        double e = fabs(rec[v] - w) * norm;
        err_add(&stats[v], e, w, rec[v], x, y);
        if (pic.diff[v] && e > pic.diff[v][pi])
          pic.diff[v][pi] = (float)e;
      }
      if (pic.orig)
        pic.orig[pi] += (double)L[x];
      if (pic.recon)
        pic.recon[pi] += rec[V_FLOAT] / om;
    }
  }
  double t_measure = now_s() - t1;
  if (global_sum > 0xFFFFFFFFull)
    printf("WARNING: global-u32 construction overflowed: %llu units\n",
           (unsigned long long)global_sum);
  if (pic.orig) {
    for (size_t i = 0; i < pn; ++i) {
      uint32_t ox = (uint32_t)(i % pic.w), oy = (uint32_t)(i / pic.w);
      uint32_t bw = (ox + 1) * pic.bx <= W ? pic.bx : W - ox * pic.bx;
      uint32_t bh = (oy + 1) * pic.by <= H ? pic.by : H - oy * pic.by;
      double cnt = (double)bw * bh;
      pic.orig[i] /= cnt;
      if (pic.recon)
        pic.recon[i] /= cnt;
    }
  }

  /* Tile-local dynamic range: the smallest positive pixel's units per tile. */
  ae_envmap_info minfo;
  ae_envmap_get_info(map, &minfo);
  printf("sat_precision: map %ux%u sun contrast %.0e (elevation %.2f, azimuth %.2f), "
         "max/mean weight %.3g, %llu positive pixels, tiles %ux%u, table %.1f MB "
         "(64-bit: %.1f MB)\n",
         W, H, contrast, elevation, azimuth, max_w / (running / (double)N),
         (unsigned long long)positive, tile_rows, tile_cols, (double)sinfo.table_bytes / 1e6,
         (double)sinfo64.table_bytes / 1e6);
  for (int v = only_int ? V_GLOBAL : 0; v < V_COUNT; ++v) {
    const err_stat *e = &stats[v];
    printf("sat_precision: %ux%u c=%.0e %-10s MNE %.3g  MSE %.3g  (worst pixel %u,%u",
           W, H, contrast, variant_names[v], e->max, e->sum_sq / (double)N, e->max_x, e->max_y);
    if (v == V_ROUNDED || v == V_FLOAT)
      printf("; %llu negative", (unsigned long long)e->negative);
    /* Sampling with p' = w' / sum(w'): second moment of the estimator of the
       total, relative to the exact distribution's; infinite (biased) when a
       positive pixel has w' <= 0. */
    double excess = e->sum_w2_rec * e->sum_rec / (running * running) - 1.0;
    printf(")  max rel %.3g  ", e->max_rel);
    if (e->lost)
      printf("BIASED: %llu positive pixels unsampleable\n", (unsigned long long)e->lost);
    else
      printf("var excess %.2g\n", excess);
  }
  printf("sat_precision: bytes/pixel: float32 4, double 8, global-u32 4, tile-u32 4 "
         "(library: %.3f incl. row sums), tile-u64 8 (library: %.3f incl. row sums)\n",
         (double)sinfo.table_bytes / (double)N, (double)sinfo64.table_bytes / (double)N);
  printf("sat_precision: time: map %.1f s, library build %.2f s (64-bit: %.2f s), "
         "measurement %.1f s\n",
         t_map, sinfo.build_seconds, sinfo64.build_seconds, t_measure);
  if (out_dir) {
    char prefix[128];
    snprintf(prefix, sizeof prefix, "%ux%u_c%.0e", W, H, contrast);
    write_pictures(&pic, stats, out_dir, prefix);
  }

  for (int v = 0; v < V_COUNT; ++v)
    free(pic.diff[v]);
  free(pic.orig);
  free(pic.recon);
  for (int k = 0; k < 2; ++k) {
    free(sf[k]);
    free(sd[k]);
    free(sr[k]);
  }
  free(omega);
  ae_sampler_release(sampler64);
  ae_sampler_release(sampler);
  ae_envmap_release(map);
  free(lum);
  return 0;
}
