/* The batch sampling and pdf kernels, written once against a small set of
   vector primitives that batch_avx2.c and batch_avx512.c define before
   including this file (it is not a header of its own: no include guard).

   Required from the includer:
     AE_SIMD_FN(name)   the ISA's name for a kernel function
     AE_NLV, VI, MI     32-bit integer vector of AE_NLV lanes and its mask, with
                        vi_set1 vi_load vi_store vi_add vi_sub vi_mullo vi_mulhi
                        vi_le vi_gt (unsigned) vi_sel vi_and_m vi_gather
                        vi_max vi_div_hilo
     AE_DLV, VD, MD     double vector of AE_DLV lanes and its mask, with
                        vd_set1 vd_load vd_load_f vd_from_u32 vd_gather vd_add
                        vd_sub vd_mul vd_div vd_sqrt vd_fma vd_floor vd_nearest
                        vd_min vd_max vd_abs vd_neg vd_gt vd_lt vd_sel
                        vd_sel_sign vd_keep vd_or_sign md_and md_or md_bits
                        vd_store_f vd_store_u32, and vi_srl4, vd_rcp, vd_rsqrt
                        (estimates refined by Newton steps, for the pixel and
                        cell lookups only)
     AE_SIMD_VECTORS    integer vectors processed in lockstep per block
   Optional: AE_SIMD_FLOAT with float vectors VF, MF of AE_NLV lanes (vf_*,
   mf_*, vi_from_vf, vi_bits, vi_or, vi_eq, mi_any, vi_gather_m,
   vf_gather, vf_load3, vf_load3_rows, vd_round_unsure): the classical pdf's
   float path and the vector argument check (AVX2 only so far).

   Integer choices (tile, row, column, the remapped uniforms) are exact: the
   same unique answers as the scalar searches in sampler_kernels.h. Directions
   use polynomial sin/cos (FMA allowed here only); pdfs use the scalar path's
   IEEE operations, or (the float path) products whose rounding is checked
   against them. See batch.h for the stated bounds. */

#include <stddef.h>
#include <string.h>

#define AE_NL (AE_NLV * AE_SIMD_VECTORS) /* lanes per block */
_Static_assert(AE_LG_BLOCK == 16 && AE_LG_SKEW_CELLS == 16,
               "vi_srl4 divides by the light grid's block size and skew period");

/* AE_EDGE_MARGIN (shared_math.h): lanes closer to a pixel edge take the
   scalar path. */
/* AE_PIXEL_MARGIN, the pdf's direction -> pixel margin: shared_math.h. */

/* Per-lane state of a block between the stages: tile choice (tile, rest,
   tw = the tile's units in the distribution over tiles, whose total the
   caller knows), then the pixel inside the tile (px, py, q, ua, ub). A
   light-grid variant only needs its own tile stage (a per-lane CDF). */
typedef struct {
  uint32_t tile[AE_NL], rest[AE_NL], tw[AE_NL];
  uint32_t px[AE_NL], py[AE_NL], q[AE_NL], ua[AE_NL], ub[AE_NL], units[AE_NL];
} AE_SIMD_FN(lanes);

static int AE_SIMD_FN(steps)(uint32_t n) {
  int k = 0;
  while (n > 1) {
    n -= n >> 1;
    ++k;
  }
  return k;
}

/* ---- sin and cos of phi in [-pi, pi] (fdlibm kernels, Cody-Waite) ---- */
static inline void AE_SIMD_FN(sincos)(VD phi, VD *out_sin, VD *out_cos) {
  const VD n = vd_nearest(vd_mul(phi, vd_set1(AE_SINCOS_2_OVER_PI)));
  VD r = vd_sub(vd_sub(phi, vd_mul(n, vd_set1(AE_SINCOS_PIO2_HI))),
                vd_mul(n, vd_set1(AE_SINCOS_PIO2_LO)));
  const VD z = vd_mul(r, r);
  /* sin(r) = r + r z (S1 + z (S2 + ...)) */
  VD ps = vd_fma(z, vd_set1(AE_SIN_S6), vd_set1(AE_SIN_S5));
  ps = vd_fma(z, ps, vd_set1(AE_SIN_S4));
  ps = vd_fma(z, ps, vd_set1(AE_SIN_S3));
  ps = vd_fma(z, ps, vd_set1(AE_SIN_S2));
  const VD v = vd_mul(z, r);
  const VD sr = vd_add(r, vd_mul(v, vd_fma(z, ps, vd_set1(AE_SIN_S1))));
  /* cos(r) = w + (((1 - w) - z/2) + z^2 C(z)), w = 1 - z/2 */
  VD pc = vd_fma(z, vd_set1(AE_COS_C6), vd_set1(AE_COS_C5));
  pc = vd_fma(z, pc, vd_set1(AE_COS_C4));
  pc = vd_fma(z, pc, vd_set1(AE_COS_C3));
  pc = vd_fma(z, pc, vd_set1(AE_COS_C2));
  pc = vd_fma(z, pc, vd_set1(AE_COS_C1));
  const VD hz = vd_mul(vd_set1(0.5), z);
  const VD w = vd_sub(vd_set1(1.0), hz);
  const VD cr = vd_add(w, vd_add(vd_sub(vd_sub(vd_set1(1.0), w), hz), vd_mul(vd_mul(z, z), pc)));
  /* quadrant n in {-2, ..., 2} */
  const VD an = vd_abs(n);
  const MD odd = md_and(vd_gt(an, vd_set1(0.5)), vd_lt(an, vd_set1(1.5)));
  const MD two = vd_gt(an, vd_set1(1.5));
  VD sv = vd_sel(odd, cr, sr), cv = vd_sel(odd, sr, cr);
  const MD sneg = md_or(two, vd_lt(n, vd_set1(-0.5)));
  const MD cneg = md_or(two, md_and(odd, vd_gt(n, vd_set1(0.5))));
  *out_sin = vd_sel(sneg, vd_neg(sv), sv);
  *out_cos = vd_sel(cneg, vd_neg(cv), cv);
}

/* ---- atan2(y, x) (Cephes atan on [0, 1]), within ~1e-15 rad ---- */
static inline VD AE_SIMD_FN(atan2)(VD y, VD x) {
  const VD ax = vd_abs(x), ay = vd_abs(y);
  const VD num = vd_min(ax, ay), den = vd_max(ax, ay); /* num / den in [0, 1] */
  /* ratio > 0.66: atan(r) = pi/4 + atan((r - 1) / (r + 1)), one division either way */
  const MD big = vd_gt(num, vd_mul(vd_set1(AE_ATAN_SPLIT), den));
  /* reciprocal estimates instead of divisions: the callers' edge margins
     cover their error (see vd_rcp) */
  const VD xr = vd_mul(vd_sub(num, vd_keep(big, den)), vd_rcp(vd_add(den, vd_keep(big, num))));
  const VD z = vd_mul(xr, xr);
  VD p = vd_fma(z, vd_set1(AE_ATAN_P4), vd_set1(AE_ATAN_P3));
  p = vd_fma(z, p, vd_set1(AE_ATAN_P2));
  p = vd_fma(z, p, vd_set1(AE_ATAN_P1));
  p = vd_fma(z, p, vd_set1(AE_ATAN_P0));
  VD q = vd_add(z, vd_set1(AE_ATAN_Q4));
  q = vd_fma(z, q, vd_set1(AE_ATAN_Q3));
  q = vd_fma(z, q, vd_set1(AE_ATAN_Q2));
  q = vd_fma(z, q, vd_set1(AE_ATAN_Q1));
  q = vd_fma(z, q, vd_set1(AE_ATAN_Q0));
  const VD t = vd_mul(vd_mul(z, p), vd_rcp(q));
  VD a = vd_fma(xr, t, xr);
  a = vd_add(vd_keep(big, vd_set1(AE_ATAN_PIO4_HI)),
             vd_add(a, vd_keep(big, vd_set1(AE_ATAN_PIO4_LO))));
  /* |y| > |x| exactly where ax - ay is negative */
  a = vd_sel_sign(vd_sub(ax, ay), vd_add(vd_sub(vd_set1(AE_ATAN_PIO2_HI), a),
                                         vd_set1(AE_ATAN_PIO2_LO)), a);
  a = vd_sel_sign(x, vd_add(vd_sub(vd_set1(AE_ATAN_PI_HI), a),
                            vd_set1(AE_ATAN_PI_LO)), a);
  /* a >= +0 here: the sign of y is the result's */
  return vd_or_sign(a, y);
}

/* Lanes whose largest component lies in (2^-60, 2^60): there the float
   reciprocal estimates of atan2 neither overflow nor lose their precision
   (smaller ratios give NaN, which fails the margin tests). Others take the
   scalar path. */
static inline MD AE_SIMD_FN(in_range)(VD a0, VD a1, VD a2) {
  const VD mx = vd_max(vd_max(vd_abs(a0), vd_abs(a1)), vd_abs(a2));
  return md_and(vd_gt(mx, vd_set1(0x1p-60)), vd_lt(mx, vd_set1(0x1p60)));
}

/* floor(a / n) for integers 0 <= a < 2^40 and n >= 1, given a + 1/2 and
   1 / n (rounded): exact without a correction step, because (a + 1/2) / n
   lies at least 1 / (2n) from an integer, while the two roundings move it by
   at most about (a + 1/2) / n * 2^-52, less than 1 / (2n) for a < 2^50. */
static inline VD AE_SIMD_FN(idiv)(VD a_half, double inv_n) {
  return vd_floor(vd_mul(a_half, vd_set1(inv_n)));
}

/* ---- sampling ---- */

/* Tile stage of a block: the classical distribution over tiles (the
   sampler's exclusive CDF, cdf[0] = 0), by a lockstep branch-free search
   that keeps the last probe it moved past: cdf[k] itself. */
/* X = U0 total + floor(E total / 2^8) (ae__u_scale) as its high and low
   words, from Eh = E << 24: floor(E total / 2^8) is mulhi(Eh, total). */
