#!/usr/bin/env python3
"""time_vs_error: classical against adaptive environment sampling at equal time.

Renders a reference per scene (cached on disk), then every mode at a ladder of
sample counts with build/examples/ae_render, and measures, against the
reference, the relative MSE, the plain MSE and the share of the error in the
worst 1% of pixels, versus wall time (learning included). The effective
speedup of a mode is classical time / mode time to the same relative MSE, read
off a log-log least-squares fit of the classical curve.

The reference is rendered as two independent halves A and B (classical, MIS);
its own noise (estimated per pixel as (A - B)^2 / 4) is subtracted from every
error, so a finite reference does not flatten the curves.

Maps: the scene's generated sun-and-sky by default; --env FILE renders every
case (reference included) under any EXR or Radiance HDR map; --sky-sweep runs
classical against adaptive under each generated sky of SKY_SWEEP (sun low
behind the building, sun low in front, noon, overcast without sun, a night
sky of many small lights) and reports per scene and map the speedup at every
rung and its minimum over rungs. --render-args passes ae_render options to
every render (e.g. --volume-samples 0 for the free-flight fog estimator).

Needs numpy and matplotlib (pip install numpy matplotlib).

Writes under --out (default out/time_vs_error): results.json (one record per
scene and mode, with its effective_speedup), results.md (markdown table),
error_vs_time_<scene>.png, crops_<scene>.png, and the renders themselves;
with --sky-sweep, sky_sweep.json and sky_sweep.md.
"""
import argparse
import hashlib
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

CONFIGS = {
    # default: within 10 minutes on 2 cores (measured, see README)
    "small": dict(width=640, height=360, ref_spp=64, ladder=[2, 4, 8, 16], depth=3,
                  scenes=["interior", "exterior", "fog", "blinds"], direct=["interior"],
                  modes=["classical", "classical-comp", "adaptive", "adaptive-comp", "adaptive-prog", "uniform"]),
    # larger: 1280x720, longer ladder, better reference (about an hour on 2 cores)
    "large": dict(width=1280, height=720, ref_spp=256, ladder=[1, 2, 4, 8, 16, 32], depth=3,
                  scenes=["interior", "exterior", "fog", "blinds"], direct=["interior", "exterior"],
                  modes=["classical", "classical-comp", "adaptive", "adaptive-comp", "adaptive-prog", "uniform"]),
}
# Benchmark modes that are an ae_render mode plus flags: adaptive-prog also learns from the render's own light
# samples (ae_render --progressive; add it to --modes).
MODE_FLAGS = {"adaptive-prog": ("adaptive", ["--progressive"]), "adaptive-prog-comp": ("adaptive-comp", ["--progressive"])}

# The generated sky's sweep (--sky-sweep): ae_render options per map. Sun directions depend on the kind of scene:
# the rooms' windows are in the wall x = 4; outdoors the camera looks at the house along -z. "Low" is about 20
# degrees of elevation.
SKY_SWEEP = {
    "sun-behind": dict(room=["--sun", "-0.7,0.3,0.35"], outdoor=["--sun", "-0.137,0.3,-0.917"]),
    "sun-front": dict(room=["--sun", "0.8,0.3,0.2"], outdoor=["--sun", "0.3,0.3,0.9"]),
    "noon": dict(all=["--sun", "0.15,1,0.1"]),
    "overcast": dict(all=["--sky-model", "overcast", "--sun-ratio", "0"]),
    "night": dict(all=["--sky-model", "night", "--sun-ratio", "0", "--sky-lights", "400"]),
}
ROOM_SCENES = ("interior", "blinds", "plane", "occluded")


def sky_args(name, scene):
    m = SKY_SWEEP[name]
    return m.get("all") or m["room" if scene in ROOM_SCENES else "outdoor"]


TKEY = "cpu_s"
EPS_REL = 1e-2  # relative MSE: (t - r)^2 / (r^2 + EPS_REL), on luminance


def read_pfm(path):
    with open(path, "rb") as f:
        assert f.readline().strip() == b"PF"
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        data = np.fromfile(f, dtype="<f4" if scale < 0 else ">f4", count=w * h * 3)
    return data.reshape(h, w, 3)[::-1].astype(np.float64)


def lum(img):
    return 0.2126 * img[..., 0] + 0.7152 * img[..., 1] + 0.0722 * img[..., 2]


