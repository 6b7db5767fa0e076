/* A minimal parallel-for over pthreads: the only threading the core needs. */
#ifndef AE_PARALLEL_H
#define AE_PARALLEL_H

#include <stdint.h>

/* Runs task(context, index, worker) for index in [0, count) on up to
   `num_threads` workers (0 = all online cores), handing out indices
   dynamically. worker is in [0, workers) where workers = ae__parallel_workers(). 
   Results must not depend on which worker runs which index. Falls back to the
   calling thread alone if threads cannot be created. */
typedef void (*ae__task_fn)(void *context, uint32_t index, uint32_t worker);

uint32_t ae__parallel_workers(uint32_t num_threads, uint32_t count);
void ae__parallel_for(uint32_t workers, uint32_t count, ae__task_fn task, void *context);

#endif