static inline void AE_SIMD_FN(u_scale)(VI U0, VI Eh, VI total, VI *hi, VI *lo) {
  const VI e = vi_mulhi(Eh, total), x = vi_add(vi_mullo(U0, total), e);
  const VI h = vi_mulhi(U0, total);
  *hi = vi_sel(vi_le(e, x), h, vi_add(h, vi_set1(1))); /* the carry of the low word */
  *lo = x;
}

static void AE_SIMD_FN(pick_tiles)(const ae_sampler *s, const uint32_t *U0a, const uint32_t *Eha,
                                   AE_SIMD_FN(lanes) *L) {
  const ae__tables *tb = &s->tables;
  enum { V = AE_SIMD_VECTORS };
  const uint32_t *cdf = tb->tile_cdf;
  const VI one = vi_set1(1), total = vi_set1(tb->tile_total);
  VI tgt[V], xlo[V], lo[V], lower[V];
  for (int v = 0; v < V; ++v) {
    AE_SIMD_FN(u_scale)(vi_load(U0a + v * AE_NLV), vi_load(Eha + v * AE_NLV), total, &tgt[v],
                        &xlo[v]);
    lo[v] = vi_set1(0);
    lower[v] = vi_set1(0);
  }
  /* the largest k in [0, num_tiles) with cdf[k] <= target */
  for (uint32_t len = tb->num_tiles; len > 1;) {
    const uint32_t half = len >> 1;
    const VI h = vi_set1(half);
    for (int v = 0; v < V; ++v) {
      const VI val = vi_gather(cdf, vi_add(lo[v], h));
      const MI go = vi_le(val, tgt[v]);
      lo[v] = vi_sel(go, vi_add(lo[v], h), lo[v]);
      lower[v] = vi_sel(go, val, lower[v]);
    }
    len -= half;
  }
  for (int v = 0; v < V; ++v) {
    const VI upper = vi_gather(cdf, vi_add(lo[v], one));
    const VI width = vi_sub(upper, lower[v]);
    vi_store(L->tile + v * AE_NLV, lo[v]);
    vi_store(L->tw + v * AE_NLV, width);
    vi_store(L->rest + v * AE_NLV, vi_div_hilo(vi_sub(tgt[v], lower[v]), xlo[v], width));
  }
}

/* Tile stage of a block for the light grid: each lane searches its own
   cell's two-level layout (light_grid_internal.h, ae__lg_pick_layout) at
   base[k] (ae__lg_layout_offset): a lockstep search over the block tops,
   then one over the block's inner entries (slot[k]: the lane's slot, for
   its total). Writes tile, rest, tw (the tile's units) and tot (the
   layout's total). The entry below the tile is the last probe that
   moved a search forward (a bisection's lower end is always probed), so
   only the entry at the tile takes a gather of its own: three gathers a
   vector fewer than reading both ends again. */
static void AE_SIMD_FN(pick_tiles_grid)(const ae_light_grid *g, const uint32_t *basea,
                                        const uint32_t *slota, const uint32_t *U0a,
                                        const uint32_t *Eha, uint32_t *tile_o, uint32_t *rest_o,
                                        uint32_t *tw_o, uint32_t *tot_o) {
  enum { V = AE_SIMD_VECTORS };
  const uint32_t *cdf = g->cdf, n = g->num_tiles;
  const uint32_t nb = ae__lg_nblocks(n);
  const VI zero = vi_set1(0), one = vi_set1(1), BL = vi_set1(AE_LG_BLOCK);
  VI base[V], tgt[V], xlo[V], lo[V], below[V];
  for (int v = 0; v < V; ++v) {
    base[v] = vi_load(basea + v * AE_NLV);
    const VI U0 = vi_load(U0a + v * AE_NLV);
    /* ae__lg_cell_total: from the hints where they exist (a line that
       stays in cache), not from the layout's last top */
    const VI tot = g->cell_total ? vi_gather(g->cell_total, vi_load(slota + v * AE_NLV))
                                 : vi_gather(cdf, vi_add(base[v], vi_set1(nb - 1)));
    vi_store(tot_o + v * AE_NLV, tot);
    AE_SIMD_FN(u_scale)(U0, vi_load(Eha + v * AE_NLV), tot, &tgt[v], &xlo[v]);
    lo[v] = zero;
    below[v] = zero;
  }
  /* the smallest block b with top[b] > target; below = top[b - 1] (0: b = 0) */
  for (uint32_t len = nb; len > 1;) {
    const uint32_t half = len >> 1;
    const VI h = vi_set1(half), hm = vi_set1(half - 1);
    for (int v = 0; v < V; ++v) {
      const VI val = vi_gather(cdf, vi_add(vi_add(base[v], lo[v]), hm));
      const MI go = vi_le(val, tgt[v]);
      lo[v] = vi_sel(go, vi_add(lo[v], h), lo[v]);
      below[v] = vi_sel(go, val, below[v]);
    }
    len -= half;
  }
  VI b[V], ib[V], j[V], nn[V], blen[V];
  for (int v = 0; v < V; ++v) {
    b[v] = lo[v];
    const VI rem = vi_sub(vi_set1(n), vi_mullo(b[v], BL));
    blen[v] = vi_sel(vi_le(rem, BL), rem, BL);
    ib[v] = vi_add(vi_add(base[v], vi_set1(nb)), vi_mullo(b[v], vi_set1(AE_LG_BLOCK - 1)));
    j[v] = zero;
    nn[v] = blen[v];
  }
  /* inside the block: the smallest j in [0, len) whose cumulative units
     exceed the target (entry len - 1, the block's top, is never probed);
     below = inner[j - 1] where j > 0 */
  for (int k = 0; k < AE_SIMD_FN(steps)(AE_LG_BLOCK); ++k) {
    for (int v = 0; v < V; ++v) {
      const VI half = vi_srl1(nn[v]);
      const MI has = vi_gt(half, zero);
      const VI idx = vi_sel(has, vi_sub(vi_add(vi_add(ib[v], j[v]), half), one), base[v]);
      const VI val = vi_gather(cdf, idx);
      const MI go = vi_and_m(has, vi_le(val, tgt[v]));
      j[v] = vi_sel(go, vi_add(j[v], half), j[v]);
      below[v] = vi_sel(go, val, below[v]);
      nn[v] = vi_sub(nn[v], half);
    }
  }
  for (int v = 0; v < V; ++v) {
    /* the tile's own entry: the block's top for its last tile */
    const MI last = vi_le(vi_sub(blen[v], one), j[v]);
    const VI at = vi_gather(cdf, vi_sel(last, vi_add(base[v], b[v]), vi_add(ib[v], j[v])));
    const VI width = vi_sub(at, below[v]);
    vi_store(tile_o + v * AE_NLV, vi_add(vi_mullo(b[v], BL), j[v]));
    vi_store(tw_o + v * AE_NLV, width);
    vi_store(rest_o + v * AE_NLV, vi_div_hilo(vi_sub(tgt[v], below[v]), xlo[v], width));
  }
}

/* Pixel stage of a block: inside each lane's tile (with units > 0), a row by
   the tile's cumulative row sums, then a column of that row, by lockstep
   branch-free searches (all lanes take the same number of steps, so their
   cache misses overlap). */
static void AE_SIMD_FN(pick_pixels)(const ae_sampler *s, int row_steps, int col_steps,
                                    const uint32_t *U1a, AE_SIMD_FN(lanes) *L) {
  const ae__tables *tb = &s->tables;
  enum { V = AE_SIMD_VECTORS };
  const uint32_t *rowc = tb->row_cdf, *tab = tb->table;
  const uint32_t *t32 = (const uint32_t *)(const void *)tb->tiles;
  const uint32_t TS = (uint32_t)(sizeof(ae__tile) / 4);
  const VI zero = vi_set1(0), one = vi_set1(1);
  VI tgt[V], xlo[V], lo[V], n[V], off[V], w[V], ymask[V], U1[V], roff[V];
  for (int v = 0; v < V; ++v) {
    U1[v] = vi_load(U1a + v * AE_NLV);
    const VI t = vi_load(L->tile + v * AE_NLV), rest = vi_load(L->rest + v * AE_NLV);
    const VI ti = vi_mullo(t, vi_set1(TS));
    const VI units = vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, units) / 4))));
    vi_store(L->units + v * AE_NLV, units);
    vi_store(L->px + v * AE_NLV, vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, x0) / 4)))));
    vi_store(L->py + v * AE_NLV, vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, y0) / 4)))));
    w[v] = vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, w) / 4))));
    n[v] = vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, h) / 4))));
    /* low halves of the 64-bit offsets (tables < 2^31 entries) */
    off[v] = vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, offset) / 4))));
    roff[v] = vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, row_offset) / 4))));
    tgt[v] = vi_mulhi(rest, units);
    xlo[v] = vi_mullo(rest, units);
    lo[v] = zero;
  }
  /* row: the smallest y in [0, h) with rows[y] > target */
  for (int k = 0; k < row_steps; ++k) {
    for (int v = 0; v < V; ++v) {
      const VI half = vi_srl1(n[v]);
      const VI idx = vi_sub(vi_add(vi_add(roff[v], lo[v]), vi_max(half, one)), one);
      const VI val = vi_gather(rowc, idx);
      const MI go = vi_and_m(vi_gt(half, zero), vi_le(val, tgt[v]));
      lo[v] = vi_sel(go, vi_add(lo[v], half), lo[v]);
      n[v] = vi_sub(n[v], half);
    }
  }
  VI rb[V], rbu[V];
  for (int v = 0; v < V; ++v) {
    const VI y = lo[v];
    const MI ypos = vi_gt(y, zero);
    const VI below =
        vi_sel(ypos, vi_gather(rowc, vi_sub(vi_add(roff[v], vi_max(y, one)), one)), zero);
    const VI at = vi_gather(rowc, vi_add(roff[v], y));
    const VI ru = vi_sub(at, below);
    vi_store(L->ua + v * AE_NLV, vi_div_hilo(vi_sub(tgt[v], below), xlo[v], ru));
    vi_store(L->py + v * AE_NLV, vi_add(vi_load(L->py + v * AE_NLV), y));
    tgt[v] = vi_mulhi(U1[v], ru);
    xlo[v] = vi_mullo(U1[v], ru);
    rb[v] = vi_add(off[v], vi_mullo(y, w[v]));
    rbu[v] = vi_sel(ypos, vi_sub(rb[v], w[v]), rb[v]);
    ymask[v] = vi_sel(ypos, vi_set1(0xFFFFFFFFu), zero);
    lo[v] = zero;
    n[v] = w[v];
  }
  /* column: the smallest x in [0, w) with C(x) = P(x, y) - P(x, y - 1) > target */
  for (int k = 0; k < col_steps; ++k) {
    for (int v = 0; v < V; ++v) {
      const VI half = vi_srl1(n[v]);
      const VI kk = vi_sub(vi_add(lo[v], vi_max(half, one)), one);
      const VI c = vi_sub(vi_gather(tab, vi_add(rb[v], kk)),
                          vi_andv(vi_gather(tab, vi_add(rbu[v], kk)), ymask[v]));
      const MI go = vi_and_m(vi_gt(half, zero), vi_le(c, tgt[v]));
      lo[v] = vi_sel(go, vi_add(lo[v], half), lo[v]);
      n[v] = vi_sub(n[v], half);
    }
  }
  for (int v = 0; v < V; ++v) {
    const VI x = lo[v];
    const MI xpos = vi_gt(x, zero);
    const VI km = vi_sub(vi_max(x, one), one);
    const VI cb = vi_sel(xpos,
                         vi_sub(vi_gather(tab, vi_add(rb[v], km)),
                                vi_andv(vi_gather(tab, vi_add(rbu[v], km)), ymask[v])),
                         zero);
    const VI ca = vi_sub(vi_gather(tab, vi_add(rb[v], x)),
                         vi_andv(vi_gather(tab, vi_add(rbu[v], x)), ymask[v]));
    const VI q = vi_sub(ca, cb);
    vi_store(L->q + v * AE_NLV, q);
    vi_store(L->ub + v * AE_NLV, vi_div_hilo(vi_sub(tgt[v], cb), xlo[v], q));
    vi_store(L->px + v * AE_NLV, vi_add(vi_load(L->px + v * AE_NLV), x));
  }
}

