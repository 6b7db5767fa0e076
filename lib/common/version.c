/* Run-time version, so callers can detect a header/library mismatch. */
#include <adaptenv/version.h>

uint32_t ae_version(void) { return AE_VERSION; }
const char *ae_version_string(void) { return AE_VERSION_STRING; }
