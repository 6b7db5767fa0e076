/* The light grid's commit: pooled per-cell estimates -> defensive mixture ->
   integer CDF with the tile tables' quantization rule; cells that do not gain
   share the classical distribution. Deterministic: it reads integer sums and
   combines them in a fixed order, whatever the number of threads. Only cells
   whose data or pooling neighbourhood changed since the last commit are
   recomputed; the others keep their state and layout (the same result, as
   every input of a cell's computation is unchanged). */
#include "grid/light_grid_internal.h"
#include "common/memory.h"
#include "common/parallel.h"
#include "tables/quantize.h"

#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct {
  ae_light_grid *g;
  const uint32_t *cells; /* candidate cells */
  uint32_t *units;       /* per candidate: num_tiles units (then its CDF) */
  double **scratch;      /* per worker: 5 * num_tiles doubles */
  ae_status *status;     /* per candidate */
  uint8_t *by_reports;   /* per candidate: decided by its next-event reports */
  /* per cell: its tile sums (ae__lg_tile_sum), computed once per commit for
     every cell a candidate reads, NULL for the others: pooling reads nine
     cells' sums, which from the accumulators would be nine cells' report
     lines (4 B of 32 used) per candidate */
  double *const *sums;
  ae__lg_split *splits;  /* per candidate: split_tiles of them */
  uint32_t *num_splits;  /* per candidate */
  uint8_t *retracked;    /* per candidate: changed the tiles it tracks */
} lg_commit_job;

typedef struct {
  ae_light_grid *g;
  const uint32_t *cells;
  double *const *sums;
} lg_sums_job;

static void lg_sum_cell(void *context, uint32_t index, uint32_t worker) {
  (void)worker;
  const lg_sums_job *job = (const lg_sums_job *)context;
  const ae_light_grid *g = job->g;
  const uint32_t c = job->cells[index];
  const ae__lg_acc *a = atomic_load_explicit(&g->acc[c], memory_order_acquire);
  const ae__lg_ext *e = atomic_load_explicit(&a->ext, memory_order_acquire);
  double *out = job->sums[c];
  for (uint32_t t = 0; t < g->num_tiles; ++t)
    out[t] = ae__lg_tile_sum(a, e, t, g->report_weight);
}

/* The cells of cell c's pooling neighbourhood: the 3 x 3 block around it,
   columns wrapping (distinct ones only), rows clipped; in a fixed order
   (rows top to bottom; columns c, c + 1, c - 1), so sums over it are
   deterministic. */
static uint32_t lg_neighbours(const ae_light_grid *g, uint32_t c, uint32_t out[9]) {
  const uint32_t n = g->cells_x, cx = c % n, cy = c / n;
  uint32_t cols[3], ncols = 0, k = 0;
  cols[ncols++] = cx;
  if (n >= 2)
    cols[ncols++] = (cx + 1) % n;
  if (n >= 3)
    cols[ncols++] = (cx + n - 1) % n;
  for (int dy = -1; dy <= 1; ++dy) {
    const int64_t y = (int64_t)cy + dy;
    if (y < 0 || y >= (int64_t)g->cells_y)
      continue;
    for (uint32_t j = 0; j < ncols; ++j)
      out[k++] = (uint32_t)y * n + cols[j];
  }
  return k;
}

/* A split's rect distribution mixes the learned one with this share of the
   rects' luminance (the candidate with the lowest held-out second moment),
   so that every direction with radiance keeps pdf > 0. At least 0.25: a
   wrong split costs a rect at most 4x its density (with 0.1 and unpooled
   sums, the interior under the night sky lost half its equal-spp ratio). */
static const double lg_split_betas[] = {0.25, 0.5};
#define AE_LG_SPLIT_BETAS (sizeof lg_split_betas / sizeof lg_split_betas[0])
/* Reports per half a tracked tile needs before it may split, and the
   held-out reduction of the tile's second moment that a split must show. */
#define AE_LG_SPLIT_MIN_REPORTS 16u
#define AE_LG_SPLIT_MIN_GAIN 0.1
/* ... and what that is worth to the cell: the reduction times the tile's
   share of the cell's second moment must pay for the split's extra cost,
   AE_LG_SPLIT_COST of a sample's (the rect search reads the table where a
   whole tile's reads its row sums) times the tile's probability. */
#define AE_LG_SPLIT_COST 0.15

/* The rect distribution (1 - beta) f / sum f + beta B of a tracked tile
   (B: the rects' luminance shares; rects without luminance get 0). */
static void lg_split_mix(const double *f, const double *B, uint32_t nr, double beta, double *q) {
  double sum = 0.0;
  for (uint32_t r = 0; r < nr; ++r)
    sum += B[r] > 0.0 ? f[r] : 0.0;
  for (uint32_t r = 0; r < nr; ++r)
    q[r] = !(B[r] > 0.0) ? 0.0 : (sum > 0.0 ? (1.0 - beta) * f[r] / sum + beta * B[r] : B[r]);
}

static double lg_split_moment(const double *s, const double *q, uint32_t nr) {
  double m = 0.0;
  for (uint32_t r = 0; r < nr; ++r)
    if (s[r] > 0.0 && q[r] > 0.0)
      m += s[r] / q[r];
  return m;
}

