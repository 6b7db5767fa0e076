/* Procedural sun-and-sky lat-long environment map (adaptenv's orientation:
   +Y up, phi = atan2(x, z), pixel (x, y) covers u in [x/W, (x+1)/W),
   v = theta/pi in [y/H, (y+1)/H)). */
#ifndef AE_SKY_H
#define AE_SKY_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct ae_sky_params {
  float sun_dir[3];      /* towards the sun (normalised internally) */
  float sun_ratio;       /* sun disc radiance / zenith sky luminance; default 2e5 (>= 1e5) */
  float sun_radius_deg;  /* angular radius of the disc; default 0.27 */
  float sky_scale;       /* zenith sky luminance; default 1 */
  float ground_albedo;   /* lower hemisphere: this times the sky's mean; default 0.15 */
} ae_sky_params;

void ae_sky_params_init(ae_sky_params *p);
/* width x height x 3 floats (RGB, top row first), malloc'd; NULL on failure.
   The sun's pixels hold its exact coverage (solid-angle supersampling), so
   the sun's power does not depend on the resolution. */
float *ae_sky_make(uint32_t width, uint32_t height, const ae_sky_params *p);

#ifdef __cplusplus
}
#endif

#endif
