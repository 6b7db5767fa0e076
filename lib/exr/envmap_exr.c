/* adaptenv_exr: environment maps from OpenEXR files, through OpenEXRCore.

   What is accepted (the header exr.h gives the contract):
   - Parts: a single-part file, or in a multi-part file the first flat
     (scanline or tiled) part, in file order, whose channels form one of the
     sets below. Deep parts are never read; if the only matching parts are
     deep, the load fails with AE_ERROR_UNSUPPORTED.
   - Channel sets, in this order of preference:
       1. R, G and B (a 3-channel map; A and any other channel are ignored);
       2. Y alone (a 1-channel map); Y with RY/BY chroma is refused;
       3. only when neither unprefixed set exists: the same with one layer
          prefix, "<layer>.R", "<layer>.G", "<layer>.B" (or "<layer>.Y"),
          where <layer> is everything before the last '.'; if several layers
          qualify, the first in the file's (alphabetical) channel order wins,
          RGB layers before Y layers.
   - Half or float channels, each converted to float; uint channels and
     sub-sampled channels are refused (AE_ERROR_UNSUPPORTED).
   - Tiled parts: level (0, 0) of mip- or rip-mapped files.
   - The map is the data window (the display window is ignored), top row
     (data window min.y) first.
   - Every compression OpenEXR defines (NONE, RLE, ZIPS, ZIP, PIZ, PXR24,
     B44, B44A, DWAA, DWAB). The decoding is OpenEXRCore's own pipeline, one
     chunk at a time. What this OpenEXRCore cannot decode (it reports
     EXR_ERR_FEATURE_NOT_IMPLEMENTED: DWAA and DWAB before 3.1.10, and Debian
     12 ships 3.1.5) is decoded by the OpenEXR C++ library instead
     (envmap_exr_cxx.cpp). The C code here still chooses the part and the
     channels, checks the header and walks every chunk's table entry (a part
     with chunks cut off is refused here, before the C++ library sees it); the
     C++ side only decodes the part into the same buffer. DWA files are sent
     there directly, from the Core's run-time version; any other
     not-implemented report makes the load start over with it. */

/* fseeko/ftello, and 64-bit file offsets on 32-bit hosts. */
#define _POSIX_C_SOURCE 200809L
#define _FILE_OFFSET_BITS 64

#include <adaptenv/exr.h>

#include "exr/envmap_exr_internal.h"

#include <openexr.h>

#include <errno.h>
#include <limits.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#  define AE_FSEEK _fseeki64
#  define AE_FTELL _ftelli64
typedef __int64 ae__off_t;
#else
#  include <sys/types.h>
#  define AE_FSEEK fseeko
#  define AE_FTELL ftello
typedef off_t ae__off_t;
#endif

#define AE_FN "ae_envmap_load_exr"

/* The stream behind an OpenEXR context. We read the file ourselves rather
   than let OpenEXR open it, so that "the OS could not read it" (AE_ERROR_IO)
   stays distinguishable from "the file is short or broken"
   (AE_ERROR_CORRUPT_DATA): OpenEXR reports both as read errors. The context
   is used from one thread only, so one FILE* with seek + read is enough. */
typedef struct exr_source {
  FILE *file;
  int64_t size;
  int read_failed; /* the OS reported an error (not a short read) */
  int read_errno;
  /* First message OpenEXR reported since the last reset: the first one names
     the cause, later ones only repeat that an outer call failed. */
  char message[256];
} exr_source;

typedef struct channel_set {
  int count;    /* 3 (RGB) or 1 (Y); 0 = none found */
  int index[3]; /* into the part's channel list, in R, G, B order */
} channel_set;

/* strerror's buffer may be shared between threads; loads may run in
   parallel. */
static const char *errno_text(int err, char *buf, size_t size) {
#if defined(_WIN32)
  if (strerror_s(buf, size, err) != 0) snprintf(buf, size, "error %d", err);
#else
  if (strerror_r(err, buf, size) != 0) snprintf(buf, size, "error %d", err);
#endif
  return buf;
}

static void on_exr_error(exr_const_context_t ctxt, exr_result_t code, const char *msg) {
  void *user = NULL;
  exr_source *src;
  if (!ctxt || exr_get_user_data(ctxt, &user) != EXR_ERR_SUCCESS || !user) return;
  src = (exr_source *)user;
  if (src->message[0] != '\0') return;
  snprintf(src->message, sizeof src->message, "%s",
           msg ? msg : exr_get_default_error_message(code));
}

