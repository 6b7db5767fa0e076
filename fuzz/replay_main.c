/* Corpus replay driver: feeds every file named on the command line (or
   every regular file of a named directory, in name order) to the target's
   LLVMFuzzerTestOneInput, so that the seed corpora run as ordinary ctest
   tests in builds without libFuzzer. An invariant violation aborts (the test
   fails); a crash reproducer from a fuzzing run replays the same way:
     fuzz_<target>_replay crash-<sha1>
   `--write-seeds DIR` (fuzz_light_grid_blob only) writes the committed
   grid's own blob as DIR/valid_blob, a seed for the corpus. */
#define _POSIX_C_SOURCE 200809L
#include "fuzz_common.h"

#include <dirent.h>
#include <sys/stat.h>

#ifdef AE_FUZZ_HAVE_SEED_WRITER
size_t ae_fuzz_light_grid_seed(void *buffer, size_t capacity);
#endif

static int g_files;

static int run_file(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) {
    fprintf(stderr, "replay: cannot open %s\n", path);
    return 1;
  }
  size_t cap = 1 << 16, n = 0;
  uint8_t *buf = (uint8_t *)malloc(cap);
  for (;;) {
    if (n == cap) {
      cap *= 2;
      buf = (uint8_t *)realloc(buf, cap);
    }
    size_t got = fread(buf + n, 1, cap - n, f);
    n += got;
    if (got == 0)
      break;
  }
  fclose(f);
  /* An exact-size copy, so that ASan catches reads past the input. */
  uint8_t *exact = (uint8_t *)malloc(n ? n : 1);
  memcpy(exact, buf, n);
  free(buf);
  LLVMFuzzerTestOneInput(exact, n);
  free(exact);
  ++g_files;
  return 0;
}

static int cmp_names(const void *a, const void *b) {
  return strcmp(*(char *const *)a, *(char *const *)b);
}

static int run_path(const char *path) {
  struct stat sb;
  if (stat(path, &sb) != 0) {
    fprintf(stderr, "replay: %s does not exist\n", path);
    return 1;
  }
  if (!S_ISDIR(sb.st_mode))
    return run_file(path);
  DIR *d = opendir(path);
  if (!d)
    return 1;
  char **names = NULL;
  size_t count = 0, cap = 0;
  struct dirent *e;
  while ((e = readdir(d)) != NULL) {
    if (e->d_name[0] == '.')
      continue;
    if (count == cap) {
      cap = cap ? 2 * cap : 64;
      names = (char **)realloc(names, cap * sizeof *names);
    }
    size_t len = strlen(path) + strlen(e->d_name) + 2;
    names[count] = (char *)malloc(len);
    snprintf(names[count], len, "%s/%s", path, e->d_name);
    ++count;
  }
  closedir(d);
  if (count)
    qsort(names, count, sizeof *names, cmp_names);
  int bad = 0;
  for (size_t i = 0; i < count; ++i) {
    struct stat fs;
    if (stat(names[i], &fs) == 0 && S_ISREG(fs.st_mode))
      bad |= run_file(names[i]);
    free(names[i]);
  }
  free(names);
  return bad;
}

int main(int argc, char **argv) {
  if (argc == 3 && strcmp(argv[1], "--write-seeds") == 0) {
#ifdef AE_FUZZ_HAVE_SEED_WRITER
    static uint8_t buf[1 << 20];
    size_t n = ae_fuzz_light_grid_seed(buf, sizeof buf);
    char path[4096];
    snprintf(path, sizeof path, "%s/valid_blob", argv[2]);
    FILE *f = fopen(path, "wb");
    if (!f || fwrite(buf, 1, n, f) != n)
      return 1;
    fclose(f);
    printf("wrote %s (%zu bytes)\n", path, n);
    return 0;
#else
    fprintf(stderr, "replay: this target writes no seeds\n");
    return 2;
#endif
  }
  if (argc < 2) {
    fprintf(stderr, "usage: %s CORPUS_DIR_OR_FILE...\n", argv[0]);
    return 2;
  }
  int bad = 0;
  for (int i = 1; i < argc; ++i)
    bad |= run_path(argv[i]);
  printf("replayed %d inputs\n", g_files);
  return bad || g_files == 0;
}
