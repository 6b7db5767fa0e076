/* The per-pixel loops of the SAT build (tile_table.c), one set per ISA. Every
   set computes the same integers as the scalar one, bit for bit: the same
   IEEE operations (no fused multiply-add) and exact integer arithmetic. */
#ifndef AE_SAT_KERNELS_H
#define AE_SAT_KERNELS_H

#include <adaptenv/batch.h>

#include "tables/quantize.h"
#include "sampler/sampler_internal.h"

typedef struct ae_sat_kernels {
  /* out[x] = bits of the importance weight of pixel x of a row of w pixels
     (channels 1 or 3) times omega; returns the largest of max_in and them. */
  double (*weights_row)(const float *px, uint32_t w, uint32_t channels, const double coeff[3],
                        double omega, uint64_t *out, double max_in);
  /* The sum of ae__to_fixed(the double whose bits f[k] holds, scale) over
     k, the non-zero ones counted into *positive; f is left as it is (the
     floor loop converts again: cheaper than storing the values here). */
  uint64_t (*fixed_sum)(const uint64_t *f, uint32_t n, double scale, uint32_t *positive);
  /* The loops of ae__quantize_floor (NULL members: the scalar ones). */
  ae_quantize_kernels quant;
  /* One row of the table: q[x] = ae__quantize_adjust(a, q[x], rem[x]) for
     x = 0 .. w - 1 in order, then q[x] = (inclusive prefix sum of the row)
     + above[x] (above NULL: the first row). Returns the row's sum. */
  uint32_t (*adjust_scan_row)(uint32_t *q, const uint64_t *rem, const uint32_t *above,
                              uint32_t w, ae_quant_adjust *a);
} ae_sat_kernels;

extern const ae_sat_kernels ae__sat_kernels_avx2;
extern const ae_sat_kernels ae__sat_kernels_avx512;

/* ae__build_tables with the kernels of `isa` (AE_ISA_AUTO: ae_batch_isa();
   the caller has checked that the CPU runs it). */
ae_status ae__build_tables_isa(ae_sampler *s, uint32_t num_threads, ae_isa isa);

#endif
