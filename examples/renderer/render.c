#define _DEFAULT_SOURCE
/* The example path tracer (see render.h). */
#include "render.h"

#include <embree3/rtcore.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#define TILE 16
#define EPS 1e-4f

void rt_settings_init(rt_settings *s) {
  memset(s, 0, sizeof *s);
  s->width = 640;
  s->height = 360;
  s->spp = 16;
  s->max_depth = 3;
  s->light_samples = 1;
  s->seed = 1;
  s->progress = 1;
  s->learn_rays_per_cell = 4096.0;
  s->learn_spp = 0.125;
  s->learn_secondary_points = 2;
  s->volume_samples = 1;
}

struct rt_renderer {
  RTCDevice device;
  RTCScene scene;
  rt_scene_desc desc; /* shallow copy: the mesh stays the caller's */
  vec3 *normals;      /* geometric normal per triangle */
  env_light *env;
  rt_settings s;
  vec3 cam_o, cam_fwd, cam_right, cam_up;
  float tan_half;
  uint32_t learn_rays_full; /* the light's rays per learning point (none left out) */
};

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double cpu_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void rt_camera_frame(const rt_camera *c, float m[9]) {
  vec3 f = v_norm(v_sub(c->target, c->eye));
  vec3 r = v_norm(v_cross(f, c->up));
  vec3 u = v_cross(r, f);
  vec3 rows[3] = {v_scale(r, -1.0f), u, f};
  for (int i = 0; i < 3; ++i) {
    m[3 * i] = rows[i].x;
    m[3 * i + 1] = rows[i].y;
    m[3 * i + 2] = rows[i].z;
  }
}

rt_renderer *rt_renderer_create(const rt_scene_desc *scene, env_light *env, const rt_settings *s, char *err,
                                size_t err_size) {
  rt_renderer *r = (rt_renderer *)calloc(1, sizeof *r);
  if (!r) return NULL;
  r->desc = *scene;
  r->env = env;
  r->s = *s;
  if (!r->s.threads) {
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    r->s.threads = n > 0 ? (uint32_t)n : 1u;
  }
  char cfg[64];
  snprintf(cfg, sizeof cfg, "threads=%u", r->s.threads);
  r->device = rtcNewDevice(cfg);
  if (!r->device) {
    snprintf(err, err_size, "rtcNewDevice failed");
    free(r);
    return NULL;
  }
  const rt_mesh *m = &scene->mesh;
  r->scene = rtcNewScene(r->device);
  rtcSetSceneFlags(r->scene, RTC_SCENE_FLAG_ROBUST);
  RTCGeometry g = rtcNewGeometry(r->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  float *vb = (float *)rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                               m->num_vertices);
  unsigned *ib = (unsigned *)rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                     3 * sizeof(unsigned), m->num_triangles);
  memcpy(vb, m->positions, (size_t)m->num_vertices * 3 * sizeof(float));
  memcpy(ib, m->indices, (size_t)m->num_triangles * 3 * sizeof(unsigned));
  rtcCommitGeometry(g);
  rtcAttachGeometry(r->scene, g);
  rtcReleaseGeometry(g);
  rtcCommitScene(r->scene);
  r->normals = (vec3 *)malloc((size_t)m->num_triangles * sizeof(vec3));
  for (uint32_t t = 0; t < m->num_triangles; ++t) {
    const float *a = m->positions + 3 * (size_t)m->indices[3 * t], *b = m->positions + 3 * (size_t)m->indices[3 * t + 1],
                *c = m->positions + 3 * (size_t)m->indices[3 * t + 2];
    vec3 e1 = v3(b[0] - a[0], b[1] - a[1], b[2] - a[2]), e2 = v3(c[0] - a[0], c[1] - a[1], c[2] - a[2]);
    r->normals[t] = v_norm(v_cross(e1, e2));
  }
  const rt_camera *c = &scene->camera;
  r->cam_o = c->eye;
  r->cam_fwd = v_norm(v_sub(c->target, c->eye));
  r->cam_right = v_norm(v_cross(r->cam_fwd, c->up));
  r->cam_up = v_cross(r->cam_right, r->cam_fwd);
  r->tan_half = tanf(0.5f * c->vfov_deg * RT_PI / 180.0f);
  return r;
}

void rt_renderer_release(rt_renderer *r) {
  if (!r) return;
  rtcReleaseScene(r->scene);
  rtcReleaseDevice(r->device);
  free(r->normals);
  free(r);
}

/* ---- rays ---- */

typedef struct hit {
  int valid;
  float t;
  vec3 p, n; /* n faces the incoming ray */
  uint32_t prim;
} hit;

static hit intersect(const rt_renderer *r, vec3 o, vec3 d) {
  struct RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  struct RTCRayHit rh;
  rh.ray.org_x = o.x;
  rh.ray.org_y = o.y;
  rh.ray.org_z = o.z;
  rh.ray.dir_x = d.x;
  rh.ray.dir_y = d.y;
  rh.ray.dir_z = d.z;
  rh.ray.tnear = 0.0f;
  rh.ray.tfar = INFINITY;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.flags = 0;
  rh.ray.time = 0.0f;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(r->scene, &ctx, &rh);
  hit h;
  memset(&h, 0, sizeof h);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) {
    h.t = INFINITY;
    return h;
  }
  h.valid = 1;
  h.t = rh.ray.tfar;
  h.prim = rh.hit.primID;
  h.p = v_add(o, v_scale(d, h.t));
  vec3 n = r->normals[h.prim];
  h.n = v_dot(n, d) > 0.0f ? v_scale(n, -1.0f) : n;
  return h;
}

static int occluded(const rt_renderer *r, vec3 o, vec3 d) {
  struct RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  struct RTCRay ray;
  ray.org_x = o.x;
  ray.org_y = o.y;
  ray.org_z = o.z;
  ray.dir_x = d.x;
  ray.dir_y = d.y;
  ray.dir_z = d.z;
  ray.tnear = 0.0f;
  ray.tfar = INFINITY;
  ray.mask = 0xFFFFFFFFu;
  ray.flags = 0;
  ray.time = 0.0f;
  rtcOccluded1(r->scene, &ctx, &ray);
  return ray.tfar < 0.0f;
}

