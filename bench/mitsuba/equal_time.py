#!/usr/bin/env python3
"""equal_time: Mitsuba 3's envmap against adaptenv's classical and adaptive
emitter (adaptenv.mitsuba), rendered by Mitsuba at equal time.

The scene is generated here: a closed room (one OBJ mesh) lit only through
two windows, a low sun shining in through one of them, a ball and a block
inside, under a generated sun-and-sky map (EXR). Mitsuba's path integrator
(llvm_ad_rgb, 3 bounces) renders it with

* envmap     - Mitsuba's own environment emitter (its default symbolic mode);
* envmap-wf  - the same in wavefront mode (the mode the adaptenv emitter
               needs), to show what the mode itself costs;
* classical  - the adaptenv emitter, classical sampler;
* adaptive   - the adaptenv emitter after its learning pass (learning time
               counted in every time).

Every mode renders a ladder of sample counts (--ladder), each rung --runs
times with other seeds (medians of time and error reported; each rung's JIT
kernels compiled by an untimed first render). Equal time: each mode's
log-log least-squares fit of error against time, read at envmap's measured
times, and the time each mode needs for envmap's error (speedup = envmap's
time / that time). Relative MSE is mean((x - r)^2 /
(r^2 + 1e-2)) on luminance against a reference of the same emitter family
(envmap modes: envmap at --ref-spp; adaptenv modes: the adaptive emitter at
--ref-spp, the same expectation as the classical one): the two emitters
reconstruct the map differently between pixel centres (bilinear texels at
rows y / (H - 1), constant pixels), so each is measured against its own
converged image; the difference of the two references is printed too. Each
reference is rendered as two halves A, B, and its own noise ((A - B)^2 / 4
per pixel) is subtracted from every error.

Needs numpy, matplotlib, mitsuba and the adaptenv package, and a libLLVM >=
16 (scripts/find-libllvm.sh finds or fetches one). Writes under --out
(default out/mitsuba): results.json, results.md, equal_time.png, renders
(.exr); --docs also rewrites docs/mitsuba.md's table and its PNG.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
EPS_REL = 1e-2


def _llvm() -> None:
    """DRJIT_LIBLLVM_PATH, before Dr.Jit starts (it loads LLVM at import)."""
    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        return
    r = subprocess.run(["bash", os.path.join(ROOT, "scripts", "find-libllvm.sh")],
                       capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit("equal_time: no libLLVM >= 16 for Mitsuba's LLVM variant: " + r.stderr.strip())
    os.environ["DRJIT_LIBLLVM_PATH"] = r.stdout.strip()


# ---- the scene ------------------------------------------------------------------

def sun_sky(w: int, h: int, sun_dir, sun_deg: float = 2.0, sun: float = 2e4) -> np.ndarray:
    """Sky gradient over a dark ground plus a sun disc (adaptenv's pixel mapping)."""
    theta = (np.arange(h) + 0.5) / h * np.pi
    phi = np.pi * (1.0 - 2.0 * (np.arange(w) + 0.5) / w)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    d = np.stack([st * np.sin(phi)[None, :], np.broadcast_to(ct, (h, w)),
                  st * np.cos(phi)[None, :]], axis=-1)
    up = d[..., 1]
    sky = np.where(up > 0, 0.4 + 0.6 * up, 0.05)
    img = sky[..., None] * np.array([0.55, 0.75, 1.0])
    s = np.asarray(sun_dir, float)
    s /= np.linalg.norm(s)
    img[(d @ s) > np.cos(np.radians(sun_deg))] = sun * np.array([1.0, 0.9, 0.75])
    return img.astype(np.float32)


def room_obj(path: str, windows) -> str:
    """A closed box room [-2, 2] x [0, 2.5] x [-2, 2] as one OBJ mesh with
    window holes (wall, a0, a1, b0, b1): walls 0..5 = -x, +x, -z, +z, floor,
    ceiling; [a0, a1] x [b0, b1] over the wall's two free axes in order.
    One mesh, because Mitsuba 3.9 merges separate shapes of one BSDF into a
    mesh with an invalid bounding box (and envmap's bounding sphere then
    lies inside the room)."""
    n = 32
    lo, hi = np.array([-2.0, 0.0, -2.0]), np.array([2.0, 2.5, 2.0])
    walls = [(0, lo[0]), (0, hi[0]), (2, lo[2]), (2, hi[2]), (1, lo[1]), (1, hi[1])]
    verts, faces = [], []
    for wi, (axis, c) in enumerate(walls):
        a_ax, b_ax = [k for k in range(3) if k != axis]
        for i in range(n):
            for j in range(n):
                a0 = lo[a_ax] + (hi[a_ax] - lo[a_ax]) * i / n
                a1 = lo[a_ax] + (hi[a_ax] - lo[a_ax]) * (i + 1) / n
                b0 = lo[b_ax] + (hi[b_ax] - lo[b_ax]) * j / n
                b1 = lo[b_ax] + (hi[b_ax] - lo[b_ax]) * (j + 1) / n
                am, bm = (a0 + a1) / 2, (b0 + b1) / 2
                if any(w[0] == wi and w[1] <= am <= w[2] and w[3] <= bm <= w[4] for w in windows):
                    continue
                base = len(verts) + 1
                for aa, bb in ((a0, b0), (a1, b0), (a1, b1), (a0, b1)):
                    v = [0.0, 0.0, 0.0]
                    v[axis], v[a_ax], v[b_ax] = c, aa, bb
                    verts.append(v)
                faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    with open(path, "w") as f:
        f.writelines(f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in verts)
        f.writelines(f"f {a} {b} {c}\n" for a, b, c in faces)
    return path


def scene_dict(mi, room: str, env: dict, width: int, height: int, depth: int) -> dict:
    T = mi.ScalarTransform4f
    grey = {"type": "twosided", "bsdf": {"type": "diffuse",
                                         "reflectance": {"type": "rgb", "value": 0.6}}}
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": depth},
        "sensor": {"type": "perspective", "fov": 75,
                   "to_world": T().look_at(origin=[-1.6, 1.3, -1.6], target=[0.5, 0.7, 0.8],
                                           up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": width, "height": height,
                            "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent"}},
        "room": {"type": "obj", "filename": room, "face_normals": True, "bsdf": grey},
        "ball": {"type": "sphere", "radius": 0.45, "center": [0.6, 0.45, 0.9],
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.3, 0.2]}}},
        "block": {"type": "cube", "to_world": T().translate([-0.4, 0.4, 1.2]) @ T().scale([0.5, 0.4, 0.3]),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.2, 0.5, 0.3]}}},
        "env": env,
    }