/* Whether tracked tile k of sub splits, and if so its CDF in *out: the
   held-out second moment (each half's mixture judged on the other half's
   reports) of the best beta against the luminance's, from every report. */
static int lg_split_tile(const ae_light_grid *g, uint32_t cell, const ae__lg_sub *sub,
                         uint32_t k, double share, double prob, ae__lg_split *out) {
  const ae__tables *tb = &g->sampler->tables;
  const uint32_t t = sub->tile[k], n = g->cfg.split_size, nr = n * n;
  const ae__tile *tl = &tb->tiles[t];
  /* Neighbours that track the tile too lend their rect sums to the fits
     (not to the judging: that stays the cell's own other half). */
  double fn[AE_LG_SPLIT_MAX_RECTS];
  for (uint32_t r = 0; r < nr; ++r)
    fn[r] = 0.0;
  if (g->cfg.pool_points > 0.0f) {
    uint32_t nb[9];
    const uint32_t nn = lg_neighbours(g, cell, nb);
    for (uint32_t i = 0; i < nn; ++i) {
      const uint32_t c = nb[i];
      const ae__lg_acc *na = atomic_load_explicit(&g->acc[c], memory_order_acquire);
      const ae__lg_sub *ns = na && c != cell ? na->sub : NULL;
      uint32_t m = 0;
      while (ns && m < ns->count && ns->tile[m] != t)
        ++m;
      if (!ns || m == ns->count)
        continue;
      for (uint32_t r = 0; r < nr; ++r) {
        const _Atomic uint64_t *v = ns->v + AE_LG_SUB_STRIDE * ((size_t)m * nr + r);
        fn[r] += (double)(atomic_load_explicit(&v[0], memory_order_relaxed) +
                          atomic_load_explicit(&v[1], memory_order_relaxed));
      }
    }
  }
  if (atomic_load_explicit(&sub->n[k][0], memory_order_relaxed) < AE_LG_SPLIT_MIN_REPORTS ||
      atomic_load_explicit(&sub->n[k][1], memory_order_relaxed) < AE_LG_SPLIT_MIN_REPORTS ||
      tl->units == 0)
    return 0;
  double f0[AE_LG_SPLIT_MAX_RECTS], f1[AE_LG_SPLIT_MAX_RECTS], f[AE_LG_SPLIT_MAX_RECTS];
  double s0[AE_LG_SPLIT_MAX_RECTS], s1[AE_LG_SPLIT_MAX_RECTS], s[AE_LG_SPLIT_MAX_RECTS];
  double B[AE_LG_SPLIT_MAX_RECTS], q0[AE_LG_SPLIT_MAX_RECTS], q1[AE_LG_SPLIT_MAX_RECTS];
  for (uint32_t r = 0; r < nr; ++r) {
    const _Atomic uint64_t *v = sub->v + AE_LG_SUB_STRIDE * ((size_t)k * nr + r);
    f0[r] = (double)atomic_load_explicit(&v[0], memory_order_relaxed) + fn[r];
    f1[r] = (double)atomic_load_explicit(&v[1], memory_order_relaxed) + fn[r];
    s0[r] = (double)atomic_load_explicit(&v[2], memory_order_relaxed);
    s1[r] = (double)atomic_load_explicit(&v[3], memory_order_relaxed);
    f[r] = f0[r] + f1[r] - fn[r];
    s[r] = s0[r] + s1[r];
    uint32_t x0, y0, x1, y1;
    ae__lg_split_rect(tl, n, r, &x0, &y0, &x1, &y1);
    B[r] = x1 > x0 && y1 > y0
               ? ae__units_d(ae__rect_units(tb, tl, x0, y0, x1, y1)) / ae__units_d(tl->units)
               : 0.0;
  }
  const double m_lum = lg_split_moment(s, B, nr);
  if (!(m_lum > 0.0))
    return 0;
  double best = 0.0, beta = lg_split_betas[0];
  for (uint32_t i = 0; i < AE_LG_SPLIT_BETAS; ++i) {
    lg_split_mix(f0, B, nr, lg_split_betas[i], q0);
    lg_split_mix(f1, B, nr, lg_split_betas[i], q1);
    const double m = lg_split_moment(s1, q0, nr) + lg_split_moment(s0, q1, nr);
    if (i == 0 || m < best) {
      best = m;
      beta = lg_split_betas[i];
    }
  }
  if (!(best <= (1.0 - AE_LG_SPLIT_MIN_GAIN) * m_lum) ||
      !((1.0 - best / m_lum) * share >= AE_LG_SPLIT_COST * prob))
    return 0;
  lg_split_mix(f, B, nr, beta, q0);
  uint32_t units[AE_LG_SPLIT_MAX_RECTS], total = 0;
  if (ae__quantize_weights(q0, nr, units, &total) != AE_SUCCESS || total == 0)
    return 0;
  out->tile = t;
  uint32_t run = 0;
  for (uint32_t r = 0; r < AE_LG_SPLIT_MAX_RECTS; ++r) {
    run += r < nr ? units[r] : 0u;
    out->cdf[r] = run;
  }
  return 1;
}

