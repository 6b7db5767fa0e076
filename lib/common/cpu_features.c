/* Which batch kernels this CPU can run, and the process-wide choice (made
   once: CPU features, overridden by the AE_ISA environment variable). */
#include "common/cpu_features.h"

#include <adaptenv/batch.h>

#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

int ae__cpu_has(ae_isa isa) {
  switch (isa) {
  case AE_ISA_AUTO:
  case AE_ISA_SCALAR:
    return 1;
#if AE_HAVE_X86_KERNELS && (defined(__GNUC__) || defined(__clang__))
  case AE_ISA_AVX2:
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  case AE_ISA_AVX512:
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
           __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
           __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl");
#endif
  default:
    return 0;
  }
}

int ae_isa_supported(ae_isa isa) { return ae__cpu_has(isa); }

const char *ae_isa_name(ae_isa isa) {
  switch (isa) {
  case AE_ISA_AUTO: return "auto";
  case AE_ISA_SCALAR: return "scalar";
  case AE_ISA_AVX2: return "avx2";
  case AE_ISA_AVX512: return "avx512";
  default: return "unknown";
  }
}

static ae_isa best_at_most(ae_isa want) {
  for (int i = (int)want; i > (int)AE_ISA_SCALAR; --i)
    if (ae__cpu_has((ae_isa)i))
      return (ae_isa)i;
  return AE_ISA_SCALAR;
}

/* 0 = not chosen yet; otherwise the ae_isa value. Idempotent: threads that
   race compute the same answer. */
static atomic_int chosen_isa;

ae_isa ae_batch_isa(void) {
  int isa = atomic_load_explicit(&chosen_isa, memory_order_relaxed);
  if (isa)
    return (ae_isa)isa;
  ae_isa want = AE_ISA_AVX512;
  const char *env = getenv("AE_ISA");
  if (env && *env) {
    if (!strcmp(env, "scalar"))
      want = AE_ISA_SCALAR;
    else if (!strcmp(env, "avx2"))
      want = AE_ISA_AVX2;
    else if (!strcmp(env, "avx512"))
      want = AE_ISA_AVX512;
  }
  ae_isa got = best_at_most(want);
  atomic_store_explicit(&chosen_isa, (int)got, memory_order_relaxed);
  return got;
}

ae_status ae__resolve_isa(ae_isa want, const char *function, ae_isa *out) {
  if ((int)want < (int)AE_ISA_AUTO || (int)want > (int)AE_ISA_AVX512)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: unknown ISA %d", function, (int)want);
  if (want == AE_ISA_AUTO)
    want = ae_batch_isa();
  else if (!ae__cpu_has(want))
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: this CPU or build cannot run %s", function,
                           ae_isa_name(want));
  *out = want;
  return AE_SUCCESS;
}
