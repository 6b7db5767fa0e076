/* Status names and the per-thread error message. */
#include <adaptenv/status.h>

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* Thread-local so that concurrent callers never see each other's messages;
   this is the library's only static storage and it is not shared. */
static _Thread_local char last_message[512];

const char *ae_status_string(ae_status status) {
  switch (status) {
  case AE_SUCCESS: return "AE_SUCCESS";
  case AE_ERROR_INVALID_ARGUMENT: return "AE_ERROR_INVALID_ARGUMENT";
  case AE_ERROR_OUT_OF_RANGE: return "AE_ERROR_OUT_OF_RANGE";
  case AE_ERROR_TOO_LARGE: return "AE_ERROR_TOO_LARGE";
  case AE_ERROR_OUT_OF_MEMORY: return "AE_ERROR_OUT_OF_MEMORY";
  case AE_ERROR_INVALID_PIXEL: return "AE_ERROR_INVALID_PIXEL";
  case AE_ERROR_ZERO_ENERGY: return "AE_ERROR_ZERO_ENERGY";
  case AE_ERROR_IO: return "AE_ERROR_IO";
  case AE_ERROR_CORRUPT_DATA: return "AE_ERROR_CORRUPT_DATA";
  case AE_ERROR_UNSUPPORTED: return "AE_ERROR_UNSUPPORTED";
  case AE_ERROR_MISMATCH: return "AE_ERROR_MISMATCH";
  }
  return "AE_ERROR_UNKNOWN_STATUS";
}

const char *ae_last_error_message(void) { return last_message; }

ae_status ae_report_error(ae_status status, const char *format, ...) {
  /* Formatted into a local buffer first: callers may pass
     ae_last_error_message() itself as an argument. */
  char buffer[sizeof last_message];
  va_list args;
  va_start(args, format);
  if (format)
    vsnprintf(buffer, sizeof buffer, format, args);
  else
    snprintf(buffer, sizeof buffer, "%s", ae_status_string(status));
  va_end(args);
  memcpy(last_message, buffer, sizeof buffer);
  return status;
}
