/* The example renderer against analytic radiance and across sampling modes.
   0. The option table parses every kind of option and refuses bad values;
      the generated sky's overcast and night models are sound.
   1. A white diffuse plane (albedo 0.8) under a constant map (radiance 1) has
      radiance 0.8 everywhere: every mode (uniform, classical, classical with
      MIS compensation — whose compensated map is all zero —, adaptive,
      adaptive with compensation) must give it within error bars.
   2. A plane under a roof with one opening, lit by a sun-and-sky map:
      classical and adaptive agree within error bars over image blocks.
   3. Fog: light samples along every medium segment (--volume-samples)
      against the free-flight estimator, classical and adaptive, within error
      bars over image blocks.
   The scenes go through OBJ (written, then loaded by tinyobjloader). */
#include <adaptenv/adaptenv.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../examples/renderer/cli.h"
#include "../examples/renderer/render.h"
#include "../examples/renderer/scene.h"
#include "../examples/sky/sky.h"

static int failures = 0;
#define CHECK(c, ...)                      \
  do {                                     \
    if (!(c)) {                            \
      fprintf(stderr, "FAIL: " __VA_ARGS__); \
      fprintf(stderr, "\n");               \
      ++failures;                          \
    }                                      \
  } while (0)

static const char *mode_names[5] = {"uniform", "classical", "classical-comp", "adaptive", "adaptive-comp"};

static void mode_config(int m, env_light_config *ec, const rt_scene_desc *sc) {
  env_light_config_init(ec);
  ec->mode = m == 0 ? ENV_UNIFORM : m <= 2 ? ENV_CLASSICAL : ENV_ADAPTIVE;
  ec->mis_compensation = m == 2 || m == 4;
  ec->camera_position = sc->camera.eye;
  rt_camera_frame(&sc->camera, ec->world_to_camera);
  ec->threads = 2;
}

static int load_scene(const char *name, rt_scene_desc *sc) {
  rt_scene_desc gen;
  if (rt_scene_preset(name, &gen)) return -1;
  char base[512], obj[600], err[512];
  snprintf(base, sizeof base, "%s/%s", AE_TEST_RENDER_DIR, name);
  if (rt_scene_write(&gen, base)) return -1;
  *sc = gen;
  memset(&sc->mesh, 0, sizeof sc->mesh);
  rt_mesh_free(&gen.mesh);
  snprintf(obj, sizeof obj, "%s.obj", base);
  if (rt_load_obj(obj, &sc->mesh, err, sizeof err)) {
    fprintf(stderr, "%s\n", err);
    return -1;
  }
  return 0;
}

/* Adaptive renders learn from their own light samples too (--progressive). */
static int g_progressive = 0;

/* Renders `images` independent images; per block of bs x bs pixels, the mean
   over images of the block's mean luminance and its standard error. */
