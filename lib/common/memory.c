/* madvise and MADV_HUGEPAGE are outside strict POSIX. */
#define _DEFAULT_SOURCE
#include "common/memory.h"

#include <stdlib.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#define AE_HUGE_PAGE ((size_t)2 << 20)

void *ae__alloc_large(size_t bytes) {
  if (bytes < 2 * AE_HUGE_PAGE)
    return malloc(bytes ? bytes : 1);
  void *p = NULL;
  if (posix_memalign(&p, AE_HUGE_PAGE, bytes) != 0)
    return NULL;
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  (void)madvise(p, bytes, MADV_HUGEPAGE); /* a hint: failure changes nothing */
#endif
  return p;
}
