/* ae_render's option table (see cli.h). */
#include "cli.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../sky/sky.h"
#include "scene.h"

typedef enum opt_kind {
  K_SECTION, /* a heading of --help, not an option */
  K_SET,     /* flag: int target = 1 */
  K_CLEAR,   /* flag: int target = 0 */
  K_STR,     /* const char * */
  K_U32,
  K_U64,
  K_F32,
  K_F64,
  K_SIZE2,   /* "WxH" into uint32_t[2] */
  K_VEC3,    /* "X,Y,Z" into vec3 */
  K_CHOICE   /* one of `choices`: its string (values NULL) or values[i] into an int */
} opt_kind;

typedef struct opt {
  const char *name, *arg; /* arg: the value's name in --help */
  opt_kind kind;
  size_t off;             /* target: offset in rt_cli */
  const char *help;       /* lines after the first are indented under it */
  const char *const *choices;
  const int *values;
} opt;

static const char *const modes[] = {"uniform", "classical", "classical-comp", "adaptive", "adaptive-comp", NULL};
static const char *const sky_models[] = {"clear", "overcast", "night", NULL};
static const int sky_model_values[] = {AE_SKY_CLEAR, AE_SKY_OVERCAST, AE_SKY_NIGHT};
static const char *const estimators[] = {"all", "blocks", "naive", NULL};
static const int estimator_values[] = {AE_LEARN_PER_TILE_ALL, AE_LEARN_PER_TILE_BLOCKS, AE_LEARN_NAIVE};

#define F(field) offsetof(rt_cli, field)
#define SECTION(title) {title, NULL, K_SECTION, 0, NULL, NULL, NULL}

