/* adaptenv_exr: loading environment maps from OpenEXR files (separate library
   target adaptenv::adaptenv_exr, so that the core never links OpenEXR).

   What ae_envmap_load_exr reads:
   - Storage: scanline and tiled parts. Tiled: only mip level 0 (level (0, 0)
     of rip-mapped files) is read; the other levels are ignored.
   - Parts: a single-part file, or in a multi-part file the first scanline or
     tiled part, in file order, that has one of the channel sets below. Deep
     parts are never read.
   - Compression: NONE, RLE, ZIPS, ZIP, PIZ, PXR24, B44, B44A, DWAA and DWAB.
     OpenEXRCore decodes DWAA/DWAB only from 3.1.10 on; with an older one
     (Debian 12: 3.1.5) such parts are decoded with the OpenEXR C++ library
     inside adaptenv_exr, with the same result. Lossy compressions give the
     values OpenEXR's own decoder gives. Compression types this OpenEXR build
     does not know: AE_ERROR_CORRUPT_DATA.
   - Channels, in this order of preference: R, G and B (a 3-channel map; A
     and any other channel are ignored); else Y alone (a 1-channel map).
     Only when neither set exists unprefixed: the same with one layer
     prefix, "<layer>.R", "<layer>.G", "<layer>.B" (or "<layer>.Y"), where
     <layer> is everything before the last '.' (it may itself contain dots);
     if several layers qualify, the first in the file's (alphabetical)
     channel order wins, RGB layers before Y layers.
   - Pixel types: half and float, converted to float.
   - The map is the part's data window (the display window is ignored), top
     row (data window min.y) first, as OpenEXR's own lat-long helpers take it.

   Not supported (AE_ERROR_UNSUPPORTED, with a message saying which): uint
   channels in the chosen set, sub-sampled channels in the chosen set,
   luminance/chroma images (Y with RY/BY), deep data (files whose only
   matching parts are deep), and files with no R, G, B or Y set at all.

   OpenEXR's global thread pool (Imf::setGlobalThreadCount) is used as the
   application set it and never changed; by default the decoding runs in the
   calling thread. Loads may run on several threads at once. Nothing is
   printed; failures are reported through the status and
   ae_last_error_message(), which names the file. */
#ifndef ADAPTENV_EXR_H
#define ADAPTENV_EXR_H

#include <adaptenv/envmap.h>
#include <adaptenv/export.h>
#include <adaptenv/status.h>

AE_EXTERN_C_BEGIN

/* Loads the file as a map with `options` (NULL: defaults), as ae_envmap_create
   does with the decoded pixels. Errors: AE_ERROR_IO (unreadable),
   AE_ERROR_CORRUPT_DATA (not OpenEXR, broken or truncated: never loaded in
   part), AE_ERROR_UNSUPPORTED (above), AE_ERROR_TOO_LARGE (checked before any
   allocation), AE_ERROR_OUT_OF_MEMORY, or what ae_envmap_create returns. */
AE_API ae_status ae_envmap_load_exr(const char *path, const ae_envmap_options *options,
                                    ae_envmap **out_map);

AE_EXTERN_C_END

#endif