static int render_blocks_v(const rt_scene_desc *sc, const ae_envmap *map, int mode, uint32_t w, uint32_t h,
                           uint32_t spp, uint32_t light_samples, uint32_t volume_samples, int images, uint32_t bs,
                           double *mean, double *se) {
  env_light_config ec;
  mode_config(mode, &ec, sc);
  char err[512];
  env_light *env = env_light_create(map, &ec, err, sizeof err);
  if (!env) {
    fprintf(stderr, "%s\n", err);
    return -1;
  }
  uint32_t bx = w / bs, by = h / bs, nb = bx * by;
  double *s1 = calloc(nb, sizeof(double)), *s2 = calloc(nb, sizeof(double));
  float *rgb = malloc((size_t)w * h * 3 * sizeof(float));
  for (int k = 0; k < images; ++k) {
    rt_settings s;
    rt_settings_init(&s);
    s.width = w;
    s.height = h;
    s.spp = spp;
    s.seed = 1000 + (uint64_t)k;
    s.threads = 2;
    s.progress = 0;
    s.learn_spp = 0.5;
    s.progressive = g_progressive;
    s.light_samples = light_samples;
    s.volume_samples = volume_samples;
    rt_renderer *r = rt_renderer_create(sc, env, &s, err, sizeof err);
    rt_render_stats st;
    if (!r || rt_render(r, rgb, &st, err, sizeof err)) {
      fprintf(stderr, "render: %s\n", err);
      return -1;
    }
    rt_renderer_release(r);
    for (uint32_t b = 0; b < nb; ++b) {
      double m = 0.0;
      uint32_t x0 = (b % bx) * bs, y0 = (b / bx) * bs;
      for (uint32_t y = y0; y < y0 + bs; ++y)
        for (uint32_t x = x0; x < x0 + bs; ++x) {
          const float *p = rgb + 3 * ((size_t)y * w + x);
          m += 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
        }
      m /= (double)bs * bs;
      s1[b] += m;
      s2[b] += m * m;
    }
  }
  for (uint32_t b = 0; b < nb; ++b) {
    mean[b] = s1[b] / images;
    double var = (s2[b] - images * mean[b] * mean[b]) / (images - 1);
    se[b] = sqrt(fmax(var, 0.0) / images);
  }
  free(s1);
  free(s2);
  free(rgb);
  env_light_release(env);
  return 0;
}

static int render_blocks_k(const rt_scene_desc *sc, const ae_envmap *map, int mode, uint32_t w, uint32_t h,
                           uint32_t spp, uint32_t light_samples, int images, uint32_t bs, double *mean, double *se) {
  return render_blocks_v(sc, map, mode, w, h, spp, light_samples, 0, images, bs, mean, se);
}

static int render_blocks(const rt_scene_desc *sc, const ae_envmap *map, int mode, uint32_t w, uint32_t h, uint32_t spp,
                         int images, uint32_t bs, double *mean, double *se) {
  return render_blocks_k(sc, map, mode, w, h, spp, 1, images, bs, mean, se);
}

/* One adaptive render of the scene with `threads` threads. */
static float *render_once(const rt_scene_desc *sc, const ae_envmap *map, uint32_t threads) {
  env_light_config ec;
  mode_config(3, &ec, sc);
  ec.threads = threads;
  char err[512];
  env_light *env = env_light_create(map, &ec, err, sizeof err);
  if (!env) return NULL;
  rt_settings s;
  rt_settings_init(&s);
  s.width = 48;
  s.height = 32;
  s.spp = 2;
  s.seed = 7;
  s.threads = threads;
  s.progress = 0;
  s.learn_spp = 1.0;
  s.progressive = g_progressive;
  float *rgb = malloc((size_t)s.width * s.height * 3 * sizeof(float));
  rt_renderer *r = rt_renderer_create(sc, env, &s, err, sizeof err);
  rt_render_stats st;
  if (!r || rt_render(r, rgb, &st, err, sizeof err)) {
    free(rgb);
    rgb = NULL;
  }
  rt_renderer_release(r);
  env_light_release(env);
  return rgb;
}


/* The option table: every kind of value parses into its target, bad values
   and unknown options are refused with a message, --help stops parsing. */
static int parse_args(rt_cli *c, const char *const *args, char *err, size_t n) {
  char *argv[64];
  int argc = 0;
  argv[argc++] = (char *)"ae_render";
  for (; *args && argc < 64; ++args) argv[argc++] = (char *)*args;
  rt_cli_init(c);
  return rt_cli_parse(c, argc, argv, err, n);
}

