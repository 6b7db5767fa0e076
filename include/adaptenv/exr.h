/* adaptenv_exr: loading environment maps from OpenEXR files (separate library
   target adaptenv::adaptenv_exr, so that the core never links OpenEXR).

   Reads scanline and tiled single-part (or the first RGB/Y part of a
   multi-part) files with every compression OpenEXR supports, half or float
   channels. The map is the file's data window, as OpenEXR's own lat-long
   helpers take it. Channels: R, G, B (A ignored), or Y alone. */
#ifndef ADAPTENV_EXR_H
#define ADAPTENV_EXR_H

#include <adaptenv/envmap.h>
#include <adaptenv/export.h>
#include <adaptenv/status.h>

AE_EXTERN_C_BEGIN

/* Missing/unreadable file: AE_ERROR_IO; broken or truncated: AE_ERROR_CORRUPT_DATA;
   no R,G,B or Y channels, deep data, or integer channels: AE_ERROR_UNSUPPORTED. */
AE_API ae_status ae_envmap_load_exr(const char *path, const ae_envmap_options *options,
                                    ae_envmap **out_map);

AE_EXTERN_C_END

#endif
