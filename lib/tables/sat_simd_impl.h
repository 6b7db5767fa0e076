/* The SAT build's per-pixel loops (sat_kernels.h) written once against
   64-bit-lane primitives that sat_avx2.c / sat_avx512.c define
   before including this file (no include guard: not a header of its own).

   Required: AE_SAT_FN(name); AE_QLV lanes; VQ (u64), MQ (its mask), VD (double)
   with vq_load vq_store vq_set1 vq_add vq_sub vq_and vq_or vq_srl vq_sll
   vq_mul32 vq_gt_s vq_eq vq_sel vq_add_masked mq_and mq_andnot mq_any
   mq_from_md vq_as_d vd_as_q vq_load_u32 vq_store_lo32 vq_hsum vd_set1
   vd_add vd_sub vd_mul vd_max vd_hmax vd_floor vd_gt vd_load_f32 vd_load_rgb;
   VS (AE_QLV lanes of u32) with vs_from_q vs_scan (inclusive prefix sum) vs_add
   vs_set1 vs_last vs_load vs_store.

   Same IEEE operations as the scalar loops (no FMA), exact integers. */

static double AE_SAT_FN(weights_row)(const float *px, uint32_t w, uint32_t channels,
                                     const double coeff[3], double omega, uint64_t *row,
                                     double max) {
  const VD om = vd_set1(omega);
  VD vmax = vd_set1(max);
  uint32_t x = 0;
  if (channels == 1) {
    for (; x + AE_QLV <= w; x += AE_QLV) {
      const VD v = vd_mul(vd_load_f32(px + x), om);
      vq_store(row + x, vd_as_q(v));
      vmax = vd_max(vmax, v);
    }
  } else {
    const VD c0 = vd_set1(coeff[0]), c1 = vd_set1(coeff[1]), c2 = vd_set1(coeff[2]);
    for (; x + AE_QLV <= w; x += AE_QLV) {
      VD R, G, B;
      vd_load_rgb(px + (size_t)x * 3, &R, &G, &B);
      const VD v = vd_mul(vd_add(vd_add(vd_mul(c0, R), vd_mul(c1, G)), vd_mul(c2, B)), om);
      vq_store(row + x, vd_as_q(v));
      vmax = vd_max(vmax, v);
    }
  }
  max = vd_hmax(vmax);
  for (; x < w; ++x) {
    double v = channels == 1 ? (double)px[x] * omega
                             : ae__importance3(coeff, px + (size_t)x * 3) * omega;
    memcpy(&row[x], &v, sizeof v);
    max = v > max ? v : max;
  }
  return max;
}

/* (v * scale + 2^52) holds round(v * scale) in its low mantissa bits;
   0 stays 0, other values at least 1: ae__to_fixed, lane by lane. */
static inline VQ AE_SAT_FN(to_fixed)(VD v, VD S) {
  const VD BIG = vd_set1(0x1p52), ZERO = vd_set1(0.0);
  const VQ BIGBITS = vq_set1(0x4330000000000000ull), one = vq_set1(1), zq = vq_set1(0);
  VQ r = vq_sub(vd_as_q(vd_add(vd_mul(v, S), BIG)), BIGBITS);
  r = vq_sel(vq_eq(r, zq), one, r);
  return vq_sel(mq_from_md(vd_gt(v, ZERO)), r, zq);
}

static uint64_t AE_SAT_FN(fixed_sum)(const uint64_t *f, uint32_t n, double scale,
                                     uint32_t *positive) {
  const VD S = vd_set1(scale);
  const VQ one = vq_set1(1), zq = vq_set1(0);
  VQ tot = zq, pos = zq;
  uint32_t k = 0;
  for (; k + AE_QLV <= n; k += AE_QLV) {
    const VQ r = AE_SAT_FN(to_fixed)(vq_as_d(vq_load(f + k)), S);
    tot = vq_add(tot, r);
    pos = vq_add_masked(pos, vq_gt_s(r, zq), one);
  }
  uint64_t total = vq_hsum(tot);
  uint32_t count = (uint32_t)vq_hsum(pos);
  for (; k < n; ++k) {
    double v;
    memcpy(&v, &f[k], sizeof v);
    const uint64_t r = ae__to_fixed(v, scale);
    total += r;
    count += r != 0;
  }
  *positive = count;
  return total;
}

/* convert: f holds double weights to turn into fixed point (with S) first;
   always inlined with a constant flag, so each variant has no test inside. */
