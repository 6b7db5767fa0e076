/* Allocation of the large arrays (map copy, tables). */
#ifndef AE_MEMORY_H
#define AE_MEMORY_H

#include <stddef.h>

/* Like malloc (release with free), but large blocks are aligned to 2 MiB and
   marked for transparent huge pages where the OS offers them: first-touch page
   faults otherwise cost as much as building the table itself. */
void *ae__alloc_large(size_t bytes);

#endif
