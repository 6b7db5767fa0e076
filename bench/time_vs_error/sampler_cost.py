#!/usr/bin/env python3
"""sampler_cost: where ae_render's time per spp goes, per scene and mode.

Runs ae_render --json N times per (scene, mode) and prints the medians of its
own split of the render passes (thread time summed over threads): the
sampler's calls (cell lookup, sampling, pdf), the shadow rays, the map
lookups, and the sampler's share of the render's CPU time. Then the adaptive
mode's extra cost per spp against classical, split into the extra shadow rays
and the extra sampler time.

With --baseline EXE, every run is paired with one of another ae_render build
(interleaved, same settings) and the table gives both, so that a change is
measured against its baseline in the same run.
"""
import argparse
import json
import math
import os
import statistics
import subprocess


def run(exe, args):
    p = subprocess.run([exe, "--quiet", "--json", "--out", ""] + args, stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        raise SystemExit(p.stderr)
    return json.loads(p.stdout.strip().splitlines()[-1])


def summary(recs):
    # builds without the split report NaN for it
    med = lambda k: statistics.median(r.get(k, math.nan) / r["spp"] for r in recs)
    px = recs[0]["width"] * recs[0]["height"]
    return dict(render=med("render_cpu_s"), sampler=med("sampler_s"), shadow=med("shadow_s"),
                eval=med("env_eval_s"),
                cell=med("cell_s"), sample=med("sample_s"), pdf=med("pdf_s"),
                share=statistics.median(r.get("sampler_s", math.nan) / r["render_cpu_s"] for r in recs),
                shadow_rays=statistics.median(r["shadow_rays"] / r["spp"] / px for r in recs))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--exe", default="build/examples/ae_render")
    ap.add_argument("--baseline", help="another ae_render build, run in alternation with --exe")
    ap.add_argument("--scenes", default="interior,exterior,fog")
    ap.add_argument("--modes", default="classical,adaptive")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=180)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--scene-dir", default="out/scenes")
    ap.add_argument("--extra", default="", help="more ae_render arguments")
    a = ap.parse_args()
    exes = [("new", a.exe)] + ([("baseline", a.baseline)] if a.baseline else [])
    print(f"ae_render {a.width}x{a.height}, {a.spp} spp, {a.threads} threads, medians of {a.runs} runs; "
          "seconds per spp are thread seconds (summed over threads)")
    print("| build | scene | mode | render cpu s/spp | sampler s/spp (cell, sample, pdf) | sampler share | "
          "shadow rays s/spp | shadow rays per px per spp | map lookups s/spp |")
    print("|---|---|---|---|---|---|---|---|---|")
    res = {}
    for scene in a.scenes.split(","):
        for mode in a.modes.split(","):
            args = ["--scene", scene, "--mode", mode, "--width", str(a.width), "--height", str(a.height),
                    "--spp", str(a.spp), "--threads", str(a.threads), "--scene-dir", a.scene_dir] + a.extra.split()
            recs = {k: [] for k, _ in exes}
            for _ in range(a.runs):
                for k, exe in exes:
                    recs[k].append(run(exe, args))
            for k, _ in exes:
                s = summary(recs[k])
                res[k, scene, mode] = s
                print(f"| {k} | {scene} | {mode} | {s['render']:.4f} | {s['sampler']:.4f} ({s['cell']:.4f}, "
                      f"{s['sample']:.4f}, {s['pdf']:.4f}) | {100 * s['share']:.1f}% | {s['shadow']:.4f} | "
                      f"{s['shadow_rays']:.2f} | {s['eval']:.4f} |", flush=True)
    modes = a.modes.split(",")
    if "classical" in modes:
        print("\nextra render cost per spp against classical (same build), and what it is made of:")
        for (k, scene, mode), s in res.items():
            if mode == "classical":
                continue
            c = res[k, scene, "classical"]
            d = s["render"] - c["render"]
            print(f"  {k} {scene} {mode}: cost per spp {s['render'] / c['render']:.2f}x classical "
                  f"(+{d:.4f} s/spp): extra shadow rays {s['shadow'] - c['shadow']:+.4f} s, extra sampler time "
                  f"{s['sampler'] - c['sampler']:+.4f} s, map lookups {s['eval'] - c['eval']:+.4f} s, rest "
                  f"{d - (s['shadow'] - c['shadow']) - (s['sampler'] - c['sampler']) - (s['eval'] - c['eval']):+.4f} s; "
                  f"sampler time = {100 * s['sampler'] / c['render']:.1f}% of classical's render time")


if __name__ == "__main__":
    main()
