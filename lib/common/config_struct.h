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

/* Copies the library's filled info struct `src` (`size` bytes, starting with
   size_t struct_size) into the caller's `dst`, whose struct_size says how
   many bytes it holds: only min(struct_size, size) bytes are written, so a
   caller compiled against an older, shorter struct gets its own fields and
   nothing past them; dst->struct_size becomes the bytes written. A
   struct_size below min_size (the size up to the end of the first field
   after struct_size) is refused and nothing is written. */
ae_status ae__write_info(void *dst, const void *src, size_t size, size_t min_size,
                         const char *function, const char *type);

#endif