def run_render(exe, args, log):
    cmd = [exe, "--quiet", "--json"] + args
    t0 = time.time()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        sys.stderr.write(p.stderr)
        raise SystemExit("ae_render failed: " + " ".join(cmd))
    log.write(" ".join(cmd) + "\n" + p.stderr)
    rec = json.loads(p.stdout.strip().splitlines()[-1])
    rec["process_s"] = time.time() - t0
    return rec


def errors(img, ref, ref_noise):
    t, r = lum(img), lum(ref)
    d2 = (t - r) ** 2
    w = 1.0 / (r * r + EPS_REL)
    rel_px = d2 * w
    rel = max(float(np.mean(rel_px - ref_noise * w)), 1e-30)
    mse = max(float(np.mean(d2 - ref_noise)), 1e-30)
    flat = np.sort(rel_px.ravel())[::-1]
    k = max(1, int(0.01 * flat.size))
    worst = float(flat[:k].sum() / max(flat.sum(), 1e-300))
    return rel, mse, worst


def fit_loglog(points):
    """log(err) = a + b log(t) through (t, err) points; b fixed at -1 with one point."""
    ts = np.log([p[0] for p in points])
    es = np.log([p[1] for p in points])
    if len(points) < 2:
        return float(es[0] + ts[0]), -1.0
    b, a = np.polyfit(ts, es, 1)
    return float(a), float(b)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default="build-render", help="CMake build tree with examples/ae_render")
    ap.add_argument("--out", default="out/time_vs_error")
    ap.add_argument("--config", default="small", choices=sorted(CONFIGS))
    ap.add_argument("--scenes", help="comma-separated presets (default: the config's)")
    ap.add_argument("--modes", help="comma-separated modes (default: the config's)")
    ap.add_argument("--direct", help="scenes also run direct-light only (depth 1); '' for none")
    ap.add_argument("--width", type=int)
    ap.add_argument("--height", type=int)
    ap.add_argument("--ref-spp", type=int)
    ap.add_argument("--ladder", help="comma-separated spp ladder")
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--extra", default="", help="extra ae_render arguments for the adaptive modes")
    ap.add_argument("--prog-extra", default="",
                    help="extra ae_render arguments for the progressive modes only (after --extra)")
    ap.add_argument("--env", help="environment map for every render (EXR or Radiance HDR, through ae_render --env) "
                                   "instead of the generated sky")
    ap.add_argument("--sky-sweep", nargs="?", const=",".join(SKY_SWEEP),
                    help="instead: classical against adaptive on --scenes under each generated sky of the comma-"
                         "separated list (default all: " + ", ".join(SKY_SWEEP) + "), the speedup at every rung and "
                         "its minimum over rungs")
    ap.add_argument("--render-args", default="",
                    help="extra ae_render arguments for every render, references included (e.g. '--volume-samples 4')")
    ap.add_argument("--tag", default="", help="suffix of the output names (sweeps)")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--equal-time", type=float, default=0.0,
                    help="also render classical and adaptive for this many wall seconds each "
                         "(learning included) and print the error ratio")
    ap.add_argument("--clock", default="cpu", choices=["cpu", "wall"],
                    help="time axis: process CPU time (default; steadier on a shared machine) or wall time")
    ap.add_argument("--sweep-table1", action="store_true",
                    help="instead: the supplement's Table 1 sweep (T_u, G_y) plus an alpha sweep of the adaptive "
                         "mode on --scenes at --sweep-spp, as ratios of time to equal error against the defaults")
    ap.add_argument("--sweep-spp", type=int, default=8)
    ap.add_argument("--why", action="store_true",
                    help="instead: where each scene's error comes from. Renders classical and adaptive at --sweep-spp "
                         "with 1 and --why-light-samples environment samples per vertex and splits each error into "
                         "light-sampling noise and the rest of the path's (floor F + N / K)")
    ap.add_argument("--why-light-samples", type=int, default=16)
    a = ap.parse_args()
    global TKEY
    TKEY = "cpu_s" if a.clock == "cpu" else "time_s"
    cfg = dict(CONFIGS[a.config])
    if a.scenes: cfg["scenes"] = a.scenes.split(",")
    if a.modes: cfg["modes"] = a.modes.split(",")
    if a.direct is not None: cfg["direct"] = [s for s in a.direct.split(",") if s]
    if a.width: cfg["width"] = a.width
    if a.height: cfg["height"] = a.height
    if a.ref_spp: cfg["ref_spp"] = a.ref_spp
    if a.ladder: cfg["ladder"] = [int(x) for x in a.ladder.split(",")]
    exe = os.path.join(a.build, "examples", "ae_render")
    if not os.path.exists(exe):
        raise SystemExit(f"{exe} not found: build the examples first (cmake --build {a.build})")
    os.makedirs(os.path.join(a.out, "renders"), exist_ok=True)
    os.makedirs(os.path.join(a.out, "ref"), exist_ok=True)
    log = open(os.path.join(a.out, f"log{a.tag}.txt"), "w")
    W, H = cfg["width"], cfg["height"]
    common = ["--width", str(W), "--height", str(H), "--scene-dir", os.path.join(a.out, "scenes")]
    if a.threads: common += ["--threads", str(a.threads)]
    common += a.render_args.split()
    if a.env:
        if not os.path.exists(a.env):
            raise SystemExit(f"{a.env} not found")
        common += ["--env", a.env]
    t_start = time.time()
    if a.sky_sweep:
        return sky_sweep(a, cfg, exe, common, log, t_start)
    if a.sweep_table1:
        return sweep_table1(a, cfg, exe, common, log, t_start)
    if a.why:
        return why_analysis(a, cfg, exe, common, log, t_start)
    jobs = [(s, cfg["depth"]) for s in cfg["scenes"]] + [(s, 1) for s in cfg["direct"]]
    records = []
    for scene, depth in jobs:
        label = scene if depth == cfg["depth"] else f"{scene}-direct"
        if a.env:
            label += "_" + os.path.splitext(os.path.basename(a.env))[0]
        base = common + ["--scene", scene, "--depth", str(depth)]
        run_case(a, cfg, exe, base, scene, label, depth, log, records)
    total = time.time() - t_start
    out = dict(config=a.config, width=W, height=H, ref_spp=cfg["ref_spp"], ladder=cfg["ladder"],
               wall_seconds=total, records=records)
    with open(os.path.join(a.out, f"results{a.tag}.json"), "w") as f:
        json.dump(out, f, indent=1)
    eqs = [r for r in records if r["mode"] == "equal-time"]
    records_m = [r for r in records if r["mode"] != "equal-time"]
    lines = [f"time axis: {a.clock} time", "", "| scene | mode | effective speedup | vs same compensation | "
             "equal-spp variance ratio | render cost per spp | speedups per rung | relMSE (last) | MSE (last) | worst 1% share | "
             "learn s (wall) | learning rays/px | rays per active cell | active cells |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in records_m:
        vr = r['equal_spp_variance_ratio']
        lines.append(f"| {r['scene']} | {r['mode']} | {r['effective_speedup']:.2f} | "
                     f"{r['speedup_vs_same_compensation']:.2f} | {('%.2f' % vr) if vr else '-'} | "
                     f"{r['render_cost_per_spp_ratio']:.2f} | "
                     f"{' '.join(f'{s:.2f}' for s in r['speedups'])} | {r['rel_mse'][-1]:.3e} | {r['mse'][-1]:.3e} | "
                     f"{r['worst1_share'][-1]:.2f} | {r['learn_s']:.2f} | {r['learning_rays_per_pixel']:.1f} | "
                     f"{r['rays_per_active_cell']:.0f} | {r['cells_adaptive']} |")
    md = "\n".join(lines) + f"\n\n{W}x{H}, ladder {cfg['ladder']} spp, reference {cfg['ref_spp']} spp; wall {total:.0f} s\n"
    with open(os.path.join(a.out, f"results{a.tag}.md"), "w") as f:
        f.write(md)
    print(md)
    for r in records_m:
        print(f"effective_speedup {r['scene']} {r['mode']}: {r['effective_speedup']:.2f}")
    for r in eqs:
        c, ad = r["classical"], r["adaptive"]
        msg = (f"equal time {r['seconds']:g} s on {r['scene']}: classical {c['spp']} spp relMSE {c['rel_mse']:.4e}, "
               f"adaptive {ad['spp']} spp (learning {ad['learn_s']:.2f} s) relMSE {ad['rel_mse']:.4e}: "
               f"error ratio {r['error_ratio']:.2f} (MSE ratio {r['mse_ratio']:.2f})")
        print(msg)
        with open(os.path.join(a.out, f"results{a.tag}.md"), "a") as f:
            f.write("\n" + msg + "\n")
    print(f"[time_vs_error] wrote {a.out}/results{a.tag}.json, results{a.tag}.md and the plots; wall {total:.0f} s")


def run_case(a, cfg, exe, base, scene, label, depth, log, records):
    """The ladder of every mode on one scene (and map), against its reference; appends the records and returns
    the per-mode render records."""
    W, H = cfg["width"], cfg["height"]
    # ---- reference, two halves, cached ----
    ref, ref_noise = reference(a, exe, base, scene, W, H, depth, cfg["ref_spp"], log)
    per_mode = {}
    for mode in cfg["modes"]:
        ladder = cfg["ladder"] if mode != "uniform" else cfg["ladder"][:2]
        pts = []
        for spp in ladder:
            name = f"{label}_{mode}_{spp}spp{a.tag}"
            pfm = os.path.join(a.out, "renders", name + ".pfm")
            extra = a.extra.split() if (a.extra and mode.startswith("adaptive")) else []
            rmode, flags = MODE_FLAGS.get(mode, (mode, []))
            if flags:
                extra = flags + extra + (a.prog_extra.split() if a.prog_extra else [])
            rec = run_render(exe, base + ["--mode", rmode, "--spp", str(spp), "--seed", "1", "--pfm", pfm,
                                          "--out", os.path.join(a.out, "renders", name)] + extra, log)
            rel, mse, worst = errors(read_pfm(pfm), ref, ref_noise)
            rec.update(rel_mse=rel, mse=mse, worst1_share=worst, label=label)
            pts.append(rec)
            print(f"[time_vs_error] {label:16s} {mode:15s} spp {spp:3d}  wall {rec['time_s']:7.3f}s "
                  f"(learn {rec['learn_s']:.3f}s) cpu {rec['cpu_s']:7.3f}s (learn {rec['learn_cpu_s']:.3f}s)  relMSE {rel:.4e}  MSE {mse:.4e}  worst1% {worst:.2f}",
                  flush=True)
        per_mode[mode] = pts
    # ---- effective speedups against classical ----
    ca, cb = fit_loglog([(p[TKEY], p["rel_mse"]) for p in per_mode["classical"]])
    fits = {m: fit_loglog([(p[TKEY], p["rel_mse"]) for p in pts]) for m, pts in per_mode.items()}
    for mode, pts in per_mode.items():
        same = "classical-comp" if mode.endswith("-comp") and "classical-comp" in fits else "classical"
        sa_, sb_ = fits[same]
        sp_same = math.exp((math.log(pts[-1]["rel_mse"]) - sa_) / sb_) / pts[-1][TKEY]
        sp = []
        for p in pts:
            t_equiv = math.exp((math.log(p["rel_mse"]) - ca) / cb)
            sp.append(t_equiv / p[TKEY])
        a_m, b_m = fit_loglog([(p[TKEY], p["rel_mse"]) for p in pts])
        last = pts[-1]
        records.append(dict(
            scene=label, mode=mode, depth=depth, width=W, height=H,
            effective_speedup=sp[-1], speedups=sp, slope=b_m,
            speedup_vs_same_compensation=sp_same, same_compensation_baseline=same,
            render_cost_per_spp_ratio=(pts[-1][TKEY] - pts[-1]["learn_cpu_s" if TKEY == "cpu_s" else "learn_s"])
            / per_mode["classical"][-1][TKEY] * per_mode["classical"][-1]["spp"] / pts[-1]["spp"],
            equal_spp_variance_ratio=per_mode["classical"][min(len(pts), len(per_mode["classical"])) - 1]["rel_mse"] / last["rel_mse"]
            if mode != "uniform" else None,
            clock=a.clock, learn_s=last["learn_s"], learn_cpu_s=last["learn_cpu_s"],
            time_s=[p["time_s"] for p in pts], cpu_s=[p["cpu_s"] for p in pts], spp=[p["spp"] for p in pts],
            rel_mse=[p["rel_mse"] for p in pts], mse=[p["mse"] for p in pts],
            worst1_share=[p["worst1_share"] for p in pts],
            learning_rays=last["learning_rays"], cells_visited=last["cells_visited"],
            cells_adaptive=last["cells_adaptive"], rays_per_visited_cell=last["rays_per_visited_cell"],
            rays_per_active_cell=last["rays_per_adaptive_cell"],
            learning_rays_per_pixel=last["learning_rays"] / float(W * H)))
    if not a.no_plots:
        plot_scene(a, label, per_mode, ref, cfg)
    if a.equal_time > 0:
        eq = {}
        expo = display_exposure(ref)
        for mode in ("classical", "adaptive"):
            name = f"{label}_{mode}_equal{a.equal_time:g}s{a.tag}"
            pfm = os.path.join(a.out, "renders", name + ".pfm")
            rec = run_render(exe, base + ["--mode", mode, "--time", str(a.equal_time), "--seed", "11",
                                          "--exposure", f"{expo:.6g}", "--pfm", pfm, "--out", os.path.join(a.out, "renders", name)], log)
            rec["rel_mse"], rec["mse"], rec["worst1_share"] = errors(read_pfm(pfm), ref, ref_noise)
            rec["pfm"] = pfm
            rec["png"] = os.path.join(a.out, "renders", name + ".png")
            eq[mode] = rec
            print(f"[time_vs_error] equal time {label} {mode:10s}: {rec['spp']} spp in {rec['time_s']:.2f} s "
                  f"(learning {rec['learn_s']:.2f} s), relMSE {rec['rel_mse']:.4e}, MSE {rec['mse']:.4e}, "
                  f"worst 1% {rec['worst1_share']:.2f}", flush=True)
        ratio = eq["classical"]["rel_mse"] / eq["adaptive"]["rel_mse"]
        eq_rec = dict(scene=label, mode="equal-time", seconds=a.equal_time, error_ratio=ratio,
                      mse_ratio=eq["classical"]["mse"] / eq["adaptive"]["mse"],
                      classical=eq["classical"], adaptive=eq["adaptive"])
        records.append(eq_rec)
        if not a.no_plots:
            plot_equal_time(a, label, eq, ref)
    return per_mode


def sky_sweep(a, cfg, exe, common, log, t_start):
    """Classical against adaptive under every map of the sweep: per scene and map the effective speedup at every
    rung of the ladder (classical time to the same relative MSE / adaptive time, learning included) and its
    minimum over rungs (all rungs, and rungs of 4 spp or more)."""
    W, H = cfg["width"], cfg["height"]
    maps = a.sky_sweep.split(",")
    for m in maps:
        if m not in SKY_SWEEP:
            raise SystemExit(f"unknown sky {m} (sweep: {', '.join(SKY_SWEEP)})")
    if not a.modes:
        cfg["modes"] = ["classical", "adaptive"]
    rows = []
    for scene in cfg["scenes"]:
        for m in maps:
            records = []
            depth = cfg["depth"]
            base = common + ["--scene", scene, "--depth", str(depth)] + sky_args(m, scene)
            run_case(a, cfg, exe, base, scene, f"{scene}_{m}", depth, log, records)
            for r in records:
                if r["mode"] == "classical" or r["mode"] == "equal-time":
                    continue
                sp = r["speedups"]
                from4 = [x for x, spp in zip(sp, r["spp"]) if spp >= 4]
                rows.append(dict(scene=scene, map=m, mode=r["mode"], spp=r["spp"], speedups=sp, min_speedup=min(sp),
                                 min_speedup_from_4spp=min(from4) if from4 else None,
                                 equal_spp_variance_ratio=r["equal_spp_variance_ratio"],
                                 render_cost_per_spp_ratio=r["render_cost_per_spp_ratio"],
                                 learn_cpu_s=r["learn_cpu_s"], cells_adaptive=r["cells_adaptive"],
                                 learning_share=r["learn_cpu_s"] / r["cpu_s"][-1],
                                 # what limits the case: the speedup if learning were free
                                 speedup_without_learning=r["equal_spp_variance_ratio"]
                                 / r["render_cost_per_spp_ratio"],
                                 sky_args=sky_args(m, scene)))
                print(f"[sky-sweep] {scene:9s} {m:11s} {r['mode']:13s} speedups {' '.join(f'{x:.2f}' for x in sp)}  "
                      f"min {min(sp):.2f}", flush=True)
    with open(os.path.join(a.out, f"sky_sweep{a.tag}.json"), "w") as f:
        json.dump(dict(width=W, height=H, ladder=cfg["ladder"], ref_spp=cfg["ref_spp"], clock=a.clock,
                       render_args=a.render_args, rows=rows), f, indent=1)
    lines = [f"Sky sweep ({W}x{H}, ladder {cfg['ladder']} spp, reference {cfg['ref_spp']} spp, {a.clock} time, "
             "learning included): effective speedup against classical", "",
             "| scene | map | mode | speedup per rung | min over rungs | min, rungs >= 4 spp | equal-spp variance ratio "
             "(last rung) | render cost per spp | learning share (last rung) | speedup without learning |",
             "|---|" + "---|" * 9]
    for q in rows:
        m4 = q["min_speedup_from_4spp"]
        lines.append(f"| {q['scene']} | {q['map']} | {q['mode']} | {' '.join(f'{x:.2f}' for x in q['speedups'])} | "
                     f"{q['min_speedup']:.2f} | {('%.2f' % m4) if m4 is not None else '-'} | "
                     f"{q['equal_spp_variance_ratio']:.2f} | {q['render_cost_per_spp_ratio']:.2f} | "
                     f"{q['learning_share']:.2f} | {q['speedup_without_learning']:.2f} |")
    md = "\n".join(lines) + f"\n\nwall {time.time() - t_start:.0f} s\n"
    with open(os.path.join(a.out, f"sky_sweep{a.tag}.md"), "w") as f:
        f.write(md)
    print(md)


def reference(a, exe, base, scene, W, H, depth, ref_spp, log):
    half = max(1, ref_spp // 2)
    refs = []
    # the cache key holds every argument that changes the image's expectation or its map
    key = hashlib.sha1(" ".join(x for x in base if not x.startswith(a.out)).encode()).hexdigest()[:10]
    for k, seed in (("a", 1000001), ("b", 2000003)):
        p = os.path.join(a.out, "ref", f"{scene}_{W}x{H}_d{depth}_{half}spp_{k}_{key}.pfm")
        if not os.path.exists(p):
            print(f"[time_vs_error] reference {scene} depth {depth} ({k}, {half} spp)", flush=True)
            run_render(exe, base + ["--mode", "classical", "--spp", str(half), "--seed", str(seed),
                                    "--pfm", p + ".tmp", "--out", ""], log)
            os.replace(p + ".tmp", p)
        refs.append(read_pfm(p))
    return 0.5 * (refs[0] + refs[1]), (lum(refs[0]) - lum(refs[1])) ** 2 / 4.0


def sweep_table1(a, cfg, exe, common, log, t_start):
    """Table 1 of the supplement: ratio of the time to reach equal error with (T_u, G_y) against the
    defaults (16, 50), T_v = 2 T_u, G_x = 2 G_y; >1 means slower than the defaults. Time = CPU or wall
    time of learning + rendering at a fixed sample count; error = relative MSE; time to equal error
    scales as relMSE x time."""
    W, H = cfg["width"], cfg["height"]
    settings = [("T_u=16 G_y=50 (default)", ["--tiles-u", "16", "--grid-y", "50"]),
                ("T_u=8 G_y=25", ["--tiles-u", "8", "--grid-y", "25"]),
                ("T_u=8 G_y=50", ["--tiles-u", "8", "--grid-y", "50"]),
                ("T_u=16 G_y=25", ["--tiles-u", "16", "--grid-y", "25"]),
                ("T_u=16 G_y=100", ["--tiles-u", "16", "--grid-y", "100"]),
                ("T_u=32 G_y=50", ["--tiles-u", "32", "--grid-y", "50"]),
                ("T_u=32 G_y=100", ["--tiles-u", "32", "--grid-y", "100"]),
                ("alpha=0.1", ["--alpha", "0.1"]),
                ("alpha=0.5", ["--alpha", "0.5"]),
                ("learning 2048 rays/cell", ["--learn-rays-per-cell", "2048"]),
                ("learning 16384 rays/cell", ["--learn-rays-per-cell", "16384"]),
                ("estimator blocks", ["--estimator", "blocks"])]
    rows = []
    for scene in cfg["scenes"]:
        depth = cfg["depth"]
        base = common + ["--scene", scene, "--depth", str(depth)]
        ref, ref_noise = reference(a, exe, base, scene, W, H, depth, cfg["ref_spp"], log)
        res = []
        for name, extra in settings:
            tag = name.split(" (")[0].replace(" ", "_").replace("=", "").replace("/", "")
            pfm = os.path.join(a.out, "renders", f"sweep_{scene}_{tag}.pfm")
            rec = run_render(exe, base + ["--mode", "adaptive", "--spp", str(a.sweep_spp), "--seed", "1",
                                          "--pfm", pfm, "--out", ""] + extra, log)
            rel, mse, worst = errors(read_pfm(pfm), ref, ref_noise)
            res.append((name, rec, rel))
        d_rec, d_rel = res[0][1], res[0][2]
        for name, rec, rel in res:
            ratio = (rel * rec[TKEY]) / (d_rel * d_rec[TKEY])
            rows.append(dict(scene=scene, setting=name, time_ratio=ratio, rel_mse=rel, time=rec[TKEY],
                             learn=rec["learn_cpu_s" if TKEY == "cpu_s" else "learn_s"],
                             rays_per_active_cell=rec["rays_per_adaptive_cell"], cells_adaptive=rec["cells_adaptive"]))
            print(f"[table1] {scene:10s} {name:26s} time to equal error / default {ratio:5.2f}  relMSE {rel:.4e} "
                  f"time {rec[TKEY]:.2f}s  rays/active cell {rec['rays_per_adaptive_cell']:.0f}", flush=True)
    with open(os.path.join(a.out, f"table1{a.tag}.json"), "w") as f:
        json.dump(dict(spp=a.sweep_spp, width=W, height=H, clock=a.clock, rows=rows), f, indent=1)
    lines = [f"Table 1 sweep ({W}x{H}, {a.sweep_spp} spp, {a.clock} time incl. learning): time to equal error "
             "relative to T_u=16, G_y=50", "", "| setting | " + " | ".join(cfg["scenes"]) + " |",
             "|---|" + "---|" * len(cfg["scenes"])]
    for name, _ in settings:
        vals = [next(r["time_ratio"] for r in rows if r["scene"] == sc and r["setting"] == name) for sc in cfg["scenes"]]
        lines.append(f"| {name} | " + " | ".join(f"{v:.2f}" for v in vals) + " |")
    md = "\n".join(lines) + f"\n\nwall {time.time() - t_start:.0f} s\n"
    with open(os.path.join(a.out, f"table1{a.tag}.md"), "w") as f:
        f.write(md)
    print(md)


def why_analysis(a, cfg, exe, common, log, t_start):
    """Splits each mode's relative MSE at a fixed sample count into a part that the environment sampler can
    remove and a part it cannot. With K light samples per vertex (MIS with sample counts K and 1), the
    model err(K) = F + N / K from K = 1 and K = a.why_light_samples gives the light-sampling noise N and the
    floor F (the BSDF/phase sampling, distance sampling and pixel noise of the same integrator). The
    smaller of the two modes' floors bounds what any light sampler can reach at equal samples: c1 / F."""
    W, H = cfg["width"], cfg["height"]
    K, spp = a.why_light_samples, a.sweep_spp
    rows = []
    for scene in cfg["scenes"]:
        depth = cfg["depth"]
        base = common + ["--scene", scene, "--depth", str(depth)]
        ref, ref_noise = reference(a, exe, base, scene, W, H, depth, cfg["ref_spp"], log)
        r = {}
        for mode in ("classical", "adaptive"):
            for k in (1, K):
                pfm = os.path.join(a.out, "renders", f"why_{scene}_{mode}_k{k}.pfm")
                rec = run_render(exe, base + ["--mode", mode, "--spp", str(spp), "--seed", "1", "--light-samples",
                                              str(k), "--pfm", pfm, "--out", ""], log)
                rel, _, _ = errors(read_pfm(pfm), ref, ref_noise)
                r[mode, k] = (rel, rec)
                print(f"[why] {scene:10s} {mode:10s} light samples {k:3d}  relMSE {rel:.4e}  cpu {rec['cpu_s']:.2f}s "
                      f"(learn {rec['learn_cpu_s']:.2f}s)", flush=True)
        split = {}
        for mode in ("classical", "adaptive"):
            e1, eK = r[mode, 1][0], r[mode, K][0]
            n = max(e1 - eK, 0.0) * K / (K - 1)
            split[mode] = (n, max(e1 - n, 1e-30))
        c1, a1 = r["classical", 1][0], r["adaptive", 1][0]
        floor = min(split["classical"][1], split["adaptive"][1])
        tc, ta = r["classical", 1][1], r["adaptive", 1][1]
        render_cost = ta["render_cpu_s"] / tc["render_cpu_s"]
        learn_share = ta["learn_cpu_s"] / ta["cpu_s"]
        rows.append(dict(scene=scene, spp=spp, light_samples=K, classical_rel_mse=c1, adaptive_rel_mse=a1,
                         classical_light_noise=split["classical"][0], classical_floor=split["classical"][1],
                         adaptive_light_noise=split["adaptive"][0], adaptive_floor=split["adaptive"][1],
                         light_share_of_classical_error=split["classical"][0] / c1,
                         equal_spp_ratio=c1 / a1, equal_spp_bound=c1 / floor,
                         render_cost_ratio=render_cost, learning_share=learn_share,
                         speedup_at_this_spp=(c1 * tc["cpu_s"]) / (a1 * ta["cpu_s"]),
                         speedup_bound_at_this_cost=c1 / floor / render_cost))
    with open(os.path.join(a.out, f"why{a.tag}.json"), "w") as f:
        json.dump(dict(width=W, height=H, spp=spp, light_samples=K, clock="cpu", rows=rows), f, indent=1)
    lines = [f"Where the error comes from ({W}x{H}, {spp} spp, depth {cfg['depth']}, cpu time): err(K) = F + N / K "
             f"from K = 1 and {K} light samples per vertex", "",
             "| scene | classical relMSE | light share of it | adaptive relMSE | adaptive light noise N | floor F "
             "(min of both) | equal-spp ratio | its bound c1 / F | render cost adaptive / classical | learning "
             "share | speedup at this spp | bound at this cost |", "|---|" + "---|" * 11]
    for q in rows:
        lines.append(f"| {q['scene']} | {q['classical_rel_mse']:.3e} | {q['light_share_of_classical_error']:.2f} | "
                     f"{q['adaptive_rel_mse']:.3e} | {q['adaptive_light_noise']:.3e} | "
                     f"{min(q['classical_floor'], q['adaptive_floor']):.3e} | {q['equal_spp_ratio']:.2f} | "
                     f"{q['equal_spp_bound']:.2f} | {q['render_cost_ratio']:.2f} | {q['learning_share']:.2f} | "
                     f"{q['speedup_at_this_spp']:.2f} | {q['speedup_bound_at_this_cost']:.2f} |")
    md = "\n".join(lines) + f"\n\nwall {time.time() - t_start:.0f} s\n"
    with open(os.path.join(a.out, f"why{a.tag}.md"), "w") as f:
        f.write(md)
    print(md)


def tonemap(img, expo):
    c = np.maximum(img * expo, 0)
    return np.clip(np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055), 0, 1)


def display_exposure(ref):
    # One exposure for the render PNGs and the plots, so that they look alike.
    return 0.5 / max(np.percentile(lum(ref), 90), 1e-6)


def plot_equal_time(a, label, eq, ref):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    expo = display_exposure(ref)
    fig, axs = plt.subplots(1, 3, figsize=(15, 3.4))
    panels = [("reference", ref)] + [(f"{m}: {r['spp']} spp in {r['time_s']:.1f} s, relMSE {r['rel_mse']:.3g}",
                                      read_pfm(r["pfm"])) for m, r in eq.items()]
    for ax, (title, img) in zip(axs, panels):
        ax.imshow(tonemap(img, expo))
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    path = os.path.join(a.out, f"equal_time_{label}{a.tag}.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_scene(a, label, per_mode, ref, cfg):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.5))
    for mode, pts in per_mode.items():
        t = [p[TKEY] for p in pts]
        for ax, key in zip(axs, ("rel_mse", "mse", "worst1_share")):
            ax.plot(t, [p[key] for p in pts], "o-", label=mode)
    for ax, title in zip(axs, ("relative MSE", "MSE", "share of the error in the worst 1% of pixels")):
        ax.set_xscale("log")
        if title != axs[2].get_title() and "share" not in title:
            ax.set_yscale("log")
        ax.set_xlabel(("CPU" if TKEY == "cpu_s" else "wall") + " time (s, learning included)")
        ax.set_title(f"{label}: {title}")
        ax.grid(True, which="both", alpha=0.3)
    axs[0].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, f"error_vs_time_{label}{a.tag}.png"), dpi=90)
    plt.close(fig)
    # equal-time crops: classical's largest rung against the adaptive render closest in time
    cl = per_mode["classical"][-1]
    # (equal time on the chosen clock)
    shown = [("reference", ref, None)]
    for mode in ("classical", "adaptive"):
        if mode not in per_mode:
            continue
        p = min(per_mode[mode], key=lambda q: abs(math.log(q[TKEY] / cl[TKEY])))
        pfm = os.path.join(a.out, "renders", f"{label}_{mode}_{p['spp']}spp{a.tag}.pfm")
        shown.append((f"{mode} {p['spp']} spp, {p[TKEY]:.2f} s, relMSE {p['rel_mse']:.3g}", read_pfm(pfm), p))
    h, w = ref.shape[:2]
    y0, x0 = h // 4, w // 4
    expo = display_exposure(ref)
    fig, axs = plt.subplots(1, len(shown), figsize=(5 * len(shown), 3.2))
    for ax, (title, img, _) in zip(np.atleast_1d(axs), shown):
        crop = img[y0:y0 + h // 2, x0:x0 + w // 2] * expo
        crop = np.clip(np.where(crop <= 0.0031308, 12.92 * crop, 1.055 * np.power(np.maximum(crop, 0), 1 / 2.4) - 0.055), 0, 1)
        ax.imshow(crop)
        ax.set_title(title, fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, f"crops_{label}{a.tag}.png"), dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