/* Adaptive cell `cell`'s split tiles into out (returns how many), from the
   counters of the tiles it tracked (tu: its tiles' new units, total their
   sum). */
static uint32_t lg_commit_splits(const ae_light_grid *g, uint32_t cell, const ae__lg_acc *a,
                                 const double *tu, double total, ae__lg_split *out) {
  const ae__lg_sub *old = a->sub;
  const ae__lg_ext *e = atomic_load_explicit(&a->ext, memory_order_acquire);
  uint32_t made = 0;
  if (!g->cfg.split_tiles || g->sampler->tables.constant || !old || !e)
    return 0;
  /* the cell's second moment under its new distribution, per tile
     s_t / P_c(t) (the total units cancel in the shares) */
  double m_cell = 0.0;
  for (uint32_t t = 0; t < g->num_tiles; ++t)
    if (tu[t] > 0.0)
      m_cell += (double)(atomic_load_explicit(&e->v[AE_LG_EXT_STRIDE * (size_t)t + 2],
                                              memory_order_relaxed) +
                         atomic_load_explicit(&e->v[AE_LG_EXT_STRIDE * (size_t)t + 3],
                                              memory_order_relaxed)) /
                tu[t];
  if (!(m_cell > 0.0))
    return 0;
  for (uint32_t k = 0; k < old->count; ++k) {
    const uint32_t t = old->tile[k];
    if (!(tu[t] > 0.0))
      continue;
    const double m_t = (double)(atomic_load_explicit(&e->v[AE_LG_EXT_STRIDE * (size_t)t + 2],
                                                     memory_order_relaxed) +
                                atomic_load_explicit(&e->v[AE_LG_EXT_STRIDE * (size_t)t + 3],
                                                     memory_order_relaxed)) /
                        tu[t];
    if (lg_split_tile(g, cell, old, k, m_t / m_cell, tu[t] / total, &out[made]))
      ++made;
  }
  return made;
}

/* Then (every cell's splits made: no one reads the counters any more) the
   tiles an adaptive cell tracks next: the split_tiles heaviest in its
   second moment under its new distribution (tu: its tiles' units, total
   their sum), or by weight before any report. Counters of tiles tracked
   before carry over. */
static int lg_track_tiles(ae_light_grid *g, ae__lg_acc *a, const double *tu, double total) {
  const uint32_t K = g->cfg.split_tiles, n = g->cfg.split_size, nr = n * n;
  const ae__tables *tb = &g->sampler->tables;
  if (!K || tb->constant)
    return 0;
  ae__lg_sub *old = a->sub;
  /* the next tracked set: top K by score, ties to the lower tile */
  const ae__lg_ext *e = atomic_load_explicit(&a->ext, memory_order_acquire);
  uint32_t pick[AE_LG_SPLIT_MAX_TILES];
  double score[AE_LG_SPLIT_MAX_TILES];
  uint32_t np = 0;
  for (uint32_t t = 0; t < g->num_tiles; ++t) {
    const ae__tile *tl = &tb->tiles[t];
    if (!(tu[t] > 0.0) || tl->units == 0 || tl->w < n || tl->h < n)
      continue;
    double sc = tu[t];
    if (e) {
      const _Atomic uint64_t *v = e->v + AE_LG_EXT_STRIDE * (size_t)t;
      sc = (double)(atomic_load_explicit(&v[2], memory_order_relaxed) +
                    atomic_load_explicit(&v[3], memory_order_relaxed)) /
           (tu[t] / total);
      if (!(sc > 0.0))
        continue;
    }
    if (np == K && !(sc > score[np - 1]))
      continue;
    uint32_t j = np < K ? np++ : K - 1;
    while (j > 0 && sc > score[j - 1]) {
      score[j] = score[j - 1];
      pick[j] = pick[j - 1];
      --j;
    }
    score[j] = sc;
    pick[j] = t;
  }
  /* increasing tile order */
  for (uint32_t i = 1; i < np; ++i)
    for (uint32_t j = i; j > 0 && pick[j] < pick[j - 1]; --j) {
      const uint32_t tmp = pick[j];
      pick[j] = pick[j - 1];
      pick[j - 1] = tmp;
    }
  int same = old && old->count == np;
  for (uint32_t i = 0; same && i < np; ++i)
    same = old->tile[i] == pick[i];
  if (same || !np)
    return 0;
  const size_t nv = AE_LG_SUB_STRIDE * (size_t)np * nr;
  ae__lg_sub *fresh = (ae__lg_sub *)malloc(sizeof(ae__lg_sub) + sizeof(uint64_t) * nv);
  if (!fresh)
    return 0; /* keeps tracking the old set: only learning is lost */
  fresh->count = np;
  for (uint32_t i = 0; i < AE_LG_SPLIT_MAX_TILES; ++i) {
    fresh->tile[i] = i < np ? pick[i] : 0u;
    atomic_init(&fresh->n[i][0], 0);
    atomic_init(&fresh->n[i][1], 0);
  }
  for (size_t i = 0; i < nv; ++i)
    atomic_init(&fresh->v[i], 0);
  for (uint32_t i = 0, j = 0; old && i < np; ++i) {
    while (j < old->count && old->tile[j] < pick[i])
      ++j;
    if (j == old->count || old->tile[j] != pick[i])
      continue;
    for (int h = 0; h < 2; ++h)
      atomic_init(&fresh->n[i][h], atomic_load_explicit(&old->n[j][h], memory_order_relaxed));
    for (size_t r = 0; r < AE_LG_SUB_STRIDE * (size_t)nr; ++r)
      atomic_init(&fresh->v[AE_LG_SUB_STRIDE * (size_t)i * nr + r],
                  atomic_load_explicit(&old->v[AE_LG_SUB_STRIDE * (size_t)j * nr + r],
                                       memory_order_relaxed));
  }
  free(old);
  a->sub = fresh;
  return 1;
}

