/* adaptenv: compile-time and run-time version. */
#ifndef ADAPTENV_VERSION_H
#define ADAPTENV_VERSION_H

#include <adaptenv/export.h>
#include <stdint.h>

#define AE_VERSION_MAJOR 0
#define AE_VERSION_MINOR 1
#define AE_VERSION_PATCH 0
/* major * 10000 + minor * 100 + patch */
#define AE_VERSION (AE_VERSION_MAJOR * 10000 + AE_VERSION_MINOR * 100 + AE_VERSION_PATCH)
#define AE_VERSION_STRING "0.1.0"

AE_EXTERN_C_BEGIN

/* Version of the library actually loaded, encoded like AE_VERSION. Compare it
   with AE_VERSION to detect a header/library mismatch. */
AE_API uint32_t ae_version(void);
AE_API const char *ae_version_string(void);

AE_EXTERN_C_END

#endif
