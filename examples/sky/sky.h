/* Procedural sun-and-sky lat-long environment map (adaptenv's orientation:
   +Y up, phi = atan2(x, z), pixel (x, y) covers u in [x/W, (x+1)/W),
   v = theta/pi in [y/H, (y+1)/H)). */
#ifndef AE_SKY_H
#define AE_SKY_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum ae_sky_model {
  AE_SKY_CLEAR = 0,    /* blue, paler at the horizon, a glow around the sun */
  AE_SKY_OVERCAST = 1, /* grey, CIE overcast: zenith three times the horizon, no glow */
  AE_SKY_NIGHT = 2     /* dark blue, brighter at the horizon, no glow */
} ae_sky_model;

typedef struct ae_sky_params {
  float sun_dir[3];      /* towards the sun (normalised internally) */
  float sun_ratio;       /* sun disc radiance / zenith sky luminance; default 2e5; 0 = no sun */
  float sun_radius_deg;  /* angular radius of the disc; default 0.27 */
  float sky_scale;       /* zenith sky luminance; default 1 */
  float ground_albedo;   /* lower hemisphere: this times the sky's mean; default 0.15 */
  ae_sky_model model;    /* default AE_SKY_CLEAR */
  /* Small lights (stars, distant lamps): num_lights discs of light_radius_deg
     at directions above the horizon drawn from light_seed, each of radiance
     light_ratio times the zenith sky luminance times a factor in [0.2, 1]. */
  uint32_t num_lights;   /* default 0 */
  float light_ratio;     /* default 5e3 */
  float light_radius_deg; /* default 0.25 */
  uint32_t light_seed;   /* default 1 */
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
