/* adaptenv: the environment map — pixels, orientation, importance weights.

   Orientation follows OpenEXR's lat-long convention: +Y is up, the top row
   looks up, longitude phi = atan2(dir.x, dir.z), and longitude decreases from
   +pi at the left edge to -pi at the right edge (the map's centre looks along +Z).

   Cell mapping (exact): pixel (x, y) of a W x H map covers
     u = 0.5 - phi / (2 pi)  in [x / W, (x + 1) / W)
     v = theta / pi          in [y / H, (y + 1) / H),  theta = acos(dir.y)
   so pixel edges, not centres, lie on the seam (u = 0 and 1, both phi = +-pi,
   the -Z direction) and the poles (v = 0 is +Y, v = 1 is -Y). A direction on
   the seam belongs to column 0; the poles belong to rows 0 and H - 1. This
   differs from OpenEXR's own helper, which puts pixel centres on the seam and
   poles (spacing W - 1, H - 1); renderers usually treat pixels as cells.

   Solid angle of every pixel in row y:
     Omega(y) = (2 pi / W) * (cos(pi y / H) - cos(pi (y + 1) / H)).
   Importance weight of pixel (x, y): w = max(0, I(x, y)) * Omega(y), with I the
   Rec.709 luminance 0.2126 R + 0.7152 G + 0.0722 B (or one chosen channel).

   Thread safety: a map is immutable after creation; every query may be called
   from any number of threads at once. */
#ifndef ADAPTENV_ENVMAP_H
#define ADAPTENV_ENVMAP_H

#include <adaptenv/export.h>
#include <adaptenv/status.h>
#include <stddef.h>
#include <stdint.h>

AE_EXTERN_C_BEGIN

typedef struct ae_envmap ae_envmap;

/* Largest accepted width or height, and pixel count. */
#define AE_MAX_MAP_DIMENSION (1u << 20)
#define AE_MAX_MAP_PIXELS (1ull << 34)

/* A caller's image in memory: float pixels, top row first. */
typedef struct ae_image_view {
  const float *pixels;
  uint32_t width;
  uint32_t height;
  uint32_t channels;      /* 1 (luminance), 3 (RGB) or 4 (RGBA; alpha ignored) */
  size_t row_stride;      /* bytes between rows, a multiple of 4; 0 = width * channels * 4 */
} ae_image_view;

typedef enum ae_importance {
  AE_IMPORTANCE_LUMINANCE = 0, /* Rec.709 luminance of RGB; the value itself for 1 channel */
  AE_IMPORTANCE_CHANNEL = 1    /* options.importance_channel alone */
} ae_importance;

/* What to do with NaN and +-Inf pixels. Negative values are always clamped to
   0 per channel (real DWAB-compressed maps have them) and counted in the info. */
typedef enum ae_nonfinite_policy {
  AE_NONFINITE_ERROR = 0, /* refuse the map with AE_ERROR_INVALID_PIXEL (default) */
  AE_NONFINITE_ZERO = 1   /* replace the channel by 0 and count it in the info */
} ae_nonfinite_policy;

typedef struct ae_envmap_options {
  size_t struct_size;          /* sizeof(ae_envmap_options); set by ae_envmap_options_init */
  ae_importance importance;    /* default AE_IMPORTANCE_LUMINANCE */
  uint32_t importance_channel; /* for AE_IMPORTANCE_CHANNEL; default 0 */
  ae_nonfinite_policy nonfinite; /* default AE_NONFINITE_ERROR */
  /* Rotation from world space to map space, row-major (map = R * world).
     Must be orthonormal with determinant +1 (tolerance 1e-4). Default identity. */
  float world_to_map[9];
  /* Threads used to copy and check the pixels; 0 = all online cores. */
  uint32_t num_threads;
} ae_envmap_options;

/* Fills defaults and struct_size. */
AE_API void ae_envmap_options_init(ae_envmap_options *options);

typedef struct ae_envmap_info {
  uint32_t width, height;
  uint32_t channels;          /* channels kept: 1 or 3 */
  uint64_t negative_clamped;  /* channel values < 0 that were set to 0 */
  uint64_t nonfinite_zeroed;  /* NaN/Inf channel values set to 0 (AE_NONFINITE_ZERO) */
  uint64_t positive_pixels;   /* pixels with importance > 0 */
  int is_constant;            /* every pixel has the same importance > 0 */
  double total_weight;        /* sum of importance weights (importance x solid angle) */
  size_t bytes;               /* memory held by the map */
} ae_envmap_info;

/* Copies the image (the caller's buffer may be freed afterwards). options may
   be NULL for defaults. */
AE_API ae_status ae_envmap_create(const ae_image_view *image,
                                  const ae_envmap_options *options,
                                  ae_envmap **out_map);
/* Accepts NULL. */
AE_API void ae_envmap_release(ae_envmap *map);

AE_API ae_status ae_envmap_get_info(const ae_envmap *map, ae_envmap_info *out_info);

/* Radiance (RGB; a 1-channel map gives its value in all three) of the pixel a
   world-space direction falls in (nearest pixel). dir need not be unit length
   but must be finite and non-zero. */
AE_API ae_status ae_envmap_eval(const ae_envmap *map, const float dir[3], float out_rgb[3]);

/* Pixel containing a world-space direction (rotation applied). */
AE_API ae_status ae_envmap_direction_to_pixel(const ae_envmap *map, const float dir[3],
                                              uint32_t *out_x, uint32_t *out_y);

/* World-space unit direction at continuous map coordinates (px, py) in pixel
   units: px in [0, W], py in [0, H]; the centre of pixel (x, y) is (x + 0.5, y + 0.5). */
AE_API ae_status ae_envmap_pixel_to_direction(const ae_envmap *map, double px, double py,
                                              float out_dir[3]);

/* Solid angle of every pixel in row y (steradians). */
AE_API ae_status ae_envmap_row_solid_angle(const ae_envmap *map, uint32_t y, double *out_omega);

/* Importance weight w of pixel (x, y): importance x solid angle. */
AE_API ae_status ae_envmap_pixel_weight(const ae_envmap *map, uint32_t x, uint32_t y,
                                        double *out_weight);

AE_EXTERN_C_END

#endif