# ---- measuring ---------------------------------------------------------------------

def lum(img: np.ndarray) -> np.ndarray:
    return 0.2126 * img[..., 0] + 0.7152 * img[..., 1] + 0.0722 * img[..., 2]


def rel_mse(x: np.ndarray, ref: np.ndarray, ref_noise: np.ndarray) -> float:
    """Relative MSE on luminance, the reference's own noise subtracted."""
    r = lum(ref)
    return float(np.mean(((lum(x) - r) ** 2 - ref_noise) / (r * r + EPS_REL)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--height", type=int, default=96)
    ap.add_argument("--depth", type=int, default=3)
    ap.add_argument("--map", type=int, default=512, help="map width (height = width / 2)")
    ap.add_argument("--ladder", default="4,8,16,32,64", help="spp of every mode's renders")
    ap.add_argument("--show-spp", type=int, default=16, help="spp of the renders shown")
    ap.add_argument("--runs", type=int, default=5, help="seeds per render (medians reported)")
    ap.add_argument("--ref-spp", type=int, default=1024)
    ap.add_argument("--cells", default="64x32", help="light grid cells")
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "mitsuba"))
    ap.add_argument("--docs", action="store_true", help="write docs/mitsuba.md's table and PNG")
    ap.add_argument("--replot", metavar="DIR",
                    help="only redo table, PNG (and --docs) from an earlier run's --out DIR")
    args = ap.parse_args()
    if args.replot:
        _replot(args)
        return

    _llvm()
    import drjit as dr
    import mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    import adaptenv.mitsuba as aem

    os.makedirs(args.out, exist_ok=True)
    mw = args.map
    sun_dir = (-0.8, 0.35, -0.5)  # behind the building: hidden from every point inside
    exr = os.path.join(args.out, "sky.exr")
    mi.Bitmap(sun_sky(mw, mw // 2, sun_dir)).write(exr)
    room = room_obj(os.path.join(args.out, "room.obj"),
                    windows=[(1, 0.8, 2.0, -0.3, 1.2), (3, -1.6, -0.6, 0.9, 1.9)])
    cx, cy = (int(v) for v in args.cells.split("x"))

    def load(kind: str):
        env = {"type": "envmap", "filename": exr} if kind.startswith("envmap") else \
            {"type": "adaptenv", "filename": exr, "cells_x": cx, "cells_y": cy}
        return mi.load_dict(scene_dict(mi, room, env, args.width, args.height, args.depth))

    def render(scene, kind: str, spp: int, seed: int) -> tuple:
        # An opaque seed: a literal one would compile new kernels for every seed.
        sd = dr.opaque(mi.UInt32, seed)
        t0 = time.perf_counter()
        if kind == "envmap":
            img = mi.render(scene, spp=spp, seed=sd)
            dr.eval(img)
        else:
            img = aem.render(scene, spp=spp, seed=sd)
        return np.asarray(img, np.float64)[..., :3], time.perf_counter() - t0

    refs, points, images = {}, {}, {}
    ladder = [int(v) for v in args.ladder.split(",")]

    def reference(fam: str, kind: str, sc) -> None:
        half = args.ref_spp // 2
        render(sc, kind, half, 10_000)  # compiles the kernels of this spp
        a, ta = render(sc, kind, half, 10_001)
        b, tb = render(sc, kind, half, 10_002)
        refs[fam] = ((a + b) / 2, (lum(a) - lum(b)) ** 2 / 4 / 2)  # noise of the mean of A, B
        print(f"reference {fam}: {args.ref_spp} spp in {ta + tb:.1f} s", flush=True)

    def run_ladder(kind: str, sc, learn: float = 0.0) -> None:
        fam = "envmap" if kind.startswith("envmap") else "adaptenv"
        for spp in ladder:
            render(sc, kind, spp, 999)  # compiles (kernels depend on spp): not timed
            errs, times = [], []
            for run in range(args.runs):
                img, t = render(sc, kind, spp, 1 + 1000 * run + spp)
                errs.append(rel_mse(img, *refs[fam]))
                times.append(t + learn)
                if run == 0 and spp == args.show_spp:
                    images[kind] = img
            points[kind, spp] = dict(kind=kind, spp=spp, time_s=float(np.median(times)),
                                     render_s=float(np.median(times)) - learn,
                                     rel_mse=float(np.median(errs)),
                                     time_runs=[float(t) for t in times],
                                     rel_mse_runs=[float(e) for e in errs])
            print(f"{kind:10s} {spp:5d} spp: median {np.median(times):7.3f} s, "
                  f"relMSE {np.median(errs):.4e}", flush=True)

    # Phase 1, Mitsuba's envmap in its symbolic mode, before any adaptenv
    # emitter exists: Dr.Jit's symbolic calls trace every live emitter, and
    # the adaptenv emitter refuses to be traced.
    sc_env = load("envmap")
    reference("envmap", "envmap", sc_env)
    run_ladder("envmap", sc_env)

    # Phase 2: wavefront mode, the adaptenv emitter.
    scenes = {k: load(k) for k in ("envmap-wf", "classical", "adaptive")}
    render(scenes["adaptive"], "classical", 1, 0)  # warm the kernels learning shares
    t0 = time.perf_counter()
    grid = aem.emitter_of(scenes["adaptive"]).learn(scenes["adaptive"])
    learn_s = time.perf_counter() - t0
    gi = grid.info
    print(f"learning: {learn_s:.2f} s, {gi.learning_points} points, {gi.learning_rays} rays, "
          f"{gi.cells_adaptive} of {gi.num_cells} cells adaptive", flush=True)
    reference("adaptenv", "adaptive", scenes["adaptive"])
    r_e, r_a = refs["envmap"][0], refs["adaptenv"][0]
    ref_diff = float(np.mean((lum(r_e) - lum(r_a)) ** 2 / (lum(r_e) ** 2 + EPS_REL)))
    print(f"relative MSE between the two references: {ref_diff:.3e} "
          f"(means {lum(r_e).mean():.4f} / {lum(r_a).mean():.4f})", flush=True)
    for kind in ("envmap-wf", "classical", "adaptive"):
        run_ladder(kind, scenes[kind], learn_s if kind == "adaptive" else 0.0)

    # Equal time: each mode's log-log least-squares fit of relMSE against its
    # render time, read at envmap's measured times less the mode's learning
    # time (none when learning alone takes longer); and the time each needs,
    # learning included, for envmap's error.
    kinds = ["envmap", "envmap-wf", "classical", "adaptive"]
    learn_of = {k: (learn_s if k == "adaptive" else 0.0) for k in kinds}
    fits = {}
    for k in kinds:
        t = np.log([points[k, s]["render_s"] for s in ladder])
        e = np.log([points[k, s]["rel_mse"] for s in ladder])
        slope, icpt = np.polyfit(t, e, 1)
        fits[k] = (float(slope), float(icpt))
    rows = []
    for s in ladder:
        t_env = points["envmap", s]["time_s"]
        e_env = points["envmap", s]["rel_mse"]
        for k in kinds:
            slope, icpt = fits[k]
            avail = t_env - learn_of[k]
            e_at = float(np.exp(icpt + slope * np.log(avail))) if avail > 0 else None
            t_to = float(np.exp((np.log(e_env) - icpt) / slope)) + learn_of[k]
            rows.append(dict(kind=k, envmap_spp=s, time_s=t_env, rel_mse_at_time=e_at,
                             error_ratio=(e_env / e_at) if e_at else None,
                             time_to_envmap_error=t_to, speedup=t_env / t_to))
    # Where the adaptive emitter, learning included, overtakes envmap.
    (se, ie), (sa, ia) = fits["envmap"], fits["adaptive"]
    grid_t = np.geomspace(learn_s * 1.001, learn_s * 1e3, 4000)
    better = np.exp(ia + sa * np.log(grid_t - learn_s)) < np.exp(ie + se * np.log(grid_t))
    crossover = float(grid_t[np.argmax(better)]) if better.any() else None

    meta = dict(width=args.width, height=args.height, depth=args.depth, map=[mw, mw // 2],
                ladder=ladder, runs=args.runs, ref_spp=args.ref_spp, cells=[cx, cy],
                learn_s=learn_s, learning_points=int(gi.learning_points),
                learning_rays=int(gi.learning_rays), cells_adaptive=int(gi.cells_adaptive),
                num_cells=int(gi.num_cells), fits=fits, reference_rel_mse_diff=ref_diff,
                adaptive_overtakes_envmap_at_s=crossover,
                cpu=_cpu(), mitsuba=mi.__version__)
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(dict(meta=meta, rows=rows, points=list(points.values())), f, indent=1)
    table = _table(rows, points, ladder, meta)
    with open(os.path.join(args.out, "results.md"), "w") as f:
        f.write(table)
    print()
    print(table)
    png = os.path.join(args.out, "equal_time.png")
    _plot(points, ladder, images, r_a, png)
    for k, img in list(images.items()) + [("reference_envmap", r_e), ("reference_adaptenv", r_a)]:
        mi.Bitmap(img.astype(np.float32)).write(os.path.join(args.out, f"{k}.exr"))
    if args.docs:
        _docs(table, png)


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            names = [l.split(":", 1)[1].strip() for l in f if l.startswith("model name")]
        return f"{len(names)} x {names[0]}" if names else "?"
    except OSError:
        return "?"


def _table(rows, points, ladder, meta) -> str:
    kinds = ["envmap", "envmap-wf", "classical", "adaptive"]
    out = ["Measured (medians of %d runs each; time includes learning for adaptive):" % meta["runs"],
           "", "| mode | " + " | ".join(f"{s} spp" for s in ladder) + " |",
           "|---|" + "---|" * len(ladder)]
    for k in kinds:
        cells = [f"{points[k, s]['time_s']:.2f} s, {points[k, s]['rel_mse']:.3g}" for s in ladder]
        out.append(f"| {k} | " + " | ".join(cells) + " |")
    out += ["", "At equal time (each mode's log-log fit read at envmap's times):", "",
            "| envmap spp (time) | mode | relative MSE at that time | envmap's / this | "
            "time to envmap's error | speedup vs envmap |", "|---|---|---|---|---|---|"]
    for r in rows:
        at = (f"{r['rel_mse_at_time']:.3g} | {r['error_ratio']:.2f}" if r["rel_mse_at_time"]
              else "- (learning takes longer) | -")
        out.append(f"| {r['envmap_spp']} ({r['time_s']:.2f} s) | {r['kind']} | {at} | "
                   f"{r['time_to_envmap_error']:.2f} s | {r['speedup']:.2f} |")
    m = meta
    cross = m["adaptive_overtakes_envmap_at_s"]
    out += ["", "Adaptive, learning included, reaches a lower error than envmap from "
            + (f"{cross:.1f} s on (fits)." if cross else "no time within 1000 x its learning time.")]
    out += ["", f"{m['width']}x{m['height']} px, {m['depth']} bounces, map {m['map'][0]}x{m['map'][1]}, "
            f"references {m['ref_spp']} spp. Learning: {m['learn_s']:.2f} s ({m['learning_points']} "
            f"points, {m['learning_rays']} rays, {m['cells_adaptive']} of {m['num_cells']} cells "
            f"adaptive). Relative MSE between the envmap and adaptenv references: "
            f"{m['reference_rel_mse_diff']:.2e}. Mitsuba {m['mitsuba']}, {m['cpu']}.", ""]
    return "\n".join(out)


def _plot(points, ladder, images, r_a, png) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    kinds = ["envmap", "envmap-wf", "classical", "adaptive"]
    fig = plt.figure(figsize=(9.0, 3.0), dpi=80)
    ax = fig.add_axes([0.07, 0.16, 0.3, 0.76])
    for k in kinds:
        t = [points[k, s]["time_s"] for s in ladder]
        e = [points[k, s]["rel_mse"] for s in ladder]
        ax.loglog(t, e, "o-", label=k, ms=3)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("relative MSE (median)")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    exposure = 0.25 / max(float(lum(r_a).mean()), 1e-6)  # one exposure for every panel

    def tone(img):
        x = img * exposure
        return np.clip((x / (1 + x)) ** (1 / 2.2), 0, 1)

    panels = [("reference", r_a)] + [(k, images[k]) for k in ("envmap", "classical", "adaptive")
                                     if k in images]
    for i, (name, img) in enumerate(panels):
        a = fig.add_axes([0.40 + i * 0.15, 0.16, 0.14, 0.76])
        a.imshow(tone(img))
        a.set_title(name, fontsize=8)
        a.axis("off")
    fig.savefig(png)
    plt.close(fig)


def _replot(args) -> None:
    """Table and PNG again from results.json and the saved renders (EXR,
    read with OpenEXR's Python binding or Mitsuba's Bitmap)."""
    with open(os.path.join(args.replot, "results.json")) as f:
        res = json.load(f)
    meta, rows = res["meta"], res["rows"]
    ladder = meta["ladder"]
    points = {(p["kind"], p["spp"]): p for p in res["points"]}
    _llvm()
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    read = lambda name: np.array(mi.Bitmap(os.path.join(args.replot, name + ".exr")),  # noqa: E731
                                 np.float64)[..., :3]
    images = {k: read(k) for k in ("envmap", "classical", "adaptive")}
    table = _table(rows, points, ladder, meta)
    with open(os.path.join(args.replot, "results.md"), "w") as f:
        f.write(table)
    print(table)
    png = os.path.join(args.replot, "equal_time.png")
    _plot(points, ladder, images, read("reference_adaptenv"), png)
    if args.docs:
        _docs(table, png)


def _docs(table: str, png: str) -> None:
    import shutil
    doc = os.path.join(ROOT, "docs", "mitsuba.md")
    shutil.copyfile(png, os.path.join(ROOT, "docs", "mitsuba_equal_time.png"))
    start, end = "<!-- equal_time table -->", "<!-- /equal_time table -->"
    text = open(doc).read() if os.path.exists(doc) else f"{start}\n{end}\n"
    a, b = text.index(start) + len(start), text.index(end)
    with open(doc, "w") as f:
        f.write(text[:a] + "\n" + table + "\n" + text[b:])


if __name__ == "__main__":
    main()
