/* Bad input: NULL arguments, sizes, strides, channels, pixels, options,
   rotations, indices, directions; error messages (per thread); status strings
   and the version. */
#define _POSIX_C_SOURCE 200809L
#include "test_util.h"
#include "testmaps.h"

#include <pthread.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

/* Every expected failure: the status, and a fresh non-empty message (a
   sentinel message is recorded first through ae_report_error, and the call
   must replace it). */
static int g_sentinel = 0;
static char g_sentinel_text[64];

static void set_sentinel(void) {
  snprintf(g_sentinel_text, sizeof g_sentinel_text, "sentinel message %d", ++g_sentinel);
  ae_report_error(AE_ERROR_IO, "%s", g_sentinel_text);
}

static int g_print_messages = 0;

static void expect_fail_impl(ae_status got, ae_status expected, const char *file, int line,
                             const char *expr) {
  const char *msg = ae_last_error_message();
  if (got != expected) {
    tu_report_failure(file, line, expr, "got %s, expected %s (message: \"%s\")",
                      ae_status_string(got), ae_status_string(expected), msg ? msg : "(NULL)");
    return;
  }
  tu_passed++;
  if (!msg || !msg[0] || strcmp(msg, g_sentinel_text) == 0)
    tu_report_failure(file, line, expr, "failed with %s but left no message of its own",
                      ae_status_string(got));
  else {
    tu_passed++;
    if (g_print_messages) tu_info("%-60.60s -> %s: %s", expr, ae_status_string(got), msg);
  }
}