static void test_cli(void) {
  rt_cli c;
  char err[256] = "";
  const char *ok[] = {"--scene", "fog", "--mode", "adaptive-comp", "--sky", "256x128", "--sun", "0.5,-1,2e-1",
                      "--estimator", "naive", "--spp", "7", "--seed", "18446744073709551615", "--learn-spp", "0.25",
                      "--alpha", "0.125", "--quiet", "--json", "--out", "", "--volume-samples", "3",
                      "--sky-model", "night", "--sky-lights", "40", "--sun-ratio", "0", NULL};
  CHECK(parse_args(&c, ok, err, sizeof err) == 0, "option table: valid line refused: %s", err);
  CHECK(!strcmp(c.scene_name, "fog") && !strcmp(c.mode, "adaptive-comp"), "option table: strings");
  CHECK(c.ec.mode == ENV_ADAPTIVE && c.ec.mis_compensation == 1, "option table: --mode applied");
  CHECK(c.sky_size[0] == 256 && c.sky_size[1] == 128, "option table: --sky");
  CHECK(c.sun.x == 0.5f && c.sun.y == -1.0f && c.sun.z == 0.2f && rt_cli_given(&c, "--sun"), "option table: --sun");
  CHECK(c.ec.estimator == AE_LEARN_NAIVE && c.s.spp == 7 && c.s.seed == UINT64_MAX, "option table: numbers");
  CHECK(c.s.learn_spp == 0.25 && c.ec.alpha == 0.125f && c.s.progress == 0 && c.json == 1 && !*c.out,
        "option table: floats and flags");
  CHECK(c.s.volume_samples == 3 && c.sky_model == AE_SKY_NIGHT && c.sky_lights == 40 && c.sun_ratio == 0.0f,
        "option table: fog and sky options");
  CHECK(!rt_cli_given(&c, "--env") && c.s.width == 640 && c.s.max_depth == 3, "option table: defaults kept");
  const char *defaults[] = {NULL};
  CHECK(parse_args(&c, defaults, err, sizeof err) == 0 && !strcmp(c.scene_name, "interior") &&
            c.ec.mode == ENV_ADAPTIVE && c.s.progress == 1,
        "option table: defaults");
  const char *bad[][3] = {{"--spp", "x", NULL},         {"--spp", "-1", NULL},        {"--spp", "4294967296", NULL},
                          {"--alpha", "nan", NULL},     {"--sky", "256", NULL},       {"--sun", "1,2", NULL},
                          {"--mode", "fast", NULL},     {"--estimator", "x", NULL},   {"--bogus", NULL, NULL},
                          {"--width", NULL, NULL},      {"--light-samples", "0", NULL}, {"--width", "0", NULL},
                          {"--volume-samples", "65", NULL}, {"--sky-model", "dusk", NULL}, {"--sun-ratio", "-1", NULL}};
  for (size_t k = 0; k < sizeof bad / sizeof bad[0]; ++k) {
    err[0] = 0;
    CHECK(parse_args(&c, bad[k], err, sizeof err) == -1 && err[0], "option table: %s %s accepted", bad[k][0],
          bad[k][1] ? bad[k][1] : "");
  }
  const char *help[] = {"--spp", "3", "-h", "--bogus", NULL};
  CHECK(parse_args(&c, help, err, sizeof err) == 1, "option table: -h");
  printf("option table: valid, default, %zu bad and help lines as expected\n", sizeof bad / sizeof bad[0]);
}

/* The generated sky's models: finite everywhere without a sun, the overcast
   sky three times brighter at the zenith than at the horizon, the night's
   small lights holding most of its energy. */