/* Cells of a light-grid block: per lane 1 where the cell has its own layout
   (base = ae__lg_layout_offset(num_tiles, slot), and the slot itself in
   slots[] unless slots is NULL), 0 where it uses the classical distribution (base and slot 0).
   Returns bit 0: some lane classical, bit 1: some lane adaptive. */
static int AE_SIMD_FN(grid_lanes)(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                                  size_t i0, size_t cnt, uint32_t *isg, uint32_t *base,
                                  uint32_t *slots) {
  if (!g->committed) {
    memset(isg, 0, sizeof(uint32_t) * AE_NL);
    memset(base, 0, sizeof(uint32_t) * AE_NL);
    if (slots)
      memset(slots, 0, sizeof(uint32_t) * AE_NL);
    return 1;
  }
  if (cs == 1 && cnt == AE_NL) {
    const VI none = vi_set1(AE_LG_NO_SLOT), zero = vi_set1(0), one = vi_set1(1);
    const VI n = vi_set1(g->num_tiles);
    for (int v = 0; v < AE_NL; v += AE_NLV) {
      const VI slot = vi_gather(g->slot, vi_load(cells + i0 + v));
      const MI own = vi_gt(none, slot);
      /* ae__lg_layout_offset (AE_LG_SKEW_CELLS = AE_LG_BLOCK = 16) */
      const VI off =
          vi_add(vi_mullo(slot, n), vi_mullo(vi_srl4(slot), vi_set1(AE_LG_SKEW_ENTRIES)));
      vi_store(isg + v, vi_sel(own, one, zero));
      vi_store(base + v, vi_sel(own, off, zero));
      if (slots)
        vi_store(slots + v, vi_sel(own, slot, zero));
    }
  } else {
    for (size_t k = 0; k < AE_NL; ++k) {
      const uint32_t slot = g->slot[cells[(i0 + (k < cnt ? k : 0)) * cs]];
      isg[k] = slot != AE_LG_NO_SLOT;
      base[k] = isg[k] ? (uint32_t)ae__lg_layout_offset(g->num_tiles, slot) : 0u;
      if (slots)
        slots[k] = isg[k] ? slot : 0u;
    }
  }
  uint32_t some = 0, all = 1;
  for (size_t k = 0; k < AE_NL; ++k) {
    some |= isg[k];
    all &= isg[k];
  }
  return (all ? 0 : 1) | (some ? 2 : 0);
}

static void AE_SIMD_FN(sample_impl)(const ae_sampler *s, const ae_light_grid *g,
                                    const uint32_t *cells, size_t cs, size_t begin, size_t end,
                                    const ae_batch_uniforms *u, const ae_batch_samples *out) {
  const ae__tables *tb = &s->tables;
  const ae_envmap *m = tb->map;
  const size_t us = u->stride ? u->stride : 1;
  const int row_steps = AE_SIMD_FN(steps)((m->height + tb->tile_rows - 1) / tb->tile_rows);
  const int col_steps = AE_SIMD_FN(steps)((m->width + tb->tile_cols - 1) / tb->tile_cols);
  const double W = (double)m->width;
  const double total = (double)tb->tile_total;
  const float *R = m->world_to_map;
  const int rotated = m->rotated;
  const int want_dir = out->dir_x != NULL;
  uint32_t U0[AE_NL], U1[AE_NL], Eh[AE_NL];
  AE_SIMD_FN(lanes) L;
  float dx[AE_NL], dy[AE_NL], dz[AE_NL], pdf[AE_NL], pdfg[AE_NL];
  unsigned safe[AE_NL / AE_DLV];
  uint32_t isg[AE_NL], gbase[AE_NL], gslot[AE_NL], ttot[AE_NL], gt[AE_NL], gr[AE_NL], gw[AE_NL];
  for (size_t i0 = begin; i0 < end; i0 += AE_NL) {
    const size_t cnt = end - i0 < AE_NL ? end - i0 : AE_NL;
    for (size_t k = 0; k < AE_NL; ++k) {
      size_t i = i0 + (k < cnt ? k : 0);
      uint32_t U[2];
      ae__u_pair(u->u0[i * us], u->u1[i * us], U);
      U0[k] = U[0];
      U1[k] = U[1];
      Eh[k] = ae__u_extra(U[1]) << (32u - AE_U_EXTRA_BITS);
    }
    const int any = g ? AE_SIMD_FN(grid_lanes)(g, cells, cs, i0, cnt, isg, gbase, gslot) : 1;
    if ((any & 2) && g->guide) {
      /* the second-level block each lane's guide names, asked for now, so
         that it loads with the first level's line instead of after it. No
         look-ahead into the next block: with the totals read from the
         hints, it measured slower than none (its prefetches compete with
         this block's misses) */
      const uint32_t nb = ae__lg_nblocks(g->num_tiles);
      for (size_t k = 0; k < AE_NL; ++k)
        if (isg[k])
          ae__lg_prefetch_block(g->cdf + gbase[k], nb,
                                g->guide[(size_t)gslot[k] * AE_LG_GUIDE_BINS +
                                         U0[k] / AE_LG_GUIDE_SPAN]);
    }
    if (any & 1)
      AE_SIMD_FN(pick_tiles)(s, U0, Eh, &L);
    for (size_t k = 0; k < AE_NL; ++k)
      ttot[k] = tb->tile_total;
    if (any & 2) {
      AE_SIMD_FN(pick_tiles_grid)(g, gbase, gslot, U0, Eh, gt, gr, gw, ttot);
      for (size_t k = 0; k < AE_NL; ++k)
        if (isg[k]) {
          L.tile[k] = gt[k];
          L.rest[k] = gr[k];
          L.tw[k] = gw[k];
        } else {
          ttot[k] = tb->tile_total;
        }
    }
    AE_SIMD_FN(pick_pixels)(s, row_steps, col_steps, U1, &L);
    for (int c = 0; c < AE_NL; c += AE_DLV) {
      const VD omega = vd_gather(m->row_omega, L.py + c);
      const VD tp = vd_div(vd_from_u32(L.tw + c), (any & 2) ? vd_from_u32(ttot + c) : vd_set1(total));
      const VD pq = vd_div(vd_from_u32(L.q + c), vd_from_u32(L.units + c));
      /* classical: P(t) * (q / Q) / Omega; light grid: P_c(t) * ((q / Q) / Omega) */
      if (any & 1)
        vd_store_f(pdf + c, vd_div(vd_mul(tp, pq), omega));
      if (any & 2)
        vd_store_f(pdfg + c, vd_mul(tp, vd_div(pq, omega)));
      if (!want_dir)
        continue;
      const VD a = vd_mul(vd_add(vd_from_u32(L.ua + c), vd_set1(0.5)), vd_set1(AE_INV_TWO_POW_32));
      const VD b = vd_mul(vd_add(vd_from_u32(L.ub + c), vd_set1(0.5)), vd_set1(AE_INV_TWO_POW_32));
      const VD c0 = vd_gather(m->cos_edge, L.py + c), c1 = vd_gather(m->cos_edge + 1, L.py + c);
      const VD z = vd_sub(c0, vd_mul(a, vd_sub(c0, c1)));
      const VD st = vd_sqrt(vd_max(vd_set1(0.0), vd_mul(vd_sub(vd_set1(1.0), z),
                                                       vd_add(vd_set1(1.0), z))));
      const VD phi = vd_mul(vd_set1(AE_PI),
                            vd_sub(vd_set1(1.0), vd_mul(vd_set1(2.0),
                                                        vd_div(vd_add(vd_from_u32(L.px + c), b),
                                                               vd_set1(W)))));
      VD sn, cn;
      AE_SIMD_FN(sincos)(phi, &sn, &cn);
      const VD d0 = vd_mul(sn, st), d2 = vd_mul(cn, st);
      if (!rotated) {
        vd_store_f(dx + c, d0);
        vd_store_f(dy + c, z);
        vd_store_f(dz + c, d2);
      } else {
        float *o[3] = {dx + c, dy + c, dz + c};
        for (int k = 0; k < 3; ++k)
          vd_store_f(o[k], vd_add(vd_add(vd_mul(vd_set1((double)R[k]), d0),
                                         vd_mul(vd_set1((double)R[3 + k]), z)),
                                  vd_mul(vd_set1((double)R[6 + k]), d2)));
      }
      const VD M = vd_set1(AE_EDGE_MARGIN);
      const VD arc = vd_mul(vd_min(b, vd_sub(vd_set1(1.0), b)),
                            vd_mul(vd_set1(2.0 * AE_PI / W), st));
      const MD ok = md_and(md_and(vd_gt(vd_sub(c0, z), M), vd_gt(vd_sub(z, c1), M)),
                           vd_gt(arc, M));
      safe[c / AE_DLV] = md_bits(ok);
    }
    for (size_t k = 0; k < cnt; ++k) {
      float dir[3] = {0.0f, 0.0f, 0.0f};
      if (want_dir) {
        if ((safe[k / AE_DLV] >> (k % AE_DLV)) & 1u) {
          dir[0] = dx[k];
          dir[1] = dy[k];
          dir[2] = dz[k];
        } else {
          ae__pixel_direction(m, L.px[k], L.py[k], L.ua[k], L.ub[k], dir);
        }
      }
      ae__batch_store(out, i0 + k, dir, (any & 2) && isg[k] ? pdfg[k] : pdf[k], L.tile[k],
                      L.px[k], L.py[k]);
    }
    /* lanes that drew a split tile: their rect and pixel from the scalar
       kernel, continuing from the lane's tile search (the scalar one's) */
    if ((any & 2) && g->split_first)
      for (size_t k = 0; k < cnt; ++k) {
        const ae__lg_split *sp = isg[k] ? ae__lg_find_split(g, gslot[k], L.tile[k]) : NULL;
        if (!sp)
          continue;
        ae_sample smp;
        ae__lg_sample_split_tail(g, sp, L.tile[k], gr[k], U1[k], gw[k], ttot[k], &smp);
        ae__batch_store(out, i0 + k, smp.direction, smp.pdf, smp.tile, smp.pixel_x,
                        smp.pixel_y);
      }
  }
}