static void lg_track_cell(void *context, uint32_t index, uint32_t worker) {
  lg_commit_job *job = (lg_commit_job *)context;
  ae_light_grid *g = job->g;
  const uint32_t cell = job->cells[index], nt = g->num_tiles;
  if (g->state[cell] != AE_CELL_ADAPTIVE)
    return;
  const uint32_t *L = job->units + (size_t)index * nt;
  double *tu = job->scratch[worker];
  uint32_t below = 0;
  for (uint32_t t = 0; t < nt; ++t) {
    const uint32_t cum = ae__lg_cum(L, nt, t);
    tu[t] = (double)(cum - below);
    below = cum;
  }
  job->retracked[index] = (uint8_t)lg_track_tiles(
      g, atomic_load_explicit(&g->acc[cell], memory_order_acquire), tu, (double)below);
}


static uint64_t lg_reports(const ae__lg_acc *a) {
  const ae__lg_ext *e = a ? atomic_load_explicit(&a->ext, memory_order_acquire) : NULL;
  return e ? atomic_load_explicit(&e->reports[0], memory_order_relaxed) +
                 atomic_load_explicit(&e->reports[1], memory_order_relaxed)
           : 0;
}

/* What a cell's tile sums are worth in learning points. */
static double lg_estimates(const ae__lg_acc *a, double rw) {
  return (double)atomic_load_explicit(&a->points, memory_order_relaxed) +
         rw * (double)lg_reports(a);
}

static double lg_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}


#define LG_NUM_CANDIDATES (AE_LG_NUM_ALPHAS + 1u)

/* Held-out second moments m[i] of the mixtures (1 - alpha_i) own_h / sum_h +
   alpha_i share, alpha_i = ae__lg_alpha_of(g, i), built from one half and
   judged on the other half's reports: one pass over the tiles for every
   defensive share (each m[i] sums the same terms in the same order as a pass
   of its own would). */
static void lg_heldout_moments(const ae_light_grid *g, const double *own_h, double sum_h,
                               const _Atomic uint64_t *s_other, double n_other, double *m) {
  double al[LG_NUM_CANDIDATES];
  for (uint32_t i = 0; i < LG_NUM_CANDIDATES; ++i) {
    al[i] = ae__lg_alpha_of(g, i);
    m[i] = 0.0;
  }
  for (uint32_t t = 0; t < g->num_tiles; ++t) {
    const double s2 =
        (double)atomic_load_explicit(&s_other[AE_LG_EXT_STRIDE * (size_t)t], memory_order_relaxed);
    if (!(s2 > 0.0) || !(g->base_prob[t] > 0.0))
      continue;
    const double share = g->energy_share[t];
    if (sum_h > 0.0)
      for (uint32_t i = 0; i < LG_NUM_CANDIDATES; ++i)
        m[i] += s2 / ((1.0 - al[i]) * own_h[t] / sum_h + al[i] * share);
    else
      for (uint32_t i = 0; i < LG_NUM_CANDIDATES; ++i)
        m[i] += s2 / share;
  }
  for (uint32_t i = 0; i < LG_NUM_CANDIDATES; ++i)
    m[i] /= n_other * AE_LG_FIXED_SCALE;
}