static const opt table[] = {
    SECTION("scene"),
    {"--scene", "NAME", K_STR, F(scene_name), "preset (see the list below), generated as OBJ under --scene-dir", NULL, NULL},
    {"--obj", "FILE.obj", K_STR, F(obj), "any Wavefront OBJ (+MTL); camera from FILE.cam or --cam", NULL, NULL},
    {"--cam", "FILE.cam", K_STR, F(cam), "camera/fog/sun file (eye, target, up, vfov, sun, sky, fog lines)", NULL, NULL},
    {"--scene-dir", "DIR", K_STR, F(scene_dir), "where presets and their skies are written (default out/scenes)", NULL, NULL},
    {"--env", "FILE", K_STR, F(env_path),
     "environment map, OpenEXR (.exr) or Radiance (.hdr) lat-long\n(default: a generated sun-and-sky map)", NULL, NULL},
    {"--sky", "WxH", K_SIZE2, F(sky_size), "resolution of the generated sky (default: the scene's)", NULL, NULL},
    {"--sun-ratio", "R", K_F32, F(sun_ratio), "sun / zenith-sky radiance of the generated sky (default 2e5)", NULL, NULL},
    {"--sun", "X,Y,Z", K_VEC3, F(sun), "sun direction of the generated sky (default: the scene's)", NULL, NULL},
    {"--sky-model", "M", K_CHOICE, F(sky_model),
     "generated sky: clear | overcast | night (default clear; --sun-ratio 0: no sun)", sky_models, sky_model_values},
    {"--sky-lights", "N", K_U32, F(sky_lights), "small lights (stars, lamps) in the generated sky (default 0)", NULL,
     NULL},
    {"--sky-light-ratio", "R", K_F32, F(sky_light_ratio), "their radiance at most / zenith-sky radiance (default 5e3)", NULL,
     NULL},
    {"--ground", "A", K_F32, F(ground_albedo),
     "the generated sky's lower hemisphere: A times the sky's mean (default 0.15;\n"
     "0: black, so that a surface facing up sees every direction the map lights)",
     NULL, NULL},
    SECTION("sampling"),
    {"--mode", "M", K_CHOICE, F(mode),
     "uniform | classical | classical-comp | adaptive | adaptive-comp\n(-comp: MIS compensation); default adaptive",
     modes, NULL},
    {"--tiles-u", "T", K_U32, F(ec.tile_rows), "tile rows T_u (T_v = 2 T_u; default 16)", NULL, NULL},
    {"--grid-y", "G", K_U32, F(ec.grid_rows), "light-grid rows G_y (G_x = 2 G_y; default 50)", NULL, NULL},
    {"--alpha", "A", K_F32, F(ec.alpha), "light-grid defensive share (library default)", NULL, NULL},
    {"--pool", "K", K_F32, F(ec.pool_points), "light-grid pooling pseudo-points (library default)", NULL, NULL},
    {"--split-tiles", "K", K_U32, F(ec.split_tiles), "light-grid tiles per cell that may split into sub-rectangles\n(0: off; library default)", NULL, NULL},
    {"--estimator", "E", K_CHOICE, F(ec.estimator), "all | blocks | naive (library default: all)", estimators,
     estimator_values},
    {"--learn-rays-per-cell", "R", K_F64, F(s.learn_rays_per_cell), "learning rays per visited cell at most (default 4096;\n2048 with --progressive)",
     NULL, NULL},
    {"--learn-spp", "F", K_F64, F(s.learn_spp), "learning paths per pixel (default 0.125)", NULL, NULL},
    {"--learn-secondary-points", "N", K_U32, F(s.learn_secondary_points),
     "learning points per cell from bounces (default 2)", NULL, NULL},
    {"--progressive", NULL, K_SET, F(s.progressive),
     "adaptive: also learn from the render's own light samples, committed\nafter 1, 2, 4 and 8 passes",
     NULL, NULL},
    SECTION("rendering"),
    {"--width", "W", K_U32, F(s.width), "image width (default 640)", NULL, NULL},
    {"--height", "H", K_U32, F(s.height), "image height (default 360)", NULL, NULL},
    {"--spp", "N", K_U32, F(s.spp), "samples per pixel (default 16)", NULL, NULL},
    {"--time", "S", K_F64, F(s.time_budget), "equal-time mode: learning + 1-spp passes until S seconds", NULL, NULL},
    {"--depth", "D", K_U32, F(s.max_depth), "bounces with light gathered (1 = direct light only; default 3)", NULL, NULL},
    {"--light-samples", "K", K_U32, F(s.light_samples), "environment samples per vertex, MIS-weighted (default 1)", NULL,
     NULL},
    {"--volume-samples", "M", K_U32, F(s.volume_samples),
     "fog: light-sampled points per medium segment, drawn from its transmittance,\n"
     "whether the path scatters there or not (0: light samples only where it scatters;\ndefault 1)",
     NULL, NULL},
    {"--seed", "S", K_U64, F(s.seed), "seed of every random stream (default 1)", NULL, NULL},
    {"--threads", "N", K_U32, F(s.threads), "threads (default: all cores)", NULL, NULL},
    {"--quiet", NULL, K_CLEAR, F(s.progress), "no progress bar", NULL, NULL},
    SECTION("output"),
    {"--out", "PREFIX", K_STR, F(out), "writes PREFIX.exr and PREFIX.png (default out/render; '' for none)", NULL, NULL},
    {"--pfm", "PATH", K_STR, F(pfm), "also raw floats (PFM)", NULL, NULL},
    {"--exposure", "E", K_F32, F(exposure), "PNG exposure (default 1)", NULL, NULL},
    {"--json", NULL, K_SET, F(json), "one JSON line with the timings and statistics on stdout", NULL, NULL},
};
#undef F
#undef SECTION

enum { NOPT = (int)(sizeof table / sizeof table[0]) };
_Static_assert(NOPT <= (int)sizeof(((rt_cli *)0)->given), "rt_cli.given holds a byte per table entry");

