/* adaptenv: status codes and per-thread error messages. */
#ifndef ADAPTENV_STATUS_H
#define ADAPTENV_STATUS_H

#include <adaptenv/export.h>

AE_EXTERN_C_BEGIN

/* Every fallible call returns one of these. On failure the call also leaves a
   readable message, retrieved with ae_last_error_message() on the same thread;
   output arguments are left untouched or zeroed (handles: set to NULL). */
typedef enum ae_status {
  AE_SUCCESS = 0,
  AE_ERROR_INVALID_ARGUMENT = 1, /* NULL pointer, bad enum, bad struct_size, bad stride */
  AE_ERROR_OUT_OF_RANGE = 2,     /* sample u outside [0,1] or NaN, index outside the map */
  AE_ERROR_TOO_LARGE = 3,        /* sizes that overflow or exceed the library's limits */
  AE_ERROR_OUT_OF_MEMORY = 4,
  AE_ERROR_INVALID_PIXEL = 5,    /* NaN or infinite pixel under AE_NONFINITE_ERROR */
  AE_ERROR_ZERO_ENERGY = 6,      /* the map has no pixel with positive importance */
  AE_ERROR_IO = 7,               /* file missing or unreadable */
  AE_ERROR_CORRUPT_DATA = 8,     /* broken or truncated file or blob */
  AE_ERROR_UNSUPPORTED = 9,      /* valid input this build cannot handle (e.g. deep EXR) */
  AE_ERROR_MISMATCH = 10         /* data made for another map, grid or version */
} ae_status;

/* Static English name of a status ("AE_ERROR_IO"); never NULL. */
AE_API const char *ae_status_string(ae_status status);

/* Message of the most recent failed call made on this thread (creation calls
   included), e.g. "ae_envmap_create: pixel (12, 40) channel 1 is NaN". Empty
   string if no call failed yet on this thread. Successful calls leave it as it
   is. The pointer stays valid until the next failing call on this thread. */
AE_API const char *ae_last_error_message(void);

/* For layered libraries (adaptenv_exr, language bindings): records a failure
   so that ae_last_error_message() reports it, and returns `status`. */
AE_API ae_status ae_report_error(ae_status status, const char *format, ...)
#if defined(__GNUC__) || defined(__clang__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

AE_EXTERN_C_END

#endif