static void AE_SIMD_FN(sample_batch)(const ae_sampler *s, size_t begin, size_t end,
                                  const ae_batch_uniforms *u, const ae_batch_samples *out) {
  AE_SIMD_FN(sample_impl)(s, NULL, NULL, 0, begin, end, u, out);
}

static void AE_SIMD_FN(lg_sample_batch)(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                                     size_t begin, size_t end, const ae_batch_uniforms *u,
                                     const ae_batch_samples *out) {
  AE_SIMD_FN(sample_impl)(g->sampler, g, cells, cs ? cs : 1, begin, end, u, out);
}

/* ---- pdf ---- */

/* A pdf block between its two stages: what the direction -> pixel stage
   found (pixel row, tile, the table entries of the pixel and of the one
   above it, the tile's units) and, for the light grid, where the tile's
   cumulative units lie in each lane's cell layout. The first stage also
   prefetches all of those, so that a block's misses are in flight while the
   next block's arithmetic runs. */
typedef struct {
  uint32_t py[AE_NL], tile[AE_NL], units[AE_NL], lx[AE_NL], ly[AE_NL];
  uint32_t base[AE_NL], up[AE_NL];
  /* top: where the lane's total units are, in g->cell_total (the slot)
     where the grid has it, else in g->cdf (the layout's last top entry) */
  uint32_t isg[AE_NL], gbase[AE_NL], pos0[AE_NL], pos1[AE_NL], top[AE_NL];
  uint64_t ok; /* bit k: lane k's vector pixel is the scalar one */
  int any;     /* as grid_lanes returns it */
} AE_SIMD_FN(pdf_block);

_Static_assert(AE_NL <= 64, "pdf_block.ok holds one bit per lane");

/* The array pdf_block.top indexes: the grid's cell totals, or its layouts. */
static const uint32_t *AE_SIMD_FN(grid_tops)(const ae_light_grid *g) {
  return g->cell_total ? g->cell_total : g->cdf;
}

#ifdef AE_SIMD_FLOAT
/* ---- direction -> pixel in float lanes (the classical and the grid's pdf) ---- */

/* atan(num / den) for 0 <= num <= den, den > 0: Cephes' atanf (reduced
   by pi/4 above tan(pi/8)), within 2e-7 rad (NaN where den is 0). */
static inline VF AE_SIMD_FN(atanf01)(VF num, VF den) {
  const MF big = vf_gt(num, vf_mul(vf_set1(0.41421356237f), den));
  const VF xr = vf_div(vf_sel(big, vf_sub(num, den), num), vf_sel(big, vf_add(num, den), den));
  const VF z = vf_mul(xr, xr);
  VF p = vf_fma(z, vf_set1(8.05374449538e-2f), vf_set1(-1.38776856032e-1f));
  p = vf_fma(z, p, vf_set1(1.99777106478e-1f));
  p = vf_fma(z, p, vf_set1(-3.33329491539e-1f));
  const VF a = vf_fma(vf_mul(p, z), xr, xr);
  return vf_add(a, vf_keep(big, vf_set1(0.785398163397f)));
}

/* Whether the float path may map this map's directions: unrotated, sizes
   where the tile arithmetic below is exact in float (tiles x size < 2^22)
   and the margins stay small, a table of at least two entries (the
   zero-tile lanes read entry 1). */
static int AE_SIMD_FN(pdf_float_ok)(const ae_sampler *s) {
  const ae__tables *tb = &s->tables;
  const ae_envmap *m = tb->map;
  return s->batch_pdf_tiles && !m->rotated && m->width <= (1u << 20) && m->height <= (1u << 20) &&
         (uint64_t)m->width * tb->tile_cols < (1u << 22) &&
         (uint64_t)m->height * tb->tile_rows < (1u << 22) && tb->table_entries >= 2;
}

/* The map's constants of pdff_map, as vectors made once per call. */
typedef struct AE_SIMD_FN(pdff_consts) {
  VF mu, mu1, mv, mv1, k, nk, kh, nkh, w, w14, w12, w34, h, h12, wm1, hm1;
  VF tr, trh, tc, tch, inv_w, inv_h, inv_tr, inv_tc, wh, hh;
  VI cols;
} AE_SIMD_FN(pdff_consts);

static inline AE_SIMD_FN(pdff_consts) AE_SIMD_FN(pdff_init)(const ae_sampler *s) {
  AE_SIMD_FN(pdff_consts) c, *k = &c;
  const ae__tables *tb = &s->tables;
  const ae_envmap *m = tb->map;
  const float W = (float)m->width, H = (float)m->height;
  const float TR = (float)tb->tile_rows, TC = (float)tb->tile_cols;
  /* Error bounds (radians, then pixels): atan within 2e-7, its argument
     and hyp within 3 float roundings (under 2e-7 rad more); fu = c W +- a K
     with c W exact adds K's rounding and one of its own (6e-8 W each): fu
     within 1.1e-7 W, fv within 1.7e-7 H. The margins take twice those. */
  const float Mu = 2.2e-7f * W + 0x1p-20f, Mv = 3.4e-7f * H + 0x1p-20f;
  const float K = (float)(W / (2.0 * AE_PI)), KH = (float)(H / AE_PI);
  k->mu = vf_set1(Mu);
  k->mu1 = vf_set1(1.0f - Mu);
  k->mv = vf_set1(Mv);
  k->mv1 = vf_set1(1.0f - Mv);
  k->k = vf_set1(K);
  k->nk = vf_set1(-K);
  k->kh = vf_set1(KH);
  k->nkh = vf_set1(-KH);
  k->w = vf_set1(W);
  k->w14 = vf_set1(0.25f * W);
  k->w12 = vf_set1(0.5f * W);
  k->w34 = vf_set1(0.75f * W);
  k->h = vf_set1(H);
  k->h12 = vf_set1(0.5f * H);
  k->wm1 = vf_set1(W - 1.0f);
  k->hm1 = vf_set1(H - 1.0f);
  k->tr = vf_set1(TR);
  k->trh = vf_set1(TR - 0.5f);
  k->tc = vf_set1(TC);
  k->tch = vf_set1(TC - 0.5f);
  k->inv_w = vf_set1(1.0f / W);
  k->inv_h = vf_set1(1.0f / H);
  k->inv_tr = vf_set1(1.0f / TR);
  k->inv_tc = vf_set1(1.0f / TC);
  k->wh = vf_set1(W + 0.5f);
  k->hh = vf_set1(0.5f);
  k->cols = vi_set1(tb->tile_cols);
  return c;
}

/* Direction -> pixel and tile of one vector in float lanes: the pixel
   (0, 0 where not ok), its tile row and column; ok: lanes whose float
   pixel is the scalar one. */
typedef struct {
  VF px, py, tr, tc;
  MF ok;
} AE_SIMD_FN(pdff_pix);