/* Medium interval of the ray inside the fog sphere, clipped to [0, tmax]. */
static int fog_interval(const rt_renderer *r, vec3 o, vec3 d, float tmax, float *t0, float *t1) {
  const rt_fog *f = &r->desc.fog;
  if (!f->enabled) return 0;
  vec3 oc = v_sub(o, f->center);
  float b = v_dot(oc, d), c = v_dot(oc, oc) - f->radius * f->radius, disc = b * b - c;
  if (disc <= 0.0f) return 0;
  float sq = sqrtf(disc), a0 = -b - sq, a1 = -b + sq;
  if (a0 < 0.0f) a0 = 0.0f;
  if (a1 > tmax) a1 = tmax;
  if (a1 <= a0) return 0;
  *t0 = a0;
  *t1 = a1;
  return 1;
}

/* Transmittance towards the environment from o along d (0 if blocked). */
static float env_transmittance(const rt_renderer *r, vec3 o, vec3 d) {
  if (occluded(r, o, d)) return 0.0f;
  float t0, t1;
  if (!fog_interval(r, o, d, INFINITY, &t0, &t1)) return 1.0f;
  return expf(-(r->desc.fog.sigma_s + r->desc.fog.sigma_a) * (t1 - t0));
}

/* ---- BSDF: diffuse kd / pi + modified Phong ks (n + 2) / (2 pi) cos^n ---- */

static float glossy_prob(const rt_material *m) {
  float ld = v_lum(m->kd), lg = v_lum(m->ks);
  return lg > 0.0f ? lg / (ld + lg) : 0.0f;
}

static vec3 reflect_dir(vec3 wo, vec3 n) { return v_sub(v_scale(n, 2.0f * v_dot(n, wo)), wo); }

static void bsdf_eval(const rt_material *m, vec3 n, vec3 wo, vec3 wi, vec3 *f, float *pdf) {
  float cosi = v_dot(n, wi);
  if (cosi <= 0.0f) {
    *f = v3(0, 0, 0);
    *pdf = 0.0f;
    return;
  }
  float pg = glossy_prob(m);
  *f = v_scale(m->kd, 1.0f / RT_PI);
  *pdf = (1.0f - pg) * cosi / RT_PI;
  if (pg > 0.0f) {
    float ca = v_dot(reflect_dir(wo, n), wi);
    if (ca > 0.0f) {
      float p = powf(ca, m->exponent);
      *f = v_add(*f, v_scale(m->ks, (m->exponent + 2.0f) / (2.0f * RT_PI) * p));
      *pdf += pg * (m->exponent + 1.0f) / (2.0f * RT_PI) * p;
    }
  }
}

/* Samples wi; returns 0 when the sample is below the surface. */
static int bsdf_sample(const rt_material *m, vec3 n, vec3 wo, rt_rng *rng, vec3 *wi) {
  float pg = glossy_prob(m), us = rt_rng_float(rng), u1 = rt_rng_float(rng), u2 = rt_rng_float(rng);
  vec3 axis = n;
  float ct;
  if (us < pg) {
    axis = reflect_dir(wo, n);
    ct = powf(u1, 1.0f / (m->exponent + 1.0f));
  } else {
    ct = sqrtf(u1);
  }
  float st = sqrtf(fmaxf(0.0f, 1.0f - ct * ct)), ph = 2.0f * RT_PI * u2;
  vec3 t, b;
  v_basis(axis, &t, &b);
  *wi = v_norm(v_add(v_add(v_scale(t, st * cosf(ph)), v_scale(b, st * sinf(ph))), v_scale(axis, ct)));
  return v_dot(*wi, n) > 0.0f;
}

static float mis(float a, float b) {
  a *= a;
  b *= b;
  return a + b > 0.0f ? a / (a + b) : 0.0f;
}

static vec3 uniform_sphere(float u0, float u1) {
  float z = 1.0f - 2.0f * u0, r = sqrtf(fmaxf(0.0f, 1.0f - z * z)), ph = 2.0f * RT_PI * u1;
  return v3(r * cosf(ph), z, r * sinf(ph));
}

/* Per-thread counters; the tick sums time the render's calls into the light
   (cell lookup, sampling, pdf, radiance) and its shadow rays. Padded to a
   cache line so that threads do not share one. */
typedef struct counters {
  uint64_t camera, shadow, learning;
  uint64_t t_cell, t_sample, t_pdf, t_eval, t_shadow, t_render, t_report;
  uint64_t report_cpu_ns; /* the thread's CPU time inside report flushes */
  char pad[128 - 11 * sizeof(uint64_t)];
} counters;

/* A cheap clock for the timings above: the time-stamp counter where there is
   one, else the monotonic clock in ns. Both run while a thread is descheduled
   (a loaded machine), so the calls' shares of the workers' rendering time
   (t_render) are converted to seconds of the render's CPU time. */
#if defined(__x86_64__) || defined(__i386__)
#include <x86intrin.h>
static inline uint64_t tick(void) { return __rdtsc(); }
#else
static inline uint64_t tick(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}
#endif
#define TIMED(cnt, field, stmt) \
  do {                          \
    uint64_t t_ = tick();       \
    stmt;                       \
    (cnt)->field += tick() - t_; \
  } while (0)

static void camera_ray(const rt_renderer *r, uint32_t x, uint32_t y, rt_rng *rng, vec3 *d) {
  float sx = ((float)x + rt_rng_float(rng)) / (float)r->s.width * 2.0f - 1.0f;
  float sy = 1.0f - ((float)y + rt_rng_float(rng)) / (float)r->s.height * 2.0f;
  float aspect = (float)r->s.width / (float)r->s.height;
  *d = v_norm(v_add(r->cam_fwd, v_add(v_scale(r->cam_right, sx * aspect * r->tan_half),
                                      v_scale(r->cam_up, sy * r->tan_half))));
}

/* ---- learning ---- */

typedef struct vis_ctx {
  const rt_renderer *r;
  vec3 p, n;
  int volume;
  uint64_t rays;
  uint64_t occluded; /* rays below the surface's horizon or not fully transmitted */
  uint32_t expected; /* rays of a learning point with none left out */
} vis_ctx;

static float learning_visibility(void *vctx, const float dir[3]) {
  vis_ctx *c = (vis_ctx *)vctx;
  vec3 d = v3(dir[0], dir[1], dir[2]);
  float cosv = 1.0f;
  if (!c->volume) {
    cosv = v_dot(c->n, d);
    if (cosv <= 0.0f) { /* no ray needed */
      c->occluded++;
      return 0.0f;
    }
  }
  c->rays++;
  float tr = env_transmittance(c->r, c->p, d);
  c->occluded += !(tr >= 1.0f);
  return cosv * tr;
}

