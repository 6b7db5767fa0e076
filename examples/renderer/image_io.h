/* Image output of the examples: EXR (OpenEXR C++ API), PNG (stb_image_write),
   PFM (raw floats, read by the benchmark's Python driver). */
#ifndef AE_RT_IMAGE_IO_H
#define AE_RT_IMAGE_IO_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* rgb: width x height x 3 floats, top row first. Return 0 on success. */
int rt_write_exr(const char *path, const float *rgb, uint32_t width, uint32_t height);
int rt_write_pfm(const char *path, const float *rgb, uint32_t width, uint32_t height);
/* 8-bit sRGB PNG: rgb times exposure, clamped to [0, 1], sRGB-encoded. */
int rt_write_png(const char *path, const float *rgb, uint32_t width, uint32_t height, float exposure);

/* Radiance .hdr through stb_image: width x height x 3 floats (malloc'd, top
   row first), NULL on failure. */
float *rt_load_hdr(const char *path, uint32_t *width, uint32_t *height);

#ifdef __cplusplus
}
#endif

#endif