static inline __attribute__((always_inline)) uint64_t AE_SAT_FN(floor_loop_conv)(
    uint64_t *f, uint32_t n, uint64_t total, uint64_t budget, double ratio, double scale,
    int convert, int shift, uint32_t *q, uint32_t *hist) {
  /* ae__floor_step, lane by lane (the estimate by the 2^52 trick) */
  const VD R = vd_set1(ratio), BIG = vd_set1(0x1p52);
  const VQ BIGBITS = vq_set1(0x4330000000000000ull), TOT = vq_set1(total),
           TOTM1 = vq_set1(total - 1), BUD = vq_set1(budget), one = vq_set1(1),
           zq = vq_set1(0), THI = vq_set1(total >> 32);
  uint32_t h2[4096];
  memset(h2, 0, sizeof h2);
  VQ floors = zq;
  uint32_t k = 0;
  const VD S = vd_set1(scale);
  for (; k + AE_QLV <= n; k += AE_QLV) {
    const VQ fk = convert ? AE_SAT_FN(to_fixed)(vq_as_d(vq_load(f + k)), S)
                          : vq_load(f + k); /* < 2^41 */
    const VD fd = vd_sub(vq_as_d(vq_or(fk, BIGBITS)), BIG);
    VQ qk = vq_sub(vd_as_q(vd_add(vd_floor(vd_mul(fd, R)), BIG)), BIGBITS);
    /* f * budget and qk * total modulo 2^64 from 32 x 32 -> 64 products */
    const VQ p1 = vq_add(vq_mul32(fk, BUD), vq_sll(vq_mul32(vq_srl(fk, 32), BUD), 32));
    const VQ p2 = vq_add(vq_mul32(qk, TOT),
                         vq_sll(vq_add(vq_mul32(qk, THI), vq_mul32(vq_srl(qk, 32), TOT)), 32));
    VQ rem = vq_sub(p1, p2);
    const MQ neg = vq_gt_s(zq, rem), over = vq_gt_s(rem, TOTM1);
    qk = vq_sel(neg, vq_sub(qk, one), vq_sel(over, vq_add(qk, one), qk));
    rem = vq_sel(neg, vq_add(rem, TOT), vq_sel(over, vq_sub(rem, TOT), rem));
    vq_store_lo32(q + k, qk);
    vq_store(f + k, rem);
    floors = vq_add(floors, qk);
#ifdef AE_SAT_FUSED_HIST
    /* the histogram here, while the remainders are in registers (large
       tiles: one pass less over a scratch that does not fit the L2) */
    uint64_t dg[AE_QLV];
    vq_store(dg, vq_srl_var(rem, shift));
    for (uint32_t j = 0; j < AE_QLV; j += 2) {
      ++hist[dg[j] & 4095u];
      ++h2[dg[j + 1] & 4095u];
    }
#endif
  }
  uint64_t fl = vq_hsum(floors);
  const uint32_t vec_end = k;
  for (; k < n; ++k) {
    if (convert) {
      double w;
      memcpy(&w, &f[k], sizeof w);
      f[k] = ae__to_fixed(w, scale);
    }
    uint64_t rem;
    const uint64_t qk = ae__floor_step(f[k], budget, total, ratio, &rem);
    q[k] = (uint32_t)qk;
    f[k] = rem;
    fl += qk;
  }
  /* the histogram of the remainders' top digit, in two halves so that runs
     of equal remainders do not serialize on one counter */
#ifdef AE_SAT_FUSED_HIST
  for (k = vec_end; k < n; ++k)
    ++hist[(f[k] >> shift) & 4095u];
  k = n;
#else
  (void)vec_end;
  k = 0;
#endif
  for (; k + 2 <= n; k += 2) {
    ++hist[(f[k] >> shift) & 4095u];
    ++h2[(f[k + 1] >> shift) & 4095u];
  }
  if (k < n)
    ++hist[(f[k] >> shift) & 4095u];
  for (uint32_t d = 0; d < 4096; ++d)
    hist[d] += h2[d];
  return fl;
}

static uint64_t AE_SAT_FN(floor_loop)(uint64_t *f, uint32_t n, uint64_t total, uint64_t budget,
                                      double ratio, double scale, int shift, uint32_t *q,
                                      uint32_t *hist) {
  if (scale > 0.0)
    return AE_SAT_FN(floor_loop_conv)(f, n, total, budget, ratio, scale, 1, shift, q, hist);
  return AE_SAT_FN(floor_loop_conv)(f, n, total, budget, ratio, 1.0, 0, shift, q, hist);
}

