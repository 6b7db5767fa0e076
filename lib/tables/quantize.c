#include "tables/quantize.h"

#include <stdlib.h>
#include <string.h>

#define AE_DIGIT_BITS 12
#define AE_DIGITS (1u << AE_DIGIT_BITS)
#define AE_FEW_CANDIDATES 256u

/* The rounding left to do after the floors: which remainders earn one more
   unit. Applied to every element in index order. */
typedef struct {
  uint64_t threshold; /* remainders above it get +1 ... */
  uint32_t need_eq;   /* ... and this many equal to it, lowest index first */
  int active;         /* 0: no deficit to hand out */
} quant_adjust;

/* Phase 2 for one element (its floor and remainder), in index order. */
static uint32_t quantize_adjust(quant_adjust *a, uint32_t q, uint64_t rem) {
  if (a->active) {
    if (rem > a->threshold) {
      ++q;
    } else if (rem == a->threshold && a->need_eq) {
      ++q;
      --a->need_eq;
    }
  }
  /* A positive weight has a non-zero floor or remainder: keep it sampleable. */
  return q == 0 && rem != 0 ? 1u : q;
}

typedef struct {
  uint64_t value;
  uint32_t index;
} candidate;

static int candidate_desc(const void *a, const void *b) {
  const candidate *x = (const candidate *)a, *y = (const candidate *)b;
  if (x->value != y->value)
    return x->value > y->value ? -1 : 1;
  return x->index < y->index ? -1 : (x->index > y->index);
}

static int top_digit_shift(uint64_t bound) {
  int bits = 64 - __builtin_clzll(bound);
  return bits > AE_DIGIT_BITS ? bits - AE_DIGIT_BITS : 0;
}

static uint32_t match_scalar(const uint64_t *r, uint32_t n, uint64_t mask, uint64_t prefix,
                             uint32_t *idx, uint32_t max) {
  uint32_t c = 0;
  for (uint32_t k = 0; k < n; ++k)
    if ((r[k] & mask) == prefix) {
      if (c < max)
        idx[c] = k;
      ++c;
    }
  return c;
}

static uint32_t range_scalar(const uint64_t *r, uint32_t n, uint64_t mask, uint64_t prefix,
                             uint64_t *lo, uint64_t *hi) {
  uint32_t c = 0;
  uint64_t a = UINT64_MAX, b = 0;
  for (uint32_t k = 0; k < n; ++k)
    if ((r[k] & mask) == prefix) {
      a = r[k] < a ? r[k] : a;
      b = r[k] > b ? r[k] : b;
      ++c;
    }
  if (c) {
    *lo = a;
    *hi = b;
  }
  return c;
}

static void hist_scalar(const uint64_t *r, uint32_t n, uint64_t mask, uint64_t prefix,
                        int shift, uint32_t *hist) {
  for (uint32_t k = 0; k < n; ++k)
    if ((r[k] & mask) == prefix)
      ++hist[(r[k] >> shift) & (AE_DIGITS - 1)];
}

/* Finds t, the rank-th largest of r[0..n) (rank >= 1), and how many of the
   values equal to t (taken in index order) fall within the top `rank`. Radix
   selection on 12-bit digits from the top, starting from the caller's
   histogram of the top digit: usually one more pass over r. */
