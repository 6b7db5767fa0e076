/* adaptenv: importance sampling of HDR environment maps with learned
   visibility. Umbrella header: includes every public header of the core. */
#ifndef ADAPTENV_ADAPTENV_H
#define ADAPTENV_ADAPTENV_H

#include <adaptenv/export.h>
#include <adaptenv/version.h>
#include <adaptenv/status.h>
#include <adaptenv/envmap.h>
#include <adaptenv/sampler.h>
#include <adaptenv/batch.h>
#include <adaptenv/light_grid.h>

#endif
