/* The SAT build's per-pixel loops (sat_kernels.h) written once against
   64-bit-lane primitives that sat_avx2.c / sat_avx512.c define
   before including this file (no include guard: not a header of its own).

   Required: AE_SAT_FN(name); AE_QLV lanes; VQ (u64), MQ (its mask), VD (double)
   with vq_load vq_store vq_set1 vq_add vq_sub vq_and vq_or vq_srl vq_sll
   vq_mul32 vq_gt_s vq_sel vq_and_m vq_eq_m vq_scan (inclusive prefix sum)
   vq_bcast_last vq_last mq_and mq_any mq_from_md vq_as_d vd_as_q vq_hsum
   vd_set1 vd_add vd_sub vd_mul vd_max vd_hmax vd_floor vd_gt vd_load_f32
   vd_load_rgb; VS (AE_QLV lanes of u32) with vs_from_q vs_add vs_load
   vs_store.

   Same IEEE operations as the scalar loops (no FMA), exact integers. */

/* ae__to_fixed lane by lane: r + [r = 0] where v > 0, else 0 (r < 2^41). */
static inline __attribute__((always_inline)) VQ AE_SAT_FN(to_fixed)(VD v, VD S, VD BIG, VD ZERO,
                                                                     VQ BIGBITS, VQ zq) {
  const VQ r = vq_sub(vd_as_q(vd_add(vd_mul(v, S), BIG)), BIGBITS);
  return vq_and_m(mq_from_md(vd_gt(v, ZERO)), vq_sub(r, vq_eq_m(r, zq)));
}

/* One vector of weights out: their bits, or (pack) their fixed point at S
   with its sum and smallest positive value (as r - 1, 0 - 1 taken as
   2^63 - 1: signed compares are exact, r < 2^41). */
#define AE_SAT_EMIT(o, v)                                                        \
  do {                                                                           \
    if (pack) {                                                                  \
      const VQ r_ = AE_SAT_FN(to_fixed)(v, S, BIG, ZERO, BIGBITS, zq);           \
      vq_store(o, r_);                                                           \
      tot = vq_add(tot, r_);                                                     \
      const VQ rm_ = vq_and(vq_sub(r_, one), ABS);                               \
      lo = vq_sel(vq_gt_s(lo, rm_), rm_, lo);                                    \
    } else {                                                                     \
      vq_store(o, vd_as_q(v));                                                   \
    }                                                                            \
  } while (0)

static inline __attribute__((always_inline)) double AE_SAT_FN(weights_body)(
    const float *px, uint32_t w, uint32_t channels, const double coeff[3], double omega,
    uint64_t *row, double max, int pack, double scale, uint64_t *total, uint64_t *min_positive) {
  const VD om = vd_set1(omega);
  const VD S = vd_set1(scale), BIG = vd_set1(0x1p52), ZERO = vd_set1(0.0);
  const VQ BIGBITS = vq_set1(0x4330000000000000ull), zq = vq_set1(0), one = vq_set1(1),
           ABS = vq_set1(0x7FFFFFFFFFFFFFFFull);
  VQ tot = zq, lo = ABS;
  VD vmax = vd_set1(max);
  uint32_t x = 0;
  if (channels == 1) {
    for (; x + AE_QLV <= w; x += AE_QLV) {
      const VD v = vd_mul(vd_load_f32(px + x), om);
      AE_SAT_EMIT(row + x, v);
      vmax = vd_max(vmax, v);
    }
  } else {
    const VD c0 = vd_set1(coeff[0]), c1 = vd_set1(coeff[1]), c2 = vd_set1(coeff[2]);
    const float *p = px;
    uint64_t *o = row;
#ifdef AE_SAT_RGB_PAIRS
    /* two vectors of pixels from one set of loads and shuffles */
    for (; x + 2 * AE_QLV <= w; x += 2 * AE_QLV, p += 6 * AE_QLV, o += 2 * AE_QLV) {
      VD R0, G0, B0, R1, G1, B1;
      vd_load_rgb_pair(p, &R0, &G0, &B0, &R1, &G1, &B1);
      const VD v0 = vd_mul(vd_add(vd_add(vd_mul(c0, R0), vd_mul(c1, G0)), vd_mul(c2, B0)), om);
      const VD v1 = vd_mul(vd_add(vd_add(vd_mul(c0, R1), vd_mul(c1, G1)), vd_mul(c2, B1)), om);
      AE_SAT_EMIT(o, v0);
      AE_SAT_EMIT(o + AE_QLV, v1);
      vmax = vd_max(vmax, vd_max(v0, v1));
    }
#endif
    for (; x + AE_QLV <= w; x += AE_QLV, p += 3 * AE_QLV, o += AE_QLV) {
      VD R, G, B;
      vd_load_rgb(p, &R, &G, &B);
      const VD v = vd_mul(vd_add(vd_add(vd_mul(c0, R), vd_mul(c1, G)), vd_mul(c2, B)), om);
      AE_SAT_EMIT(o, v);
      vmax = vd_max(vmax, v);
    }
  }
  max = vd_hmax(vmax);
  uint64_t t = 0, m = UINT64_MAX;
  if (pack) {
    uint64_t lanes[AE_QLV];
    t = vq_hsum(tot);
    vq_store(lanes, lo);
    m = *min_positive;
    for (uint32_t i = 0; i < AE_QLV; ++i)
      m = lanes[i] != 0x7FFFFFFFFFFFFFFFull && lanes[i] + 1 < m ? lanes[i] + 1 : m;
  }
  for (; x < w; ++x) {
    double v = channels == 1 ? (double)px[x] * omega
                             : ae__importance3(coeff, px + (size_t)x * 3) * omega;
    max = v > max ? v : max;
    if (pack) {
      const uint64_t r = ae__to_fixed_row(v, scale);
      row[x] = r;
      t += r;
      m = r != 0 && r < m ? r : m;
    } else {
      memcpy(&row[x], &v, sizeof v);
    }
  }
  if (pack) {
    *total += t;
    *min_positive = m;
  }
  return max;
}
#undef AE_SAT_EMIT