static void lg_commit_cell(void *context, uint32_t index, uint32_t worker) {
  lg_commit_job *job = (lg_commit_job *)context;
  ae_light_grid *g = job->g;
  const uint32_t nt = g->num_tiles;
  const uint32_t cell = job->cells[index];
  double *own = job->scratch[worker], *pool = own + nt, *w = pool + nt;
  double *own0 = w + nt, *own1 = own0 + nt;
  uint32_t *units = job->units + (size_t)index * nt;
  const ae__lg_acc *a = atomic_load_explicit(&g->acc[cell], memory_order_acquire);
  const double *own_sums = job->sums[cell];

  for (uint32_t t = 0; t < nt; ++t) {
    own[t] = own_sums[t];
    pool[t] = 0.0;
  }
  const double k = g->cfg.pool_points;
  double scale = 0.0;
  if (k > 0.0) {
    uint32_t nb[9];
    const uint32_t nn = lg_neighbours(g, cell, nb);
    double pool_points = 0.0;
    for (uint32_t i = 0; i < nn; ++i) {
      const ae__lg_acc *n = atomic_load_explicit(&g->acc[nb[i]], memory_order_acquire);
      if (!n)
        continue;
      pool_points += lg_estimates(n, g->report_weight);
      const double *ns = job->sums[nb[i]];
      for (uint32_t t = 0; t < nt; ++t)
        pool[t] += ns[t];
    }
    scale = pool_points > 0.0 ? k / pool_points : 0.0;
    for (uint32_t t = 0; t < nt; ++t)
      own[t] += scale * pool[t];
  }
  double sum = 0.0;
  for (uint32_t t = 0; t < nt; ++t)
    sum += own[t];
  if (!(sum > 0.0)) {
    g->state[cell] = AE_CELL_OCCLUDED;
    g->gain[cell] = 1.0f;
    return;
  }
  uint32_t alpha_index = AE_LG_NUM_ALPHAS;
  double alpha = g->cfg.alpha;
  double gain;
  const int by_reports = job->by_reports[index];
  if (by_reports) {
    /* Held-out estimates of the next-event estimator's second moment under
       candidate mixtures, from the reports (drawn where the renderer shades,
       weighted as it uses them); the classical one's from every report. */
    const ae__lg_ext *e = atomic_load_explicit(&a->ext, memory_order_acquire);
    const _Atomic uint64_t *s0 = e->v + 2, *s1 = e->v + 3;
    const double n0 = (double)atomic_load_explicit(&e->reports[0], memory_order_relaxed);
    const double n1 = (double)atomic_load_explicit(&e->reports[1], memory_order_relaxed);
    double sum0 = 0.0, sum1 = 0.0, mean = 0.0, m_base = 0.0;
    for (uint32_t t = 0; t < nt; ++t) {
      const _Atomic uint64_t *v = e->v + AE_LG_EXT_STRIDE * (size_t)t;
      const uint64_t a0 = atomic_load_explicit(&v[0], memory_order_relaxed);
      const uint64_t a1 = atomic_load_explicit(&v[1], memory_order_relaxed);
      const double learn =
          (double)atomic_load_explicit(&a->a[t], memory_order_relaxed) + scale * pool[t];
      own0[t] = learn + g->report_weight * (double)a0;
      own1[t] = learn + g->report_weight * (double)a1;
      sum0 += own0[t];
      sum1 += own1[t];
      mean += (double)(a0 + a1);
      if (g->base_prob[t] > 0.0)
        m_base += (double)(atomic_load_explicit(&v[2], memory_order_relaxed) +
                           atomic_load_explicit(&v[3], memory_order_relaxed)) /
                  g->base_prob[t];
    }
    mean /= (n0 + n1) * AE_LG_FIXED_SCALE;
    m_base /= (n0 + n1) * AE_LG_FIXED_SCALE;
    double best = 0.0, m01[LG_NUM_CANDIDATES], m10[LG_NUM_CANDIDATES];
    lg_heldout_moments(g, own0, sum0, s1, n1, m01);
    lg_heldout_moments(g, own1, sum1, s0, n0, m10);
    for (uint32_t i = 0; i < LG_NUM_CANDIDATES; ++i) {
      const double m = 0.5 * (m01[i] + m10[i]);
      if (i == 0 || m < best) {
        best = m;
        alpha = ae__lg_alpha_of(g, i);
        alpha_index = i;
      }
    }
    /* The held-out mixtures saw half the reports each; the committed one
       sees all of them, and less noise wants less of the defensive part:
       the next smaller candidate (interior and blinds in time_vs_error,
       equal-spp error ratios: 3.80 -> 4.06 and 1.49 -> 1.54). The second
       moment judged stays the held-out one's, which errs towards classical. */
    if (alpha_index > 0 && alpha_index < AE_LG_NUM_ALPHAS) {
      --alpha_index;
      alpha = ae__lg_alpha_of(g, alpha_index);
    }
    /* Variances with the mean over the cell's points squared: the spread of
       the points' own means is in both and cannot be sampled away, so the
       ratio errs towards classical. */
    const double mu2 = mean * mean;
    const double v_base = m_base - mu2;
    double v_cell = best - mu2;
    v_cell = v_cell > 1e-12 * m_base ? v_cell : 1e-12 * m_base;
    gain = v_base > 0.0 ? v_base / v_cell : 1.0;
    g->gain[cell] = (float)gain;
    const double keep = 1.0 - (double)g->cfg.min_gain;
    if (!(v_base > 0.0) || !(v_cell <= keep * v_base)) {
      g->state[cell] = AE_CELL_NO_GAIN;
      return;
    }
    if (!(v_cell * (double)g->cfg.adaptive_cost <= keep * v_base)) {
      g->state[cell] = AE_CELL_NO_PAYOFF;
      return;
    }
  }
  /* AE_MIS_CELL_MEAN: a report-decided cell was judged uncompensated (the
     second moments are those of light sampling alone); what it commits
     subtracts its own mean. */
  if (by_reports && g->cm_first) {
    const double csum = ae__lg_cell_mean_compensate(g, own, sum);
    if (csum > 0.0)
      sum = csum;
    else
      for (uint32_t t = 0; t < nt; ++t) /* nothing above the mean: keep it plain */
        own[t] = own_sums[t] + scale * pool[t];
  }
  for (uint32_t t = 0; t < nt; ++t)
    w[t] = g->base_prob[t] > 0.0 ? (1.0 - alpha) * (own[t] / sum) + alpha * g->energy_share[t]
                                 : 0.0;
  uint32_t total = 0;
  ae_status st = ae__quantize_weights(w, nt, units, &total);
  if (st != AE_SUCCESS || total == 0) {
    job->status[index] = st != AE_SUCCESS ? st : AE_ERROR_ZERO_ENERGY;
    return;
  }
  if (!by_reports) {
    /* Estimated second moments (tile t: E_t * a_t / P(t), a_t = own[t]). */
    double s_cell = 0.0, s_base = 0.0;
    for (uint32_t t = 0; t < nt; ++t) {
      if (!(own[t] > 0.0) || units[t] == 0)
        continue;
      double m = g->energy_share[t] * (own[t] / sum);
      s_cell += m / ((double)units[t] / (double)total);
      s_base += m / g->base_prob[t];
    }
    gain = s_cell > 0.0 ? s_base / s_cell : 1.0;
    g->gain[cell] = (float)gain;
    if (!(s_cell <= (1.0 - (double)g->cfg.min_gain) * s_base)) {
      g->state[cell] = AE_CELL_NO_GAIN;
      return;
    }
    if (g->cm_first) { /* decided uncompensated, as above */
      const double csum = ae__lg_cell_mean_compensate(g, own, sum);
      if (csum > 0.0) {
        for (uint32_t t = 0; t < nt; ++t)
          w[t] = g->base_prob[t] > 0.0
                     ? (1.0 - alpha) * (own[t] / csum) + alpha * g->energy_share[t]
                     : 0.0;
        st = ae__quantize_weights(w, nt, units, &total);
        if (st != AE_SUCCESS || total == 0) {
          job->status[index] = st != AE_SUCCESS ? st : AE_ERROR_ZERO_ENERGY;
          return;
        }
      }
    }
  }
  g->state[cell] = AE_CELL_ADAPTIVE;
  g->alpha[cell] = alpha;
  /* Cumulative units in the two-level layout (w is free now: park the units there). */
  for (uint32_t t = 0; t < nt; ++t)
    w[t] = (double)units[t];
  /* no splits configured: no array (NULL + 0 is undefined) */
  job->num_splits[index] =
      job->splits ? lg_commit_splits(g, cell, a, w, (double)total,
                                     job->splits + (size_t)index * g->cfg.split_tiles)
                  : 0;
  uint32_t run = 0;
  for (uint32_t t = 0; t < nt; ++t) {
    run += (uint32_t)w[t];
    units[ae__lg_pos(nt, t)] = run;
  }
}