/* Learning runs in steps so that the result does not depend on thread
   interleaving: (1) trace the learning paths and record their vertices,
   (2) keep, per cell, the first cell_cap vertices in path order, (3) trace
   the library's learning rays of each cell's first kept vertex, (4) those of
   the other kept vertices of the cells where (3) saw occlusion (a ray
   blocked, attenuated or below the surface): a cell whose first point sees
   every direction has nothing to learn and stays classical (the library's
   sums do not depend on the order of the reports). */
typedef struct learn_vertex {
  vec3 p, n;
  uint32_t cell;
  int volume; /* -1: no vertex */
  uint64_t seed;
} learn_vertex;

static void learning_path(const rt_renderer *r, uint64_t index, learn_vertex *out, counters *cnt) {
  uint64_t npix = (uint64_t)r->s.width * r->s.height;
  rt_rng rng = rt_rng_make(r->s.seed ^ 0x6c6561726eull, index, 7);
  uint64_t pix = rt_rng_u64(&rng) % npix;
  vec3 o = r->cam_o, d;
  camera_ray(r, (uint32_t)(pix % r->s.width), (uint32_t)(pix / r->s.width), &rng, &d);
  const rt_fog *fog = &r->desc.fog;
  float sigma_t = fog->sigma_s + fog->sigma_a;
  for (uint32_t depth = 0; depth < r->s.max_depth; ++depth) out[depth].volume = -1;
  for (uint32_t depth = 0; depth < r->s.max_depth; ++depth) {
    hit h = intersect(r, o, d);
    cnt->camera++;
    learn_vertex *v = &out[depth];
    v->seed = rt_mix64(index * 8 + depth + (r->s.seed << 40));
    float t0, t1;
    if (fog_interval(r, o, d, h.t, &t0, &t1)) {
      float t = t0 - logf(1.0f - rt_rng_float(&rng)) / sigma_t;
      if (t < t1) {
        vec3 p = v_add(o, v_scale(d, t));
        v->p = p;
        v->n = v3(0, 1, 0);
        v->volume = 1;
        v->cell = env_light_cell(r->env, p);
        o = p;
        d = uniform_sphere(rt_rng_float(&rng), rt_rng_float(&rng));
        continue;
      }
    }
    if (!h.valid) break;
    vec3 p = v_add(h.p, v_scale(h.n, EPS * fmaxf(1.0f, fabsf(h.t))));
    v->p = p;
    v->n = h.n;
    v->volume = 0;
    v->cell = env_light_cell(r->env, h.p);
    const rt_material *m = &r->desc.mesh.mats[r->desc.mesh.materials[h.prim]];
    vec3 wi, wo = v_scale(d, -1.0f);
    if (!bsdf_sample(m, h.n, wo, &rng, &wi)) break;
    o = p;
    d = wi;
  }
}

/* Returns whether any of the point's rays saw occlusion. */
static int learn_vertex_rays(const rt_renderer *r, const learn_vertex *v, counters *cnt) {
  vis_ctx c = {r, v->p, v->n, v->volume, 0, 0, r->learn_rays_full};
  uint32_t n = env_light_learn_point(r->env, v->cell, v->seed, v->volume ? NULL : &v->n, learning_visibility, &c);
  cnt->learning += c.rays;
  /* rays left out behind the surface are occlusion too */
  return c.occluded > 0 || n < c.expected;
}

/* ---- threads ---- */

typedef struct job {
  rt_renderer *r;
  float *accum; /* sums over passes */
  uint32_t pass, passes_total;
  uint32_t tiles_x, tiles_y;
  _Atomic uint32_t next;
  _Atomic uint64_t done_units;
  _Atomic int failed; /* a worker could not allocate its scratch memory */
  uint64_t learn_paths;
  int learning; /* 1: trace learning paths, 2: trace learning rays of kept vertices */
  int reporting; /* progressive learning: the pass reports its light samples */
  learn_vertex *verts;
  uint64_t *kept;
  uint64_t num_kept;
  _Atomic uint8_t *cell_occluded; /* per cell: its first point saw occlusion (step 2 of learning) */
  counters cnt[64];
} job;

/* ---- rendering: one tile's paths advance together, a bounce at a time ----

   Every stage gathers the tile's requests of one kind and hands them to the
   light in one batch call (cells, samples, pdfs: the library's SIMD batch
   kernels), instead of one call per sample. Each path draws from its own
   random stream in the same order as a path traced alone would, so the
   image depends on the seed only, not on threads or batching. */

#define MAX_PATHS (TILE * TILE)
#define BATCH 1024 /* light samples per batch call at most */

typedef enum cont_kind { CONT_NONE = 0, CONT_SURFACE, CONT_VOLUME } cont_kind;

typedef struct path {
  vec3 o, d, beta, L;
  float prev_pdf; /* BSDF/phase pdf of the direction that led here; 0 = camera */
  float prev_c;   /* the light strategy's sample count in that vertex's MIS */
  float vc;       /* that count at the vertex it continues from (prev_c afterwards) */
  uint32_t prev_cell;
  rt_rng rng;
  /* the vertex the path continues from after next-event estimation */
  cont_kind cont;
  vec3 vp, vq, vn, vwo; /* offset point, point of the cell, normal, outgoing */
  uint32_t vmat, vcell;
} path;

/* One next-event estimation: light_samples shadow rays from p. */
typedef struct nee_req {
  vec3 p, q;  /* shadow-ray origin; the point whose cell samples */
  vec3 n, wo; /* surfaces: normal and outgoing direction */
  vec3 w;     /* throughput of the estimate */
  float c;    /* the light strategy's sample count in the MIS weight */
  uint32_t path, mat, cell;
  int volume; /* 1: phase function, else the surface's BSDF */
  int vertex; /* 1: its point is the path's vertex (cell looked up there) */
} nee_req;

typedef struct scratch {
  path paths[MAX_PATHS];
  uint32_t pix[MAX_PATHS];
  uint32_t active[MAX_PATHS];
  nee_req *reqs;
  uint32_t reqs_cap;
  /* escapes: paths whose ray left the scene, weighted by the light's pdf */
  uint32_t esc[MAX_PATHS], esc_cell[MAX_PATHS];
  float esc_dir[3 * MAX_PATHS];
  vec3 esc_w[MAX_PATHS];
  /* batch buffers */
  float pts[3 * BATCH], u[2 * BATCH], dirs[3 * BATCH], pdf[BATCH];
  uint32_t cells[BATCH], idx[BATCH], tiles[BATCH];
  int oom; /* a request list could not grow */
  int reporting; /* progressive learning: this pass reports its light samples */
  int need_cells; /* the light samples by cell, or reports need them */
  env_report_buf rb;
} scratch;