void rt_cli_init(rt_cli *c) {
  memset(c, 0, sizeof *c);
  c->scene_dir = "out/scenes";
  c->out = "out/render";
  c->mode = "adaptive";
  c->sun_ratio = 2e5f;
  c->sky_model = AE_SKY_CLEAR;
  c->sky_light_ratio = 5e3f;
  c->ground_albedo = 0.15f;
  c->exposure = 1.0f;
  c->sun = v3(0, 1, 0);
  rt_settings_init(&c->s);
  env_light_config_init(&c->ec);
}

static int parse_u64(const char *v, uint64_t max, uint64_t *out) {
  if (!*v || *v == '-' || *v == '+' || *v == ' ') return -1;
  char *end;
  errno = 0;
  unsigned long long x = strtoull(v, &end, 10);
  if (errno || *end || x > max) return -1;
  *out = (uint64_t)x;
  return 0;
}

static int parse_f64(const char *v, double *out) {
  char *end;
  errno = 0;
  double x = strtod(v, &end);
  if (!*v || *end || errno == ERANGE || !isfinite(x)) return -1;
  *out = x;
  return 0;
}

/* Parses one value into the entry's target; 0 on success. */
static int parse_value(const opt *o, const char *v, rt_cli *c) {
  char *t = (char *)c + o->off;
  uint64_t u;
  double d;
  switch (o->kind) {
  case K_STR:
    *(const char **)t = v;
    return 0;
  case K_U32:
    if (parse_u64(v, UINT32_MAX, &u)) return -1;
    *(uint32_t *)t = (uint32_t)u;
    return 0;
  case K_U64:
    if (parse_u64(v, UINT64_MAX, &u)) return -1;
    *(uint64_t *)t = u;
    return 0;
  case K_F32:
    if (parse_f64(v, &d) || fabs(d) > 3.4e38) return -1;
    *(float *)t = (float)d;
    return 0;
  case K_F64:
    if (parse_f64(v, &d)) return -1;
    *(double *)t = d;
    return 0;
  case K_SIZE2: {
    const char *x = strchr(v, 'x');
    uint64_t w, h;
    char buf[32];
    size_t n = x ? (size_t)(x - v) : 0;
    if (!x || n >= sizeof buf) return -1;
    memcpy(buf, v, n);
    buf[n] = 0;
    if (parse_u64(buf, UINT32_MAX, &w) || parse_u64(x + 1, UINT32_MAX, &h)) return -1;
    ((uint32_t *)t)[0] = (uint32_t)w;
    ((uint32_t *)t)[1] = (uint32_t)h;
    return 0;
  }
  case K_VEC3: {
    float f[3];
    const char *p = v;
    for (int k = 0; k < 3; ++k) {
      char *end;
      errno = 0;
      f[k] = strtof(p, &end);
      if (end == p || errno == ERANGE || !isfinite(f[k]) || *end != (k < 2 ? ',' : 0)) return -1;
      p = end + 1;
    }
    *(vec3 *)t = v3(f[0], f[1], f[2]);
    return 0;
  }
  case K_CHOICE:
    for (int k = 0; o->choices[k]; ++k)
      if (!strcmp(v, o->choices[k])) {
        if (o->values) *(int *)t = o->values[k];
        else *(const char **)t = o->choices[k];
        return 0;
      }
    return -1;
  default:
    return -1;
  }
}

static const opt *find(const char *name, int *index) {
  for (int i = 0; i < NOPT; ++i)
    if (table[i].kind != K_SECTION && !strcmp(table[i].name, name)) {
      if (index) *index = i;
      return &table[i];
    }
  return NULL;
}