#define EXPECT_FAIL(call, expected)                                          \
  do {                                                                       \
    set_sentinel();                                                          \
    ae_status st_ = (call);                                                  \
    expect_fail_impl(st_, (expected), __FILE__, __LINE__, #call);            \
  } while (0)

/* For codes the headers leave open: any of two codes, reported. */
#define EXPECT_FAIL2(call, e1, e2)                                           \
  do {                                                                       \
    set_sentinel();                                                          \
    ae_status st_ = (call);                                                  \
    expect_fail_impl(st_, st_ == (e2) ? (e2) : (e1), __FILE__, __LINE__, #call); \
    tu_info("(open) %s -> %s", #call, ae_status_string(st_));              \
  } while (0)

static ae_image_view view(const float *p, uint32_t w, uint32_t h, uint32_t ch, size_t stride) {
  ae_image_view v;
  v.pixels = p;
  v.width = w;
  v.height = h;
  v.channels = ch;
  v.row_stride = stride;
  return v;
}

/* create that must fail with `expected` (or `alt`, if not AE_SUCCESS, for
   codes the headers leave open) and set the handle to NULL */
static void create_fails(const ae_image_view *v, const ae_envmap_options *o, ae_status expected,
                         ae_status alt, const char *what, int line) {
  ae_envmap *m = (ae_envmap *)(uintptr_t)0x1234;
  set_sentinel();
  ae_status st = ae_envmap_create(v, o, &m);
  if (alt != AE_SUCCESS && st == alt) {
    expect_fail_impl(st, alt, __FILE__, line, what);
    tu_info("(open) %s -> %s", what, ae_status_string(st));
  } else {
    expect_fail_impl(st, expected, __FILE__, line, what);
  }
  if (m != NULL) {
    tu_report_failure(__FILE__, line, what, "handle not set to NULL on failure");
    if (st == AE_SUCCESS) ae_envmap_release(m);
  } else {
    tu_passed++;
  }
}
#define CREATE_FAILS(v, o, e, what) create_fails((v), (o), (e), AE_SUCCESS, (what), __LINE__)
#define CREATE_FAILS2(v, o, e, alt, what) create_fails((v), (o), (e), (alt), (what), __LINE__)

static ae_envmap *create_ok(const ae_image_view *v, const ae_envmap_options *o, const char *what) {
  ae_envmap *m = NULL;
  ae_status st = ae_envmap_create(v, o, &m);
  TU_CHECK(st == AE_SUCCESS && m, "%s: %s (%s)", what, ae_status_string(st),
           ae_last_error_message());
  return st == AE_SUCCESS ? m : NULL;
}

/* Runs fn in a child process; returns 1 if it exited normally. */
static int survives(void (*fn)(void)) {
  fflush(stdout);
  pid_t pid = fork();
  if (pid < 0) return -1;
  if (pid == 0) {
    fn();
    _exit(0);
  }
  int status = 0;
  if (waitpid(pid, &status, 0) != pid) return -1;
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

static void init_options_null(void) { ae_envmap_options_init(NULL); }
static void init_config_null(void) { ae_sampler_config_init(NULL); }

/* ---- status strings, version ---- */

static void test_status_and_version(void) {
  const char *names[11];
  for (int s = 0; s <= 10; s++) {
    const char *str = ae_status_string((ae_status)s);
    names[s] = str;
    TU_CHECK(str != NULL && str[0] != 0, "ae_status_string(%d) empty", s);
    if (str) TU_CHECK(strncmp(str, "AE_", 3) == 0, "ae_status_string(%d) = \"%s\"", s, str);
  }
  for (int a = 0; a <= 10; a++)
    for (int b = a + 1; b <= 10; b++)
      if (names[a] && names[b])
        TU_CHECK(strcmp(names[a], names[b]) != 0, "status %d and %d share the name %s", a, b,
                 names[a]);
  TU_CHECK(names[0] && strcmp(names[0], "AE_SUCCESS") == 0, "AE_SUCCESS name \"%s\"", names[0]);
  TU_CHECK(names[7] && strcmp(names[7], "AE_ERROR_IO") == 0, "AE_ERROR_IO name \"%s\"", names[7]);
  const char *unk = ae_status_string((ae_status)99);
  TU_CHECK(unk != NULL && unk[0] != 0, "ae_status_string(99) is NULL or empty");
  unk = ae_status_string((ae_status)-1);
  TU_CHECK(unk != NULL, "ae_status_string(-1) is NULL");

  TU_CHECK(ae_version() == AE_VERSION, "ae_version() = %u, AE_VERSION = %d", ae_version(),
           AE_VERSION);
  const char *vs = ae_version_string();
  TU_CHECK(vs && strcmp(vs, AE_VERSION_STRING) == 0, "ae_version_string() = \"%s\"",
           vs ? vs : "(NULL)");
}

/* ---- messages ---- */

typedef struct thread_result {
  char initial[256];
  char after[256];
  ae_status st;
} thread_result;

static void *thread_fn(void *arg) {
  thread_result *r = (thread_result *)arg;
  const char *m = ae_last_error_message();
  snprintf(r->initial, sizeof r->initial, "%s", m ? m : "(NULL)");
  r->st = ae_envmap_create(NULL, NULL, NULL);
  m = ae_last_error_message();
  snprintf(r->after, sizeof r->after, "%s", m ? m : "(NULL)");
  return NULL;
}

static void test_messages(void) {
  /* ae_report_error formats and returns the status */
  ae_status st = ae_report_error(AE_ERROR_CORRUPT_DATA, "custom %d %s", 42, "text");
  TU_CHECK(st == AE_ERROR_CORRUPT_DATA, "ae_report_error returned %s", ae_status_string(st));
  const char *m = ae_last_error_message();
  TU_CHECK(m && strstr(m, "custom 42 text") != NULL, "message after ae_report_error: \"%s\"",
           m ? m : "(NULL)");

  /* a successful call leaves the message as it is */
  set_sentinel();
  ae_envmap_options o;
  ae_envmap_options_init(&o);
  float px[3] = {1, 2, 3};
  ae_image_view v = view(px, 1, 1, 3, 0);
  ae_envmap *map = create_ok(&v, &o, "1x1 map");
  m = ae_last_error_message();
  TU_CHECK(m && strcmp(m, g_sentinel_text) == 0, "a successful call changed the message to \"%s\"",
           m ? m : "(NULL)");
  ae_envmap_release(map);

  /* per thread: another thread starts empty and its failure does not touch ours */
  EXPECT_FAIL(ae_envmap_create(&v, NULL, NULL), AE_ERROR_INVALID_ARGUMENT);
  char mine[512];
  snprintf(mine, sizeof mine, "%s", ae_last_error_message());
  thread_result r;
  memset(&r, 0, sizeof r);
  pthread_t t;
  TU_CHECK(pthread_create(&t, NULL, thread_fn, &r) == 0, "pthread_create");
  pthread_join(t, NULL);
  TU_CHECK(r.initial[0] == 0, "a new thread's message is \"%s\", expected empty", r.initial);
  TU_CHECK(r.st == AE_ERROR_INVALID_ARGUMENT, "thread: create(NULL) gave %s",
           ae_status_string(r.st));
  TU_CHECK(r.after[0] != 0, "thread: failure left no message");
  TU_CHECK(strcmp(ae_last_error_message(), mine) == 0,
           "another thread's failure changed this thread's message: \"%s\" -> \"%s\"", mine,
           ae_last_error_message());
}

/* ---- envmap creation ---- */

static float g_dummy[64]; /* never big enough for the sizes it is passed with */

static void test_envmap_create(void) {
  float px[4 * 3 * 2];
  for (int i = 0; i < 24; i++) px[i] = 1.0f + i;
  ae_image_view ok = view(px, 4, 2, 3, 0);
  ae_envmap *m = (ae_envmap *)(uintptr_t)0x1234;

  /* NULLs */
  CREATE_FAILS(NULL, NULL, AE_ERROR_INVALID_ARGUMENT, "create(NULL image)");
  EXPECT_FAIL(ae_envmap_create(&ok, NULL, NULL), AE_ERROR_INVALID_ARGUMENT);
  ae_image_view v = view(NULL, 4, 2, 3, 0);
  CREATE_FAILS(&v, NULL, AE_ERROR_INVALID_ARGUMENT, "create(pixels NULL)");

  /* sizes */
  v = view(px, 0, 2, 3, 0);
  CREATE_FAILS(&v, NULL, AE_ERROR_INVALID_ARGUMENT, "create(width 0)");
  v = view(px, 4, 0, 3, 0);
  CREATE_FAILS(&v, NULL, AE_ERROR_INVALID_ARGUMENT, "create(height 0)");
  v = view(px, 0, 0, 3, 0);
  CREATE_FAILS(&v, NULL, AE_ERROR_INVALID_ARGUMENT, "create(0 x 0)");
  v = view(g_dummy, AE_MAX_MAP_DIMENSION + 1, 1, 1, 0);
  CREATE_FAILS(&v, NULL, AE_ERROR_TOO_LARGE, "create(width MAX_DIMENSION + 1)");
  v = view(g_dummy, 1, AE_MAX_MAP_DIMENSION + 1, 1, 0);
  CREATE_FAILS(&v, NULL, AE_ERROR_TOO_LARGE, "create(height MAX_DIMENSION + 1)");
  v = view(g_dummy, AE_MAX_MAP_DIMENSION, (uint32_t)(AE_MAX_MAP_PIXELS / AE_MAX_MAP_DIMENSION) + 1,
           1, 0);
  CREATE_FAILS(&v, NULL, AE_ERROR_TOO_LARGE, "create(2^20 x (2^14 + 1): pixels > MAX_MAP_PIXELS)");
  v = view(g_dummy, AE_MAX_MAP_DIMENSION, AE_MAX_MAP_DIMENSION, 4, 0);
  CREATE_FAILS(&v, NULL, AE_ERROR_TOO_LARGE, "create(2^20 x 2^20)");
  v = view(g_dummy, UINT32_MAX, UINT32_MAX, 4, 0);
  CREATE_FAILS(&v, NULL, AE_ERROR_TOO_LARGE, "create(UINT32_MAX x UINT32_MAX)");
  /* a row stride whose total span overflows size_t */
  v = view(g_dummy, 1, 4, 1, (SIZE_MAX / 2) & ~(size_t)3);
  CREATE_FAILS2(&v, NULL, AE_ERROR_TOO_LARGE, AE_ERROR_INVALID_ARGUMENT,
                "create(row_stride ~SIZE_MAX/2, 4 rows: the span overflows)");
  /* a stride that is not a multiple of 4 (headers silent; reported) */
  {
    float pp[2 * 8];
    for (int i = 0; i < 16; i++) pp[i] = 1.0f;
    v = view(pp, 2, 2, 1, 10);
    ae_envmap *mm = NULL;
    ae_status st = ae_envmap_create(&v, NULL, &mm);
    tu_info("(open) create(row_stride 10 bytes, 1 channel x 2) -> %s", ae_status_string(st));
    ae_envmap_release(mm);
  }

  /* strides */
  v = view(px, 4, 2, 3, 4 * 3 * 4 - 4);
  CREATE_FAILS(&v, NULL, AE_ERROR_INVALID_ARGUMENT, "create(stride one float short of a row)");
  v = view(px, 4, 2, 3, 1);
  CREATE_FAILS(&v, NULL, AE_ERROR_INVALID_ARGUMENT, "create(stride 1)");
  v = view(px, 8, 1, 3, 8 * 3 * 4 - 1);
  CREATE_FAILS(&v, NULL, AE_ERROR_INVALID_ARGUMENT, "create(stride one byte short, 1 row)");

  /* channels */
  uint32_t bad_ch[] = {0, 2, 5, 100};
  for (size_t i = 0; i < sizeof bad_ch / sizeof bad_ch[0]; i++) {
    v = view(px, 2, 1, bad_ch[i], 0);
    char what[48];
    snprintf(what, sizeof what, "create(channels %u)", bad_ch[i]);
    CREATE_FAILS(&v, NULL, AE_ERROR_INVALID_ARGUMENT, what);
  }

  /* options: struct_size, enums, channel */
  ae_envmap_options o;
  size_t bad_sizes[] = {0, 1, sizeof(size_t), (size_t)1 << 40, SIZE_MAX};
  for (size_t i = 0; i < sizeof bad_sizes / sizeof bad_sizes[0]; i++) {
    ae_envmap_options_init(&o);
    TU_CHECK(o.struct_size == sizeof(ae_envmap_options), "options_init struct_size %zu",
             o.struct_size);
    o.struct_size = bad_sizes[i];
    char what[64];
    snprintf(what, sizeof what, "create(options.struct_size %zu)", bad_sizes[i]);
    CREATE_FAILS(&ok, &o, AE_ERROR_INVALID_ARGUMENT, what);
  }
  ae_envmap_options_init(&o);
  o.importance = (ae_importance)2;
  CREATE_FAILS(&ok, &o, AE_ERROR_INVALID_ARGUMENT, "create(importance 2)");
  ae_envmap_options_init(&o);
  o.importance = (ae_importance)-1;
  CREATE_FAILS(&ok, &o, AE_ERROR_INVALID_ARGUMENT, "create(importance -1)");
  ae_envmap_options_init(&o);
  o.nonfinite = (ae_nonfinite_policy)2;
  CREATE_FAILS(&ok, &o, AE_ERROR_INVALID_ARGUMENT, "create(nonfinite 2)");
  ae_envmap_options_init(&o);
  o.importance = AE_IMPORTANCE_CHANNEL;
  o.importance_channel = 3;
  CREATE_FAILS(&ok, &o, AE_ERROR_INVALID_ARGUMENT, "create(importance_channel 3 of RGB)");
  {
    float one[2] = {1, 2};
    ae_image_view v1 = view(one, 2, 1, 1, 0);
    ae_envmap_options_init(&o);
    o.importance = AE_IMPORTANCE_CHANNEL;
    o.importance_channel = 1;
    CREATE_FAILS(&v1, &o, AE_ERROR_INVALID_ARGUMENT, "create(importance_channel 1 of 1 channel)");
    o.importance_channel = 0;
    m = create_ok(&v1, &o, "importance_channel 0 of 1 channel");
    ae_envmap_release(m);
  }
  /* options with importance_channel out of range but importance LUMINANCE: ignored */
  ae_envmap_options_init(&o);
  o.importance_channel = 7;
  m = create_ok(&ok, &o, "importance_channel ignored under LUMINANCE");
  ae_envmap_release(m);

  /* rotations */
  struct {
    const char *name;
    float r[9];
    int valid;
  } rots[] = {
      {"identity", {1, 0, 0, 0, 1, 0, 0, 0, 1}, 1},
      {"rot90 z", {0, -1, 0, 1, 0, 0, 0, 0, 1}, 1},
      {"identity + 1e-6", {1 + 1e-6f, 0, 0, 0, 1, 1e-6f, 0, 0, 1}, 1},
      {"scale 2", {2, 0, 0, 0, 2, 0, 0, 0, 2}, 0},
      {"scale 1.01 on x", {1.01f, 0, 0, 0, 1, 0, 0, 0, 1}, 0},
      {"reflection (det -1)", {1, 0, 0, 0, 1, 0, 0, 0, -1}, 0},
      {"swap x y (det -1)", {0, 1, 0, 1, 0, 0, 0, 0, 1}, 0},
      {"shear", {1, 0.1f, 0, 0, 1, 0, 0, 0, 1}, 0},
      {"shear 1e-3", {1, 1e-3f, 0, 0, 1, 0, 0, 0, 1}, 0},
      {"zero", {0, 0, 0, 0, 0, 0, 0, 0, 0}, 0},
      {"NaN", {1, 0, 0, 0, NAN, 0, 0, 0, 1}, 0},
      {"Inf", {1, 0, 0, 0, 1, 0, INFINITY, 0, 1}, 0},
  };
  for (size_t i = 0; i < sizeof rots / sizeof rots[0]; i++) {
    ae_envmap_options_init(&o);
    memcpy(o.world_to_map, rots[i].r, sizeof o.world_to_map);
    char what[64];
    snprintf(what, sizeof what, "create(world_to_map %s)", rots[i].name);
    if (rots[i].valid) {
      m = create_ok(&ok, &o, what);
      ae_envmap_release(m);
    } else {
      CREATE_FAILS(&ok, &o, AE_ERROR_INVALID_ARGUMENT, what);
    }
  }

  /* non-finite pixels */
  const float specials[3] = {NAN, INFINITY, -INFINITY};
  const char *sname[3] = {"NaN", "+Inf", "-Inf"};
  for (int k = 0; k < 3; k++) {
    float p[4 * 2 * 3];
    memcpy(p, px, sizeof p);
    p[3 * 5 + 1] = specials[k]; /* pixel (1, 1) channel 1 */
    ae_image_view vv = view(p, 4, 2, 3, 0);
    char what[64];
    snprintf(what, sizeof what, "create(%s pixel, default policy)", sname[k]);
    CREATE_FAILS(&vv, NULL, AE_ERROR_INVALID_PIXEL, what);
    ae_envmap_options_init(&o);
    TU_CHECK(o.nonfinite == AE_NONFINITE_ERROR, "default nonfinite policy %d", (int)o.nonfinite);
    CREATE_FAILS(&vv, &o, AE_ERROR_INVALID_PIXEL, what);
    /* 1 channel too */
    float q[6] = {1, 2, 3, 4, 5, 6};
    q[4] = specials[k];
    ae_image_view v1 = view(q, 3, 2, 1, 0);
    CREATE_FAILS(&v1, NULL, AE_ERROR_INVALID_PIXEL, what);
  }
  {
    /* AE_NONFINITE_ZERO: 3 NaN, 1 +Inf, 1 -Inf channel values; 4 negatives
       (one denormal); -0.0 is not negative */
    float p[4 * 2 * 3];
    memcpy(p, px, sizeof p);
    p[0] = NAN;        /* (0,0) R */
    p[4] = NAN;        /* (1,0) G */
    p[8] = NAN;        /* (2,0) B */
    p[10] = INFINITY;  /* (3,0) G */
    p[12] = -INFINITY; /* (0,1) R */
    p[15] = -1.0f;     /* (1,1) R */
    p[16] = 2.0f;      /* (1,1) G */
    p[17] = 0.0f;      /* (1,1) B */
    p[18] = -1e-40f;   /* (2,1) R, denormal */
    p[20] = -5.0f;     /* (2,1) B */
    p[22] = -0.5f;     /* (3,1) G */
    p[23] = -0.0f;     /* (3,1) B: not < 0 */
    ae_image_view vv = view(p, 4, 2, 3, 0);
    ae_envmap_options_init(&o);
    o.nonfinite = AE_NONFINITE_ZERO;
    m = create_ok(&vv, &o, "AE_NONFINITE_ZERO");
    if (m) {
      ae_envmap_info info;
      TU_OK(ae_envmap_get_info(m, &info));
      TU_CHECK(info.nonfinite_zeroed == 5, "nonfinite_zeroed %llu, expected 5",
               (unsigned long long)info.nonfinite_zeroed);
      TU_CHECK(info.negative_clamped == 4, "negative_clamped %llu, expected 4",
               (unsigned long long)info.negative_clamped);
      /* eval returns 0 in those channels */
      struct {
        uint32_t x, y;
        int ch;
      } z[] = {{0, 0, 0}, {1, 0, 1}, {2, 0, 2}, {3, 0, 1}, {0, 1, 0}, {1, 1, 0}, {2, 1, 0},
               {2, 1, 2}, {3, 1, 1}};
      for (size_t i = 0; i < sizeof z / sizeof z[0]; i++) {
        float d[3], c[3] = {-1, -1, -1};
        TU_OK(ae_envmap_pixel_to_direction(m, z[i].x + 0.5, z[i].y + 0.5, d));
        TU_OK(ae_envmap_eval(m, d, c));
        TU_CHECK(c[z[i].ch] == 0.0f,
                 "pixel (%u, %u) channel %d evaluates to %g, expected 0", z[i].x, z[i].y, z[i].ch,
                 c[z[i].ch]);
      }
      /* per-channel clamp: pixel (1,1) = (0, 2, 0) after clamping */
      double w11, om;
      TU_OK(ae_envmap_pixel_weight(m, 1, 1, &w11));
      TU_OK(ae_envmap_row_solid_angle(m, 1, &om));
      TU_CHECK(tu_rel_err(w11, 0.7152 * 2.0 * om) < 1e-6,
               "pixel (1,1) (-1, 2, 0): weight %.9g, expected 0.7152*2*Omega = %.9g", w11,
               0.7152 * 2.0 * om);
      ae_envmap_release(m);
    }
    /* with NaN and the default policy the same image is refused */
    CREATE_FAILS(&vv, NULL, AE_ERROR_INVALID_PIXEL, "create(NaN, default policy)");
  }
  {
    /* negatives only, default policy: accepted and counted */
    float p[6] = {-1, 2, 3, 4, -5, -6};
    ae_image_view vv = view(p, 2, 1, 3, 0);
    m = create_ok(&vv, NULL, "negative pixels (default policy)");
    if (m) {
      ae_envmap_info info;
      TU_OK(ae_envmap_get_info(m, &info));
      TU_CHECK(info.negative_clamped == 3, "negative_clamped %llu, expected 3",
               (unsigned long long)info.negative_clamped);
      TU_CHECK(info.nonfinite_zeroed == 0, "nonfinite_zeroed %llu",
               (unsigned long long)info.nonfinite_zeroed);
      TU_CHECK(info.positive_pixels == 2, "positive_pixels %llu, expected 2",
               (unsigned long long)info.positive_pixels);
      ae_envmap_release(m);
    }
  }
}

/* ---- envmap queries ---- */

static void test_envmap_queries(ae_envmap *m, uint32_t w, uint32_t h) {
  ae_envmap_info info;
  float d[3] = {0.3f, 0.4f, 0.5f}, rgb[3];
  uint32_t x, y;
  double om, wt;
  EXPECT_FAIL(ae_envmap_get_info(NULL, &info), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_get_info(m, NULL), AE_ERROR_INVALID_ARGUMENT);

  EXPECT_FAIL(ae_envmap_eval(NULL, d, rgb), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_eval(m, NULL, rgb), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_eval(m, d, NULL), AE_ERROR_INVALID_ARGUMENT);

  EXPECT_FAIL(ae_envmap_direction_to_pixel(NULL, d, &x, &y), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_direction_to_pixel(m, NULL, &x, &y), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_direction_to_pixel(m, d, NULL, &y), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_direction_to_pixel(m, d, &x, NULL), AE_ERROR_INVALID_ARGUMENT);

  /* zero / non-finite directions: the headers say "must be finite and
     non-zero" without a code; we expect AE_ERROR_INVALID_ARGUMENT */
  const float bad_dirs[][3] = {{0, 0, 0},       {-0.0f, 0, -0.0f}, {NAN, 0, 1},
                               {0, NAN, 0},     {INFINITY, 0, 0},  {0, -INFINITY, 1},
                               {1e-45f, 0, 0}};
  for (size_t i = 0; i < sizeof bad_dirs / sizeof bad_dirs[0]; i++) {
    if (i == 6) continue; /* denormal: valid, see below */
    EXPECT_FAIL(ae_envmap_eval(m, bad_dirs[i], rgb), AE_ERROR_INVALID_ARGUMENT);
    EXPECT_FAIL(ae_envmap_direction_to_pixel(m, bad_dirs[i], &x, &y), AE_ERROR_INVALID_ARGUMENT);
  }
  /* a tiny but non-zero direction is valid: +X at denormal length */
  {
    uint32_t x2, y2;
    float px[3] = {1, 0, 0};
    TU_OK(ae_envmap_direction_to_pixel(m, bad_dirs[6], &x, &y));
    TU_OK(ae_envmap_direction_to_pixel(m, px, &x2, &y2));
    TU_CHECK(x == x2 && y == y2, "denormal-length +X -> (%u, %u), +X -> (%u, %u)", x, y, x2, y2);
    float big[3] = {3e38f, 0, 0};
    TU_OK(ae_envmap_direction_to_pixel(m, big, &x, &y));
    TU_CHECK(x == x2 && y == y2, "3e38 * X -> (%u, %u), +X -> (%u, %u)", x, y, x2, y2);
  }

  EXPECT_FAIL(ae_envmap_pixel_to_direction(NULL, 0.5, 0.5, d), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_pixel_to_direction(m, 0.5, 0.5, NULL), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_pixel_to_direction(m, -0.01, 0.5, d), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_envmap_pixel_to_direction(m, w + 0.01, 0.5, d), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_envmap_pixel_to_direction(m, 0.5, -1e-9, d), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_envmap_pixel_to_direction(m, 0.5, h + 1.0, d), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_envmap_pixel_to_direction(m, NAN, 0.5, d), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_envmap_pixel_to_direction(m, 0.5, NAN, d), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_envmap_pixel_to_direction(m, INFINITY, 0.5, d), AE_ERROR_OUT_OF_RANGE);
  TU_OK(ae_envmap_pixel_to_direction(m, 0.0, 0.0, d));
  TU_OK(ae_envmap_pixel_to_direction(m, (double)w, (double)h, d));

  EXPECT_FAIL(ae_envmap_row_solid_angle(NULL, 0, &om), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_row_solid_angle(m, 0, NULL), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_row_solid_angle(m, h, &om), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_envmap_row_solid_angle(m, UINT32_MAX, &om), AE_ERROR_OUT_OF_RANGE);
  TU_OK(ae_envmap_row_solid_angle(m, h - 1, &om));

  EXPECT_FAIL(ae_envmap_pixel_weight(NULL, 0, 0, &wt), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_pixel_weight(m, 0, 0, NULL), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_envmap_pixel_weight(m, w, 0, &wt), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_envmap_pixel_weight(m, 0, h, &wt), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_envmap_pixel_weight(m, UINT32_MAX, UINT32_MAX, &wt), AE_ERROR_OUT_OF_RANGE);
  TU_OK(ae_envmap_pixel_weight(m, w - 1, h - 1, &wt));
}

/* ---- sampler ---- */

static void test_sampler(ae_envmap *m, uint32_t w, uint32_t h) {
  ae_sampler *s = (ae_sampler *)(uintptr_t)0x1234;
  ae_sampler_config c;

  set_sentinel();
  expect_fail_impl(ae_sampler_create(NULL, NULL, &s), AE_ERROR_INVALID_ARGUMENT, __FILE__,
                   __LINE__, "ae_sampler_create(NULL map)");
  TU_CHECK(s == NULL, "sampler handle not set to NULL on failure");
  EXPECT_FAIL(ae_sampler_create(m, NULL, NULL), AE_ERROR_INVALID_ARGUMENT);

  size_t bad_sizes[] = {0, 1, (size_t)1 << 40, SIZE_MAX};
  for (size_t i = 0; i < sizeof bad_sizes / sizeof bad_sizes[0]; i++) {
    ae_sampler_config_init(&c);
    TU_CHECK(c.struct_size == sizeof(ae_sampler_config), "config_init struct_size %zu",
             c.struct_size);
    c.struct_size = bad_sizes[i];
    s = (ae_sampler *)(uintptr_t)0x1234;
    set_sentinel();
    expect_fail_impl(ae_sampler_create(m, &c, &s), AE_ERROR_INVALID_ARGUMENT, __FILE__, __LINE__,
                     "ae_sampler_create(config.struct_size bad)");
    TU_CHECK(s == NULL, "sampler handle not NULL after failure (struct_size %zu)", bad_sizes[i]);
  }
  /* explicit tile counts larger than the map */
  ae_sampler_config_init(&c);
  c.tile_rows = h + 1;
  c.tile_cols = 1;
  s = (ae_sampler *)(uintptr_t)0x1234;
  EXPECT_FAIL(ae_sampler_create(m, &c, &s), AE_ERROR_INVALID_ARGUMENT);
  TU_CHECK(s == NULL, "handle not NULL (tile_rows > height)");
  ae_sampler_config_init(&c);
  c.tile_rows = 1;
  c.tile_cols = w + 1;
  EXPECT_FAIL(ae_sampler_create(m, &c, &s), AE_ERROR_INVALID_ARGUMENT);
  ae_sampler_config_init(&c);
  c.tile_rows = UINT32_MAX;
  c.tile_cols = UINT32_MAX;
  EXPECT_FAIL(ae_sampler_create(m, &c, &s), AE_ERROR_INVALID_ARGUMENT);
  /* exactly the map size is allowed: one pixel per tile */
  ae_sampler_config_init(&c);
  c.tile_rows = h;
  c.tile_cols = w;
  s = NULL;
  TU_OK(ae_sampler_create(m, &c, &s));
  ae_sampler_release(s);

  /* a good sampler for the queries */
  ae_sampler_config_init(&c);
  c.tile_rows = 2;
  c.tile_cols = 4;
  s = NULL;
  if (!TU_OK_IF(ae_sampler_create(m, &c, &s))) return;
  const uint32_t ntiles = 8;
  ae_sampler_info si;
  ae_tile_info ti;
  ae_sample smp;
  float u[2] = {0.5f, 0.5f}, pdf;
  float d[3] = {0.1f, 0.2f, 0.9f};
  double p;
  uint64_t units;
  ae_rect r = {0, 0, 2, 2};

  EXPECT_FAIL(ae_sampler_get_info(NULL, &si), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_get_info(s, NULL), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_get_tile_info(NULL, 0, &ti), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_get_tile_info(s, 0, NULL), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_get_tile_info(s, ntiles, &ti), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_sampler_get_tile_info(s, UINT32_MAX, &ti), AE_ERROR_OUT_OF_RANGE);
  TU_OK(ae_sampler_get_tile_info(s, ntiles - 1, &ti));

  EXPECT_FAIL(ae_sampler_sample(NULL, u, &smp), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_sample(s, NULL, &smp), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_sample(s, u, NULL), AE_ERROR_INVALID_ARGUMENT);
  const float bad_u[][2] = {{-1e-7f, 0.5f}, {0.5f, -1e-7f}, {1.0000001f, 0.5f},
                            {0.5f, 1.0000001f}, {NAN, 0.5f},   {0.5f, NAN},
                            {INFINITY, 0.5f},   {0.5f, -INFINITY}, {-1e-45f, 0.5f}};
  for (size_t i = 0; i < sizeof bad_u / sizeof bad_u[0]; i++) {
    EXPECT_FAIL(ae_sampler_sample(s, bad_u[i], &smp), AE_ERROR_OUT_OF_RANGE);
    EXPECT_FAIL(ae_sampler_sample_tile(s, 0, bad_u[i], &smp), AE_ERROR_OUT_OF_RANGE);
    EXPECT_FAIL(ae_sampler_sample_rect(s, &r, bad_u[i], &smp), AE_ERROR_OUT_OF_RANGE);
  }

  EXPECT_FAIL(ae_sampler_pdf(NULL, d, &pdf), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_pdf(s, NULL, &pdf), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_pdf(s, d, NULL), AE_ERROR_INVALID_ARGUMENT);
  const float bad_dirs[][3] = {{0, 0, 0}, {NAN, 0, 1}, {0, INFINITY, 0}};
  for (int i = 0; i < 3; i++)
    EXPECT_FAIL(ae_sampler_pdf(s, bad_dirs[i], &pdf), AE_ERROR_INVALID_ARGUMENT);

  EXPECT_FAIL(ae_sampler_sample_tile(NULL, 0, u, &smp), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_sample_tile(s, 0, NULL, &smp), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_sample_tile(s, 0, u, NULL), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_sample_tile(s, ntiles, u, &smp), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_sampler_sample_tile(s, UINT32_MAX, u, &smp), AE_ERROR_OUT_OF_RANGE);

  EXPECT_FAIL(ae_sampler_sample_rect(NULL, &r, u, &smp), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_sample_rect(s, NULL, u, &smp), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_sample_rect(s, &r, NULL, &smp), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_sample_rect(s, &r, u, NULL), AE_ERROR_INVALID_ARGUMENT);
  ae_rect out1 = {0, 0, w + 1, 1}, out2 = {0, 0, 1, h + 1}, out3 = {w, 0, w + 1, 1};
  EXPECT_FAIL(ae_sampler_sample_rect(s, &out1, u, &smp), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_sampler_sample_rect(s, &out2, u, &smp), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_sampler_sample_rect(s, &out3, u, &smp), AE_ERROR_OUT_OF_RANGE);
  ae_rect empty = {1, 1, 1, 2};
  EXPECT_FAIL2(ae_sampler_sample_rect(s, &empty, u, &smp), AE_ERROR_ZERO_ENERGY,
               AE_ERROR_INVALID_ARGUMENT);
  ae_rect inverted = {2, 0, 1, 1};
  EXPECT_FAIL2(ae_sampler_sample_rect(s, &inverted, u, &smp), AE_ERROR_INVALID_ARGUMENT,
               AE_ERROR_OUT_OF_RANGE);

  EXPECT_FAIL(ae_sampler_pixel_probability(NULL, 0, 0, &p), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_pixel_probability(s, 0, 0, NULL), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_pixel_probability(s, w, 0, &p), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_sampler_pixel_probability(s, 0, h, &p), AE_ERROR_OUT_OF_RANGE);

  EXPECT_FAIL(ae_sampler_tile_rect_units(NULL, 0, &r, &units), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_tile_rect_units(s, 0, NULL, &units), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_tile_rect_units(s, 0, &r, NULL), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_tile_rect_units(s, ntiles, &r, &units), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL(ae_sampler_tile_rect_units(s, 0, &out1, &units), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL2(ae_sampler_tile_rect_units(s, 0, &inverted, &units), AE_ERROR_INVALID_ARGUMENT,
               AE_ERROR_OUT_OF_RANGE);

  EXPECT_FAIL(ae_sampler_rect_weight(NULL, &r, &p), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_rect_weight(s, NULL, &p), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_rect_weight(s, &r, NULL), AE_ERROR_INVALID_ARGUMENT);
  EXPECT_FAIL(ae_sampler_rect_weight(s, &out2, &p), AE_ERROR_OUT_OF_RANGE);
  EXPECT_FAIL2(ae_sampler_rect_weight(s, &inverted, &p), AE_ERROR_INVALID_ARGUMENT,
               AE_ERROR_OUT_OF_RANGE);
  /* an empty rectangle inside the map has weight 0 (header silent; reported) */
  {
    double ew = -1;
    ae_status st = ae_sampler_rect_weight(s, &empty, &ew);
    tu_info("(open) rect_weight(empty rect) -> %s, %g", ae_status_string(st), ew);
  }
  ae_sampler_release(s);
}

static void test_zero_energy(void) {
  /* all zero */
  float z[8 * 4 * 3];
  memset(z, 0, sizeof z);
  ae_image_view v = view(z, 8, 4, 3, 0);
  ae_envmap *m = create_ok(&v, NULL, "all-zero map");
  if (m) {
    ae_envmap_info info;
    TU_OK(ae_envmap_get_info(m, &info));
    TU_CHECK(info.positive_pixels == 0 && info.total_weight == 0.0,
             "all-zero map: positive %llu total %g", (unsigned long long)info.positive_pixels,
             info.total_weight);
    TU_CHECK(info.is_constant == 0, "all-zero map reported constant (needs importance > 0)");
    ae_sampler *s = (ae_sampler *)(uintptr_t)0x1234;
    EXPECT_FAIL(ae_sampler_create(m, NULL, &s), AE_ERROR_ZERO_ENERGY);
    TU_CHECK(s == NULL, "zero-energy: handle not NULL");
    ae_envmap_release(m);
  }
  /* all negative (clamped to zero) */
  for (size_t i = 0; i < sizeof z / sizeof z[0]; i++) z[i] = -1.0f;
  m = create_ok(&v, NULL, "all-negative map");
  if (m) {
    ae_sampler *s = NULL;
    EXPECT_FAIL(ae_sampler_create(m, NULL, &s), AE_ERROR_ZERO_ENERGY);
    ae_envmap_release(m);
  }
  /* importance channel that is zero everywhere while luminance is not */
  for (size_t i = 0; i < sizeof z / sizeof z[0]; i++) z[i] = (i % 3 == 2) ? 0.0f : 1.0f;
  ae_envmap_options o;
  ae_envmap_options_init(&o);
  o.importance = AE_IMPORTANCE_CHANNEL;
  o.importance_channel = 2;
  m = create_ok(&v, &o, "blue-less map, importance = blue");
  if (m) {
    ae_sampler *s = NULL;
    EXPECT_FAIL(ae_sampler_create(m, NULL, &s), AE_ERROR_ZERO_ENERGY);
    ae_envmap_release(m);
  }
  /* zero-energy tile: sample_tile and sample_rect give AE_ERROR_ZERO_ENERGY */
  for (size_t i = 0; i < sizeof z / sizeof z[0]; i++) z[i] = (i < 8 * 2 * 3) ? 1.0f : 0.0f;
  m = create_ok(&v, NULL, "upper half lit");
  if (m) {
    ae_sampler_config c;
    ae_sampler_config_init(&c);
    c.tile_rows = 2;
    c.tile_cols = 2;
    ae_sampler *s = NULL;
    if (TU_OK_IF(ae_sampler_create(m, &c, &s))) {
      float u[2] = {0.5f, 0.5f};
      ae_sample smp;
      EXPECT_FAIL(ae_sampler_sample_tile(s, 2, u, &smp), AE_ERROR_ZERO_ENERGY);
      EXPECT_FAIL(ae_sampler_sample_tile(s, 3, u, &smp), AE_ERROR_ZERO_ENERGY);
      TU_OK(ae_sampler_sample_tile(s, 0, u, &smp));
      ae_rect lower = {0, 2, 8, 4};
      EXPECT_FAIL(ae_sampler_sample_rect(s, &lower, u, &smp), AE_ERROR_ZERO_ENERGY);
      ae_sampler_release(s);
    }
    ae_envmap_release(m);
  }
}

int main(int argc, char **argv) {
  g_print_messages = argc > 1 && strcmp(argv[1], "-v") == 0;
  test_status_and_version();
  test_messages();
  test_envmap_create();

  const uint32_t w = 8, h = 4;
  float *img = aet_make_sky(w, h);
  TU_CHECK(img != NULL, "aet_make_sky");
  if (img) {
    ae_image_view v = view(img, w, h, 3, 0);
    ae_envmap *m = create_ok(&v, NULL, "8x4 sky");
    free(img);
    if (m) {
      test_envmap_queries(m, w, h);
      test_sampler(m, w, h);
      ae_envmap_release(m);
    }
  }
  test_zero_energy();

  /* release(NULL) is fine */
  ae_envmap_release(NULL);
  ae_sampler_release(NULL);
  tu_passed++;

  /* The headers do not say whether the void init functions accept NULL:
     reported, not asserted (run in a child process in case they crash). */
  tu_info("(open) ae_envmap_options_init(NULL): %s",
          survives(init_options_null) == 1 ? "no crash" : "CRASHES");
  tu_info("(open) ae_sampler_config_init(NULL): %s",
          survives(init_config_null) == 1 ? "no crash" : "CRASHES");
  return tu_finish();
}