static nee_req *add_req(scratch *sc, uint32_t *n) {
  if (*n == sc->reqs_cap) {
    uint32_t cap = sc->reqs_cap ? 2 * sc->reqs_cap : 4 * MAX_PATHS;
    nee_req *q = (nee_req *)realloc(sc->reqs, (size_t)cap * sizeof *q);
    if (!q) {
      sc->oom = 1;
      return NULL;
    }
    sc->reqs = q;
    sc->reqs_cap = cap;
  }
  return &sc->reqs[(*n)++];
}

/* Cells of the points gathered in sc->pts (n of them) into out. */
static void lookup_cells(const rt_renderer *r, scratch *sc, uint32_t n, uint32_t *out, counters *cnt) {
  if (!n) return;
  if (!sc->need_cells) {
    memset(out, 0, n * sizeof *out);
    return;
  }
  TIMED(cnt, t_cell, env_light_cell_batch(r->env, n, sc->pts, out));
}

static uint64_t thread_cpu_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

/* Hands the thread's reports to the light: timed on the cheap clock (its
   share of the render) and on the thread's CPU clock (a system call, once
   per ENV_REPORT_BATCH reports), which a loaded machine does not inflate. */
static void flush_reports(const rt_renderer *r, scratch *sc, counters *cnt) {
  const uint64_t c0 = thread_cpu_ns();
  TIMED(cnt, t_report, env_light_flush_reports(r->env, &sc->rb));
  cnt->report_cpu_ns += thread_cpu_ns() - c0;
}

/* Appends a light sample to the thread's report buffer; only handing a full
   buffer to the light is timed (two clock reads per sample would cost about
   as much as filling its report). */
static void report_sample(const rt_renderer *r, scratch *sc, counters *cnt, uint32_t cell, uint32_t tile, vec3 wl,
                          float pl, float tr, float cosr, vec3 Le) {
  env_light_report(r->env, &sc->rb, cell, tile, wl, pl, tr, cosr, Le);
  if (sc->rb.n == ENV_REPORT_BATCH) flush_reports(r, sc, cnt);
}

/* Runs requests [b, e): cells, uniforms (from each path's stream, in request
   order), one batch of samples, then the shadow rays. */
static void run_nee(const rt_renderer *r, scratch *sc, uint32_t b, uint32_t e, counters *cnt) {
  const uint32_t nl = r->s.light_samples ? r->s.light_samples : 1;
  const float fl = (float)nl, phase = 1.0f / (4.0f * RT_PI);
  uint32_t np = 0;
  for (uint32_t i = b; i < e; ++i) {
    nee_req *q = &sc->reqs[i];
    if (q->vertex) {
      q->cell = sc->paths[q->path].vcell;
      continue;
    }
    sc->pts[3 * np] = q->q.x;
    sc->pts[3 * np + 1] = q->q.y;
    sc->pts[3 * np + 2] = q->q.z;
    sc->idx[np++] = i;
  }
  lookup_cells(r, sc, np, sc->cells, cnt);
  for (uint32_t k = 0; k < np; ++k) sc->reqs[sc->idx[k]].cell = sc->cells[k];
  uint32_t ns = 0;
  for (uint32_t i = b; i < e; ++i) {
    nee_req *q = &sc->reqs[i];
    rt_rng *rng = &sc->paths[q->path].rng;
    for (uint32_t k = 0; k < nl; ++k, ++ns) {
      sc->u[2 * ns] = rt_rng_float(rng);
      sc->u[2 * ns + 1] = rt_rng_float(rng);
      sc->cells[ns] = q->cell;
    }
  }
  TIMED(cnt, t_sample,
        env_light_sample_batch(r->env, ns, sc->cells, sc->u, sc->dirs, sc->pdf, sc->reporting ? sc->tiles : NULL));
  ns = 0;
  for (uint32_t i = b; i < e; ++i) {
    const nee_req *q = &sc->reqs[i];
    path *P = &sc->paths[q->path];
    const rt_material *m = q->volume ? NULL : &r->desc.mesh.mats[q->mat];
    for (uint32_t k = 0; k < nl; ++k, ++ns) {
      float pl = sc->pdf[ns];
      if (!(pl > 0.0f)) continue;
      vec3 wl = v3(sc->dirs[3 * ns], sc->dirs[3 * ns + 1], sc->dirs[3 * ns + 2]);
      vec3 f = v3(0, 0, 0);
      float pb = phase;
      const float cosr = m ? v_dot(q->n, wl) : 1.0f;
      if (m) {
        bsdf_eval(m, q->n, q->wo, wl, &f, &pb);
        if (!(pb > 0.0f)) {
          /* below the surface: a sample the light could have spent elsewhere */
          if (sc->reporting)
            report_sample(r, sc, cnt, q->cell, sc->tiles[ns], wl, pl, 0.0f, cosr, v3(0, 0, 0));
          continue;
        }
      }
      float tr;
      TIMED(cnt, t_shadow, tr = env_transmittance(r, q->p, wl));
      cnt->shadow++;
      if (!(tr > 0.0f)) {
        if (sc->reporting)
          report_sample(r, sc, cnt, q->cell, sc->tiles[ns], wl, pl, 0.0f, cosr, v3(0, 0, 0));
        continue;
      }
      vec3 Le;
      TIMED(cnt, t_eval, Le = env_light_eval(r->env, wl));
      if (sc->reporting)
        report_sample(r, sc, cnt, q->cell, sc->tiles[ns], wl, pl, tr, cosr, Le);
      if (m) {
        float cosl = v_dot(q->n, wl);
        P->L = v_add(P->L, v_scale(v_mul(v_mul(q->w, f), Le), cosl * tr / (fl * pl) * mis(q->c * pl, pb)));
      } else {
        P->L = v_add(P->L, v_scale(v_mul(q->w, Le), phase * tr / (fl * pl) * mis(q->c * pl, phase)));
      }
    }
  }
}

/* Adds an escape of path i with throughput w. */
static void add_escape(scratch *sc, const path *P, uint32_t i, vec3 w, uint32_t *nesc) {
  uint32_t k = (*nesc)++;
  sc->esc[k] = i;
  sc->esc_w[k] = w;
  sc->esc_cell[k] = P->prev_cell;
  sc->esc_dir[3 * k] = P->d.x;
  sc->esc_dir[3 * k + 1] = P->d.y;
  sc->esc_dir[3 * k + 2] = P->d.z;
}

