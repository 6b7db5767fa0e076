/* adaptenv_exr internals: the decoder behind ae_envmap_load_exr for parts
   that OpenEXRCore cannot decode (DWAA/DWAB before OpenEXRCore 3.1.10),
   implemented with the OpenEXR C++ library in envmap_exr_cxx.cpp.

   envmap_exr.c alone decides which part and which channels are read and
   checks the header (types, sampling, size limits) and every chunk's place in
   the file; this function only decodes what it is told, into the buffer the
   C loader would have filled. Not exported (hidden visibility). */
#ifndef ADAPTENV_ENVMAP_EXR_INTERNAL_H
#define ADAPTENV_ENVMAP_EXR_INTERNAL_H

#include <adaptenv/status.h>

#include <stdint.h>
#include <stdio.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct ae__exr_cxx_request {
  const char *path; /* for messages */
  /* The open file (binary), read with seek + read from this one thread only
     (OpenEXR's worker threads, if the application configured any, do not
     touch it); left open. Its position is unspecified afterwards. */
  FILE *file;
  int64_t file_size;
  int part;  /* part number, in file order */
  int tiled; /* 0: scanline part; 1: tiled part, level (0, 0) is read */
  /* 3 (R, G, B in this order) or 1 (Y); names are not NUL-terminated. */
  int channel_count;
  const char *channel_names[3];
  int32_t channel_name_lengths[3];
  /* The data window the C loader read from the header; the part must have
     exactly this one. */
  int32_t min_x, min_y;
  int64_t width, height;
  /* width * height * channel_count floats, interleaved, row min_y first,
     rows of width * channel_count floats. */
  float *pixels;
} ae__exr_cxx_request;

/* Decodes the part into req->pixels. Never throws; failures are reported with
   ae_report_error: AE_ERROR_IO (the OS could not read the file),
   AE_ERROR_OUT_OF_MEMORY, AE_ERROR_CORRUPT_DATA (everything else: truncated,
   corrupt, or a header that disagrees with the request). */
ae_status ae__exr_decode_part_cxx(const ae__exr_cxx_request *req);

#ifdef __cplusplus
}
#endif

#endif
