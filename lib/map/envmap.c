/* Environment map: validation and copy of the caller's pixels, orientation,
   solid angles and importance weights. */
#include "common/config_struct.h"
#include "map/envmap_internal.h"
#include "common/memory.h"
#include "common/parallel.h"

#include <stdlib.h>
#include <string.h>

void ae_envmap_options_init(ae_envmap_options *options) {
  if (!options)
    return;
  memset(options, 0, sizeof *options);
  options->struct_size = sizeof *options;
  options->importance = AE_IMPORTANCE_LUMINANCE;
  options->importance_channel = 0;
  options->nonfinite = AE_NONFINITE_ERROR;
  options->world_to_map[0] = options->world_to_map[4] = options->world_to_map[8] = 1.0f;
}

static ae_status check_rotation(const float r[9], int *rotated) {
  double worst = 0.0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double dot = 0.0;
      for (int k = 0; k < 3; ++k)
        dot += (double)r[3 * i + k] * r[3 * j + k];
      double e = fabs(dot - (i == j ? 1.0 : 0.0));
      if (!(e <= worst)) /* also catches NaN */
        worst = isnan(e) ? INFINITY : e;
    }
  double det = (double)r[0] * ((double)r[4] * r[8] - (double)r[5] * r[7]) -
               (double)r[1] * ((double)r[3] * r[8] - (double)r[5] * r[6]) +
               (double)r[2] * ((double)r[3] * r[7] - (double)r[4] * r[6]);
  if (!(worst <= 1e-4) || !(fabs(det - 1.0) <= 1e-4))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_envmap_create: world_to_map is not a rotation "
                           "(orthonormality error %g, determinant %g)",
                           worst, det);
  *rotated = !(r[0] == 1.0f && r[4] == 1.0f && r[8] == 1.0f && r[1] == 0.0f && r[2] == 0.0f &&
               r[3] == 0.0f && r[5] == 0.0f && r[6] == 0.0f && r[7] == 0.0f);
  return AE_SUCCESS;
}

static ae_status check_image(const ae_image_view *image, size_t *row_bytes) {
  if (image->width == 0 || image->height == 0)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_envmap_create: image is %ux%u",
                           image->width, image->height);
  if (image->width > AE_MAX_MAP_DIMENSION || image->height > AE_MAX_MAP_DIMENSION ||
      (uint64_t)image->width * image->height > AE_MAX_MAP_PIXELS)
    return ae_report_error(AE_ERROR_TOO_LARGE,
                           "ae_envmap_create: image %ux%u exceeds the limits (%u per side, "
                           "%llu pixels)",
                           image->width, image->height, AE_MAX_MAP_DIMENSION,
                           (unsigned long long)AE_MAX_MAP_PIXELS);
  if (image->channels != 1 && image->channels != 3 && image->channels != 4)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_envmap_create: %u channels (expected 1, 3 or 4)", image->channels);
  if (!image->pixels)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_envmap_create: image.pixels is NULL");
  size_t packed = (size_t)image->width * image->channels * sizeof(float);
  size_t stride = image->row_stride ? image->row_stride : packed;
  if (stride < packed)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_envmap_create: row_stride %zu is smaller than a row (%zu bytes)",
                           stride, packed);
  if (stride % sizeof(float) != 0)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_envmap_create: row_stride %zu is not a multiple of 4", stride);
  if (stride > SIZE_MAX / image->height)
    return ae_report_error(AE_ERROR_TOO_LARGE, "ae_envmap_create: image size overflows");
  *row_bytes = stride;
  return AE_SUCCESS;
}

static void compute_rows(ae_envmap *m) {
  const double dphi = 2.0 * AE_PI / m->width;
  for (uint32_t y = 0; y <= m->height; ++y)
    m->cos_edge[y] = cos(AE_PI * y / m->height);
  m->cos_edge[0] = 1.0;
  m->cos_edge[m->height] = -1.0;
  for (uint32_t y = 0; y < m->height; ++y) {
    /* cos(a) - cos(b) = 2 sin((a+b)/2) sin((b-a)/2): no cancellation at the poles. */
    double a = AE_PI * y / m->height, b = AE_PI * (y + 1) / m->height;
    m->row_omega[y] = dphi * 2.0 * sin(0.5 * (a + b)) * sin(0.5 * (b - a));
  }
}

