/* What this CPU and build can run, and the process-wide ISA choice. */
#ifndef AE_CPU_FEATURES_H
#define AE_CPU_FEATURES_H

#include <adaptenv/sampler.h> /* ae_isa */

/* Whether the x86-64 kernels (AVX2, AVX-512) are compiled in. */
#if defined(__x86_64__) || defined(_M_X64)
#  define AE_HAVE_X86_KERNELS 1
#else
#  define AE_HAVE_X86_KERNELS 0
#endif

/* The CPU can run the ISA (no environment involved; AUTO and SCALAR: 1). */
int ae__cpu_has(ae_isa isa);

/* A caller's ISA made concrete: AUTO becomes the process-wide choice
   (ae_batch_isa); others must be known values, and ones the CPU cannot run
   are refused. `function` names the caller in the message. */
ae_status ae__resolve_isa(ae_isa want, const char *function, ae_isa *out);

#endif