static int64_t read_source(exr_const_context_t ctxt, void *userdata, void *buffer, uint64_t sz,
                           uint64_t offset, exr_stream_error_func_ptr_t error_cb) {
  exr_source *src = (exr_source *)userdata;
  uint64_t avail;
  size_t want, got;
  char why[128];
  /* Reads past the end are short reads; OpenEXR turns them into errors
     where it needs the bytes. */
  if (offset >= (uint64_t)src->size) return 0;
  avail = (uint64_t)src->size - offset;
  if (sz > avail) sz = avail;
  want = sz > (uint64_t)SIZE_MAX ? SIZE_MAX : (size_t)sz;
  if (AE_FSEEK(src->file, (ae__off_t)offset, SEEK_SET) != 0) {
    src->read_failed = 1;
    src->read_errno = errno;
    if (error_cb) error_cb(ctxt, EXR_ERR_READ_IO, "cannot seek to offset %llu: %s",
                           (unsigned long long)offset,
                           errno_text(src->read_errno, why, sizeof why));
    return -1;
  }
  got = fread(buffer, 1, want, src->file);
  if (got < want && ferror(src->file)) {
    src->read_failed = 1;
    src->read_errno = errno;
    clearerr(src->file);
    if (error_cb) error_cb(ctxt, EXR_ERR_READ_IO, "read error at offset %llu: %s",
                           (unsigned long long)offset,
                           errno_text(src->read_errno, why, sizeof why));
    return -1;
  }
  return (int64_t)got;
}

static int64_t size_source(exr_const_context_t ctxt, void *userdata) {
  (void)ctxt;
  return ((const exr_source *)userdata)->size;
}

static ae_status status_from_exr(const exr_source *src, exr_result_t rv) {
  if (src->read_failed) return AE_ERROR_IO;
  switch (rv) {
  case EXR_ERR_OUT_OF_MEMORY: return AE_ERROR_OUT_OF_MEMORY;
  case EXR_ERR_FILE_ACCESS: return AE_ERROR_IO;
  case EXR_ERR_FEATURE_NOT_IMPLEMENTED: return AE_ERROR_UNSUPPORTED;
  default: return AE_ERROR_CORRUPT_DATA;
  }
}

static const char *exr_reason(const exr_source *src, exr_result_t rv) {
  return src->message[0] != '\0' ? src->message : exr_get_default_error_message(rv);
}

static const char *compression_name(exr_compression_t c) {
  static const char *const names[] = {"NONE", "RLE",  "ZIPS", "ZIP",  "PIZ",
                                      "PXR24", "B44", "B44A", "DWAA", "DWAB"};
  return (unsigned)c < sizeof names / sizeof names[0] ? names[c] : "unknown";
}

/* Index of the channel named prefix + suffix, or -1. */
static int find_channel(const exr_attr_chlist_t *list, const char *prefix, size_t prefix_len,
                        const char *suffix) {
  size_t suffix_len = strlen(suffix);
  int i;
  for (i = 0; i < list->num_channels; ++i) {
    const exr_attr_string_t *name = &list->entries[i].name;
    if (name->length < 0 || (size_t)name->length != prefix_len + suffix_len) continue;
    if (memcmp(name->str, prefix, prefix_len) == 0 &&
        memcmp(name->str + prefix_len, suffix, suffix_len) == 0)
      return i;
  }
  return -1;
}

/* Picks the channel set of one layer ("" = unprefixed): RGB, else Y.
   *chroma is set when Y comes with RY/BY (a luminance/chroma image). */
static int pick_in_layer(const exr_attr_chlist_t *list, const char *prefix, size_t prefix_len,
                         int want_rgb, channel_set *out, int *chroma) {
  if (want_rgb) {
    int r = find_channel(list, prefix, prefix_len, "R");
    int g = find_channel(list, prefix, prefix_len, "G");
    int b = find_channel(list, prefix, prefix_len, "B");
    if (r < 0 || g < 0 || b < 0) return 0;
    out->count = 3;
    out->index[0] = r;
    out->index[1] = g;
    out->index[2] = b;
    return 1;
  } else {
    int y = find_channel(list, prefix, prefix_len, "Y");
    if (y < 0) return 0;
    *chroma = find_channel(list, prefix, prefix_len, "RY") >= 0 ||
              find_channel(list, prefix, prefix_len, "BY") >= 0;
    out->count = 1;
    out->index[0] = out->index[1] = out->index[2] = y;
    return 1;
  }
}