/* One ray's segment with volume_samples > 0: next-event estimation along the
   whole medium interval, whether or not the path scatters in it. Of the
   radiance T(t) sigma_s L_s(t) dt + T L_end arriving over the segment:
   - in-scattering: M distance samples, stratified, from the transmittance
     on [t0, t1] (density sigma_t e^(-sigma_t (t - t0)) / (1 - T)), each with
     light_samples light samples; MIS against phase sampling with the joint
     sample count M K / (1 - T) (M K samples at a density 1 / (1 - T) times
     that of the free flight that places the phase-sampled vertex);
   - the end: the surface's light samples and the map seen past it, weighted
     by T, always;
   - the path goes on by free flight: it scatters with probability 1 - T
     (phase sampling, throughput sigma_s / sigma_t), else it continues from
     the surface with its throughput unchanged (T / T).
   The same integral as the free-flight estimator's, with in-scattered light
   estimated on every segment instead of on the fraction that scatters. */
static void segment(const rt_renderer *r, scratch *sc, path *P, uint32_t i, const hit *h, int in_fog, float t0,
                    float t1, uint32_t depth, uint32_t *nreq, uint32_t *nesc) {
  const rt_fog *fog = &r->desc.fog;
  const float sigma_t = fog->sigma_s + fog->sigma_a;
  const uint32_t M = r->s.volume_samples, nl = r->s.light_samples ? r->s.light_samples : 1;
  const float fl = (float)nl;
  float omT = in_fog ? -expm1f(-sigma_t * (t1 - t0)) : 0.0f, T = 1.0f - omT;
  vec3 beta = P->beta;
  int live = depth < r->s.max_depth;
  /* the free-flight decision first: it tells whether the surface is the vertex */
  float ts = INFINITY;
  if (in_fog) ts = t0 - logf(1.0f - rt_rng_float(&P->rng)) / sigma_t;
  int scatter = in_fog && ts < t1;
  float cseg = omT > 0.0f ? (float)M * fl / omT : 0.0f;
  if (in_fog && live && omT > 0.0f) {
    vec3 w = v_scale(beta, fog->sigma_s / sigma_t * omT / (float)M);
    for (uint32_t k = 0; k < M; ++k) {
      float u = ((float)k + rt_rng_float(&P->rng)) / (float)M;
      float t = t0 - log1pf(-u * omT) / sigma_t;
      if (t > t1) t = t1;
      nee_req *q = add_req(sc, nreq);
      if (!q) return;
      q->p = q->q = v_add(P->o, v_scale(P->d, t));
      q->w = w;
      q->c = cseg;
      q->path = i;
      q->volume = 1;
      q->vertex = 0;
    }
  }
  if (!h->valid) {
    add_escape(sc, P, i, v_scale(beta, T), nesc);
  } else if (live) {
    vec3 p = v_add(h->p, v_scale(h->n, EPS * fmaxf(1.0f, fabsf(h->t))));
    nee_req *q = add_req(sc, nreq);
    if (!q) return;
    q->p = p;
    q->q = h->p;
    q->n = h->n;
    q->wo = v_scale(P->d, -1.0f);
    q->w = v_scale(beta, T);
    q->c = fl;
    q->path = i;
    q->mat = r->desc.mesh.materials[h->prim];
    q->volume = 0;
    q->vertex = !scatter;
    if (!scatter) {
      P->cont = CONT_SURFACE;
      P->vmat = q->mat;
      P->vwo = q->wo;
      P->vn = h->n;
      P->vq = h->p;
      P->vp = p;
    }
  }
  if (scatter && live) {
    P->beta = v_scale(beta, fog->sigma_s / sigma_t);
    P->cont = CONT_VOLUME;
    P->vp = P->vq = v_add(P->o, v_scale(P->d, ts));
    P->vc = cseg;
  }
}

