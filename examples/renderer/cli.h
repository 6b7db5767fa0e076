/* ae_render's command line: one table of options (name, kind, target, help)
   from which parsing and --help are both generated. */
#ifndef AE_RT_CLI_H
#define AE_RT_CLI_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "env_light.h"
#include "render.h"

/* Everything the options set. */
typedef struct rt_cli {
  const char *scene_name, *obj, *cam, *scene_dir, *env_path;
  const char *out, *pfm, *mode;
  uint32_t sky_size[2]; /* --sky W x H; 0 x 0 = the scene's */
  float sun_ratio, exposure;
  int sky_model;            /* ae_sky_model */
  uint32_t sky_lights;      /* small lights of the generated sky */
  float sky_light_ratio;
  float ground_albedo;      /* the generated sky's ground: this times the sky's mean */
  vec3 sun;             /* --sun; valid when rt_cli_given(c, "--sun") */
  int json;
  rt_settings s;
  env_light_config ec;
  unsigned char given[64]; /* per table entry: set on the command line */
} rt_cli;

/* Defaults of every option (those of rt_settings_init and env_light_config_init). */
void rt_cli_init(rt_cli *c);

/* Parses argv[1..argc-1]. Returns 0 on success, 1 if --help or -h was asked
   for (nothing else done), -1 on bad input with a message in err. --mode is
   applied to c->ec (mode and MIS compensation). */
int rt_cli_parse(rt_cli *c, int argc, char **argv, char *err, size_t err_size);

/* 1 if the option `name` (e.g. "--sun") was on the command line. */
int rt_cli_given(const rt_cli *c, const char *name);

/* The --help text, generated from the table. */
void rt_cli_usage(FILE *f);

#endif