static inline AE_SIMD_FN(pdff_pix) AE_SIMD_FN(pdff_pixel)(const AE_SIMD_FN(pdff_consts) *k,
                                                          VF x, VF y, VF z) {
  const VF zerof = vf_set1(0.0f);
  const VF ax = vf_abs(x), ay = vf_abs(y), az = vf_abs(z);
  /* no square below overflows there, and one that underflows is too small
     to move hyp (where hyp itself is that small the row margin fails) */
  const VF mx = vf_max(vf_max(ax, ay), az);
  const MF inr = mf_and(vf_gt(mx, vf_set1(0x1p-30f)), vf_lt(mx, vf_set1(0x1p30f)));
  const MF xneg = vf_lt(x, zerof), yneg = vf_lt(y, zerof), zneg = vf_lt(z, zerof);
  /* u = 0.5 - atan2(x, z) / 2 pi as c + s a / 2 pi, a = atan(min / max) of
     |x|, |z|: c in {0, 1/4, 1/2, 3/4, 1}, s = +1 where an odd number of
     (|x| > |z|, z < 0, x < 0) hold */
  const MF swap = vf_gt(ax, az);
  const VF a = AE_SIMD_FN(atanf01)(vf_min(ax, az), vf_max(ax, az));
  const VF cu = vf_sel(swap, vf_sel(xneg, k->w34, k->w14),
                       vf_sel(zneg, vf_keep(xneg, k->w), k->w12));
  const VF su = vf_sel(mf_xor(mf_xor(swap, zneg), xneg), k->k, k->nk);
  const VF fu = vf_fma(a, su, cu);
  /* theta = atan2(hyp, y) as c + s b, c in {0, pi/2, pi}, s = +1 where
     hyp > |y| and y < 0 both hold or neither */
  const VF hyp = vf_sqrt(vf_fma(ax, ax, vf_mul(az, az)));
  const MF tswap = vf_gt(hyp, ay);
  const VF b = AE_SIMD_FN(atanf01)(vf_min(hyp, ay), vf_max(hyp, ay));
  const VF cv = vf_sel(tswap, k->h12, vf_keep(yneg, k->h));
  const VF sv = vf_sel(mf_xor(tswap, yneg), k->nkh, k->kh);
  const VF fv = vf_fma(b, sv, cv);
  const VF fx = vf_floor(fu), fy = vf_floor(fv);
  const VF ru = vf_sub(fu, fx), rv = vf_sub(fv, fy);
  const MF ok = mf_and(mf_and(mf_and(vf_gt(ru, k->mu), vf_lt(ru, k->mu1)),
                              mf_and(vf_gt(rv, k->mv), vf_lt(rv, k->mv1))),
                       inr);
  /* pixel (0, 0) for the scalar path's lanes: valid reads, replaced later */
  const VF px = vf_keep(ok, vf_min(vf_max(fx, zerof), k->wm1));
  const VF py = vf_keep(ok, vf_min(vf_max(fy, zerof), k->hm1));
  /* tile_of: floor(((y + 1) rows - 1) / H) as floor(((y + 1) rows - 1/2) *
     (1 / H)), exact while rows * H < 2^22 (the quotient lies 1 / 2H from
     an integer, the two roundings move it less); the tile's first column
     floor(c W / cols) the same way */
  const VF tr = vf_floor(vf_mul(vf_fma(py, k->tr, k->trh), k->inv_h));
  const VF tc = vf_floor(vf_mul(vf_fma(px, k->tc, k->tch), k->inv_w));
  AE_SIMD_FN(pdff_pix) P = {px, py, tr, tc, ok};
  return P;
}

#endif

struct AE_SIMD_FN(pdff_consts); /* defined where AE_SIMD_FLOAT */

/* Direction -> pixel -> table entries of a block of directions
   [i0, i0 + cnt); lanes past cnt repeat lane 0. fk: the float lanes'
   constants where pdf_float_ok (their ok lanes' pixels are the scalar
   ones), or NULL for the double lanes. */
static void AE_SIMD_FN(pdf_front)(const ae_sampler *s, const ae_light_grid *g,
                                  const uint32_t *cells, size_t cs, size_t i0, size_t cnt,
                                  const ae_batch_directions *d, size_t ds,
                                  const struct AE_SIMD_FN(pdff_consts) *fk,
                                  AE_SIMD_FN(pdf_block) *B) {
  const ae__tables *tb = &s->tables;
  const ae_envmap *m = tb->map;
  const double W = (double)m->width, H = (double)m->height;
  const double TR = (double)tb->tile_rows, TC = (double)tb->tile_cols;
  const float *R = m->world_to_map;
  const int rotated = m->rotated;
  /* whole blocks of packed arrays are read by vector loads */
  const int packed = ds == 1 && cnt == AE_NL;
  double w[3][AE_NL];
  if (!packed && !fk)
    for (size_t k = 0; k < AE_NL; ++k) {
      const size_t i = (i0 + (k < cnt ? k : 0)) * ds;
      w[0][k] = (double)d->x[i];
      w[1][k] = (double)d->y[i];
      w[2][k] = (double)d->z[i];
    }
  uint32_t px[AE_NL];
  uint64_t okm = 0;
#ifdef AE_SIMD_FLOAT
  if (fk)
    for (int v = 0; v < AE_NL; v += AE_NLV) {
      VF x, y, z;
      if (packed) {
        x = vf_load(d->x + i0 + v);
        y = vf_load(d->y + i0 + v);
        z = vf_load(d->z + i0 + v);
      } else {
        float f[3][AE_NLV];
        for (int k = 0; k < AE_NLV; ++k) {
          const size_t i = (i0 + ((size_t)(v + k) < cnt ? (size_t)(v + k) : 0)) * ds;
          f[0][k] = d->x[i];
          f[1][k] = d->y[i];
          f[2][k] = d->z[i];
        }
        x = vf_load(f[0]);
        y = vf_load(f[1]);
        z = vf_load(f[2]);
      }
      const AE_SIMD_FN(pdff_pix) P = AE_SIMD_FN(pdff_pixel)(fk, x, y, z);
      okm |= (uint64_t)mf_bits(P.ok) << v;
      vi_store(px + v, vi_from_vf(P.px));
      vi_store(B->py + v, vi_from_vf(P.py));
      vi_store(B->tile + v, vi_add(vi_mullo(vi_from_vf(P.tr), fk->cols), vi_from_vf(P.tc)));
    }
  else
#endif
  {
    for (int c = 0; c < AE_NL; c += AE_DLV) {
      VD a0, a1, a2;
      if (packed) {
        a0 = vd_load_f(d->x + i0 + c);
        a1 = vd_load_f(d->y + i0 + c);
        a2 = vd_load_f(d->z + i0 + c);
      } else {
        a0 = vd_load(w[0] + c);
        a1 = vd_load(w[1] + c);
        a2 = vd_load(w[2] + c);
      }
      if (rotated) {
        VD b[3];
        for (int k = 0; k < 3; ++k)
          b[k] = vd_add(vd_add(vd_mul(vd_set1((double)R[3 * k]), a0),
                               vd_mul(vd_set1((double)R[3 * k + 1]), a1)),
                        vd_mul(vd_set1((double)R[3 * k + 2]), a2));
        a0 = b[0];
        a1 = b[1];
        a2 = b[2];
      }
      const VD phi = AE_SIMD_FN(atan2)(a0, a2);
      const VD h2 = vd_add(vd_mul(a0, a0), vd_mul(a2, a2));
      const VD hyp = vd_mul(h2, vd_rsqrt(h2)); /* NaN or 0 where h2 is 0 or tiny: scalar path */
      const VD theta = AE_SIMD_FN(atan2)(hyp, a1);
      /* multiplications by the reciprocals: lanes this could move across a
         pixel edge fail the margin test below and take the scalar path */
      const VD uu = vd_sub(vd_set1(0.5), vd_mul(phi, vd_set1(1.0 / (2.0 * AE_PI))));
      const VD vv = vd_mul(theta, vd_set1(1.0 / AE_PI));
      const VD fu = vd_mul(uu, vd_set1(W)), fv = vd_mul(vv, vd_set1(H));
      const VD fx = vd_floor(fu), fy = vd_floor(fv);
      const VD ru = vd_sub(fu, fx), rv = vd_sub(fv, fy);
      const VD lo = vd_set1(AE_PIXEL_MARGIN), hi = vd_set1(1.0 - AE_PIXEL_MARGIN);
      const MD ok = md_and(md_and(md_and(vd_gt(ru, lo), vd_lt(ru, hi)),
                                  md_and(vd_gt(rv, lo), vd_lt(rv, hi))),
                           md_and(vd_gt(hyp, vd_set1(1e-300)), AE_SIMD_FN(in_range)(a0, a1, a2)));
      okm |= (uint64_t)md_bits(ok) << c;
      /* the scalar clamps: x in [0, W) with W -> 0, y in [0, H - 1] */
      VD x = vd_max(fx, vd_set1(0.0));
      x = vd_keep(md_and(ok, vd_lt(x, vd_set1(W))), x);
      VD y = vd_max(fy, vd_set1(0.0));
      y = vd_keep(ok, vd_min(y, vd_set1(H - 1.0)));
      /* tile_of: floor(((y + 1) * rows - 1) / H), the same for columns (all
         products exact) */
      const VD tr = AE_SIMD_FN(idiv)(vd_sub(vd_mul(vd_add(y, vd_set1(1.0)), vd_set1(TR)),
                                            vd_set1(0.5)), 1.0 / H);
      const VD tc = AE_SIMD_FN(idiv)(vd_sub(vd_mul(vd_add(x, vd_set1(1.0)), vd_set1(TC)),
                                            vd_set1(0.5)), 1.0 / W);
      vd_store_u32(px + c, x);
      vd_store_u32(B->py + c, y);
      vd_store_u32(B->tile + c, vd_add(vd_mul(tr, vd_set1(TC)), tc));
    }
  }
  B->ok = okm;
  /* the pixel's entry in its tile's table and the one above it (lanes of a
     tile without a table, and those of rejected lanes, read valid entries
     and are zeroed or replaced later) */
  const uint32_t *t32 = (const uint32_t *)(const void *)tb->tiles;
  const VI TS = vi_set1((uint32_t)(sizeof(ae__tile) / 4)), zero = vi_set1(0), one = vi_set1(1);
  for (int v = 0; v < AE_NL; v += AE_NLV) {
    const VI t = vi_load(B->tile + v), x = vi_load(px + v), y = vi_load(B->py + v);
    const VI ti = vi_mullo(t, TS);
    const VI un = vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, units) / 4))));
    const VI x0 = vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, x0) / 4))));
    const VI y0 = vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, y0) / 4))));
    const VI wv = vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, w) / 4))));
    /* low halves of the 64-bit offsets (tables < 2^31 entries) */
    const VI off = vi_gather(t32, vi_add(ti, vi_set1((uint32_t)(offsetof(ae__tile, offset) / 4))));
    const MI has = vi_gt(un, zero);
    const VI lx = vi_sub(x, x0), ly = vi_sub(y, y0);
    const VI base = vi_sel(has, vi_add(off, vi_add(vi_mullo(ly, wv), lx)), zero);
    vi_store(B->units + v, un);
    vi_store(B->lx + v, lx);
    vi_store(B->ly + v, ly);
    vi_store(B->base + v, base);
    vi_store(B->up + v, vi_sel(vi_and_m(has, vi_gt(ly, zero)), vi_sub(base, wv), base));
  }
  const int any = g ? AE_SIMD_FN(grid_lanes)(g, cells, cs, i0, cnt, B->isg, B->gbase, B->top) : 1;
  B->any = any;
  for (size_t k = 0; k < AE_NL; ++k) {
    __builtin_prefetch(tb->table + B->base[k]);
    __builtin_prefetch(tb->table + B->up[k]);
  }
  if (!(any & 2))
    return;
  /* positions of cum(t), cum(t - 1) and the total in each lane's layout
     (classical lanes: in slot 0's, valid and unused) */
  const uint32_t n = g->num_tiles, nb = ae__lg_nblocks(n);
  const VI BL = vi_set1(AE_LG_BLOCK);
  for (int v = 0; v < AE_NL; v += AE_NLV) {
    const VI t = vi_load(B->tile + v), gb = vi_load(B->gbase + v);
    for (int h = 0; h < 2; ++h) {
      const VI tt = h ? vi_sub(vi_max(t, one), one) : t;
      const VI b = vi_srl4(tt), jj = vi_andv(tt, vi_set1(AE_LG_BLOCK - 1));
      const VI rem = vi_sub(vi_set1(n), vi_mullo(b, BL));
      const VI len = vi_sel(vi_le(rem, BL), rem, BL);
      const MI last = vi_le(vi_sub(len, one), jj);
      const VI pos = vi_sel(last, b, vi_add(vi_add(vi_set1(nb), vi_mullo(b, vi_set1(AE_LG_BLOCK - 1))), jj));
      vi_store((h ? B->pos1 : B->pos0) + v, vi_add(gb, pos));
    }
    if (!g->cell_total)
      vi_store(B->top + v, vi_add(gb, vi_set1(nb - 1)));
  }
  const uint32_t *tops = AE_SIMD_FN(grid_tops)(g);
  for (size_t k = 0; k < AE_NL; ++k)
    if (B->isg[k]) {
      __builtin_prefetch(tops + B->top[k]);
      __builtin_prefetch(g->cdf + B->pos0[k]);
      __builtin_prefetch(g->cdf + B->pos1[k]);
    }
}

