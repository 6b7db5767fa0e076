/* ae_reach: which (tile column, row) cells of positive probability a float u
   can reach, adaptenv beside pbrt-v4's marginal/conditional sampler (pwc2d)
   on the peer benchmark's maps. Not a timing: exact counts.

     ae_reach [--sizes WxH[,WxH...]] [--maps a,b,...] [--check N]

   The u grid: each of u[0], u[1] takes the 2^g floats k / 2^g, k < 2^g, for
   g = 24 (every float of [0.5, 1) and what most generators draw) and g = 23
   (generators that fill a float's mantissa with 23 random bits). A cell is
   one tile column of one row; both samplers are cut by adaptenv's tile
   columns.

   adaptenv: the tile and the row come from the 32-bit uniform of the
   library's u conversion (ae__u_pair) and the eight bits of u[1]'s that
   extend it to 40 bits in the tile step (ae__u_extra, ae__u_scale); for
   each tile and row the tool solves the integer searches for the interval
   of that 40-bit uniform which picks them, and counts the grid's pairs
   whose uniform falls in it. Two mappings are counted: the library's
   (`adaptenv`) and u[0] alone picking the tile and the row (`adaptenv_u0`,
   the mapping before u[1]'s bits were spent there: 32 bits, the low 8 zero
   on the grid). --check N (default 2^20) samples N random grid pairs
   through ae_sampler_sample and counts those whose tile and row are not
   the cell the solved intervals give (`check_mismatches`, 0 when the
   counting is the library's). pwc2d: u[1] picks the row by the marginal's float CDF, u[0]
   the column by the row's, each by pbrt's FindInterval; a cell's count is
   the product of the two.

   Per map and size (prefix MAP_WxH_g{24,23}_): cells_pdf_pos_{adaptenv,pbrt}
   (cells with probability > 0 in each sampler's own distribution),
   unreached_{adaptenv,adaptenv_u0,pbrt} (of those, cells no grid pair
   reaches), tv_* (total-variation distance between the distribution of the
   grid's pairs over cells and the stated one), and
   reached_by_pbrt_not_adaptenv; then the sums (and the worst TV) over every
   map and size. */
#include <adaptenv/adaptenv.h>

#include "pwc2d.h"
#include "sampler/sampler_kernels.h"
#include "testmaps.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef unsigned __int128 u128;