static int pick_channels(const exr_attr_chlist_t *list, channel_set *out, int *chroma) {
  int pass, i;
  memset(out, 0, sizeof *out);
  *chroma = 0;
  if (pick_in_layer(list, "", 0, 1, out, chroma)) return 1;
  if (pick_in_layer(list, "", 0, 0, out, chroma)) return 1;
  for (pass = 0; pass < 2; ++pass) {
    for (i = 0; i < list->num_channels; ++i) {
      const exr_attr_string_t *name = &list->entries[i].name;
      const char *dot;
      size_t prefix_len;
      if (name->length < 3 || !name->str) continue;
      dot = name->str + name->length - 2;
      if (*dot != '.') continue;
      if (pass == 0 ? dot[1] != 'R' && dot[1] != 'G' && dot[1] != 'B' : dot[1] != 'Y') continue;
      prefix_len = (size_t)(name->length - 1);
      if (pick_in_layer(list, name->str, prefix_len, pass == 0, out, chroma)) return 1;
    }
  }
  return 0;
}

/* Comma-separated channel names for messages, truncated to fit. */
static void describe_channels(const exr_attr_chlist_t *list, char *buf, size_t size) {
  size_t used = 0;
  int i;
  buf[0] = '\0';
  for (i = 0; list && i < list->num_channels && used + 1 < size; ++i) {
    int n = snprintf(buf + used, size - used, "%s%.*s", i ? ", " : "",
                     list->entries[i].name.length, list->entries[i].name.str);
    if (n < 0) break;
    used += (size_t)n;
  }
  if (used >= size && size > 4) strcpy(buf + size - 4, "...");
  if (buf[0] == '\0' && size > 6) strcpy(buf, "(none)");
}

typedef struct exr_job {
  const char *path;
  exr_context_t ctxt;
  exr_source *src;
  int part;
  channel_set set;
  const exr_attr_chlist_t *list;
  exr_compression_t compression;
  int64_t width, height;
  exr_attr_box2i_t window;
  float *pixels;
  /* Where the channels the map does not keep are decoded to (one chunk of
     4-byte samples, shared by all of them): OpenEXRCore 3.1 writes through
     the null pointer that should skip a channel in some files (B, G, Y
     halves in a raw chunk: a crash found by fuzzing). */
  uint8_t *sink;
  size_t sink_bytes;
  exr_result_t (*decompress)(exr_decode_pipeline_t *); /* the chosen routine */
  /* Only check each chunk's table entry and place; the C++ library decodes
     the part afterwards (ae__exr_decode_part_cxx). */
  int validate_only;
  int core_lacks_codec; /* the Core reported EXR_ERR_FEATURE_NOT_IMPLEMENTED */
} exr_job;

/* Decodes one chunk whose top-left pixel is (x0, y0) of the map and which is
   expected to cover width x height pixels. */
