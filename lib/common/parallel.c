#include "common/parallel.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <unistd.h>

typedef struct {
  ae__task_fn task;
  void *context;
  uint32_t count;
  atomic_uint next;
} parallel_job;

typedef struct {
  parallel_job *job;
  uint32_t worker;
} parallel_worker;

static void parallel_drain(parallel_job *job, uint32_t worker) {
  for (;;) {
    uint32_t i = atomic_fetch_add_explicit(&job->next, 1u, memory_order_relaxed);
    if (i >= job->count)
      return;
    job->task(job->context, i, worker);
  }
}

static void *parallel_main(void *arg) {
  parallel_worker *w = (parallel_worker *)arg;
  parallel_drain(w->job, w->worker);
  return NULL;
}

uint32_t ae__parallel_workers(uint32_t num_threads, uint32_t count) {
  uint32_t n = num_threads;
  if (n == 0) {
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    n = cores > 0 ? (uint32_t)cores : 1u;
  }
  if (n > 256)
    n = 256;
  if (n > count)
    n = count;
  return n ? n : 1u;
}

void ae__parallel_for(uint32_t workers, uint32_t count, ae__task_fn task, void *context) {
  parallel_job job;
  job.task = task;
  job.context = context;
  job.count = count;
  atomic_init(&job.next, 0u);
  if (workers <= 1 || count <= 1) {
    parallel_drain(&job, 0);
    return;
  }
  pthread_t *threads = (pthread_t *)malloc(sizeof(pthread_t) * workers);
  parallel_worker *args = (parallel_worker *)malloc(sizeof(parallel_worker) * workers);
  uint32_t started = 0;
  if (threads && args) {
    for (uint32_t w = 1; w < workers; ++w) {
      args[w].job = &job;
      args[w].worker = w;
      if (pthread_create(&threads[w], NULL, parallel_main, &args[w]) != 0)
        break;
      started = w;
    }
  }
  parallel_drain(&job, 0);
  for (uint32_t w = 1; w <= started; ++w)
    pthread_join(threads[w], NULL);
  free(threads);
  free(args);
}