/* Renders one tile's pixels for pass j->pass and adds them to the sums. */
static void render_tile(const rt_renderer *r, const job *j, uint32_t x0, uint32_t y0, scratch *sc, counters *cnt) {
  const rt_fog *fog = &r->desc.fog;
  const float sigma_t = fog->sigma_s + fog->sigma_a, phase = 1.0f / (4.0f * RT_PI);
  const uint32_t nl = r->s.light_samples ? r->s.light_samples : 1;
  const float fl = (float)nl;
  uint32_t na = 0;
  for (uint32_t y = y0; y < y0 + TILE && y < r->s.height; ++y)
    for (uint32_t x = x0; x < x0 + TILE && x < r->s.width; ++x) {
      path *P = &sc->paths[na];
      sc->pix[na] = y * r->s.width + x;
      P->rng = rt_rng_make(r->s.seed, (uint64_t)sc->pix[na], j->pass);
      camera_ray(r, x, y, &P->rng, &P->d);
      P->o = r->cam_o;
      P->beta = v3(1, 1, 1);
      P->L = v3(0, 0, 0);
      P->prev_pdf = 0.0f;
      P->prev_c = fl;
      P->prev_cell = 0;
      sc->active[na] = na;
      ++na;
    }
  const uint32_t npaths = na, nvs = r->s.volume_samples;
  for (uint32_t depth = 0; na > 0; ++depth) {
    /* 1: trace, and decide each path's events at this bounce */
    uint32_t nreq = 0, nesc = 0;
    for (uint32_t a = 0; a < na; ++a) {
      uint32_t i = sc->active[a];
      path *P = &sc->paths[i];
      P->cont = CONT_NONE;
      hit h = intersect(r, P->o, P->d);
      cnt->camera++;
      float t0, t1;
      int in_fog = fog_interval(r, P->o, P->d, h.t, &t0, &t1);
      if (nvs) {
        segment(r, sc, P, i, &h, in_fog, t0, t1, depth, &nreq, &nesc);
        continue;
      }
      if (in_fog) {
        /* free-flight distance sampling inside the medium interval; passing
           through has probability T, which cancels the transmittance */
        float t = t0 - logf(1.0f - rt_rng_float(&P->rng)) / sigma_t;
        if (t < t1) {
          /* volume scattering event */
          P->beta = v_scale(P->beta, fog->sigma_s / sigma_t);
          if (depth >= r->s.max_depth) continue;
          vec3 p = v_add(P->o, v_scale(P->d, t));
          P->cont = CONT_VOLUME;
          P->vp = P->vq = p;
          P->vc = fl;
          nee_req *q = add_req(sc, &nreq);
          if (!q) continue;
          q->p = q->q = p;
          q->w = P->beta;
          q->c = fl;
          q->path = i;
          q->volume = 1;
          q->vertex = 1;
          continue;
        }
      }
      if (!h.valid) {
        sc->esc[nesc] = i;
        sc->esc_w[nesc] = P->beta;
        sc->esc_cell[nesc] = P->prev_cell;
        sc->esc_dir[3 * nesc] = P->d.x;
        sc->esc_dir[3 * nesc + 1] = P->d.y;
        sc->esc_dir[3 * nesc + 2] = P->d.z;
        ++nesc;
        continue;
      }
      if (depth >= r->s.max_depth) continue;
      P->cont = CONT_SURFACE;
      P->vmat = r->desc.mesh.materials[h.prim];
      P->vwo = v_scale(P->d, -1.0f);
      P->vn = h.n;
      P->vq = h.p;
      P->vp = v_add(h.p, v_scale(h.n, EPS * fmaxf(1.0f, fabsf(h.t))));
      /* next-event estimation: nl light samples, MIS-weighted against one
         BSDF sample (the power heuristic with sample counts nl and 1) */
      nee_req *q = add_req(sc, &nreq);
      if (!q) continue;
      q->p = P->vp;
      q->q = h.p;
      q->n = h.n;
      q->wo = P->vwo;
      q->w = P->beta;
      q->c = fl;
      q->path = i;
      q->mat = P->vmat;
      q->volume = 0;
      q->vertex = 1;
    }
    /* 2: rays that left the scene: the map's radiance, MIS-weighted */
    uint32_t npdf = 0;
    for (uint32_t k = 0; k < nesc; ++k)
      if (sc->paths[sc->esc[k]].prev_pdf > 0.0f) {
        sc->idx[npdf] = k;
        sc->cells[npdf] = sc->esc_cell[k];
        memcpy(sc->dirs + 3 * npdf, sc->esc_dir + 3 * k, 3 * sizeof(float));
        ++npdf;
      }
    if (npdf) TIMED(cnt, t_pdf, env_light_pdf_batch(r->env, npdf, sc->cells, sc->dirs, sc->pdf));
    for (uint32_t k = 0, m = 0; k < nesc; ++k) {
      path *P = &sc->paths[sc->esc[k]];
      vec3 d = v3(sc->esc_dir[3 * k], sc->esc_dir[3 * k + 1], sc->esc_dir[3 * k + 2]);
      vec3 Le;
      TIMED(cnt, t_eval, Le = env_light_eval(r->env, d));
      float w = 1.0f;
      if (P->prev_pdf > 0.0f) w = mis(P->prev_pdf, P->prev_c * sc->pdf[m++]);
      P->L = v_add(P->L, v_scale(v_mul(sc->esc_w[k], Le), w));
    }
    /* 3: the cells of the vertices the paths continue from */
    uint32_t nv = 0;
    for (uint32_t a = 0; a < na; ++a) {
      path *P = &sc->paths[sc->active[a]];
      if (P->cont == CONT_NONE) continue;
      sc->pts[3 * nv] = P->vq.x;
      sc->pts[3 * nv + 1] = P->vq.y;
      sc->pts[3 * nv + 2] = P->vq.z;
      sc->idx[nv++] = sc->active[a];
      if (nv == BATCH) {
        lookup_cells(r, sc, nv, sc->cells, cnt);
        for (uint32_t k = 0; k < nv; ++k) sc->paths[sc->idx[k]].vcell = sc->cells[k];
        nv = 0;
      }
    }
    if (nv) {
      lookup_cells(r, sc, nv, sc->cells, cnt);
      for (uint32_t k = 0; k < nv; ++k) sc->paths[sc->idx[k]].vcell = sc->cells[k];
    }
    /* 4: next-event estimation, in batches of at most BATCH light samples */
    uint32_t per = BATCH / nl ? BATCH / nl : 1;
    for (uint32_t b = 0; b < nreq; b += per) run_nee(r, sc, b, b + per < nreq ? b + per : nreq, cnt);
    /* 5: continue by BSDF or phase sampling */
    uint32_t nn = 0;
    for (uint32_t a = 0; a < na; ++a) {
      uint32_t i = sc->active[a];
      path *P = &sc->paths[i];
      if (P->cont == CONT_VOLUME) {
        P->o = P->vp;
        P->d = uniform_sphere(rt_rng_float(&P->rng), rt_rng_float(&P->rng));
        P->prev_pdf = phase;
        P->prev_c = P->vc;
        P->prev_cell = P->vcell;
        sc->active[nn++] = i;
      } else if (P->cont == CONT_SURFACE) {
        const rt_material *m = &r->desc.mesh.mats[P->vmat];
        vec3 wi;
        if (!bsdf_sample(m, P->vn, P->vwo, &P->rng, &wi)) continue;
        vec3 f;
        float pb;
        bsdf_eval(m, P->vn, P->vwo, wi, &f, &pb);
        if (!(pb > 0.0f)) continue;
        P->beta = v_mul(P->beta, v_scale(f, v_dot(P->vn, wi) / pb));
        P->o = P->vp;
        P->d = wi;
        P->prev_pdf = pb;
        P->prev_c = fl;
        P->prev_cell = P->vcell;
        sc->active[nn++] = i;
      }
    }
    na = nn;
  }
  for (uint32_t i = 0; i < npaths; ++i) {
    vec3 L = sc->paths[i].L;
    if (!(L.x == L.x && L.y == L.y && L.z == L.z)) L = v3(0, 0, 0);
    float *acc = j->accum + 3 * (size_t)sc->pix[i];
    acc[0] += L.x;
    acc[1] += L.y;
    acc[2] += L.z;
  }
}