static ae_status decode_chunk(exr_job *job, exr_decode_pipeline_t *dec, int *initialized,
                              const exr_chunk_info_t *ci, int chunk_number, int64_t x0,
                              int64_t y0, int64_t width, int64_t height) {
  const size_t nc = (size_t)job->set.count;
  exr_result_t rv;
  int c;

  if (ci->width != width || ci->height != height || x0 < 0 || y0 < 0 ||
      x0 + width > job->width || y0 + height > job->height)
    return ae_report_error(AE_ERROR_CORRUPT_DATA,
                           AE_FN ": '%s': chunk %d is %dx%d pixels, expected %lldx%lld at "
                           "(%lld, %lld) of the data window",
                           job->path, chunk_number, (int)ci->width, (int)ci->height,
                           (long long)width, (long long)height, (long long)x0, (long long)y0);
  /* Catching this here names the cause; OpenEXR would only report a short
     read. */
  if (ci->data_offset > (uint64_t)job->src->size ||
      ci->packed_size > (uint64_t)job->src->size - ci->data_offset)
    return ae_report_error(AE_ERROR_CORRUPT_DATA,
                           AE_FN ": '%s': chunk %d is truncated (%llu bytes at offset %llu, "
                           "file size %lld)",
                           job->path, chunk_number, (unsigned long long)ci->packed_size,
                           (unsigned long long)ci->data_offset, (long long)job->src->size);
  if (job->validate_only) return AE_SUCCESS;

  rv = *initialized ? exr_decoding_update(job->ctxt, job->part, ci, dec)
                    : exr_decoding_initialize(job->ctxt, job->part, ci, dec);
  if (rv == EXR_ERR_FEATURE_NOT_IMPLEMENTED) job->core_lacks_codec = 1;
  if (rv != EXR_ERR_SUCCESS)
    return ae_report_error(status_from_exr(job->src, rv), AE_FN ": '%s': chunk %d: %s", job->path,
                           chunk_number, exr_reason(job->src, rv));

  for (c = 0; c < dec->channel_count; ++c) {
    exr_coding_channel_info_t *ch = &dec->channels[c];
    size_t k;
    const size_t sink_need = (size_t)(ch->width > 0 ? ch->width : 0) *
                             (size_t)(ch->height > 0 ? ch->height : 0) * 4u;
    if (sink_need > job->sink_bytes) {
      uint8_t *grown = (uint8_t *)realloc(job->sink, sink_need);
      if (!grown)
        return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                               AE_FN ": '%s': chunk %d: cannot allocate %zu bytes", job->path,
                               chunk_number, sink_need);
      job->sink = grown;
      job->sink_bytes = sink_need;
    }
    /* Not kept: decoded, unconverted, into the sink (see exr_job). */
    ch->decode_to_ptr = job->sink;
    ch->user_pixel_stride = ch->bytes_per_element;
    ch->user_line_stride = ch->width * ch->bytes_per_element;
    ch->user_bytes_per_element = ch->bytes_per_element;
    ch->user_data_type = ch->data_type;
    for (k = 0; k < nc; ++k) {
      const exr_attr_string_t *want = &job->list->entries[job->set.index[k]].name;
      if (strlen(ch->channel_name) != (size_t)want->length ||
          memcmp(ch->channel_name, want->str, (size_t)want->length) != 0)
        continue;
      /* Sampling was checked on the header; a chunk disagreeing with it
         would write outside its rows. */
      if (ch->width != width || ch->height != height)
        return ae_report_error(AE_ERROR_CORRUPT_DATA,
                               AE_FN ": '%s': chunk %d: channel %s has %dx%d samples, "
                               "expected %lldx%lld",
                               job->path, chunk_number, ch->channel_name, (int)ch->width,
                               (int)ch->height, (long long)width, (long long)height);
      ch->decode_to_ptr =
          (uint8_t *)(job->pixels + ((size_t)y0 * (size_t)job->width + (size_t)x0) * nc + k);
      ch->user_pixel_stride = (int32_t)(nc * sizeof(float));
      ch->user_line_stride = (int32_t)((size_t)job->width * nc * sizeof(float));
      ch->user_bytes_per_element = (int16_t)sizeof(float);
      ch->user_data_type = (uint16_t)EXR_PIXEL_FLOAT;
      /* With only Y, one channel is all we fill; for RGB each name occurs
         once in the set. */
      break;
    }
  }

  if (!*initialized) {
    /* The routines depend on the channel layout, which is the same for
       every chunk, so they are chosen once. */
    rv = exr_decoding_choose_default_routines(job->ctxt, job->part, dec);
    if (rv == EXR_ERR_FEATURE_NOT_IMPLEMENTED) job->core_lacks_codec = 1;
    if (rv != EXR_ERR_SUCCESS)
      return ae_report_error(status_from_exr(job->src, rv), AE_FN ": '%s': chunk %d: %s", job->path,
                             chunk_number, exr_reason(job->src, rv));
    job->decompress = dec->decompress_fn;
    *initialized = 1;
  }
  /* A chunk whose compressed form would not be smaller is stored raw, and
     the OpenEXR C++ library reads any chunk with packed size == unpacked
     size as raw. OpenEXRCore (3.1.5 here) exempts B44/B44A from that rule
     and "decompresses" such chunks, which scrambles the channels of files
     whose channels are all float (B44 leaves float data uncompressed, so
     every chunk of such a file has that size). Follow the C++ library,
     which wrote these files. */
  dec->decompress_fn = job->decompress;
  if ((job->compression == EXR_COMPRESSION_B44 || job->compression == EXR_COMPRESSION_B44A) &&
      ci->packed_size == ci->unpacked_size)
    dec->decompress_fn = NULL;

  rv = exr_decoding_run(job->ctxt, job->part, dec);
  if (rv == EXR_ERR_FEATURE_NOT_IMPLEMENTED) job->core_lacks_codec = 1;
  if (rv != EXR_ERR_SUCCESS) {
    ae_status st = status_from_exr(job->src, rv);
    if (st == AE_ERROR_UNSUPPORTED) {
      int major = 0, minor = 0, patch = 0;
      const char *extra = NULL;
      exr_get_library_version(&major, &minor, &patch, &extra);
      /* OpenEXRCore decodes DWAA/DWAB only from 3.1.10 on. */
      return ae_report_error(st,
                             AE_FN ": '%s': chunk %d: this OpenEXRCore (%d.%d.%d%s) cannot "
                             "decode the file's %s compression: %s",
                             job->path, chunk_number, major, minor, patch, extra ? extra : "",
                             compression_name(job->compression), exr_reason(job->src, rv));
    }
    if (st == AE_ERROR_CORRUPT_DATA)
      return ae_report_error(st, AE_FN ": '%s': chunk %d is corrupt: %s", job->path, chunk_number,
                             exr_reason(job->src, rv));
    return ae_report_error(st, AE_FN ": '%s': chunk %d: %s", job->path, chunk_number,
                           exr_reason(job->src, rv));
  }
  return AE_SUCCESS;
}