typedef struct {
  uint64_t negatives, nonfinite, positive;
  double sum;       /* importance summed along the row, in order */
  double first;     /* importance of the row's first pixel */
  int constant;     /* every pixel of the row has importance `first` */
  uint32_t bad_x;   /* first non-finite pixel refused, or UINT32_MAX */
  uint32_t bad_c;
  float bad_value;
} row_stats;

typedef struct {
  ae_envmap *m;
  const ae_image_view *image;
  size_t stride;
  ae_nonfinite_policy policy;
  row_stats *rows;
} copy_job;

static void copy_row(void *context, uint32_t y, uint32_t worker) {
  copy_job *job = (copy_job *)context;
  ae_envmap *m = job->m;
  row_stats *st = &job->rows[y];
  const uint32_t in_ch = job->image->channels, out_ch = m->channels, w = m->width;
  const float *src = (const float *)((const char *)job->image->pixels + job->stride * y);
  float *dst = m->pixels + (size_t)y * w * out_ch;
  memset(st, 0, sizeof *st);
  st->bad_x = UINT32_MAX;
  st->constant = 1;
  /* Branch-free clamp and count (it vectorises); find the culprit only if
     the row is refused. */
  uint32_t negatives = 0, nonfinite = 0;
  if (in_ch == out_ch) {
    const uint32_t n = w * out_ch;
    for (uint32_t i = 0; i < n; ++i) {
      float v = src[i];
      uint32_t bad = !(v - v == 0.0f); /* v - v is NaN for NaN and +-Inf */
      uint32_t neg = (v < 0.0f) & !bad;
      nonfinite += bad;
      negatives += neg;
      dst[i] = (bad | neg) ? 0.0f : v;
    }
  } else { /* RGBA -> RGB */
    for (uint32_t x = 0; x < w; ++x)
      for (uint32_t c = 0; c < 3; ++c) {
        float v = src[(size_t)x * 4 + c];
        uint32_t bad = !(v - v == 0.0f);
        uint32_t neg = (v < 0.0f) & !bad;
        nonfinite += bad;
        negatives += neg;
        dst[(size_t)x * 3 + c] = (bad | neg) ? 0.0f : v;
      }
  }
  if (nonfinite && job->policy == AE_NONFINITE_ERROR) {
    for (uint32_t x = 0; x < w && st->bad_x == UINT32_MAX; ++x)
      for (uint32_t c = 0; c < out_ch; ++c) {
        float v = src[(size_t)x * in_ch + c];
        if (!isfinite(v)) {
          st->bad_x = x;
          st->bad_c = c;
          st->bad_value = v;
          break;
        }
      }
    return;
  }
  st->negatives = negatives;
  st->nonfinite = nonfinite;
  const double first = ae__importance(m, dst);
  uint32_t positive = 0, differ = 0;
  double sum = 0.0;
  if (out_ch == 1) {
    for (uint32_t x = 0; x < w; ++x) {
      double imp = (double)dst[x];
      positive += imp > 0.0;
      differ += imp != first;
      sum += imp;
    }
  } else {
    for (uint32_t x = 0; x < w; ++x) {
      double imp = ae__importance3(m->coeff, dst + (size_t)x * 3);
      positive += imp > 0.0;
      differ += imp != first;
      sum += imp;
    }
  }
  st->first = first;
  st->constant = differ == 0;
  st->positive = positive;
  st->sum = sum;
}

/* Copies, clamps and validates the pixels (rows in parallel); fills the info
   counters, reduced in row order so they do not depend on threads. */