static void test_sky(void) {
  const uint32_t w = 256, h = 128;
  ae_sky_params p;
  ae_sky_params_init(&p);
  p.model = AE_SKY_OVERCAST;
  p.sun_ratio = 0.0f;
  float *img = ae_sky_make(w, h, &p);
  int finite = img != NULL;
  for (size_t i = 0; img && i < (size_t)w * h * 3; ++i) finite &= isfinite(img[i]) && img[i] >= 0.0f;
  CHECK(finite, "overcast sky without sun: non-finite or negative pixels");
  if (img) {
    double zen = img[1], hor = img[3 * ((size_t)(h / 2 - 1) * w) + 1];
    CHECK(fabs(zen / hor - 3.0) < 0.1, "overcast sky: zenith / horizon %.3f, expected 3", zen / hor);
  }
  free(img);
  ae_sky_params_init(&p);
  p.model = AE_SKY_NIGHT;
  p.sun_ratio = 0.0f;
  p.num_lights = 200;
  img = ae_sky_make(w, h, &p);
  ae_sky_params_init(&p);
  p.model = AE_SKY_NIGHT;
  p.sun_ratio = 0.0f;
  float *dark = ae_sky_make(w, h, &p);
  double e_all = 0.0, e_sky = 0.0;
  finite = img && dark;
  for (uint32_t y = 0; finite && y < h; ++y) {
    double omega = (cos(RT_PI * y / h) - cos(RT_PI * (y + 1.0) / h)) * 2.0 * RT_PI / w;
    for (uint32_t x = 0; x < w; ++x) {
      size_t i = 3 * ((size_t)y * w + x) + 1;
      finite &= isfinite(img[i]);
      e_all += img[i] * omega;
      e_sky += dark[i] * omega;
    }
  }
  CHECK(finite, "night sky: non-finite pixels");
  CHECK(e_all > 3.0 * e_sky, "night sky: its 200 lights hold %.3f of the energy", 1.0 - e_sky / e_all);
  printf("generated sky: overcast without sun finite, night sky's 200 lights hold %.2f of its energy\n",
         1.0 - e_sky / e_all);
  free(img);
  free(dark);
}