static ae_status decode_part(exr_job *job, exr_storage_t storage) {
  exr_decode_pipeline_t dec;
  int initialized = 0;
  ae_status st = AE_SUCCESS;
  exr_result_t rv;
  int chunk_number = 0;

  memset(&dec, 0, sizeof dec);
  if (storage == EXR_STORAGE_SCANLINE) {
    int32_t lines = 0;
    int64_t y;
    rv = exr_get_scanlines_per_chunk(job->ctxt, job->part, &lines);
    if (rv != EXR_ERR_SUCCESS || lines <= 0)
      return ae_report_error(AE_ERROR_CORRUPT_DATA, AE_FN ": '%s': no scanlines per chunk: %s",
                             job->path, exr_reason(job->src, rv));
    for (y = 0; y < job->height && st == AE_SUCCESS; y += lines, ++chunk_number) {
      exr_chunk_info_t ci;
      int64_t rows = job->height - y < lines ? job->height - y : lines;
      job->src->message[0] = '\0';
      rv = exr_read_scanline_chunk_info(job->ctxt, job->part, (int)(job->window.min.y + y), &ci);
      if (rv != EXR_ERR_SUCCESS) {
        st = status_from_exr(job->src, rv);
        st = ae_report_error(st, AE_FN ": '%s': chunk %d (scanline %lld)%s: %s", job->path,
                             chunk_number, (long long)(job->window.min.y + y),
                             st == AE_ERROR_CORRUPT_DATA ? " is truncated or corrupt" : "",
                             exr_reason(job->src, rv));
        break;
      }
      if ((int64_t)ci.start_y != job->window.min.y + y)
        st = ae_report_error(AE_ERROR_CORRUPT_DATA,
                             AE_FN ": '%s': chunk %d starts at scanline %d, expected %lld",
                             job->path, chunk_number, (int)ci.start_y,
                             (long long)(job->window.min.y + y));
      else
        st = decode_chunk(job, &dec, &initialized, &ci, chunk_number, 0, y, job->width, rows);
    }
  } else {
    int32_t tile_w = 0, tile_h = 0, level_w = 0, level_h = 0;
    int64_t tx, ty, tiles_x, tiles_y;
    rv = exr_get_tile_sizes(job->ctxt, job->part, 0, 0, &tile_w, &tile_h);
    if (rv == EXR_ERR_SUCCESS)
      rv = exr_get_level_sizes(job->ctxt, job->part, 0, 0, &level_w, &level_h);
    if (rv != EXR_ERR_SUCCESS || tile_w <= 0 || tile_h <= 0 || level_w != job->width ||
        level_h != job->height)
      return ae_report_error(AE_ERROR_CORRUPT_DATA, AE_FN ": '%s': bad tile description: %s",
                             job->path, rv != EXR_ERR_SUCCESS ? exr_reason(job->src, rv)
                                                              : "tile or level size mismatch");
    tiles_x = (job->width + tile_w - 1) / tile_w;
    tiles_y = (job->height + tile_h - 1) / tile_h;
    for (ty = 0; ty < tiles_y && st == AE_SUCCESS; ++ty) {
      for (tx = 0; tx < tiles_x && st == AE_SUCCESS; ++tx, ++chunk_number) {
        exr_chunk_info_t ci;
        int64_t x0 = tx * tile_w, y0 = ty * tile_h;
        int64_t w = job->width - x0 < tile_w ? job->width - x0 : tile_w;
        int64_t h = job->height - y0 < tile_h ? job->height - y0 : tile_h;
        job->src->message[0] = '\0';
        rv = exr_read_tile_chunk_info(job->ctxt, job->part, (int)tx, (int)ty, 0, 0, &ci);
        if (rv != EXR_ERR_SUCCESS) {
          st = status_from_exr(job->src, rv);
          st = ae_report_error(st, AE_FN ": '%s': chunk %d (tile %lld, %lld)%s: %s", job->path,
                               chunk_number, (long long)tx, (long long)ty,
                               st == AE_ERROR_CORRUPT_DATA ? " is truncated or corrupt" : "",
                               exr_reason(job->src, rv));
          break;
        }
        st = decode_chunk(job, &dec, &initialized, &ci, chunk_number, x0, y0, w, h);
      }
    }
  }
  exr_decoding_destroy(job->ctxt, &dec);
  return st;
}