static void *worker(void *arg) {
  job *j = (job *)((void **)arg)[0];
  uint32_t tid = (uint32_t)(uintptr_t)((void **)arg)[1];
  rt_renderer *r = j->r;
  counters *cnt = &j->cnt[tid % 64];
  if (j->learning) {
    const uint32_t chunk = j->learning == 1 ? 256 : 16;
    uint64_t total = j->learning == 1 ? j->learn_paths : j->num_kept;
    for (;;) {
      uint64_t b = (uint64_t)atomic_fetch_add(&j->next, 1u) * chunk;
      if (b >= total) break;
      uint64_t e = b + chunk < total ? b + chunk : total;
      for (uint64_t i = b; i < e; ++i) {
        if (j->learning == 1) {
          learning_path(r, i, j->verts + i * r->s.max_depth, cnt);
        } else {
          const learn_vertex *v = &j->verts[j->kept[i]];
          if (learn_vertex_rays(r, v, cnt) && j->cell_occluded)
            atomic_store_explicit(&j->cell_occluded[v->cell], 1, memory_order_relaxed);
        }
      }
      atomic_fetch_add(&j->done_units, 1u);
    }
    return NULL;
  }
  uint32_t ntiles = j->tiles_x * j->tiles_y;
  scratch *sc = (scratch *)calloc(1, sizeof *sc);
  /* without memory, keep counting tiles so that the progress loop ends */
  if (!sc) atomic_store(&j->failed, 1);
  if (sc) {
    sc->reporting = j->reporting;
    sc->need_cells = j->reporting || !env_light_all_classical(r->env);
  }
  for (;;) {
    uint32_t t = atomic_fetch_add(&j->next, 1u);
    if (t >= ntiles) break;
    uint64_t k0 = tick();
    if (sc) render_tile(r, j, (t % j->tiles_x) * TILE, (t / j->tiles_x) * TILE, sc, cnt);
    cnt->t_render += tick() - k0;
    atomic_fetch_add(&j->done_units, 1u);
  }
  if (sc && sc->oom) atomic_store(&j->failed, 1);
  if (sc && sc->reporting) flush_reports(r, sc, cnt);
  if (sc) free(sc->reqs);
  free(sc);
  return NULL;
}

static void progress_bar(const char *what, double frac, double elapsed) {
  int w = 40, n = (int)(frac * w + 0.5);
  if (n > w) n = w;
  char bar[64];
  for (int i = 0; i < w; ++i) bar[i] = i < n ? '#' : '.';
  bar[w] = 0;
  fprintf(stderr, "\r%-9s [%s] %5.1f%% %6.1fs", what, bar, 100.0 * frac, elapsed);
  fflush(stderr);
}

/* Runs the job on all threads; the calling thread shows progress. */
static void run_job(job *j, const char *what, uint64_t units, double t_start, double frac0, double frac_span) {
  uint32_t nt = j->r->s.threads > 64 ? 64 : j->r->s.threads;
  pthread_t th[64];
  void *args[64][2];
  atomic_store(&j->next, 0u);
  atomic_store(&j->done_units, 0u);
  for (uint32_t i = 0; i < nt; ++i) {
    args[i][0] = j;
    args[i][1] = (void *)(uintptr_t)i;
    pthread_create(&th[i], NULL, worker, args[i]);
  }
  if (j->r->s.progress) {
    while (atomic_load(&j->done_units) < units) {
      progress_bar(what, frac0 + frac_span * (double)atomic_load(&j->done_units) / (double)units, now_s() - t_start);
      usleep(100000);
    }
  }
  for (uint32_t i = 0; i < nt; ++i) pthread_join(th[i], NULL);
}