/* Table reads and pdfs of a block the first stage prepared; lanes it
   rejected are recomputed by the scalar path. */
static void AE_SIMD_FN(pdf_back)(const ae_sampler *s, const ae_light_grid *g,
                                 const uint32_t *cells, size_t cs, size_t i0, size_t cnt,
                                 const ae_batch_directions *d, size_t ds, float *pdf, size_t ps,
                                 const AE_SIMD_FN(pdf_block) *B) {
  const ae__tables *tb = &s->tables;
  const ae_envmap *m = tb->map;
  const int any = B->any;
  const uint32_t *tab = tb->table;
  const VI zero = vi_set1(0), one = vi_set1(1);
  uint32_t q[AE_NL], units[AE_NL], tw[AE_NL], ttot[AE_NL];
  const uint32_t *tops = (any & 2) ? AE_SIMD_FN(grid_tops)(g) : NULL;
  /* units of each pixel from the four corners of its tile's table, by
     gathers (lanes without a table read entry 0 and are zeroed) */
  for (int v = 0; v < AE_NL; v += AE_NLV) {
    const VI t = vi_load(B->tile + v), un = vi_load(B->units + v);
    const VI base = vi_load(B->base + v), upb = vi_load(B->up + v);
    const MI has = vi_gt(un, zero);
    const MI left = vi_and_m(has, vi_gt(vi_load(B->lx + v), zero));
    const MI up = vi_and_m(has, vi_gt(vi_load(B->ly + v), zero));
    const MI diag = vi_and_m(left, up);
    const VI A = vi_gather(tab, base);
    const VI Bv = vi_sel(left, vi_gather(tab, vi_sel(left, vi_sub(base, one), base)), zero);
    const VI C = vi_sel(up, vi_gather(tab, upb), zero);
    const VI D = vi_sel(diag, vi_gather(tab, vi_sel(diag, vi_sub(upb, one), base)), zero);
    vi_store(q + v, vi_sel(has, vi_add(vi_sub(vi_sub(A, Bv), C), D), zero));
    vi_store(units + v, vi_sel(has, un, one));
    const VI cw = vi_sub(vi_gather(tb->tile_cdf, vi_add(t, one)), vi_gather(tb->tile_cdf, t));
    if (!(any & 2)) {
      vi_store(tw + v, cw);
      continue;
    }
    /* the tile's units in its cell's layout: cum(t) - cum(t - 1) */
    const MI gm = vi_gt(vi_load(B->isg + v), zero);
    const VI below = vi_sel(vi_gt(t, zero), vi_gather(g->cdf, vi_load(B->pos1 + v)), zero);
    vi_store(tw + v, vi_sel(gm, vi_sub(vi_gather(g->cdf, vi_load(B->pos0 + v)), below), cw));
    vi_store(ttot + v, vi_sel(gm, vi_gather(tops, vi_load(B->top + v)), vi_set1(tb->tile_total)));
  }
  float pf[AE_NL], pg[AE_NL];
  for (int c = 0; c < AE_NL; c += AE_DLV) {
    const VD tp = vd_div(vd_from_u32(tw + c), (any & 2) ? vd_from_u32(ttot + c)
                                                        : vd_set1((double)tb->tile_total));
    const VD pq = vd_div(vd_from_u32(q + c), vd_from_u32(units + c));
    const VD omega = vd_gather(m->row_omega, B->py + c);
    if (any & 1)
      vd_store_f(pf + c, vd_div(vd_mul(tp, pq), omega));
    if (any & 2)
      vd_store_f(pg + c, vd_mul(tp, vd_div(pq, omega)));
  }
  if (ps == 1 && cnt == AE_NL) {
    float *o = pdf + i0;
    if (!(any & 2)) {
      memcpy(o, pf, sizeof pf);
    } else if (!(any & 1)) {
      memcpy(o, pg, sizeof pg);
    } else {
      for (int v = 0; v < AE_NL; v += AE_NLV)
        vi_store((uint32_t *)(void *)(o + v),
                 vi_sel(vi_gt(vi_load(B->isg + v), zero),
                        vi_load((const uint32_t *)(const void *)(pg + v)),
                        vi_load((const uint32_t *)(const void *)(pf + v))));
    }
  } else {
    for (size_t k = 0; k < cnt; ++k)
      pdf[(i0 + k) * ps] = (any & 2) && B->isg[k] ? pg[k] : pf[k];
  }
  uint64_t bad = ~B->ok & (cnt >= 64 ? ~(uint64_t)0 : (((uint64_t)1 << cnt) - 1));
  /* lanes in a split tile of their cell: the scalar kernel */
  if ((any & 2) && g->split_first)
    for (size_t k = 0; k < cnt; ++k)
      if (B->isg[k] && ae__lg_find_split(g, g->slot[cells[(i0 + k) * cs]], B->tile[k]))
        bad |= (uint64_t)1 << k;
  while (bad) {
    const size_t k = (size_t)__builtin_ctzll(bad);
    bad &= bad - 1;
    const size_t i = (i0 + k) * ds;
    const float dir[3] = {d->x[i], d->y[i], d->z[i]};
    pdf[(i0 + k) * ps] = g ? ae__lg_pdf_of(g, cells[(i0 + k) * cs], dir) : ae__pdf_of(s, dir);
  }
}

/* Blocks whose first stage runs ahead of their second: one covers the
   misses (two measured no better). */
#define AE_PDF_AHEAD 1

static void AE_SIMD_FN(pdf_impl)(const ae_sampler *s, const ae_light_grid *g,
                                 const uint32_t *cells, size_t cs, size_t begin, size_t end,
                                 const ae_batch_directions *d, float *pdf, size_t pdf_stride) {
  const size_t ds = d->stride ? d->stride : 1, ps = pdf_stride ? pdf_stride : 1;
  AE_SIMD_FN(pdf_block) blk[AE_PDF_AHEAD + 1];
  const struct AE_SIMD_FN(pdff_consts) *fk = NULL;
#ifdef AE_SIMD_FLOAT
  /* the grid's lanes map directions to pixels as the classical float path
     does (the classical pdf comes here only where that path may not) */
  AE_SIMD_FN(pdff_consts) K;
  if (AE_SIMD_FN(pdf_float_ok)(s)) {
    K = AE_SIMD_FN(pdff_init)(s);
    fk = &K;
  }
#endif
  for (size_t step = 0;; ++step) {
    const size_t f0 = begin + step * AE_NL;
    if (f0 < end)
      AE_SIMD_FN(pdf_front)(s, g, cells, cs, f0, end - f0 < AE_NL ? end - f0 : AE_NL, d, ds, fk,
                            &blk[step % (AE_PDF_AHEAD + 1)]);
    if (step < AE_PDF_AHEAD)
      continue;
    const size_t b0 = f0 - (size_t)AE_PDF_AHEAD * AE_NL;
    if (b0 >= end)
      break;
    AE_SIMD_FN(pdf_back)(s, g, cells, cs, b0, end - b0 < AE_NL ? end - b0 : AE_NL, d, ds, pdf,
                         ps, &blk[(step - AE_PDF_AHEAD) % (AE_PDF_AHEAD + 1)]);
  }
}

#ifdef AE_SIMD_FLOAT
/* ---- pdf of the classical sampler, direction -> pixel in float lanes ----

   The pixel comes from float arithmetic with error bounds (below); lanes
   whose position lies within its margin of a pixel edge, and directions
   whose largest component is outside [2^-30, 2^30], take the scalar path,
   so every pixel is the scalar one. The tile and its corner come from exact
   float integer arithmetic, the tile's table offset and P(t) / Q_t from
   one 16-byte record (ae__batch_pdf_tile), and the pdf from products checked
   against the scalar path's rounding (pdff_eval): bit-identical to
   ae__pdf_of. */