/* Whether this OpenEXRCore decodes the compression: DWAA/DWAB only from
   3.1.10 on. The run-time version counts (the library may be newer than the
   headers). */
static int core_decodes(exr_compression_t c) {
  int major = 0, minor = 0, patch = 0;
  const char *extra = NULL;
  if (c != EXR_COMPRESSION_DWAA && c != EXR_COMPRESSION_DWAB) return 1;
  exr_get_library_version(&major, &minor, &patch, &extra);
  return major * 10000 + minor * 100 + patch >= 30110;
}

/* The part, checked and walked by decode_part in validate_only mode, decoded
   by the OpenEXR C++ library into job->pixels. */
static ae_status decode_with_cxx(const exr_job *job, exr_storage_t storage) {
  ae__exr_cxx_request req;
  int k;
  memset(&req, 0, sizeof req);
  req.path = job->path;
  req.file = job->src->file;
  req.file_size = job->src->size;
  req.part = job->part;
  req.tiled = storage == EXR_STORAGE_TILED;
  req.channel_count = job->set.count;
  for (k = 0; k < job->set.count; ++k) {
    const exr_attr_string_t *name = &job->list->entries[job->set.index[k]].name;
    req.channel_names[k] = name->str;
    req.channel_name_lengths[k] = name->length;
  }
  req.min_x = job->window.min.x;
  req.min_y = job->window.min.y;
  req.width = job->width;
  req.height = job->height;
  req.pixels = job->pixels;
  return ae__exr_decode_part_cxx(&req);
}

/* Finds the part to read; reports the failure itself. */
static ae_status choose_part(exr_job *job, exr_storage_t *out_storage) {
  int parts = 0, p, saw_deep = 0, saw_chroma = 0;
  char names[160];
  exr_result_t rv = exr_get_count(job->ctxt, &parts);
  if (rv != EXR_ERR_SUCCESS || parts <= 0)
    return ae_report_error(AE_ERROR_CORRUPT_DATA, AE_FN ": '%s': no parts: %s", job->path,
                           exr_reason(job->src, rv));
  for (p = 0; p < parts; ++p) {
    exr_storage_t storage;
    const exr_attr_chlist_t *list = NULL;
    channel_set set;
    int chroma = 0;
    if (exr_get_storage(job->ctxt, p, &storage) != EXR_ERR_SUCCESS ||
        exr_get_channels(job->ctxt, p, &list) != EXR_ERR_SUCCESS || !list)
      continue;
    if (!pick_channels(list, &set, &chroma)) continue;
    if (storage != EXR_STORAGE_SCANLINE && storage != EXR_STORAGE_TILED) {
      saw_deep = 1;
      continue;
    }
    if (chroma) {
      saw_chroma = 1;
      continue;
    }
    job->part = p;
    job->set = set;
    job->list = list;
    *out_storage = storage;
    return AE_SUCCESS;
  }
  if (saw_deep)
    return ae_report_error(AE_ERROR_UNSUPPORTED, AE_FN ": '%s': deep data is not supported",
                           job->path);
  if (saw_chroma)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           AE_FN ": '%s': luminance/chroma (Y, RY, BY) images are not supported",
                           job->path);
  {
    const exr_attr_chlist_t *list = NULL;
    if (exr_get_channels(job->ctxt, 0, &list) != EXR_ERR_SUCCESS) list = NULL;
    describe_channels(list, names, sizeof names);
  }
  return ae_report_error(AE_ERROR_UNSUPPORTED,
                         AE_FN ": '%s': no R, G, B or Y channels (part 0 has: %s)", job->path,
                         names);
}

