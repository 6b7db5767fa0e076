/* Reading caller-owned config structs that carry their own size. */
#ifndef AE_CONFIG_STRUCT_H
#define AE_CONFIG_STRUCT_H

#include <adaptenv/status.h>
#include <stddef.h>

/* Copies a caller's struct into `dst` (already filled with defaults, `size`
   bytes). The caller's struct starts with its size_t struct_size; it is
   accepted when min_size <= struct_size <= size, so callers compiled against
   an older, shorter struct keep working and missing fields keep defaults. */
ae_status ae__read_config(void *dst, size_t size, const void *src, size_t min_size,
                          const char *function, const char *type);

#endif