/* One vector of directions mapped to its pixel's table entries. */
typedef struct {
  VI a;       /* the pixel's entry (entry 1 in a tile without energy) */
  VI c;       /* the entry above it (a where there is none) */
  MI left;    /* the entries left of a and c lie in the tile */
  MI up;      /* c lies in the tile */
  VI tp;      /* 2 t + 1: P(t) / Q_t's index as a double of the records */
  VI row;     /* the pixel's row */
  unsigned ok; /* bit k: lane k's float pixel is the scalar one */
} AE_SIMD_FN(pdff_lanes);

static inline AE_SIMD_FN(pdff_lanes) AE_SIMD_FN(pdff_map)(const ae_sampler *s,
                                                          const AE_SIMD_FN(pdff_consts) *k,
                                                          VF x, VF y, VF z) {
  const VF zerof = vf_set1(0.0f);
  const AE_SIMD_FN(pdff_pix) P = AE_SIMD_FN(pdff_pixel)(k, x, y, z);
  const VF px = P.px, py = P.py, tr = P.tr, tc = P.tc;
  AE_SIMD_FN(pdff_lanes) L;
  L.ok = mf_bits(P.ok);
  const VF x0 = vf_floor(vf_mul(vf_fma(tc, k->w, k->hh), k->inv_tc));
  const VF x1 = vf_floor(vf_mul(vf_fma(tc, k->w, k->wh), k->inv_tc));
  const VF y0 = vf_floor(vf_mul(vf_fma(tr, k->h, k->hh), k->inv_tr));
  const VF lxf = vf_sub(px, x0), lyf = vf_sub(py, y0);
  const VI tile = vi_add(vi_mullo(vi_from_vf(tr), k->cols), vi_from_vf(tc));
  const VI tw = vi_from_vf(vf_sub(x1, x0));
  const uint32_t *rec = (const uint32_t *)(const void *)s->batch_pdf_tiles;
  const VI t4 = vi_add(tile, tile);
  const VI off = vi_gather(rec, vi_add(t4, t4)), one = vi_set1(1);
  const MI has = vi_gt(vi_set1(AE_PDF_NO_TABLE), off);
  L.left = vi_and_m(has, vi_bits(vf_gt(lxf, zerof)));
  L.up = vi_and_m(has, vi_bits(vf_gt(lyf, zerof)));
  L.a = vi_sel(has, vi_add(off, vi_add(vi_mullo(vi_from_vf(lyf), tw), vi_from_vf(lxf))), one);
  L.c = vi_sel(L.up, vi_sub(L.a, tw), L.a);
  L.tp = vi_add(t4, one);
  L.row = vi_from_vf(py);
  return L;
}

/* The pdfs of one vector of mapped lanes into out[0, AE_NLV); returns the
   lanes whose float may differ from the scalar pdf's (bit k: lane k; the
   others' pdfs are exact, the scalar path's lanes' are junk).

   The scalar pdf is D = ((P(t) * (q / Q)) / Omega in double, then rounded
   to float. This computes D' = (q * fl(P(t) / Q)) * fl(1 / Omega): four
   roundings of 2^-53 against D's three, so D' lies within 7 double ulps of
   D, and both round to the same float unless D' lies within 16 ulps of a
   rounding boundary (the low 29 bits of its significand near 2^28), or
   outside the normal float range: those lanes take the scalar path. A tile
   without energy has P(t) / Q = 0: +0, as the scalar pdf. */
static inline unsigned AE_SIMD_FN(pdff_eval)(const ae_sampler *s,
                                             const AE_SIMD_FN(pdff_lanes) *L, float *out) {
  const uint32_t *tab = s->tables.table;
  const double *ppu = (const double *)(const void *)s->batch_pdf_tiles;
  const VI one = vi_set1(1);
  const MI diag = vi_and_m(L->left, L->up);
  const VI A = vi_gather(tab, L->a);
  const VI Bv = vi_gather_m(tab, vi_sub(L->a, one), L->left);
  const VI C = vi_gather_m(tab, L->c, L->up);
  const VI D = vi_gather_m(tab, vi_sub(L->c, one), diag);
  uint32_t q[AE_NLV], ti[AE_NLV], row[AE_NLV];
  vi_store(q, vi_add(vi_sub(vi_sub(A, Bv), C), D));
  vi_store(ti, L->tp);
  vi_store(row, L->row);
  unsigned unsure = 0;
  for (int c = 0; c < AE_NLV; c += AE_DLV) {
    const VD r = vd_mul(vd_mul(vd_from_u32(q + c), vd_gather(ppu, ti + c)),
                        vd_gather(s->batch_inv_omega, row + c));
    vd_store_f(out + c, r);
    unsure |= md_bits(vd_round_unsure(r)) << c;
  }
  return unsure;
}

/* How pdff_load reads a block's directions: separate packed arrays, xyz
   triples, xyz together at another stride (records), gathers at a constant
   stride, or one lane at a time. */
enum { AE_PDFF_PACKED, AE_PDFF_TRIPLES, AE_PDFF_ROWS, AE_PDFF_STRIDED, AE_PDFF_COPY };

/* Lanes [i0 + c, i0 + c + AE_NLV) of d (cnt of the block's lanes real; the
   others repeat lane 0) as vectors; soff: lane k's offset k * ds. */
static inline void AE_SIMD_FN(pdff_load)(const ae_batch_directions *d, size_t ds, int how,
                                         VI soff, size_t i0, size_t cnt, int c, VF *x, VF *y,
                                         VF *z) {
  if (cnt == AE_NL && how == AE_PDFF_PACKED) {
    *x = vf_load(d->x + i0 + c);
    *y = vf_load(d->y + i0 + c);
    *z = vf_load(d->z + i0 + c);
  } else if (cnt == AE_NL && how == AE_PDFF_TRIPLES) {
    vf_load3(d->x + 3 * (i0 + c), x, y, z);
  } else if (cnt == AE_NL && how == AE_PDFF_ROWS) {
    vf_load3_rows(d->x + (i0 + c) * ds, ds, x, y, z);
  } else if (cnt == AE_NL && how == AE_PDFF_STRIDED) {
    const size_t i = (i0 + c) * ds;
    *x = vf_gather(d->x + i, soff);
    *y = vf_gather(d->y + i, soff);
    *z = vf_gather(d->z + i, soff);
  } else {
    float w[3][AE_NLV];
    for (size_t k = 0; k < AE_NLV; ++k) {
      const size_t j = c + k, i = (i0 + (j < cnt ? j : 0)) * ds;
      w[0][k] = d->x[i];
      w[1][k] = d->y[i];
      w[2][k] = d->z[i];
    }
    *x = vf_load(w[0]);
    *y = vf_load(w[1]);
    *z = vf_load(w[2]);
  }
}

/* Writes block [i0, i0 + cnt)'s pdfs pf, then the scalar path's lanes. */
static inline void AE_SIMD_FN(pdff_store)(const ae_sampler *s, size_t i0, size_t cnt,
                                          const ae_batch_directions *d, size_t ds, float *pdf,
                                          size_t ps, const float *pf, uint64_t okm) {
  if (ps == 1 && cnt == AE_NL)
    memcpy(pdf + i0, pf, sizeof(float) * AE_NL);
  else
    for (size_t k = 0; k < cnt; ++k)
      pdf[(i0 + k) * ps] = pf[k];
  uint64_t bad = ~okm & (cnt >= 64 ? ~(uint64_t)0 : (((uint64_t)1 << cnt) - 1));
  while (bad) {
    const size_t k = (size_t)__builtin_ctzll(bad);
    bad &= bad - 1;
    const size_t i = (i0 + k) * ds;
    const float dir[3] = {d->x[i], d->y[i], d->z[i]};
    pdf[(i0 + k) * ps] = ae__pdf_of(s, dir);
  }
}

/* A block's table lines are prefetched two blocks ahead of their reads:
   faster than reading them at once on every map size measured (1024 to
   4096 wide), even where the whole table fits in the last-level cache;
   one or four blocks ahead measured about the same. */
#define AE_PDFF_AHEAD 2
typedef struct {
  AE_SIMD_FN(pdff_lanes) v[AE_SIMD_VECTORS];
  uint64_t ok;
} AE_SIMD_FN(pdff_block);

static void AE_SIMD_FN(pdf_float)(const ae_sampler *s, size_t begin, size_t end,
                                  const ae_batch_directions *d, float *pdf, size_t pdf_stride) {
  const size_t ds = d->stride ? d->stride : 1, ps = pdf_stride ? pdf_stride : 1;
  /* xyz triples: three vector loads and a shuffle per vector */
  const int xyz = d->y == d->x + 1 && d->z == d->x + 2;
  const int how = ds == 1                         ? AE_PDFF_PACKED
                  : ds == 3 && xyz                ? AE_PDFF_TRIPLES
                  : xyz                           ? AE_PDFF_ROWS
                  : ds <= (1u << 24) / AE_NLV     ? AE_PDFF_STRIDED
                                                  : AE_PDFF_COPY;
  uint32_t lane_off[AE_NLV];
  for (uint32_t k = 0; k < AE_NLV; ++k)
    lane_off[k] = how == AE_PDFF_STRIDED ? k * (uint32_t)ds : 0u;
  const VI soff = vi_load(lane_off);
  const AE_SIMD_FN(pdff_consts) K = AE_SIMD_FN(pdff_init)(s);
  float pf[AE_NL];
  const uint32_t *tab = s->tables.table;
  const size_t ahead = AE_PDFF_AHEAD;
  AE_SIMD_FN(pdff_block) blk[AE_PDFF_AHEAD + 1];
  for (size_t step = 0;; ++step) {
    const size_t f0 = begin + step * AE_NL;
    if (f0 < end) {
      AE_SIMD_FN(pdff_block) *B = &blk[step % (ahead + 1)];
      const size_t cnt = end - f0 < AE_NL ? end - f0 : AE_NL;
      B->ok = 0;
      for (int v = 0; v < AE_SIMD_VECTORS; ++v) {
        VF x, y, z;
        AE_SIMD_FN(pdff_load)(d, ds, how, soff, f0, cnt, v * AE_NLV, &x, &y, &z);
        B->v[v] = AE_SIMD_FN(pdff_map)(s, &K, x, y, z);
        B->ok |= (uint64_t)B->v[v].ok << (v * AE_NLV);
        uint32_t ia[AE_NLV], ic[AE_NLV];
        vi_store(ia, B->v[v].a);
        vi_store(ic, B->v[v].c);
        for (int k = 0; k < AE_NLV; ++k) {
          __builtin_prefetch(tab + ia[k]);
          __builtin_prefetch(tab + ic[k]);
        }
      }
    }
    if (step < ahead)
      continue;
    const size_t b0 = f0 - ahead * AE_NL;
    if (b0 >= end)
      break;
    const AE_SIMD_FN(pdff_block) *B = &blk[(step - ahead) % (ahead + 1)];
    uint64_t unsure = 0;
    for (int v = 0; v < AE_SIMD_VECTORS; ++v)
      unsure |= (uint64_t)AE_SIMD_FN(pdff_eval)(s, &B->v[v], pf + v * AE_NLV) << (v * AE_NLV);
    AE_SIMD_FN(pdff_store)(s, b0, end - b0 < AE_NL ? end - b0 : AE_NL, d, ds, pdf, ps, pf,
                           B->ok & ~unsure);
  }
}
#endif

