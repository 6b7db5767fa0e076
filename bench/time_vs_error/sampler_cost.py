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

Mode adaptive-prog is ae_render --mode adaptive --progressive: its reports
and commits (CPU seconds per spp; builds without those clocks: the reports'
tick share and the commits' wall time) are the sampler's own time too, and
count in its share; learn s is the learning pass's CPU time of
the whole render (not per spp).
"""
import argparse
import json
import math
import os
import statistics
import subprocess


# Benchmark modes that are an ae_render mode plus flags (as in time_vs_error.py).
MODE_FLAGS = {"adaptive-prog": ("adaptive", ["--progressive"])}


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
    # the CPU clocks' report and commit times where the build has them (the
    # tick shares and the wall clock undercount and overcount on a loaded machine)
    rep = lambda r: r.get("report_cpu_s", r.get("report_s", 0.0))
    com = lambda r: r.get("progressive_commit_cpu_s", r.get("progressive_commit_s", 0.0))
    own = lambda r: r.get("sampler_s", math.nan) + rep(r) + com(r)
    return dict(render=med("render_cpu_s"), sampler=med("sampler_s"), shadow=med("shadow_s"),
                eval=med("env_eval_s"),
                cell=med("cell_s"), sample=med("sample_s"), pdf=med("pdf_s"),
                report=statistics.median(rep(r) / r["spp"] for r in recs),
                commit=statistics.median(com(r) / r["spp"] for r in recs),
                own=statistics.median(own(r) / r["spp"] for r in recs),
                learn=statistics.median(r["learn_cpu_s"] for r in recs),
                share=statistics.median(own(r) / r["render_cpu_s"] for r in recs),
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
    print("| build | scene | mode | render cpu s/spp | sampler s/spp (cell, sample, pdf) | reports s/spp | "
          "commits s/spp | sampler share | shadow rays s/spp | shadow rays per px per spp | map lookups s/spp | "
          "learn s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    res = {}
    for scene in a.scenes.split(","):
        for mode in a.modes.split(","):
            rmode, flags = MODE_FLAGS.get(mode, (mode, []))
            args = flags + ["--scene", scene, "--mode", rmode, "--width", str(a.width), "--height", str(a.height),
                    "--spp", str(a.spp), "--threads", str(a.threads), "--scene-dir", a.scene_dir] + a.extra.split()
            recs = {k: [] for k, _ in exes}
            for _ in range(a.runs):
                for k, exe in exes:
                    recs[k].append(run(exe, args))
            for k, _ in exes:
                s = summary(recs[k])
                res[k, scene, mode] = s
                print(f"| {k} | {scene} | {mode} | {s['render']:.4f} | {s['sampler']:.4f} ({s['cell']:.4f}, "
                      f"{s['sample']:.4f}, {s['pdf']:.4f}) | {s['report']:.4f} | {s['commit']:.4f} | "
                      f"{100 * s['share']:.1f}% | {s['shadow']:.4f} | "
                      f"{s['shadow_rays']:.2f} | {s['eval']:.4f} | {s['learn']:.3f} |", flush=True)
    modes = a.modes.split(",")
    if "classical" in modes:
        print("\nextra render cost per spp against classical (same build), and what it is made of:")
        for (k, scene, mode), s in res.items():
            if mode == "classical":
                continue
            c = res[k, scene, "classical"]
            d = s["render"] - c["render"]
            xs = s["own"] - c["own"]
            spp = a.spp
            print(f"  {k} {scene} {mode}: cost per spp {s['render'] / c['render']:.2f}x classical "
                  f"(+{d:.4f} s/spp), learning included {(s['render'] + s['learn'] / spp) / c['render']:.2f}x: "
                  f"extra shadow rays {s['shadow'] - c['shadow']:+.4f} s, extra sampler time "
                  f"{xs:+.4f} s (reports {s['report']:.4f}, commits {s['commit']:.4f}), map lookups "
                  f"{s['eval'] - c['eval']:+.4f} s, rest "
                  f"{d - (s['shadow'] - c['shadow']) - xs - (s['eval'] - c['eval']):+.4f} s; "
                  f"sampler time = {100 * s['own'] / c['render']:.1f}% of classical's render time "
                  f"(its extra {100 * xs / c['render']:.1f}%)")


if __name__ == "__main__":
    main()
