/* Input of bindgen for src/bindings.rs: every public header of adaptenv.
   exr.h's function lives in adaptenv_exr (linked with the `exr` feature). */
#include <adaptenv/adaptenv.h>
#include <adaptenv/exr.h>