static void AE_SIMD_FN(pdf_batch)(const ae_sampler *s, size_t begin, size_t end,
                               const ae_batch_directions *d, float *pdf, size_t pdf_stride) {
#ifdef AE_SIMD_FLOAT
  if (AE_SIMD_FN(pdf_float_ok)(s)) {
    AE_SIMD_FN(pdf_float)(s, begin, end, d, pdf, pdf_stride);
    return;
  }
#endif
  AE_SIMD_FN(pdf_impl)(s, NULL, NULL, 0, begin, end, d, pdf, pdf_stride);
}

static void AE_SIMD_FN(lg_pdf_batch)(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                                  size_t begin, size_t end, const ae_batch_directions *d,
                                  float *pdf, size_t pdf_stride) {
  AE_SIMD_FN(pdf_impl)(g->sampler, g, cells, cs ? cs : 1, begin, end, d, pdf, pdf_stride);
}

/* ---- cell lookup ---- */

static void AE_SIMD_FN(lg_cells_batch)(const ae_light_grid *g, int points, size_t begin, size_t end,
                                    const ae_batch_directions *p, uint32_t *cells, size_t cs) {
  const size_t ps = p->stride ? p->stride : 1;
  cs = cs ? cs : 1;
  const double CX = (double)g->cells_x, CY = (double)g->cells_y;
  const double cam[3] = {(double)g->cfg.camera_position[0], (double)g->cfg.camera_position[1],
                         (double)g->cfg.camera_position[2]};
  const int rotated = points && g->rotated;
  double w0[AE_NL], w1[AE_NL], w2[AE_NL];
  uint32_t cx[AE_NL], cy[AE_NL];
  unsigned okb[AE_NL / AE_DLV];
  for (size_t i0 = begin; i0 < end; i0 += AE_NL) {
    const size_t cnt = end - i0 < AE_NL ? end - i0 : AE_NL;
    for (size_t k = 0; k < AE_NL; ++k) {
      size_t i = (i0 + (k < cnt ? k : 0)) * ps;
      w0[k] = (double)p->x[i];
      w1[k] = (double)p->y[i];
      w2[k] = (double)p->z[i];
    }
    for (int c = 0; c < AE_NL; c += AE_DLV) {
      VD a0 = vd_load(w0 + c), a1 = vd_load(w1 + c), a2 = vd_load(w2 + c);
      if (points) {
        a0 = vd_sub(a0, vd_set1(cam[0]));
        a1 = vd_sub(a1, vd_set1(cam[1]));
        a2 = vd_sub(a2, vd_set1(cam[2]));
      }
      if (rotated) {
        VD b[3];
        for (int k = 0; k < 3; ++k)
          b[k] = vd_add(vd_add(vd_mul(vd_set1(g->w2c[3 * k]), a0),
                               vd_mul(vd_set1(g->w2c[3 * k + 1]), a1)),
                        vd_mul(vd_set1(g->w2c[3 * k + 2]), a2));
        a0 = b[0];
        a1 = b[1];
        a2 = b[2];
      }
      const VD phi = AE_SIMD_FN(atan2)(a0, a2);
      const VD h2 = vd_add(vd_mul(a0, a0), vd_mul(a2, a2));
      const VD hyp = vd_mul(h2, vd_rsqrt(h2)); /* NaN or 0 where h2 is 0 or tiny: scalar path */
      const VD theta = AE_SIMD_FN(atan2)(hyp, a1);
      const VD uu = vd_sub(vd_set1(0.5), vd_mul(phi, vd_set1(1.0 / (2.0 * AE_PI))));
      const VD vv = vd_mul(theta, vd_set1(1.0 / AE_PI));
      const VD fu = vd_mul(uu, vd_set1(CX)), fv = vd_mul(vv, vd_set1(CY));
      const VD fx = vd_floor(fu), fy = vd_floor(fv);
      const VD ru = vd_sub(fu, fx), rv = vd_sub(fv, fy);
      const VD lo = vd_set1(AE_PIXEL_MARGIN), hi = vd_set1(1.0 - AE_PIXEL_MARGIN);
      /* hyp > 0 also sends the camera position itself (all zero) to the scalar path */
      const MD ok = md_and(md_and(md_and(vd_gt(ru, lo), vd_lt(ru, hi)),
                                  md_and(vd_gt(rv, lo), vd_lt(rv, hi))),
                           md_and(vd_gt(hyp, vd_set1(1e-300)), AE_SIMD_FN(in_range)(a0, a1, a2)));
      okb[c / AE_DLV] = md_bits(ok);
      VD x = vd_max(fx, vd_set1(0.0));
      x = vd_sel(vd_lt(x, vd_set1(CX)), x, vd_set1(0.0));
      VD y = vd_max(fy, vd_set1(0.0));
      y = vd_min(y, vd_set1(CY - 1.0));
      vd_store_u32(cx + c, vd_sel(ok, x, vd_set1(0.0)));
      vd_store_u32(cy + c, vd_sel(ok, y, vd_set1(0.0)));
    }
    for (size_t k = 0; k < cnt; ++k) {
      uint32_t cell;
      if ((okb[k / AE_DLV] >> (k % AE_DLV)) & 1u) {
        cell = cy[k] * g->cells_x + cx[k];
      } else if (points) {
        const float pt[3] = {(float)w0[k], (float)w1[k], (float)w2[k]};
        cell = ae__lg_cell_of_world_point(g, pt);
      } else {
        const double dd[3] = {w0[k], w1[k], w2[k]};
        cell = ae__lg_cell_of_camera_dir(g, dd);
      }
      cells[(i0 + k) * cs] = cell;
    }
  }
}

/* ---- argument check ---- */

#ifdef AE_SIMD_FLOAT
/* ae__dirs_ok_scalar a vector at a time (vector loads for separate arrays,
   xyz triples and records, gathers at other strides): any component with all exponent bits set (inf, NaN), or all
   three +-0. */
static int AE_SIMD_FN(dirs_ok)(const ae_batch_directions *d, size_t count) {
  const size_t ds = d->stride ? d->stride : 1;
  const int xyz = d->y == d->x + 1 && d->z == d->x + 2, aos = ds == 3 && xyz;
  if (ds > (1u << 24) / AE_NLV && !xyz)
    return ae__dirs_ok_scalar(d, count);
  uint32_t lane_off[AE_NLV];
  for (uint32_t k = 0; k < AE_NLV; ++k)
    lane_off[k] = k * (uint32_t)ds;
  const VI soff = vi_load(lane_off);
  const VI E = vi_set1(0x7F800000u), MAG = vi_set1(0x7FFFFFFFu), zero = vi_set1(0);
  VI bad = zero;
  size_t i = 0;
  for (; i + AE_NLV <= count; i += AE_NLV) {
    VF x, y, z;
    if (aos) {
      vf_load3(d->x + 3 * i, &x, &y, &z);
    } else if (ds == 1) {
      x = vf_load(d->x + i);
      y = vf_load(d->y + i);
      z = vf_load(d->z + i);
    } else if (xyz) {
      vf_load3_rows(d->x + i * ds, ds, &x, &y, &z);
    } else {
      x = vf_gather(d->x + i * ds, soff);
      y = vf_gather(d->y + i * ds, soff);
      z = vf_gather(d->z + i * ds, soff);
    }
    const VI bx = vi_bits(x), by = vi_bits(y), bz = vi_bits(z);
    bad = vi_or(bad, vi_or(vi_or(vi_eq(vi_andv(bx, E), E), vi_eq(vi_andv(by, E), E)),
                           vi_or(vi_eq(vi_andv(bz, E), E),
                                 vi_eq(vi_andv(vi_or(vi_or(bx, by), bz), MAG), zero))));
  }
  if (mi_any(bad))
    return 0;
  const ae_batch_directions rest = {d->x + i * ds, d->y + i * ds, d->z + i * ds, ds};
  return ae__dirs_ok_scalar(&rest, count - i);
}
#endif

const ae__batch_kernels AE_SIMD_FN(ae__batch_kernels) = {
    AE_SIMD_FN(sample_batch), AE_SIMD_FN(pdf_batch), AE_SIMD_FN(lg_sample_batch),
    AE_SIMD_FN(lg_pdf_batch), AE_SIMD_FN(lg_cells_batch),
#ifdef AE_SIMD_FLOAT
    AE_SIMD_FN(dirs_ok)
#else
    ae__dirs_ok_scalar
#endif
};

#undef AE_PDF_AHEAD
#undef AE_PDFF_AHEAD
#undef AE_NL
