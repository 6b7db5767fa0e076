#include "common/config_struct.h"

#include <string.h>

ae_status ae__read_config(void *dst, size_t size, const void *src, size_t min_size,
                          const char *function, const char *type) {
  size_t given;
  memcpy(&given, src, sizeof given);
  if (given < min_size || given > size)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: %s.struct_size is %zu, expected %zu (call %s_init first)",
                           function, type, given, size, type);
  memcpy(dst, src, given);
  memcpy(dst, &size, sizeof size);
  return AE_SUCCESS;
}

ae_status ae__write_info(void *dst, const void *src, size_t size, size_t min_size,
                         const char *function, const char *type) {
  size_t given;
  memcpy(&given, dst, sizeof given);
  if (given < min_size)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: %s.struct_size is %zu, need at least %zu (set it to sizeof(%s) "
                           "before the call)",
                           function, type, given, min_size, type);
  const size_t n = given < size ? given : size;
  memcpy(dst, src, n);
  memcpy(dst, &n, sizeof n);
  return AE_SUCCESS;
}