static double AE_SAT_FN(weights_row)(const float *px, uint32_t w, uint32_t channels,
                                     const double coeff[3], double omega, uint64_t *row,
                                     double max) {
  return AE_SAT_FN(weights_body)(px, w, channels, coeff, omega, row, max, 0, 1.0, NULL, NULL);
}

static double AE_SAT_FN(weights_fixed_row)(const float *px, uint32_t w, uint32_t channels,
                                           const double coeff[3], double omega, double scale,
                                           uint64_t *row, double max, uint64_t *total,
                                           uint64_t *min_positive) {
  return AE_SAT_FN(weights_body)(px, w, channels, coeff, omega, row, max, 1, scale, total,
                                 min_positive);
}

static uint64_t AE_SAT_FN(small_sum)(const uint64_t *f, uint32_t n, uint64_t small,
                                     uint32_t *count) {
  const VQ zq = vq_set1(0), one = vq_set1(1), SMALL = vq_set1(small); /* <= 2^41 */
  VQ cnt = zq, sum = zq;
  uint32_t k = 0;
  for (; k + AE_QLV <= n; k += AE_QLV) {
    const VQ r = vq_load(f + k);
    const MQ m = mq_and(vq_gt_s(SMALL, r), vq_gt_s(r, zq));
    cnt = vq_add(cnt, vq_and_m(m, one));
    sum = vq_add(sum, vq_and_m(m, r));
  }
  uint64_t s = vq_hsum(sum);
  uint32_t c = (uint32_t)vq_hsum(cnt);
  for (; k < n; ++k) {
    const int flag = f[k] != 0 && f[k] < small;
    c += (uint32_t)flag;
    s += flag ? f[k] : 0;
  }
  *count = c;
  return s;
}

/* The cumulative rule (quantize.h) over a whole tile, AE_QLV pixels at a
   time: S and P by one in-vector scan of the packed entries (the partial
   sums of f stay below 2^48, the counts land above), then floor(S B / F)
   from a double estimate within 2^-18 of S B / F (S B / F < 2^32; three
   roundings of S, B / F and the product): its floor where the
   estimate is at least 2^-16 from an integer, else the exact floor step.
   Either way the floors are exact, so the integers are the scalar loop's. */
