/* Procedural environment maps shared by the tests, benchmarks and examples
   (not part of the installed library). All images are RGB float, row-major,
   top row first, tightly packed (width * 3 floats per row), allocated with
   malloc; the caller frees them. Deterministic for given arguments. */
#ifndef AE_TESTMAPS_H
#define AE_TESTMAPS_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Smooth sky: bright blue-ish zenith fading to a dim horizon, a grey ground
   below the horizon (about 0.1-1.0 luminance). */
float *aet_make_sky(uint32_t width, uint32_t height);

/* Sky and ground as above plus a sun disc of the given angular radius
   (radians; 0 = about 0.5 degrees) at elevation `sun_elevation` (radians above
   the horizon) and azimuth `sun_azimuth` (radians, longitude of
   atan2(dir.x, dir.z)), whose radiance is `sun_contrast` times the mean sky
   radiance. Real-world sun: contrast 1e5 and more. */
float *aet_make_sun_sky(uint32_t width, uint32_t height, double sun_contrast,
                        double sun_elevation, double sun_azimuth, double sun_radius);

/* All pixels 0 except (hot_x, hot_y) = value (all three channels). */
float *aet_make_hot_pixel(uint32_t width, uint32_t height, uint32_t hot_x, uint32_t hot_y,
                          float value);

/* Every pixel = (value, value, value). */
float *aet_make_constant(uint32_t width, uint32_t height, float value);

/* Deterministic pseudo-random positive pixels in [lo, hi) (seeded). */
float *aet_make_noise(uint32_t width, uint32_t height, uint64_t seed, float lo, float hi);

/* Many small lights: a dim sky (0.02 of aet_make_sky) and 400 discs of 1 to
   4 pixels' radius (scaled with the width over 1024) anywhere on the sphere,
   luminance log-uniform in [1e2, 1e5], tinted (the peer benchmark's map). */
float *aet_make_lights(uint32_t width, uint32_t height);

/* Small deterministic PRNG (splitmix64 / PCG-quality) for tests and benches. */
typedef struct aet_rng { uint64_t state; } aet_rng;
void aet_rng_seed(aet_rng *rng, uint64_t seed);
uint64_t aet_rng_next_u64(aet_rng *rng);
/* Uniform float in [0, 1) with 24 random bits. */
float aet_rng_float(aet_rng *rng);
/* Uniform double in [0, 1) with 53 random bits. */
double aet_rng_double(aet_rng *rng);

#ifdef __cplusplus
}
#endif

#endif