int rt_cli_parse(rt_cli *c, int argc, char **argv, char *err, size_t err_size) {
  for (int i = 1; i < argc; ++i) {
    const char *a = argv[i];
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) return 1;
    int idx = 0;
    const opt *o = find(a, &idx);
    if (!o) {
      snprintf(err, err_size, "unknown option %s (--help)", a);
      return -1;
    }
    c->given[idx] = 1;
    if (o->kind == K_SET || o->kind == K_CLEAR) {
      *(int *)((char *)c + o->off) = o->kind == K_SET;
      continue;
    }
    if (i + 1 >= argc) {
      snprintf(err, err_size, "%s needs a value (--help)", a);
      return -1;
    }
    const char *v = argv[++i];
    if (parse_value(o, v, c)) {
      if (o->kind == K_CHOICE && !o->values) snprintf(err, err_size, "unknown %s %s", a + 2, v);
      else snprintf(err, err_size, "bad value for %s %s: %s (--help)", a, o->arg, v);
      return -1;
    }
  }
  static const struct {
    const char *name;
    env_mode mode;
    int comp;
  } mode_map[] = {{"uniform", ENV_UNIFORM, 0},   {"classical", ENV_CLASSICAL, 0}, {"classical-comp", ENV_CLASSICAL, 1},
                  {"adaptive", ENV_ADAPTIVE, 0}, {"adaptive-comp", ENV_ADAPTIVE, 1}};
  int known = 0;
  for (size_t k = 0; k < sizeof mode_map / sizeof mode_map[0]; ++k)
    if (!strcmp(c->mode, mode_map[k].name)) {
      c->ec.mode = mode_map[k].mode;
      c->ec.mis_compensation = mode_map[k].comp;
      known = 1;
    }
  if (!known) {
    snprintf(err, err_size, "unknown mode %s", c->mode);
    return -1;
  }
  const rt_settings *s = &c->s;
  if (!s->light_samples || s->light_samples > 1024) {
    snprintf(err, err_size, "--light-samples must be in [1, 1024]");
    return -1;
  }
  if (!(c->sun_ratio >= 0.0f) || !(c->sky_light_ratio > 0.0f) || c->sky_lights > 100000) {
    snprintf(err, err_size, "--sun-ratio must be >= 0, --sky-light-ratio > 0, --sky-lights at most 100000");
    return -1;
  }
  if (s->volume_samples > 64) {
    snprintf(err, err_size, "--volume-samples must be in [0, 64]");
    return -1;
  }
  if (!s->width || !s->height || s->width > 16384 || s->height > 16384 || (!s->spp && s->time_budget <= 0)) {
    snprintf(err, err_size, "bad image size or sample count");
    return -1;
  }
  if (!c->scene_name && !c->obj) c->scene_name = "interior";
  /* the reports follow the learning pass: half its budget does (320x180, 16 spp,
     equal-spp variance ratios interior 5.26 -> 5.10, blinds 1.64 -> 1.59,
     exterior 1.75 -> 1.72 for a third less learning time) */
  if (c->s.progressive && !rt_cli_given(c, "--learn-rays-per-cell")) c->s.learn_rays_per_cell = 2048.0;
  return 0;
}

int rt_cli_given(const rt_cli *c, const char *name) {
  int idx = 0;
  return find(name, &idx) ? c->given[idx] : 0;
}

void rt_cli_usage(FILE *f) {
  fprintf(f, "usage: ae_render [options]\n");
  for (int i = 0; i < NOPT; ++i) {
    const opt *o = &table[i];
    if (o->kind == K_SECTION) {
      fprintf(f, "%s:\n", o->name);
      continue;
    }
    char head[64];
    snprintf(head, sizeof head, "  %s%s%s", o->name, o->arg ? " " : "", o->arg ? o->arg : "");
    const char *h = o->help;
    int col = (int)strlen(head);
    fprintf(f, "%s", head);
    /* the help starts at column 26 (on the next line if the name is longer) */
    for (;;) {
      const char *nl = strchr(h, '\n');
      int n = nl ? (int)(nl - h) : (int)strlen(h);
      if (col >= 25) {
        fprintf(f, "\n");
        col = 0;
      }
      fprintf(f, "%*s%.*s\n", 26 - col, "", n, h);
      col = 0;
      if (!nl) break;
      h = nl + 1;
    }
  }
  fprintf(f, "  --help, -h              this text\nscene presets: %s\n", rt_scene_preset_names());
}