static void select_threshold(const uint64_t *r, uint32_t n, uint32_t rank, uint64_t bound,
                             uint32_t hist[AE_DIGITS], uint64_t *out_t,
                             uint32_t *out_need_eq) {
  candidate few[AE_FEW_CANDIDATES];
  uint32_t idx[AE_FEW_CANDIDATES];
  int shift = top_digit_shift(bound);
  uint64_t prefix = 0, mask = 0;
  for (int first = 1;; first = 0) {
    if (!first) {
      /* Too many candidates share the digits so far. Their range decides the
         next digit: runs of equal remainders (flat regions) end here at once
         instead of after one pass per remaining digit. */
      uint64_t lo = 0, hi = 0;
      (void)range_scalar(r, n, mask, prefix, &lo, &hi);
      if (lo == hi) {
        *out_t = lo;
        *out_need_eq = rank;
        return;
      }
      const int differ = 64 - __builtin_clzll(lo ^ hi); /* the common bits above stay */
      shift = differ > AE_DIGIT_BITS ? differ - AE_DIGIT_BITS : 0;
      mask = shift + AE_DIGIT_BITS >= 64 ? 0 : ~0ull << (shift + AE_DIGIT_BITS);
      prefix = lo & mask;
      memset(hist, 0, sizeof(uint32_t) * AE_DIGITS);
      hist_scalar(r, n, mask, prefix, shift, hist);
    }
    uint32_t d = AE_DIGITS - 1;
    while (rank > hist[d]) {
      rank -= hist[d];
      --d;
    }
    prefix |= (uint64_t)d << shift;
    mask |= (uint64_t)(AE_DIGITS - 1) << shift;
    if (shift == 0) {
      *out_t = prefix;
      *out_need_eq = rank; /* all candidates equal t now */
      return;
    }
    if (hist[d] <= AE_FEW_CANDIDATES) {
      uint32_t c = match_scalar(r, n, mask, prefix, idx, AE_FEW_CANDIDATES);
      for (uint32_t i = 0; i < c; ++i) {
        few[i].value = r[idx[i]];
        few[i].index = idx[i];
      }
      qsort(few, c, sizeof few[0], candidate_desc);
      uint64_t t = few[rank - 1].value;
      uint32_t greater = 0;
      while (few[greater].value > t)
        ++greater;
      *out_t = t;
      *out_need_eq = rank - greater;
      return;
    }
  }
}

/* Phase 1: q[k] = floor(f[k] * budget / total), f[k] = the exact remainder,
   the histogram of the remainders' top digit; returns sum(q). */
static uint64_t floor_loop(uint64_t *f, uint32_t n, uint64_t total, uint64_t budget,
                           double ratio, int shift, uint32_t *q, uint32_t *hist) {
  uint64_t floors = 0;
  for (uint32_t k = 0; k < n; ++k) {
    uint64_t rem;
    const uint64_t qk = ae__floor_step(f[k], budget, total, ratio, &rem);
    q[k] = (uint32_t)qk;
    f[k] = rem;
    ++hist[(rem >> shift) & (AE_DIGITS - 1)];
    floors += qk;
  }
  return floors;
}

uint32_t ae__quantize_fixed(uint64_t *f, uint32_t n, uint32_t *q) {
  uint64_t total = 0;
  uint32_t positive = 0;
  for (uint32_t k = 0; k < n; ++k) {
    total += f[k];
    positive += f[k] != 0;
  }
  if (total == 0) {
    memset(q, 0, sizeof(uint32_t) * n);
    return 0;
  }
  quant_adjust adjust = {UINT64_MAX, 0, 0};
  const uint64_t budget = 0xFFFFFFFFull - positive;
  const double ratio = (double)budget / (double)(int64_t)total;
  const int shift = top_digit_shift(total);
  uint32_t hist[AE_DIGITS];
  memset(hist, 0, sizeof hist);
  const uint64_t floors = floor_loop(f, n, total, budget, ratio, shift, q, hist);
  const uint64_t deficit = budget - floors; /* < number of non-zero remainders */
  if (deficit) {
    adjust.active = 1;
    select_threshold(f, n, (uint32_t)deficit, total, hist, &adjust.threshold, &adjust.need_eq);
  }
  uint32_t sum = 0;
  for (uint32_t k = 0; k < n; ++k) {
    q[k] = quantize_adjust(&adjust, q[k], f[k]);
    sum += q[k];
  }
  return sum;
}

ae_status ae__quantize_weights(const double *w, uint32_t n, uint32_t *q, uint32_t *out_total) {
  if (n > AE_MAX_QUANTIZE_COUNT)
    return ae_report_error(AE_ERROR_TOO_LARGE, "quantize: %u weights exceed 2^31", n);
  uint64_t *f = (uint64_t *)malloc(sizeof(uint64_t) * (n ? n : 1));
  if (!f)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "quantize: out of memory for %u weights", n);
  double max = 0.0;
  for (uint32_t k = 0; k < n; ++k)
    if (w[k] > max)
      max = w[k];
  if (max > 0.0) {
    double scale = ae__fixed_scale(max, ae__fixed_bits(n));
    for (uint32_t k = 0; k < n; ++k)
      f[k] = ae__to_fixed(w[k], scale);
  } else {
    memset(f, 0, sizeof(uint64_t) * (n ? n : 1));
  }
  *out_total = ae__quantize_fixed(f, n, q);
  free(f);
  return AE_SUCCESS;
}