/* Header checks that need no pixel memory: types, sampling and size. */
static ae_status check_part(exr_job *job) {
  static const char *const kinds[] = {"uint", "half", "float"};
  exr_result_t rv;
  int k;
  for (k = 0; k < job->set.count; ++k) {
    const exr_attr_chlist_entry_t *e = &job->list->entries[job->set.index[k]];
    if (e->pixel_type != EXR_PIXEL_HALF && e->pixel_type != EXR_PIXEL_FLOAT)
      return ae_report_error(AE_ERROR_UNSUPPORTED,
                             AE_FN ": '%s': channel %.*s is %s; only half and float are supported",
                             job->path, e->name.length, e->name.str,
                             (unsigned)e->pixel_type < 3 ? kinds[e->pixel_type]
                                                         : "of unknown type");
    if (e->x_sampling != 1 || e->y_sampling != 1)
      return ae_report_error(AE_ERROR_UNSUPPORTED,
                             AE_FN ": '%s': channel %.*s is sub-sampled (%d x %d); not supported",
                             job->path, e->name.length, e->name.str, (int)e->x_sampling,
                             (int)e->y_sampling);
  }
  rv = exr_get_compression(job->ctxt, job->part, &job->compression);
  if (rv != EXR_ERR_SUCCESS)
    return ae_report_error(AE_ERROR_CORRUPT_DATA, AE_FN ": '%s': no compression: %s", job->path,
                           exr_reason(job->src, rv));
  rv = exr_get_data_window(job->ctxt, job->part, &job->window);
  if (rv != EXR_ERR_SUCCESS)
    return ae_report_error(AE_ERROR_CORRUPT_DATA, AE_FN ": '%s': no data window: %s", job->path,
                           exr_reason(job->src, rv));
  job->width = (int64_t)job->window.max.x - (int64_t)job->window.min.x + 1;
  job->height = (int64_t)job->window.max.y - (int64_t)job->window.min.y + 1;
  if (job->width <= 0 || job->height <= 0)
    return ae_report_error(AE_ERROR_CORRUPT_DATA,
                           AE_FN ": '%s': empty data window (%d, %d) - (%d, %d)", job->path,
                           (int)job->window.min.x, (int)job->window.min.y,
                           (int)job->window.max.x, (int)job->window.max.y);
  if (job->width > (int64_t)AE_MAX_MAP_DIMENSION || job->height > (int64_t)AE_MAX_MAP_DIMENSION ||
      (uint64_t)job->width * (uint64_t)job->height > (uint64_t)AE_MAX_MAP_PIXELS ||
      (uint64_t)job->width * (uint64_t)job->height >
          (uint64_t)SIZE_MAX / ((uint64_t)job->set.count * sizeof(float)))
    return ae_report_error(AE_ERROR_TOO_LARGE,
                           AE_FN ": '%s': data window %lld x %lld exceeds the limits "
                           "(%u per side, %llu pixels)",
                           job->path, (long long)job->width, (long long)job->height,
                           (unsigned)AE_MAX_MAP_DIMENSION,
                           (unsigned long long)AE_MAX_MAP_PIXELS);
  return AE_SUCCESS;
}

/* A header can claim any data window: before allocating the image, check
   that the file could hold it. Every chunk needs its 8-byte offset-table entry
   and at least an 8-byte chunk header, and no codec expands data by more than
   AE_EXR_MAX_EXPANSION (deflate's limit is about 1032:1, DWA's far below this
   bound), so a 300-byte file claiming 17 GB of pixels is corrupt. */
#define AE_EXR_MAX_EXPANSION ((uint64_t)1 << 20)

static ae_status check_plausible_size(const exr_job *job) {
  int32_t chunks = 0;
  exr_result_t rv = exr_get_chunk_count(job->ctxt, job->part, &chunks);
  if (rv != EXR_ERR_SUCCESS || chunks <= 0)
    return ae_report_error(AE_ERROR_CORRUPT_DATA, AE_FN ": '%s': cannot count the chunks: %s",
                           job->path, exr_reason(job->src, rv));
  uint64_t size = (uint64_t)job->src->size;
  uint64_t bytes = (uint64_t)job->width * (uint64_t)job->height * (uint64_t)job->set.count * 2u;
  if ((uint64_t)chunks * 16u > size || bytes / AE_EXR_MAX_EXPANSION > size)
    return ae_report_error(AE_ERROR_CORRUPT_DATA,
                           AE_FN ": '%s': a %lld x %lld image in %d chunks cannot fit in a file of "
                           "%llu bytes",
                           job->path, (long long)job->width, (long long)job->height, (int)chunks,
                           (unsigned long long)size);
  return AE_SUCCESS;
}