static uint32_t AE_SAT_FN(adjust_scan_row)(uint32_t *q, const uint64_t *rem,
                                           const uint32_t *above, uint32_t w,
                                           ae__quant_adjust *a) {
  const VQ zq = vq_set1(0), one = vq_set1(1);
  const VQ THR = vq_set1(a->active ? a->threshold : 0);
  uint32_t run = 0, x = 0;
  for (; x + AE_QLV <= w; x += AE_QLV) {
    const VQ r = vq_load(rem + x);
    VQ qv = vq_load_u32(q + x);
    if (a->active) {
      /* remainders < total <= 2^62: signed compares are exact */
      if (a->need_eq && mq_any(vq_eq(r, THR))) {
        for (uint32_t j = 0; j < AE_QLV; ++j)
          q[x + j] = ae__quantize_adjust(a, q[x + j], rem[x + j]);
        qv = vq_load_u32(q + x);
      } else {
        qv = vq_add_masked(qv, vq_gt_s(r, THR), one);
        qv = vq_sel(mq_andnot(vq_eq(r, zq), vq_eq(qv, zq)), one, qv);
      }
    } else {
      qv = vq_sel(mq_andnot(vq_eq(r, zq), vq_eq(qv, zq)), one, qv);
    }
    VS sum = vs_add(vs_scan(vs_from_q(qv)), vs_set1(run));
    run = vs_last(sum);
    if (above)
      sum = vs_add(sum, vs_load(above + x));
    vs_store(q + x, sum);
  }
  for (; x < w; ++x) {
    run += ae__quantize_adjust(a, q[x], rem[x]);
    q[x] = above ? run + above[x] : run;
  }
  return run;
}

static uint32_t AE_SAT_FN(match)(const uint64_t *r, uint32_t n, uint64_t mask, uint64_t prefix,
                                 uint32_t *idx, uint32_t max) {
  const VQ M = vq_set1(mask), P = vq_set1(prefix);
  uint32_t c = 0, k = 0;
  for (; k + AE_QLV <= n; k += AE_QLV) {
    if (!mq_any(vq_eq(vq_and(vq_load(r + k), M), P)))
      continue;
    for (uint32_t j = 0; j < AE_QLV; ++j)
      if ((r[k + j] & mask) == prefix) {
        if (c < max)
          idx[c] = k + j;
        ++c;
      }
  }
  for (; k < n; ++k)
    if ((r[k] & mask) == prefix) {
      if (c < max)
        idx[c] = k;
      ++c;
    }
  return c;
}

static uint32_t AE_SAT_FN(range)(const uint64_t *r, uint32_t n, uint64_t mask, uint64_t prefix,
                                 uint64_t *lo, uint64_t *hi) {
  /* remainders < 2^62: signed compares are exact */
  const VQ M = vq_set1(mask), P = vq_set1(prefix), one = vq_set1(1);
  VQ vlo = vq_set1((uint64_t)INT64_MAX), vhi = vq_set1(0), cnt = vq_set1(0);
  uint32_t k = 0;
  for (; k + AE_QLV <= n; k += AE_QLV) {
    const VQ v = vq_load(r + k);
    const MQ m = vq_eq(vq_and(v, M), P);
    vlo = vq_sel(mq_and(m, vq_gt_s(vlo, v)), v, vlo);
    vhi = vq_sel(mq_and(m, vq_gt_s(v, vhi)), v, vhi);
    cnt = vq_add_masked(cnt, m, one);
  }
  uint64_t a[AE_QLV], b[AE_QLV];
  vq_store(a, vlo);
  vq_store(b, vhi);
  uint64_t l = (uint64_t)INT64_MAX, h = 0;
  for (uint32_t j = 0; j < AE_QLV; ++j) {
    l = a[j] < l ? a[j] : l;
    h = b[j] > h ? b[j] : h;
  }
  uint32_t c = (uint32_t)vq_hsum(cnt);
  for (; k < n; ++k)
    if ((r[k] & mask) == prefix) {
      l = r[k] < l ? r[k] : l;
      h = r[k] > h ? r[k] : h;
      ++c;
    }
  if (c) {
    *lo = l;
    *hi = h;
  }
  return c;
}

static void AE_SAT_FN(hist)(const uint64_t *r, uint32_t n, uint64_t mask, uint64_t prefix,
                            int shift, uint32_t *hist) {
  const VQ M = vq_set1(mask), P = vq_set1(prefix);
  uint32_t k = 0;
  for (; k + AE_QLV <= n; k += AE_QLV) {
    if (!mq_any(vq_eq(vq_and(vq_load(r + k), M), P)))
      continue;
    for (uint32_t j = 0; j < AE_QLV; ++j)
      if ((r[k + j] & mask) == prefix)
        ++hist[(r[k + j] >> shift) & 4095u];
  }
  for (; k < n; ++k)
    if ((r[k] & mask) == prefix)
      ++hist[(r[k] >> shift) & 4095u];
}

const ae__sat_kernels AE_SAT_FN(ae__sat_kernels) = {
    AE_SAT_FN(weights_row), AE_SAT_FN(fixed_sum),
    {AE_SAT_FN(floor_loop), AE_SAT_FN(match), AE_SAT_FN(range), AE_SAT_FN(hist)},
    AE_SAT_FN(adjust_scan_row)};