static ae_status copy_pixels(ae_envmap *m, const ae_image_view *image, size_t stride,
                             ae_nonfinite_policy policy, uint32_t num_threads) {
  row_stats *rows = (row_stats *)malloc(sizeof(row_stats) * m->height);
  if (!rows)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "ae_envmap_create: out of memory");
  copy_job job = {m, image, stride, policy, rows};
  ae__parallel_for(ae__parallel_workers(num_threads, m->height), m->height, copy_row, &job);
  ae_envmap_info *info = &m->info;
  int constant = 1;
  double total = 0.0;
  for (uint32_t y = 0; y < m->height; ++y) {
    const row_stats *st = &rows[y];
    if (st->bad_x != UINT32_MAX) {
      ae_status bad = ae_report_error(
          AE_ERROR_INVALID_PIXEL,
          "ae_envmap_create: pixel (%u, %u) channel %u is %s "
          "(use AE_NONFINITE_ZERO to replace such values by 0)",
          st->bad_x, y, st->bad_c, isnan(st->bad_value) ? "NaN" : "infinite");
      free(rows);
      return bad;
    }
    info->negative_clamped += st->negatives;
    info->nonfinite_zeroed += st->nonfinite;
    info->positive_pixels += st->positive;
    constant = constant && st->constant && st->first == rows[0].first;
    total += st->sum * m->row_omega[y];
  }
  info->is_constant = constant && rows[0].first > 0.0;
  info->total_weight = total;
  free(rows);
  return AE_SUCCESS;
}

ae_status ae_envmap_create(const ae_image_view *image, const ae_envmap_options *options,
                           ae_envmap **out_map) {
  if (!out_map)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_envmap_create: out_map is NULL");
  *out_map = NULL;
  if (!image)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_envmap_create: image is NULL");
  ae_envmap_options opt;
  ae_envmap_options_init(&opt);
  if (options) {
    ae_status s = ae__read_config(&opt, sizeof opt, options, sizeof opt, "ae_envmap_create",
                                  "ae_envmap_options");
    if (s != AE_SUCCESS)
      return s;
  }
  size_t stride = 0;
  ae_status s = check_image(image, &stride);
  if (s != AE_SUCCESS)
    return s;
  if (opt.importance != AE_IMPORTANCE_LUMINANCE && opt.importance != AE_IMPORTANCE_CHANNEL)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_envmap_create: unknown importance %d",
                           (int)opt.importance);
  if (opt.nonfinite != AE_NONFINITE_ERROR && opt.nonfinite != AE_NONFINITE_ZERO)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_envmap_create: unknown nonfinite policy %d", (int)opt.nonfinite);
  uint32_t kept = image->channels == 1 ? 1u : 3u;
  if (opt.importance == AE_IMPORTANCE_CHANNEL && opt.importance_channel >= kept)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_envmap_create: importance_channel %u but the map keeps %u "
                           "channel(s) (alpha is ignored)",
                           opt.importance_channel, kept);
  int rotated = 0;
  s = check_rotation(opt.world_to_map, &rotated);
  if (s != AE_SUCCESS)
    return s;

  ae_envmap *m = (ae_envmap *)calloc(1, sizeof *m);
  size_t count = (size_t)image->width * image->height * kept;
  if (m) {
    m->pixels = (float *)ae__alloc_large(count * sizeof(float));
    m->row_omega = (double *)malloc(sizeof(double) * image->height);
    m->cos_edge = (double *)malloc(sizeof(double) * ((size_t)image->height + 1));
  }
  if (!m || !m->pixels || !m->row_omega || !m->cos_edge) {
    ae_envmap_release(m);
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                           "ae_envmap_create: out of memory for a %ux%u map (%zu bytes)",
                           image->width, image->height, count * sizeof(float));
  }
  m->width = image->width;
  m->height = image->height;
  m->channels = kept;
  m->importance = kept == 1 ? AE_IMPORTANCE_LUMINANCE : opt.importance;
  m->importance_channel = opt.importance_channel;
  if (m->importance == AE_IMPORTANCE_CHANNEL) {
    m->coeff[0] = m->coeff[1] = m->coeff[2] = 0.0;
    m->coeff[opt.importance_channel] = 1.0;
  } else {
    m->coeff[0] = 0.2126;
    m->coeff[1] = 0.7152;
    m->coeff[2] = 0.0722;
  }
  memcpy(m->world_to_map, opt.world_to_map, sizeof m->world_to_map);
  m->rotated = rotated;
  compute_rows(m);
  s = copy_pixels(m, image, stride, opt.nonfinite, opt.num_threads);
  if (s != AE_SUCCESS) {
    ae_envmap_release(m);
    return s;
  }
  m->info.width = m->width;
  m->info.height = m->height;
  m->info.channels = kept;
  m->info.bytes = sizeof *m + count * sizeof(float) +
                  sizeof(double) * (2 * (size_t)m->height + 1);
  *out_map = m;
  return AE_SUCCESS;
}