int rt_render(rt_renderer *r, float *rgb, rt_render_stats *st, char *err, size_t err_size) {
  memset(st, 0, sizeof *st);
  size_t npix = (size_t)r->s.width * r->s.height;
  job *j = (job *)calloc(1, sizeof *j);
  float *accum = (float *)calloc(npix * 3, sizeof(float));
  if (!j || !accum) {
    free(j);
    free(accum);
    snprintf(err, err_size, "out of memory");
    return -1;
  }
  j->r = r;
  j->accum = accum;
  j->tiles_x = (r->s.width + TILE - 1) / TILE;
  j->tiles_y = (r->s.height + TILE - 1) / TILE;
  double t0 = now_s(), c0 = cpu_s();
  /* no learning point anywhere saw occlusion: nothing for the reports to learn */
  int scene_unoccluded = 0;
  if (env_light_wants_learning(r->env) && r->s.max_depth > 0) {
    env_light_stats es;
    env_light_get_stats(r->env, &es);
    r->learn_rays_full = es.rays_per_point;
    uint32_t *cell_points = (uint32_t *)calloc(es.cells_total ? es.cells_total : 1, sizeof(uint32_t));
    double capd = es.rays_per_point ? r->s.learn_rays_per_cell / es.rays_per_point : 0.0;
    uint32_t cap = (uint32_t)(capd + 0.999);
    if (cap < 2) cap = 2;
    j->learn_paths = (uint64_t)(r->s.learn_spp * (double)npix + 0.5);
    if (j->learn_paths < 1) j->learn_paths = 1;
    uint64_t nv = j->learn_paths * r->s.max_depth;
    j->verts = (learn_vertex *)malloc(nv * sizeof *j->verts);
    j->kept = (uint64_t *)malloc(nv * sizeof *j->kept);
    if (!cell_points || !j->verts || !j->kept) {
      free(cell_points);
      free(j->verts);
      free(j->kept);
      free(j);
      free(accum);
      snprintf(err, err_size, "out of memory");
      return -1;
    }
    j->learning = 1;
    run_job(j, "learning", (j->learn_paths + 255) / 256, t0, 0.0, 0.2);
    /* keep the first `cap` vertices of each cell, primary vertices first;
       later vertices only fill cells up to learn_secondary_points (cells that
       only bounces reach matter less and are many) */
    j->num_kept = 0;
    for (uint32_t depth = 0; depth < r->s.max_depth; ++depth)
      for (uint64_t i = 0; i < j->learn_paths; ++i) {
        uint64_t k = i * r->s.max_depth + depth;
        const learn_vertex *v = &j->verts[k];
        if (v->volume < 0 || v->cell >= es.cells_total) continue;
        uint32_t c = depth == 0 ? cap : (r->s.learn_secondary_points < cap ? r->s.learn_secondary_points : cap);
        if (cell_points[v->cell] >= c) continue;
        cell_points[v->cell]++;
        j->kept[j->num_kept++] = k;
      }
    /* first the first kept vertex of every cell, then the others of the
       cells that saw occlusion (kept[] is in that order: a cell's first
       kept vertex comes first) */
    uint64_t *rest = (uint64_t *)malloc((j->num_kept ? j->num_kept : 1) * sizeof *rest);
    j->cell_occluded = (_Atomic uint8_t *)calloc(es.cells_total ? es.cells_total : 1, 1);
    uint64_t nfirst = 0, nrest = 0;
    if (rest && j->cell_occluded) {
      memset(cell_points, 0, es.cells_total * sizeof *cell_points);
      for (uint64_t i = 0; i < j->num_kept; ++i) {
        const uint32_t c = j->verts[j->kept[i]].cell;
        if (cell_points[c]++ == 0) j->kept[nfirst++] = j->kept[i];
        else rest[nrest++] = j->kept[i];
      }
    } else { /* without memory: every kept vertex, as one step */
      free(j->cell_occluded);
      j->cell_occluded = NULL;
      nfirst = j->num_kept;
    }
    free(cell_points);
    j->learning = 2;
    j->num_kept = nfirst;
    run_job(j, "learning", (j->num_kept + 15) / 16, t0, 0.2, 0.4);
    if (j->cell_occluded) {
      scene_unoccluded = 1;
      for (uint32_t c = 0; c < es.cells_total; ++c)
        scene_unoccluded &= !atomic_load_explicit(&j->cell_occluded[c], memory_order_relaxed);
    }
    if (nrest) {
      j->num_kept = 0;
      for (uint64_t i = 0; i < nrest; ++i)
        if (atomic_load_explicit(&j->cell_occluded[j->verts[rest[i]].cell], memory_order_relaxed))
          j->kept[j->num_kept++] = rest[i];
      run_job(j, "learning", (j->num_kept + 15) / 16, t0, 0.6, 0.4);
    }
    free(rest);
    free((void *)j->cell_occluded);
    j->cell_occluded = NULL;
    free(j->verts);
    free(j->kept);
    j->verts = NULL;
    j->kept = NULL;
    if (env_light_commit(r->env, err, err_size)) {
      free(j);
      free(accum);
      return -1;
    }
    j->learning = 0;
    st->learn_paths = j->learn_paths;
  }
  double t1 = now_s(), c1 = cpu_s();
  counters before;
  memset(&before, 0, sizeof before);
  for (int i = 0; i < 64; ++i) {
    before.t_cell += j->cnt[i].t_cell;
    before.t_sample += j->cnt[i].t_sample;
    before.t_pdf += j->cnt[i].t_pdf;
    before.t_eval += j->cnt[i].t_eval;
    before.t_shadow += j->cnt[i].t_shadow;
  }
  st->learn_seconds = t1 - t0;
  st->learn_cpu_seconds = c1 - c0;
  uint32_t ntiles = j->tiles_x * j->tiles_y, passes = 0;
  /* progressive learning: commits after 1, 3, 7 and 15 passes (groups of
     1, 2, 4, 8) while at least as many passes follow (16 spp: after 1, 3
     and 7); the passes before a commit report their light samples */
  const int progressive = r->s.progressive && env_light_wants_learning(r->env) && !scene_unoccluded;
  uint32_t next_commit = 1, group = 1, commits = 0;
  for (;;) {
    if (r->s.time_budget > 0.0) {
      if (passes > 0 && now_s() - t0 >= r->s.time_budget) break;
    } else if (passes >= r->s.spp) {
      break;
    }
    j->pass = passes;
    double frac0, span;
    if (r->s.time_budget > 0.0) {
      frac0 = (now_s() - t0) / r->s.time_budget;
      span = 0.0;
    } else {
      frac0 = (double)passes / r->s.spp;
      span = 1.0 / r->s.spp;
    }
    const int worth = r->s.time_budget > 0.0 || 2 * next_commit <= r->s.spp;
    /* a commit that closed every reached cell as unoccluded ends the reports */
    j->reporting = progressive && commits < 4 && worth && !(commits > 0 && env_light_learning_done(r->env));
    run_job(j, "rendering", ntiles, t0, frac0 > 1.0 ? 1.0 : frac0, span);
    ++passes;
    if (j->reporting && passes == next_commit && !atomic_load(&j->failed)) {
      double tc0 = now_s(), cc0 = cpu_s();
      if (env_light_commit(r->env, err, err_size)) {
        free(j);
        free(accum);
        return -1;
      }
      st->progressive_commit_seconds += now_s() - tc0;
      st->progressive_commit_cpu_seconds += cpu_s() - cc0; /* no other thread runs */
      ++commits;
      group *= 2;
      next_commit += group;
    }
    if (atomic_load(&j->failed)) {
      free(j);
      free(accum);
      snprintf(err, err_size, "out of memory");
      return -1;
    }
  }
  double t2 = now_s();
  st->render_cpu_seconds = cpu_s() - c1;
  if (r->s.progress) {
    progress_bar("done", 1.0, t2 - t0);
    fprintf(stderr, "\n");
  }
  for (size_t i = 0; i < npix * 3; ++i) rgb[i] = accum[i] / (float)passes;
  st->spp = passes;
  st->render_seconds = t2 - t1;
  st->total_seconds = t2 - t0;
  for (int i = 0; i < 64; ++i) {
    st->camera_rays += j->cnt[i].camera;
    st->shadow_rays += j->cnt[i].shadow;
    st->learning_rays += j->cnt[i].learning;
  }
  /* the timed calls' shares of the workers' rendering time, as CPU seconds
     (learning runs none of them) */
  uint64_t tc = 0, ts = 0, tp = 0, te = 0, tsh = 0, tr = 0, trep = 0, rcpu = 0;
  for (int i = 0; i < 64; ++i) {
    trep += j->cnt[i].t_report;
    rcpu += j->cnt[i].report_cpu_ns;
    tc += j->cnt[i].t_cell;
    ts += j->cnt[i].t_sample;
    tp += j->cnt[i].t_pdf;
    te += j->cnt[i].t_eval;
    tsh += j->cnt[i].t_shadow;
    tr += j->cnt[i].t_render;
  }
  double spt = tr ? st->render_cpu_seconds / (double)tr : 0.0;
  st->cell_seconds = spt * (double)(tc - before.t_cell);
  st->sample_seconds = spt * (double)(ts - before.t_sample);
  st->pdf_seconds = spt * (double)(tp - before.t_pdf);
  st->eval_seconds = spt * (double)(te - before.t_eval);
  st->shadow_seconds = spt * (double)(tsh - before.t_shadow);
  st->report_seconds = spt * (double)trep;
  st->report_cpu_seconds = 1e-9 * (double)rcpu;
  st->sampler_seconds = st->cell_seconds + st->sample_seconds + st->pdf_seconds;
  env_light_get_stats(r->env, &st->env);
  free(j);
  free(accum);
  return 0;
}
