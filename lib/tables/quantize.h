/* Deterministic quantization of non-negative weights onto 32-bit integer
   units, by two rules. Both first make the weights fixed point relative to a
   power of two above their maximum (exact scaling, independent of summation
   order), f_k, with F = sum(f) exact, and share a budget B of units by floors
   of f * B / F. Both depend only on the weights, never on threads or ISA.

   The cumulative rule (the per-tile tables: one pass in index order). Small
   weights, 0 < f_k < min(c, m) with c = ceil(F / (2^32 - 1 - n)) for n
   weights of largest value m (ae__cum_small), hold exactly one unit each;
   the others share the rest: with P small ones, B = 2^32 - 1 - P, F' the
   others' sum, S_k the sum of the others among f_0 .. f_k and P_k the small
   ones among them,
     C_k = floor(S_k * B / F') + P_k,   q_k = C_k - C_(k-1)   (C_(-1) = 0).
   So sum(q) = 2^32 - 1 exactly, q_k = 0 where f_k = 0, q_k = 1 for a small
   weight and otherwise |q_k - f_k B / F'| < 1 (a difference of two floors
   whose arguments differ by f_k B / F'), with f_k B / F' >= 1: f_k >= c
   gives c B / F >= 1 (B >= 2^32 - 1 - n, F' <= F), f_k = m gives
   m B / (n m) >= 1. Small means worth less than about one unit: where no
   weight is, the units are the plain proportional shares of 2^32 - 1. C_k,
   the running sum of the units, is what a row-major pass stores.

   The largest-remainder rule (the tile CDF and the light grid's cell
   distributions: small arrays), with B = 2^32 - 1 - (number of positive
   weights): q_k = floor(f_k * B / F) plus one unit to the D = B - sum(q)
   weights with the largest remainders (ties: lower index first); finally
   every positive weight that still has 0 units gets 1. So sum(q) <=
   2^32 - 1, q > 0 exactly where w > 0, and |q_k - f_k B / F| < 1 but for
   those raised to 1. */
#ifndef AE_QUANTIZE_H
#define AE_QUANTIZE_H

/* ae__fixed_bits, ae__fixed_scale, ae__to_fixed, ae__floor_step,
   ae__cum_small (the arithmetic shared with the device build): */
#include <adaptenv/opencl/shared_math.h>
#include <adaptenv/status.h>
#include <stdint.h>

/* The largest-remainder rule over an array of n fixed-point weights (their
   sum below 2^62, n <= AE_MAX_QUANTIZE_COUNT), overwritten with the
   remainders; q receives the units. Returns sum(q). */
uint32_t ae__quantize_fixed(uint64_t *f, uint32_t n, uint32_t *q);

/* Convenience for small double arrays (tile energies, cell distributions). */
ae_status ae__quantize_weights(const double *w, uint32_t n, uint32_t *q, uint32_t *out_total);

/* ---- the cumulative rule ---- */

/* Constants of one array's cumulative quantization: F = total (> 0, <=
   2^62), B = budget, ratio = B / F in double (an estimate: the floors are
   corrected exactly). */
typedef struct ae__cum_rule {
  uint64_t total, budget;
  double ratio;
} ae__cum_rule;

/* Where a pass in index order stands: S, P and C of the last element
   (all 0 before the first). */
typedef struct ae__cum_state {
  uint64_t sum;      /* S_k */
  uint32_t small;    /* P_k: the small weights so far */
  uint32_t units;    /* C_k (< 2^32) */
} ae__cum_state;

static inline ae__cum_rule ae__cum_rule_make(uint64_t total, uint32_t small) {
  ae__cum_rule r;
  r.total = total;
  r.budget = 0xFFFFFFFFull - small;
  r.ratio = (double)r.budget / (double)(int64_t)total;
  return r;
}

/* C_k once S_k and P_k are known: the floor step is exact for S_k <= F <=
   2^62 (its estimate is within one of the floor, the remainder then within
   (-F, 2F)). */
static inline uint32_t ae__cum_units(const ae__cum_rule *r, uint64_t sum, uint32_t small) {
  uint64_t rem;
  return (uint32_t)ae__floor_step(sum, r->budget, r->total, r->ratio, &rem) + small;
}

#endif