void ae_envmap_release(ae_envmap *map) {
  if (!map)
    return;
  free(map->pixels);
  free(map->row_omega);
  free(map->cos_edge);
  free(map);
}

ae_status ae_envmap_get_info(const ae_envmap *map, ae_envmap_info *out_info) {
  if (!map || !out_info)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_envmap_get_info: NULL argument");
  *out_info = map->info;
  return AE_SUCCESS;
}

ae_status ae_envmap_eval(const ae_envmap *map, const float dir[3], float out_rgb[3]) {
  if (!map || !dir || !out_rgb)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_envmap_eval: NULL argument");
  if (!ae__direction_ok(dir))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_envmap_eval: direction (%g, %g, %g) is zero or not finite",
                           (double)dir[0], (double)dir[1], (double)dir[2]);
  uint32_t x, y;
  ae__world_dir_to_pixel(map, dir, &x, &y);
  const float *p = ae__pixel(map, x, y);
  if (map->channels == 1) {
    out_rgb[0] = out_rgb[1] = out_rgb[2] = p[0];
  } else {
    out_rgb[0] = p[0];
    out_rgb[1] = p[1];
    out_rgb[2] = p[2];
  }
  return AE_SUCCESS;
}

ae_status ae_envmap_direction_to_pixel(const ae_envmap *map, const float dir[3], uint32_t *out_x,
                                       uint32_t *out_y) {
  if (!map || !dir || !out_x || !out_y)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_envmap_direction_to_pixel: NULL argument");
  if (!ae__direction_ok(dir))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_envmap_direction_to_pixel: direction (%g, %g, %g) is zero or "
                           "not finite",
                           (double)dir[0], (double)dir[1], (double)dir[2]);
  ae__world_dir_to_pixel(map, dir, out_x, out_y);
  return AE_SUCCESS;
}

ae_status ae_envmap_pixel_to_direction(const ae_envmap *map, double px, double py,
                                       float out_dir[3]) {
  if (!map || !out_dir)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_envmap_pixel_to_direction: NULL argument");
  if (!(px >= 0.0 && px <= map->width && py >= 0.0 && py <= map->height))
    return ae_report_error(AE_ERROR_OUT_OF_RANGE,
                           "ae_envmap_pixel_to_direction: (%g, %g) outside [0, %u] x [0, %u]", px,
                           py, map->width, map->height);
  double d[3];
  ae__uv_to_map_dir(px / map->width, py / map->height, d);
  ae__map_to_world(map, d, out_dir);
  return AE_SUCCESS;
}

ae_status ae_envmap_row_solid_angle(const ae_envmap *map, uint32_t y, double *out_omega) {
  if (!map || !out_omega)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_envmap_row_solid_angle: NULL argument");
  if (y >= map->height)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_envmap_row_solid_angle: row %u >= %u", y,
                           map->height);
  *out_omega = map->row_omega[y];
  return AE_SUCCESS;
}

ae_status ae_envmap_pixel_weight(const ae_envmap *map, uint32_t x, uint32_t y,
                                 double *out_weight) {
  if (!map || !out_weight)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_envmap_pixel_weight: NULL argument");
  if (x >= map->width || y >= map->height)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE,
                           "ae_envmap_pixel_weight: pixel (%u, %u) outside %ux%u", x, y,
                           map->width, map->height);
  *out_weight = ae__importance(map, ae__pixel(map, x, y)) * map->row_omega[y];
  return AE_SUCCESS;
}