static inline __attribute__((always_inline)) void AE_SAT_FN(cum_rows)(
    const uint64_t *g, uint32_t w, uint32_t h, const ae__cum_rule *cr, uint64_t small,
    uint32_t *q, uint32_t *rows, ae__cum_state *st, int first, int flags) {
  const VD R = vd_set1(cr->ratio), BIG = vd_set1(0x1p52), HALF = vd_set1(0.5),
           NEAR = vd_set1(0.5 - 0x1p-16);
  const VQ BIGBITS = vq_set1(0x4330000000000000ull), zq = vq_set1(0), one = vq_set1(1),
           BUD = vq_set1(cr->budget), TLO = vq_set1(cr->total & 0xFFFFFFFFull),
           THI = vq_set1(cr->total >> 32), TOTM1 = vq_set1(cr->total - 1),
           LOW = vq_set1(AE_CUM_SMALL - 1), ABS = vq_set1(0x7FFFFFFFFFFFFFFFull);
  const VQ FLAG = vq_set1(AE_CUM_SMALL), SMALL = vq_set1(small); /* <= 2^41 */
  uint64_t sum = st->sum;
  uint32_t flagged = st->small, units = st->units;
  for (uint32_t y = 0; y < h; ++y) {
    const uint64_t *gr = g + (size_t)y * w;
    uint32_t *out = q + (size_t)y * w;
    const uint32_t *above = first && y == 0 ? NULL : out - w;
    const uint32_t start = units;
    /* lanes of P - start and C - start (wrapping): the row's entries directly */
    VQ Pb = vq_set1((uint64_t)flagged - start), Cv = vq_set1(0);
    uint32_t x = 0;
    while (x + AE_QLV <= w) {
      /* S = base + O: O, the sum since the chunk's start, below 2^52 (at most
         2048 pixels of f <= 2^40), so exact as a double; base rounded once */
      const uint64_t base = sum;
      const VD BASE = vd_set1((double)(int64_t)base);
      const VQ BASEQ = vq_set1(base);
      const uint32_t end = w - x > 2048 ? x + 2048 : w;
      VQ Ob = zq, Ov = zq;
      for (; x + AE_QLV <= end; x += AE_QLV) {
        /* the packed entries (sat_kernels.h); flags: a constant, as first */
        VQ r = vq_load(gr + x);
        if (flags)
          r = vq_sel(mq_and(vq_gt_s(SMALL, r), vq_gt_s(r, zq)), FLAG, r);
        const VQ sc = vq_scan(r);
        /* without small weights the entries are below 2^41 and P stays */
        Ov = vq_add(flags ? vq_and(sc, LOW) : sc, Ob);
        const VQ Pv = flags ? vq_add(vq_srl(sc, 48), Pb) : Pb;
        const VD xd = vd_mul(vd_add(vd_sub(vq_as_d(vq_or(Ov, BIGBITS)), BIG), BASE), R);
        const VD fl = vd_floor(xd);
        VQ e = vq_sub(vd_as_q(vd_add(fl, BIG)), BIGBITS); /* < 2^32 */
        const VD off = vq_as_d(vq_and(vd_as_q(vd_sub(vd_sub(xd, fl), HALF)), ABS));
        if (mq_any(mq_from_md(vd_gt(off, NEAR)))) {
          /* S B - e F modulo 2^64 (S < 2^62, B and e < 2^32), within (-F, 2F) */
          const VQ Sv = vq_add(Ov, BASEQ);
          const VQ p1 = vq_add(vq_mul32(Sv, BUD), vq_sll(vq_mul32(vq_srl(Sv, 32), BUD), 32));
          const VQ p2 = vq_add(vq_mul32(e, TLO), vq_sll(vq_mul32(e, THI), 32));
          const VQ rem = vq_sub(p1, p2);
          e = vq_sel(vq_gt_s(zq, rem), vq_sub(e, one),
                     vq_sel(vq_gt_s(rem, TOTM1), vq_add(e, one), e));
        }
        Cv = vq_add(e, Pv);
        VS o = vs_from_q(Cv);
        if (!first || y) /* a constant test: cum_rows is inlined with first 0 or 1 */
          o = vs_add(o, vs_load(above + x));
        vs_store(out + x, o);
        Ob = vq_bcast_last(Ov);
        if (flags)
          Pb = vq_bcast_last(Pv);
      }
      sum = base + vq_last(Ov);
    }
    if (x) {
      flagged = (uint32_t)vq_last(Pb) + start;
      units = (uint32_t)vq_last(Cv) + start;
    }
    for (; x < w; ++x) {
      const uint64_t e = ae__cum_entry(gr[x], small);
      sum += e & (AE_CUM_SMALL - 1);
      flagged += (uint32_t)(e >> 48);
      units = ae__cum_units(cr, sum, flagged);
      out[x] = units - start + (above ? above[x] : 0u);
    }
    rows[y] = out[w - 1];
  }
  st->sum = sum;
  st->small = flagged;
  st->units = units;
}

static void AE_SAT_FN(cum_tile)(const uint64_t *g, uint32_t w, uint32_t h,
                                const ae__cum_rule *cr, uint64_t small, uint32_t *q,
                                uint32_t *rows, ae__cum_state *st) {
  /* the first row has nothing above it: on its own, so that the loop over
     the others has no test of it */
  if (small) {
    AE_SAT_FN(cum_rows)(g, w, 1, cr, small, q, rows, st, 1, 1);
    if (h > 1)
      AE_SAT_FN(cum_rows)(g + w, w, h - 1, cr, small, q + w, rows + 1, st, 0, 1);
  } else {
    AE_SAT_FN(cum_rows)(g, w, 1, cr, 0, q, rows, st, 1, 0);
    if (h > 1)
      AE_SAT_FN(cum_rows)(g + w, w, h - 1, cr, 0, q + w, rows + 1, st, 0, 0);
  }
}

const ae__sat_kernels AE_SAT_FN(ae__sat_kernels) = {
    AE_SAT_FN(weights_row), AE_SAT_FN(weights_fixed_row), AE_SAT_FN(small_sum),
    AE_SAT_FN(cum_tile)};