int main(void) {
  test_cli();
  test_sky();
  /* ---- 1: analytic radiance of a white diffuse plane under a constant map ---- */
  rt_scene_desc plane;
  if (load_scene("plane", &plane)) {
    fprintf(stderr, "FAIL: cannot load the plane scene\n");
    return 1;
  }
  {
    uint32_t mw = 64, mh = 32;
    float *c = malloc((size_t)mw * mh * 3 * sizeof(float));
    for (size_t i = 0; i < (size_t)mw * mh * 3; ++i) c[i] = 1.0f;
    ae_image_view view = {c, mw, mh, 3, 0};
    ae_envmap *map = NULL;
    CHECK(ae_envmap_create(&view, NULL, &map) == AE_SUCCESS, "constant map");
    free(c);
    for (int m = 0; m < 5 && map; ++m) {
      double mean[16], se[16];
      if (render_blocks(&plane, map, m, 64, 64, 2, 16, 16, mean, se)) {
        CHECK(0, "render %s", mode_names[m]);
        continue;
      }
      double worst = 0.0;
      for (int b = 0; b < 16; ++b) {
        double z = fabs(mean[b] - 0.8) / fmax(se[b], 1e-4);
        if (z > worst) worst = z;
        CHECK(z < 5.0, "plane %s block %d: %.5f +- %.5f, expected 0.8", mode_names[m], b, mean[b], se[b]);
      }
      printf("plane under constant map, %-14s: block 0 %.5f +- %.5f (expected 0.8), worst |z| %.2f\n",
             mode_names[m], mean[0], se[0], worst);
    }
    ae_envmap_release(map);
  }
  rt_mesh_free(&plane.mesh);

  /* ---- 2: occluded scene, classical against adaptive ---- */
  rt_scene_desc occ;
  if (load_scene("occluded", &occ)) {
    fprintf(stderr, "FAIL: cannot load the occluded scene\n");
    return 1;
  }
  {
    ae_sky_params sp;
    ae_sky_params_init(&sp);
    sp.sun_dir[0] = occ.sun_dir.x;
    sp.sun_dir[1] = occ.sun_dir.y;
    sp.sun_dir[2] = occ.sun_dir.z;
    sp.sun_ratio = 1e5f;
    float *sky = ae_sky_make(256, 128, &sp);
    ae_image_view view = {sky, 256, 128, 3, 0};
    ae_envmap *map = NULL;
    CHECK(ae_envmap_create(&view, NULL, &map) == AE_SUCCESS, "sky map");
    free(sky);
    double mc[16], sc[16], ma[16], sa[16], mac[16], sac[16];
    int ok = map && !render_blocks(&occ, map, 1, 64, 64, 16, 8, 16, mc, sc) &&
             !render_blocks(&occ, map, 3, 64, 64, 16, 8, 16, ma, sa) &&
             !render_blocks(&occ, map, 4, 64, 64, 16, 8, 16, mac, sac);
    CHECK(ok, "occluded renders");
    double worst = 0.0, worst_c = 0.0, vr = 0.0;
    for (int b = 0; ok && b < 16; ++b) {
      double z = fabs(mc[b] - ma[b]) / sqrt(sc[b] * sc[b] + sa[b] * sa[b] + 1e-12);
      double zc = fabs(mc[b] - mac[b]) / sqrt(sc[b] * sc[b] + sac[b] * sac[b] + 1e-12);
      worst = fmax(worst, z);
      worst_c = fmax(worst_c, zc);
      vr += (sc[b] * sc[b]) / fmax(sa[b] * sa[b], 1e-30) / 16.0;
      CHECK(z < 4.5, "occluded block %d: classical %.5f +- %.5f, adaptive %.5f +- %.5f", b, mc[b], sc[b], ma[b], sa[b]);
      CHECK(zc < 4.5, "occluded block %d: classical %.5f +- %.5f, adaptive-comp %.5f +- %.5f", b, mc[b], sc[b],
            mac[b], sac[b]);
    }
    printf("occluded scene: classical vs adaptive worst |z| %.2f, vs adaptive-comp %.2f; mean block variance "
           "ratio classical/adaptive %.2f\n",
           worst, worst_c, vr);
    /* several light samples per vertex (MIS with sample counts K and 1): the
       same expectation, classical and adaptive */
    double mk[16], sk[16], mck[16], sck[16];
    int okk = ok && !render_blocks_k(&occ, map, 3, 64, 64, 8, 4, 8, 16, mk, sk) &&
              !render_blocks_k(&occ, map, 1, 64, 64, 8, 4, 8, 16, mck, sck);
    CHECK(okk, "occluded renders with 4 light samples");
    double worst_k = 0.0;
    for (int b = 0; okk && b < 16; ++b) {
      double z = fabs(mc[b] - mk[b]) / sqrt(sc[b] * sc[b] + sk[b] * sk[b] + 1e-12);
      double zc = fabs(mc[b] - mck[b]) / sqrt(sc[b] * sc[b] + sck[b] * sck[b] + 1e-12);
      worst_k = fmax(worst_k, fmax(z, zc));
      CHECK(z < 4.5, "occluded block %d: classical %.5f +- %.5f, adaptive with 4 light samples %.5f +- %.5f", b, mc[b],
            sc[b], mk[b], sk[b]);
      CHECK(zc < 4.5, "occluded block %d: classical %.5f +- %.5f, classical with 4 light samples %.5f +- %.5f", b,
            mc[b], sc[b], mck[b], sck[b]);
    }
    printf("occluded scene, 4 light samples per vertex (classical and adaptive) against 1: worst |z| %.2f\n", worst_k);
    /* deterministic for a seed, whatever the number of threads (learning included) */
    float *a = map ? render_once(&occ, map, 1) : NULL, *b = map ? render_once(&occ, map, 3) : NULL;
    CHECK(a && b && !memcmp(a, b, 48 * 32 * 3 * sizeof(float)), "adaptive render differs between 1 and 3 threads");
    if (a && b) printf("adaptive render with 1 and 3 threads: %s\n", memcmp(a, b, 48 * 32 * 3 * sizeof(float)) ? "differ" : "identical");
    free(a);
    free(b);
    /* progressive learning (the passes' light samples reported, committed
       after 1, 2 and 4 passes): the same expectation, deterministic too */
    g_progressive = 1;
    double mp[16], sp_[16];
    int okp = ok && !render_blocks(&occ, map, 3, 64, 64, 16, 8, 16, mp, sp_);
    CHECK(okp, "occluded progressive renders");
    double worst_p = 0.0, vrp = 0.0;
    for (int b2 = 0; okp && b2 < 16; ++b2) {
      double z = fabs(mc[b2] - mp[b2]) / sqrt(sc[b2] * sc[b2] + sp_[b2] * sp_[b2] + 1e-12);
      worst_p = fmax(worst_p, z);
      vrp += (sc[b2] * sc[b2]) / fmax(sp_[b2] * sp_[b2], 1e-30) / 16.0;
      CHECK(z < 4.5, "occluded block %d: classical %.5f +- %.5f, adaptive progressive %.5f +- %.5f", b2, mc[b2],
            sc[b2], mp[b2], sp_[b2]);
    }
    printf("occluded scene: classical vs adaptive progressive worst |z| %.2f; mean block variance ratio %.2f\n",
           worst_p, vrp);
    a = map ? render_once(&occ, map, 1) : NULL;
    b = map ? render_once(&occ, map, 3) : NULL;
    CHECK(a && b && !memcmp(a, b, 48 * 32 * 3 * sizeof(float)),
          "progressive adaptive render differs between 1 and 3 threads");
    free(a);
    free(b);
    g_progressive = 0;
    ae_envmap_release(map);
  }
  rt_mesh_free(&occ.mesh);

  /* ---- 3: fog, light samples along every medium segment against the
     free-flight estimator (same integral), classical and adaptive ---- */
  rt_scene_desc fog;
  if (load_scene("fog", &fog)) {
    fprintf(stderr, "FAIL: cannot load the fog scene\n");
    return 1;
  }
  {
    ae_sky_params sp;
    ae_sky_params_init(&sp);
    sp.sun_dir[0] = fog.sun_dir.x;
    sp.sun_dir[1] = fog.sun_dir.y;
    sp.sun_dir[2] = fog.sun_dir.z;
    float *sky = ae_sky_make(256, 128, &sp);
    ae_image_view view = {sky, 256, 128, 3, 0};
    ae_envmap *map = NULL;
    CHECK(ae_envmap_create(&view, NULL, &map) == AE_SUCCESS, "fog sky map");
    free(sky);
    double m0[16], s0[16], m4[16], s4[16], ma[16], sa[16];
    int ok = map && !render_blocks_v(&fog, map, 1, 32, 32, 16, 1, 0, 8, 8, m0, s0) &&
             !render_blocks_v(&fog, map, 1, 32, 32, 16, 1, 4, 8, 8, m4, s4) &&
             !render_blocks_v(&fog, map, 3, 32, 32, 16, 2, 3, 8, 8, ma, sa);
    CHECK(ok, "fog renders");
    double worst = 0.0, vr = 0.0;
    for (int b = 0; ok && b < 16; ++b) {
      double z = fabs(m0[b] - m4[b]) / sqrt(s0[b] * s0[b] + s4[b] * s4[b] + 1e-12);
      double za = fabs(m0[b] - ma[b]) / sqrt(s0[b] * s0[b] + sa[b] * sa[b] + 1e-12);
      worst = fmax(worst, fmax(z, za));
      vr += (s0[b] * s0[b]) / fmax(s4[b] * s4[b], 1e-30) / 16.0;
      CHECK(z < 4.5, "fog block %d: free flight %.5f +- %.5f, 4 volume samples %.5f +- %.5f", b, m0[b], s0[b], m4[b],
            s4[b]);
      CHECK(za < 4.5, "fog block %d: free flight %.5f +- %.5f, adaptive with 3 volume samples %.5f +- %.5f", b, m0[b],
            s0[b], ma[b], sa[b]);
    }
    printf("fog: free flight against 4 volume samples (classical) and 3 (adaptive, 2 light samples): worst |z| %.2f; "
           "mean block variance ratio free flight / 4 volume samples %.2f\n",
           worst, vr);
    ae_envmap_release(map);
  }
  rt_mesh_free(&fog.mesh);
  if (failures) fprintf(stderr, "%d failures\n", failures);
  else printf("test_render: all passed\n");
  return failures ? 1 : 0;
}