/* Whether cell c must be recomputed: its data changed, or (pooling) a
   neighbour's did. */
static int lg_needs_rebuild(const ae_light_grid *g, uint32_t c) {
  if (atomic_load_explicit(&g->dirty[c], memory_order_relaxed))
    return 1;
  if (!(g->cfg.pool_points > 0.0f))
    return 0;
  uint32_t nb[9];
  const uint32_t nn = lg_neighbours(g, c, nb);
  for (uint32_t i = 0; i < nn; ++i)
    if (atomic_load_explicit(&g->dirty[nb[i]], memory_order_relaxed))
      return 1;
  return 0;
}

ae_status ae_light_grid_commit(ae_light_grid *grid) {
  if (!grid)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_commit: grid is NULL");
  double start = lg_now();
  ae_light_grid *g = grid;
  const uint32_t nc = g->num_cells, nt = g->num_tiles;
  const int full = g->force_full || !g->committed || !g->state || !g->alpha;
  uint8_t *state = (uint8_t *)malloc(nc);
  float *gain = (float *)malloc(sizeof(float) * nc);
  double *alpha = (double *)calloc(nc, sizeof(double));
  uint32_t *slot = (uint32_t *)malloc(sizeof(uint32_t) * nc);
  uint32_t *cells = (uint32_t *)malloc(sizeof(uint32_t) * nc);
  uint8_t *by_reports = (uint8_t *)malloc(nc);
  uint8_t *kept = (uint8_t *)malloc(nc);
  if (!state || !gain || !alpha || !slot || !cells || !by_reports || !kept) {
    free(state); free(gain); free(alpha); free(slot); free(cells); free(by_reports); free(kept);
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "ae_light_grid_commit: out of memory");
  }
  uint32_t ncand = 0, rebuilt = 0;
  for (uint32_t c = 0; c < nc; ++c) {
    slot[c] = AE_LG_NO_SLOT;
    kept[c] = !full && !lg_needs_rebuild(g, c);
    if (kept[c]) {
      state[c] = g->state[c];
      gain[c] = g->gain[c];
      alpha[c] = g->alpha[c];
      continue;
    }
    ++rebuilt;
    const ae__lg_acc *a = atomic_load_explicit(&g->acc[c], memory_order_acquire);
    const ae__lg_ext *e = a ? atomic_load_explicit(&a->ext, memory_order_acquire) : NULL;
    gain[c] = 1.0f;
    uint64_t points = a ? atomic_load_explicit(&a->points, memory_order_relaxed) : 0;
    uint64_t n0 = e ? atomic_load_explicit(&e->reports[0], memory_order_relaxed) : 0;
    uint64_t n1 = e ? atomic_load_explicit(&e->reports[1], memory_order_relaxed) : 0;
    const uint32_t stop = g->cfg.unoccluded_reports;
    if (!a || (points == 0 && n0 + n1 == 0)) {
      state[c] = AE_CELL_UNVISITED;
    } else if (e && stop && n0 + n1 >= stop &&
               atomic_load_explicit(&e->occluded, memory_order_relaxed) == 0 &&
               atomic_load_explicit(&e->adaptive, memory_order_relaxed) == 0) {
      /* every classical sample so far was useful: nothing to learn */
      state[c] = AE_CELL_UNOCCLUDED;
    } else if (n0 + n1 >= g->cfg.min_reports && n0 && n1) {
      by_reports[ncand] = 1;
      cells[ncand++] = c;
    } else if (points >= g->cfg.min_points) {
      by_reports[ncand] = 0;
      cells[ncand++] = c;
    } else {
      state[c] = points == 0 ? AE_CELL_FEW_REPORTS : AE_CELL_FEW_POINTS;
    }
  }
  uint32_t *units = ncand ? (uint32_t *)malloc(sizeof(uint32_t) * (size_t)ncand * nt) : NULL;
  ae_status *status = ncand ? (ae_status *)calloc(ncand, sizeof(ae_status)) : NULL;
  const uint32_t K = g->cfg.split_tiles;
  ae__lg_split *csplits =
      ncand && K ? (ae__lg_split *)malloc(sizeof(ae__lg_split) * (size_t)ncand * K) : NULL;
  uint32_t *cnsplits = ncand ? (uint32_t *)calloc(ncand, sizeof(uint32_t)) : NULL;
  uint8_t *retracked = ncand ? (uint8_t *)calloc(ncand, 1) : NULL;
  uint32_t workers = ae__parallel_workers(g->cfg.num_threads, ncand ? ncand : 1);
  double **scratch = (double **)calloc(workers, sizeof(double *));
  int ok = (!ncand || (units && status && cnsplits && retracked && (!K || csplits))) && scratch;
  for (uint32_t w = 0; ok && w < workers; ++w)
    ok = (scratch[w] = (double *)malloc(sizeof(double) * 5 * (size_t)nt)) != NULL;
  ae_status st = ok ? AE_SUCCESS
                    : ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                                      "ae_light_grid_commit: out of memory for %u cells", ncand);
  /* The tile sums of every candidate and (pooling) of its neighbours with
     accumulators, once each. */
  double **sums = ok && ncand ? (double **)calloc(nc, sizeof(double *)) : NULL;
  uint32_t *summed = ok && ncand ? (uint32_t *)malloc(sizeof(uint32_t) * nc) : NULL;
  double *sum_block = NULL;
  if (ok && ncand) {
    ok = sums && summed;
    uint32_t nsum = 0;
    const int pooled = g->cfg.pool_points > 0.0f;
    for (uint32_t i = 0; ok && i < ncand; ++i) {
      uint32_t nb[9] = {cells[i]};
      const uint32_t nn = pooled ? lg_neighbours(g, cells[i], nb) : 1;
      for (uint32_t j = 0; j < nn; ++j) {
        const uint32_t n = nb[j];
        if (sums[n] || !atomic_load_explicit(&g->acc[n], memory_order_acquire))
          continue;
        sums[n] = (double *)(uintptr_t)1; /* marked; its place follows */
        summed[nsum++] = n;
      }
    }
    sum_block = ok ? (double *)malloc(sizeof(double) * (size_t)nt * (nsum ? nsum : 1)) : NULL;
    ok = ok && sum_block;
    for (uint32_t i = 0; ok && i < nsum; ++i)
      sums[summed[i]] = sum_block + (size_t)i * nt;
    if (ok) {
      lg_sums_job sj = {g, summed, sums};
      ae__parallel_for(ae__parallel_workers(g->cfg.num_threads, nsum ? nsum : 1), nsum, lg_sum_cell,
                       &sj);
    }
    if (!ok)
      st = ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                           "ae_light_grid_commit: out of memory for %u cells' tile sums", ncand);
  }
  if (ok && ncand) {
    /* The per-cell results land in the new arrays: swap them in first so the
       workers see them through the grid. */
    uint8_t *old_state = g->state;
    float *old_gain = g->gain;
    double *old_alpha = g->alpha;
    g->state = state;
    g->gain = gain;
    g->alpha = alpha;
    lg_commit_job job = {g,          cells,   units,    scratch,  status,
                         by_reports, sums,    csplits,  cnsplits, retracked};
    ae__parallel_for(workers, ncand, lg_commit_cell, &job);
    if (K && !g->sampler->tables.constant)
      ae__parallel_for(workers, ncand, lg_track_cell, &job);
    g->state = old_state;
    g->gain = old_gain;
    g->alpha = old_alpha;
    for (uint32_t i = 0; i < ncand && st == AE_SUCCESS; ++i)
      if (status[i] != AE_SUCCESS)
        st = ae_report_error(status[i], "ae_light_grid_commit: cell %u could not be quantized",
                             cells[i]);
  }
  free(sums);
  free(summed);
  free(sum_block);
  for (uint32_t w = 0; scratch && w < workers; ++w)
    free(scratch[w]);
  free(scratch);
  free(status);
  free(by_reports);
  if (st != AE_SUCCESS) {
    free(state); free(gain); free(alpha); free(slot); free(cells); free(units); free(kept);
    free(csplits); free(cnsplits); free(retracked);
    return st;
  }
  /* The adaptive cells' CDFs, in cell order, each at its slot's place
     (ae__lg_layout_offset), in huge pages where the OS has them: random-cell
     queries touch a different CDF each time, and with 4 KiB pages each costs
     a TLB miss too (measured: random-cell sampling 0.65x -> 0.71-0.77x of
     classical). Kept cells copy their layout from the previous commit. */
  uint32_t active = 0;
  for (uint32_t c = 0; c < nc; ++c)
    if (state[c] == AE_CELL_ADAPTIVE)
      slot[c] = active++;
  uint32_t *cdf = NULL;
  if (active) {
    cdf = (uint32_t *)ae__alloc_large(sizeof(uint32_t) * ae__lg_layout_entries(nt, active));
    if (!cdf) {
      free(state); free(gain); free(alpha); free(slot); free(cells); free(units); free(kept);
      free(csplits); free(cnsplits); free(retracked);
      return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                             "ae_light_grid_commit: out of memory for %u cell CDFs", active);
    }
    for (uint32_t i = 0; i < ncand; ++i) {
      const uint32_t c = cells[i];
      if (state[c] != AE_CELL_ADAPTIVE)
        continue;
      memcpy(cdf + ae__lg_layout_offset(nt, slot[c]), units + (size_t)i * nt,
             sizeof(uint32_t) * nt);
    }
    for (uint32_t c = 0; c < nc; ++c)
      if (kept[c] && state[c] == AE_CELL_ADAPTIVE)
        memcpy(cdf + ae__lg_layout_offset(nt, slot[c]),
               g->cdf + ae__lg_layout_offset(nt, g->slot[c]), sizeof(uint32_t) * nt);
    ae__lg_clear_spare_lines(cdf, nt, active);
  }
  /* The split tiles, in slot order: the rebuilt cells' new ones, the kept
     cells' from the previous commit. */
  uint32_t nsplit = 0;
  for (uint32_t c = 0, i = 0; c < nc; ++c) {
    while (i < ncand && cells[i] < c)
      ++i;
    if (state[c] != AE_CELL_ADAPTIVE)
      continue;
    if (kept[c])
      nsplit += g->split_first ? g->split_first[g->slot[c] + 1] - g->split_first[g->slot[c]] : 0u;
    else if (i < ncand && cells[i] == c)
      nsplit += cnsplits[i];
  }
  uint32_t *split_first = NULL;
  ae__lg_split *splits = NULL;
  if (nsplit) {
    split_first = (uint32_t *)malloc(sizeof(uint32_t) * ((size_t)active + 1));
    splits = (ae__lg_split *)malloc(sizeof(ae__lg_split) * nsplit);
    if (!split_first || !splits) {
      free(split_first); free(splits);
      free(state); free(gain); free(alpha); free(slot); free(cells); free(units); free(kept);
      free(csplits); free(cnsplits); free(retracked); free(cdf);
      return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                             "ae_light_grid_commit: out of memory for %u split tiles", nsplit);
    }
    uint32_t at = 0;
    for (uint32_t c = 0, i = 0; c < nc; ++c) {
      while (i < ncand && cells[i] < c)
        ++i;
      if (state[c] != AE_CELL_ADAPTIVE)
        continue;
      split_first[slot[c]] = at;
      if (kept[c]) {
        if (g->split_first)
          for (uint32_t j = g->split_first[g->slot[c]]; j < g->split_first[g->slot[c] + 1]; ++j)
            splits[at++] = g->splits[j];
      } else if (i < ncand && cells[i] == c) {
        for (uint32_t j = 0; j < cnsplits[i]; ++j)
          splits[at++] = csplits[(size_t)i * K + j];
      }
    }
    split_first[active] = at;
  }
  free(csplits);
  free(cnsplits);
  free(units);
  free(kept);
  ae__lg_free_committed(g);
  g->state = state;
  g->gain = gain;
  g->alpha = alpha;
  g->slot = slot;
  g->cdf = cdf;
  g->num_active = active;
  g->split_first = split_first;
  g->splits = splits;
  g->num_splits = nsplit;
  g->committed = 1;
  g->force_full = 0;
  g->cells_rebuilt = rebuilt;
  for (uint32_t c = 0; c < nc; ++c)
    atomic_store_explicit(&g->dirty[c], 0, memory_order_relaxed);
  /* A cell that changed the tiles it tracks changed what its splits and its
     neighbours' read: the next commit rebuilds them, as a full one would. */
  for (uint32_t i = 0; i < ncand; ++i)
    if (retracked[i])
      atomic_store_explicit(&g->dirty[cells[i]], 1, memory_order_relaxed);
  free(retracked);
  free(cells);
  ae__lg_build_search_hints(g);
  g->commit_seconds = lg_now() - start;
  return AE_SUCCESS;
}