#define CHECK(call)                                                                   \
  do {                                                                                \
    ae_status st_ = (call);                                                           \
    if (st_ != AE_SUCCESS) {                                                          \
      fprintf(stderr, "ae_reach: %s failed: %s\n", #call, ae_last_error_message());   \
      exit(1);                                                                        \
    }                                                                                 \
  } while (0)

static void *xmalloc(size_t n) {
  void *p = malloc(n ? n : 1);
  if (!p) {
    fprintf(stderr, "ae_reach: out of memory (%zu bytes)\n", n);
    exit(1);
  }
  return p;
}

static float *make_map(const char *name, uint32_t w, uint32_t h) {
  if (!strcmp(name, "sun_low")) return aet_make_sun_sky(w, h, 1e5, 0.05, 1.0, 0.0);
  if (!strcmp(name, "sun_mid")) return aet_make_sun_sky(w, h, 1e5, 0.5, 1.0, 0.0);
  if (!strcmp(name, "sun_high")) return aet_make_sun_sky(w, h, 1e5, 1.3, 1.0, 0.0);
  if (!strcmp(name, "noise")) return aet_make_noise(w, h, 7, 0.1f, 10.0f);
  if (!strcmp(name, "lights")) return aet_make_lights(w, h);
  return NULL;
}

/* ---- the distribution of the grid's uniforms ---------------------------- */

/* The tile step's uniform is the 40-bit V = U0 2^8 + E (ae__u_scale), U0 and
   E from the pair (ae__u_pair, ae__u_extra). The mapping alters only U0's
   low 16 bits, from the low 16 bits of u[0]'s uniform and the low 25 of
   u[1]'s (the high bits are checked below), so the grid's pairs put each
   value of V's high 16 bits equally often and V's low 24 bits by a
   histogram: cum[v] = pairs whose low bits are below v. */
#define VLOW 24
typedef struct {
  uint32_t *cum; /* 2^VLOW + 1 entries */
} u_dist;

static uint64_t v_of(const uint32_t U[2], int library) {
  return ((uint64_t)U[0] << AE_U_EXTRA_BITS) | (library ? ae__u_extra(U[1]) : 0u);
}

static void dist_build(u_dist *d, int g, int library) {
  const uint32_t shift = 32u - (uint32_t)g;
  const uint32_t n0 = 1u << (16 - shift), n1 = 1u << (25 - shift);
  if (!d->cum) d->cum = (uint32_t *)xmalloc(((1u << VLOW) + 1) * sizeof *d->cum);
  uint32_t *h = d->cum + 1;
  memset(d->cum, 0, ((1u << VLOW) + 1) * sizeof *d->cum);
  const float step = (float)ldexp(1.0, -g);
  for (uint32_t k0 = 0; k0 < n0; ++k0)
    for (uint32_t k1 = 0; k1 < n1; ++k1) {
      uint32_t U[2];
      ae__u_pair((float)k0 * step, (float)k1 * step, U);
      if (!library) U[0] = ae__u_bits((float)k0 * step);
      const uint64_t V = v_of(U, library);
      if (V >> VLOW) {
        fprintf(stderr, "ae_reach: the mapping changes a uniform's high bits\n");
        exit(1);
      }
      ++h[V];
    }
  for (uint32_t v = 0; v < (1u << VLOW); ++v) d->cum[v + 1] += d->cum[v];
}

/* Pairs (per high-bit pattern's worth) whose V is below X <= 2^40. */
static u128 dist_below(const u_dist *d, uint64_t X) {
  return (u128)(X >> VLOW) * d->cum[1u << VLOW] + d->cum[X & ((1u << VLOW) - 1)];
}

static double dist_prob(const u_dist *d, uint64_t L, uint64_t H) {
  return (double)(dist_below(d, H) - dist_below(d, L)) /
         ((double)d->cum[1u << VLOW] * ldexp(1.0, 40 - VLOW));
}

/* ---- adaptenv's cells ----------------------------------------------------- */

typedef struct {
  uint64_t L, H; /* the tile step's uniforms V in [L, H) pick this tile and row */
  uint32_t tile, y, tcol;
  double p; /* stated probability */
} cell;

static uint64_t ceil_div(u128 a, u128 b) { return (uint64_t)((a + b - 1) / b); }

/* Every (tile, row) with units > 0, in the order of their intervals. */
static cell *adaptenv_cells(const ae_sampler *s, size_t *count) {
  const ae__tables *tb = &s->tables;
  size_t n = 0;
  for (uint32_t t = 0; t < tb->num_tiles; ++t) n += tb->tiles[t].h;
  cell *c = (cell *)xmalloc(n * sizeof *c);
  n = 0;
  const u128 two32 = (u128)1 << 32;
  const uint64_t T = tb->tile_total;
  for (uint32_t t = 0; t < tb->num_tiles; ++t) {
    const ae__tile *tl = &tb->tiles[t];
    const uint64_t c0 = tb->tile_cdf[t], w = tb->tile_cdf[t + 1] - c0, Q = tl->units;
    if (w == 0 || Q == 0) continue;
    uint64_t below = 0;
    for (uint32_t y = 0; y < tl->h; ++y) {
      const uint64_t at =
          tb->wide ? tb->row_cdf64[tl->row_offset + y] : tb->row_cdf[tl->row_offset + y];
      if (at > below) {
        /* row y: rest in [r0, r1); the tile: U T - c0 2^32 = rest w + (< w) */
        const u128 r0 = ceil_div((u128)below << 32, Q), r1 = ceil_div((u128)at << 32, Q);
        cell *e = &c[n++];
        /* V: X = floor(V T / 2^8), rest = floor((X - c0 2^32) / w) */
        e->L = ceil_div(((u128)c0 * two32 + r0 * w) << AE_U_EXTRA_BITS, T);
        e->H = ceil_div(((u128)c0 * two32 + r1 * w) << AE_U_EXTRA_BITS, T);
        e->tile = t;
        e->y = tl->y0 + y;
        e->tcol = t % tb->tile_cols;
        e->p = ((double)w / (double)T) * ((double)(at - below) / (double)Q);
      }
      below = at;
    }
  }
  *count = n;
  return c;
}

/* The cell whose interval holds V (cells in interval order, covering [0, 2^40)). */
static const cell *cell_of(const cell *c, size_t n, uint64_t U) {
  size_t lo = 0, hi = n;
  while (hi - lo > 1) {
    size_t mid = lo + (hi - lo) / 2;
    if (c[mid].L <= U) lo = mid;
    else hi = mid;
  }
  return &c[lo];
}

/* ---- pwc2d's cells --------------------------------------------------------- */

/* Grid values k / 2^g, k < 2^g, with lo <= k / 2^g < hi (hi < 0: no bound),
   FindInterval's choice of [lo, hi) for lo, hi from one CDF. */
static uint64_t grid_count(double lo, double hi, int g) {
  const double N = ldexp(1.0, g);
  double a = ceil(lo * N), b = hi < 0 ? N : ceil(hi * N);
  if (a < 0) a = 0;
  if (b > N) b = N;
  return b > a ? (uint64_t)(b - a) : 0;
}

/* ---- one map ---------------------------------------------------------------- */

typedef struct {
  double cells[2], unreached[3], tv_worst[3], pbrt_not_ae, mismatches;
} totals;

static totals g_tot[2];

static void emit(const char *prefix, const char *name, double v) {
  printf("%s_%s: %.6g\n", prefix, name, v);
}

static void run_map(const char *map_name, uint32_t w, uint32_t h, uint32_t checks) {
  float *rgb = make_map(map_name, w, h);
  if (!rgb) {
    fprintf(stderr, "ae_reach: cannot make map %s %ux%u\n", map_name, w, h);
    exit(1);
  }
  ae_envmap_options eo;
  ae_envmap_options_init(&eo);
  ae_image_view view = {rgb, w, h, 3, 0};
  ae_envmap *map = NULL;
  CHECK(ae_envmap_create(&view, &eo, &map));
  pwc2d d;
  if (pwc2d_latlong_create(&d, rgb, w, h) != 0) {
    fprintf(stderr, "ae_reach: pwc2d build failed\n");
    exit(1);
  }
  free(rgb);
  ae_sampler_config sc;
  ae_sampler_config_init(&sc);
  ae_sampler *s = NULL;
  CHECK(ae_sampler_create(map, &sc, &s));
  const ae__tables *tb = &s->tables;
  if (tb->constant) {
    fprintf(stderr, "ae_reach: %s is constant\n", map_name);
    exit(1);
  }
  size_t nc = 0;
  cell *c = adaptenv_cells(s, &nc);
  /* tile columns' pixel ranges */
  uint32_t *xcut = (uint32_t *)xmalloc((tb->tile_cols + 1) * sizeof *xcut);
  for (uint32_t k = 0; k < tb->tile_cols; ++k) xcut[k] = tb->tiles[k].x0;
  xcut[tb->tile_cols] = w;

  for (int gi = 0; gi < 2; ++gi) {
    const int g = gi == 0 ? 24 : 23;
    char prefix[96];
    snprintf(prefix, sizeof prefix, "%s_%ux%u_g%d", map_name, w, h, g);
    static u_dist lib, u0;
    dist_build(&lib, g, 1);
    dist_build(&u0, g, 0);

    /* adaptenv, both mappings */
    double tv[2] = {0, 0}, unr[2] = {0, 0};
    unsigned char *ae_reached = (unsigned char *)xmalloc((size_t)h * tb->tile_cols);
    memset(ae_reached, 0, (size_t)h * tb->tile_cols);
    for (size_t i = 0; i < nc; ++i) {
      const double q[2] = {dist_prob(&lib, c[i].L, c[i].H), dist_prob(&u0, c[i].L, c[i].H)};
      for (int m = 0; m < 2; ++m) {
        tv[m] += fabs(q[m] - c[i].p);
        if (q[m] == 0) unr[m] += 1;
      }
      if (q[0] > 0) ae_reached[(size_t)c[i].y * tb->tile_cols + c[i].tcol] = 1;
    }

    /* the library's sampling against the solved intervals */
    uint64_t mism = 0;
    aet_rng rng;
    aet_rng_seed(&rng, 12345);
    const uint64_t gmask = (1ull << g) - 1;
    for (uint32_t i = 0; i < checks; ++i) {
      const uint64_t r = aet_rng_next_u64(&rng);
      const float u[2] = {(float)ldexp((double)(r & gmask), -g),
                          (float)ldexp((double)((r >> 32) & gmask), -g)};
      ae_sample smp;
      CHECK(ae_sampler_sample(s, u, &smp));
      uint32_t U[2];
      ae__u_pair(u[0], u[1], U);
      const cell *e = cell_of(c, nc, v_of(U, 1));
      if (e->tile != smp.tile || e->y != smp.pixel_y) ++mism;
    }

    /* pwc2d */
    double tvp = 0, unrp = 0, cellsp = 0, pbrt_not_ae = 0, total = 0;
    for (size_t i = 0; i < (size_t)w * h; ++i) total += d.func[i];
    const double inv_n = ldexp(1.0, -g);
    for (uint32_t v = 0; v < h; ++v) {
      const float *cdf = d.cdf + (size_t)v * (w + 1);
      const double pr =
          (double)grid_count(d.marg_cdf[v], v + 1 < h ? d.marg_cdf[v + 1] : -1.0, g) * inv_n;
      for (uint32_t k = 0; k < tb->tile_cols; ++k) {
        double sum = 0;
        for (uint32_t x = xcut[k]; x < xcut[k + 1]; ++x) sum += d.func[(size_t)v * w + x];
        const double pc =
            (double)grid_count(cdf[xcut[k]], xcut[k + 1] < w ? cdf[xcut[k + 1]] : -1.0, g) * inv_n;
        const double stated = sum / total, reached = pr * pc;
        tvp += fabs(reached - stated);
        if (stated > 0) {
          cellsp += 1;
          if (reached == 0) unrp += 1;
        }
        if (reached > 0 && !ae_reached[(size_t)v * tb->tile_cols + k]) pbrt_not_ae += 1;
      }
    }
    free(ae_reached);

    emit(prefix, "cells_pdf_pos_adaptenv", (double)nc);
    emit(prefix, "cells_pdf_pos_pbrt", cellsp);
    emit(prefix, "unreached_adaptenv", unr[0]);
    emit(prefix, "unreached_adaptenv_u0", unr[1]);
    emit(prefix, "unreached_pbrt", unrp);
    emit(prefix, "tv_adaptenv", 0.5 * tv[0]);
    emit(prefix, "tv_adaptenv_u0", 0.5 * tv[1]);
    emit(prefix, "tv_pbrt", 0.5 * tvp);
    emit(prefix, "reached_by_pbrt_not_adaptenv", pbrt_not_ae);
    emit(prefix, "check_mismatches", (double)mism);
    totals *t = &g_tot[gi];
    t->cells[0] += (double)nc;
    t->cells[1] += cellsp;
    t->unreached[0] += unr[0];
    t->unreached[1] += unr[1];
    t->unreached[2] += unrp;
    const double tvs[3] = {0.5 * tv[0], 0.5 * tv[1], 0.5 * tvp};
    for (int m = 0; m < 3; ++m)
      if (tvs[m] > t->tv_worst[m]) t->tv_worst[m] = tvs[m];
    t->pbrt_not_ae += pbrt_not_ae;
    t->mismatches += (double)mism;
  }
  fflush(stdout);
  free(xcut);
  free(c);
  ae_sampler_release(s);
  pwc2d_release(&d);
  ae_envmap_release(map);
}

static const char *const k_maps[] = {"sun_low", "sun_mid", "sun_high", "noise", "lights"};
#define NMAPS 5
#define MAX_SIZES 16

int main(int argc, char **argv) {
  uint32_t sizes[MAX_SIZES][2] = {{1024, 512}, {2048, 1024}, {4096, 2048}};
  int nsizes = 3;
  int use_map[NMAPS] = {1, 1, 1, 1, 1};
  uint32_t checks = 1u << 20;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--sizes") && i + 1 < argc) {
      const char *p = argv[++i];
      nsizes = 0;
      while (*p) {
        char *end;
        unsigned long a = strtoul(p, &end, 10), b;
        if (nsizes == MAX_SIZES || end == p || (*end != 'x' && *end != 'X')) goto bad;
        p = end + 1;
        b = strtoul(p, &end, 10);
        if (end == p || a == 0 || b == 0 || a > 65536 || b > 65536) goto bad;
        sizes[nsizes][0] = (uint32_t)a;
        sizes[nsizes][1] = (uint32_t)b;
        ++nsizes;
        p = end;
        if (*p == ',') ++p;
        else if (*p) goto bad;
      }
    } else if (!strcmp(argv[i], "--maps") && i + 1 < argc) {
      char buf[256];
      snprintf(buf, sizeof buf, "%s", argv[++i]);
      for (int m = 0; m < NMAPS; ++m) use_map[m] = 0;
      for (char *tok = strtok(buf, ","); tok; tok = strtok(NULL, ",")) {
        int found = 0;
        for (int m = 0; m < NMAPS; ++m)
          if (!strcmp(tok, k_maps[m])) use_map[m] = found = 1;
        if (!found) goto bad;
      }
    } else if (!strcmp(argv[i], "--check") && i + 1 < argc) {
      checks = (uint32_t)strtoul(argv[++i], NULL, 10);
    } else {
      goto bad;
    }
  }
  int nmaps = 0;
  for (int si = 0; si < nsizes; ++si)
    for (int m = 0; m < NMAPS; ++m)
      if (use_map[m]) {
        run_map(k_maps[m], sizes[si][0], sizes[si][1], checks);
        ++nmaps;
      }
  printf("maps: %d\n", nmaps);
  for (int gi = 0; gi < 2; ++gi) {
    const totals *t = &g_tot[gi];
    const int g = gi == 0 ? 24 : 23;
    printf("all_g%d_cells_pdf_pos_adaptenv: %.0f\n", g, t->cells[0]);
    printf("all_g%d_cells_pdf_pos_pbrt: %.0f\n", g, t->cells[1]);
    printf("all_g%d_unreached_adaptenv: %.0f\n", g, t->unreached[0]);
    printf("all_g%d_unreached_adaptenv_u0: %.0f\n", g, t->unreached[1]);
    printf("all_g%d_unreached_pbrt: %.0f\n", g, t->unreached[2]);
    printf("all_g%d_tv_worst_adaptenv: %.3g\n", g, t->tv_worst[0]);
    printf("all_g%d_tv_worst_adaptenv_u0: %.3g\n", g, t->tv_worst[1]);
    printf("all_g%d_tv_worst_pbrt: %.3g\n", g, t->tv_worst[2]);
    printf("all_g%d_reached_by_pbrt_not_adaptenv: %.0f\n", g, t->pbrt_not_ae);
    printf("all_g%d_check_mismatches: %.0f\n", g, t->mismatches);
  }
  return 0;
bad:
  fprintf(stderr,
          "usage: ae_reach [--sizes WxH[,WxH...]] [--maps a,b,...] [--check N]\n"
          "maps: sun_low sun_mid sun_high noise lights\n");
  return 2;
}