AE_API ae_status ae_envmap_load_exr(const char *path, const ae_envmap_options *options,
                                    ae_envmap **out_map) {
  exr_source src;
  exr_job job;
  exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
  exr_storage_t storage = EXR_STORAGE_SCANLINE;
  exr_result_t rv;
  ae_status st;
  int64_t end;
  char why[128];

  if (out_map) *out_map = NULL;
  if (!path || !out_map)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, AE_FN ": %s is NULL",
                           !path ? "path" : "out_map");

  memset(&src, 0, sizeof src);
  memset(&job, 0, sizeof job);
  job.path = path;
  job.src = &src;

  src.file = fopen(path, "rb");
  if (!src.file)
    return ae_report_error(AE_ERROR_IO, AE_FN ": '%s': cannot open: %s", path,
                           errno_text(errno, why, sizeof why));
  if (AE_FSEEK(src.file, 0, SEEK_END) != 0 || (end = (int64_t)AE_FTELL(src.file)) < 0) {
    st = ae_report_error(AE_ERROR_IO, AE_FN ": '%s': cannot determine the size: %s", path,
                         errno_text(errno, why, sizeof why));
    fclose(src.file);
    return st;
  }
  src.size = end;

  init.error_handler_fn = on_exr_error;
  init.user_data = &src;
  init.read_fn = read_source;
  init.size_fn = size_source;
  rv = exr_start_read(&job.ctxt, path, &init);
  if (rv != EXR_ERR_SUCCESS) {
    st = status_from_exr(&src, rv);
    st = ae_report_error(st, AE_FN ": '%s': %s: %s", path,
                         st == AE_ERROR_IO ? "cannot read" : "not a valid OpenEXR file",
                         exr_reason(&src, rv));
    goto done;
  }
  /* OpenEXRCore 3.1 reports some broken headers (a required attribute of the
     wrong type) through the error handler yet still opens them, and then
     crashes in the decoder: an error raised while opening is fatal here. */
  if (src.message[0] != '\0') {
    st = ae_report_error(AE_ERROR_CORRUPT_DATA, AE_FN ": '%s': not a valid OpenEXR file: %s", path,
                         src.message);
    goto done;
  }

  st = choose_part(&job, &storage);
  if (st == AE_SUCCESS) st = check_part(&job);
  if (st == AE_SUCCESS) st = check_plausible_size(&job);
  if (st != AE_SUCCESS) goto done;

  job.pixels = (float *)malloc((size_t)job.width * (size_t)job.height *
                               (size_t)job.set.count * sizeof(float));
  if (!job.pixels) {
    st = ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                         AE_FN ": '%s': cannot allocate %lld x %lld x %d floats", path,
                         (long long)job.width, (long long)job.height, job.set.count);
    goto done;
  }

  job.validate_only = !core_decodes(job.compression);
  st = decode_part(&job, storage);
  if (st == AE_ERROR_UNSUPPORTED && job.core_lacks_codec && !job.validate_only) {
    /* Not foreseen by core_decodes: let the C++ library decode the part,
       after checking every chunk as for DWA. */
    job.validate_only = 1;
    st = decode_part(&job, storage);
  }
  if (st == AE_SUCCESS && job.validate_only) st = decode_with_cxx(&job, storage);
  if (st == AE_SUCCESS) {
    ae_image_view view;
    view.pixels = job.pixels;
    view.width = (uint32_t)job.width;
    view.height = (uint32_t)job.height;
    view.channels = (uint32_t)job.set.count;
    view.row_stride = 0;
    st = ae_envmap_create(&view, options, out_map);
    if (st != AE_SUCCESS) {
      /* Add the file name; the core's message is copied first because
         ae_report_error overwrites the buffer it lives in. */
      char core[384];
      snprintf(core, sizeof core, "%s", ae_last_error_message());
      st = ae_report_error(st, AE_FN ": '%s': %s", path, core);
      *out_map = NULL;
    }
  }

done:
  free(job.pixels);
  free(job.sink);
  if (job.ctxt) exr_finish(&job.ctxt);
  fclose(src.file);
  return st;
}
