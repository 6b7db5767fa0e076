#!/usr/bin/env python3
"""Mitsuba 3's envmap emitter beside adaptenv's batch calls, on the maps of
ae_bench_peers (written by its --dump-map as PFM files, read into numpy).

    python bench/peers/mitsuba_peer.py --bench BUILD/bench/peers/ae_bench_peers \
        --libllvm "$(scripts/find-libllvm.sh)" [--sizes WxH,...] [--large]
        [--maps a,b] [--repeat N] [--samples N]

Mitsuba runs its llvm_ad_rgb variant with one Dr.Jit thread; the envmap's
sample_direction and pdf_direction are called on N lanes at once (the
vectorised calls a wavefront renderer makes), only the direction sample's
direction and pdf evaluated (dr.eval), so the weight is never computed.
adaptenv runs Sampler.sample / Sampler.pdf (ae_sampler_sample_batch /
ae_sampler_pdf_batch, the process's ISA) on the same uniforms and directions.
Each repeat runs both back to back, the order swapped every other repeat,
after one untimed round that compiles Mitsuba's kernels. Times are process
CPU time (every thread's, Dr.Jit's worker included) and wall time; rates in
M/s; a ratio is adaptenv's rate over Mitsuba's (above 1: adaptenv faster),
the median of the per-repeat ratios with their [min, max].

Mitsuba's llvm variants need libLLVM 16 or later (Debian 12's LLVM 15 aborts
inside Dr.Jit): pass --libllvm (or set DRJIT_LIBLLVM_PATH);
scripts/find-libllvm.sh finds or fetches one. Without one the script stops
with a message; it never falls back to another variant.
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

SIZES = [(1024, 512), (2048, 1024), (4096, 2048)]
LARGE = [(8192, 4096), (15000, 7500)]
MAPS = ["sun_low", "sun_mid", "sun_high", "noise", "lights"]
TARGET = 1.2


def fail(msg):
    print(f"mitsuba_peer: {msg}", file=sys.stderr)
    sys.exit(1)


def parse_args():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bench", required=True, help="the ae_bench_peers executable (writes the maps)")
    ap.add_argument("--libllvm", default=os.environ.get("DRJIT_LIBLLVM_PATH"),
                    help="libLLVM 16+ shared library for Dr.Jit (default: $DRJIT_LIBLLVM_PATH)")
    ap.add_argument("--sizes", help="WxH[,WxH...] (default 1024x512,2048x1024,4096x2048)")
    ap.add_argument("--large", action="store_true", help="add 8192x4096 and 15000x7500")
    ap.add_argument("--maps", default=",".join(MAPS))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--samples", type=int, default=1 << 20)
    a = ap.parse_args()
    if a.sizes:
        try:
            a.sizes = [tuple(int(v) for v in s.lower().split("x")) for s in a.sizes.split(",")]
        except ValueError:
            ap.error("--sizes: WxH[,WxH...]")
    else:
        a.sizes = SIZES + (LARGE if a.large else [])
    a.maps = a.maps.split(",")
    for m in a.maps:
        if m not in MAPS:
            ap.error(f"unknown map {m}")
    if a.repeat < 1 or a.samples < 1024:
        ap.error("--repeat >= 1, --samples >= 1024")
    return a


def check_llvm(path):
    if not path:
        fail("no libLLVM given (--libllvm or DRJIT_LIBLLVM_PATH): Mitsuba's llvm_ad_rgb needs "
             "LLVM 16 or later (LLVM 19 works; Debian 12's LLVM 15 aborts in Dr.Jit): "
             "--libllvm \"$(scripts/find-libllvm.sh)\" finds or fetches one. "
             "Not running Mitsuba on any other variant.")
    if not os.path.isfile(path):
        fail(f"libLLVM not found at {path}")
    m = re.search(r"libLLVM(?:-|\.so\.)(\d+)", os.path.basename(path))
    if not m:
        fail(f"cannot read the LLVM version from the file name {os.path.basename(path)} "
             "(expected libLLVM.so.N* or libLLVM-N*)")
    if int(m.group(1)) < 16:
        fail(f"LLVM {m.group(1)} at {path}: Dr.Jit aborts with LLVM 15 and older "
             "(\"Cannot select fmaximum\"); LLVM 19 works")
    os.environ["DRJIT_LIBLLVM_PATH"] = path
    return int(m.group(1))


def read_pfm(path, np):
    with open(path, "rb") as f:
        if f.readline().strip() != b"PF":
            fail(f"{path}: not a colour PFM")
        w, h = (int(v) for v in f.readline().split())
        scale = float(f.readline())
        data = np.fromfile(f, dtype="<f4" if scale < 0 else ">f4", count=w * h * 3)
    return np.ascontiguousarray(data.reshape(h, w, 3)[::-1], dtype=np.float32)


def mib_available():
    try:
        with open("/proc/meminfo") as f:
            for ln in f:
                if ln.startswith("MemAvailable:"):
                    return int(ln.split()[1]) / 1024.0
    except OSError:
        pass
    return None


# Peak resident memory per pixel of one map (image, adaptenv's map and table,
# Mitsuba's padded copy, its luminance and warp, Dr.Jit's transfers): 14 GB
# measured at 15000x7500.
BYTES_PER_PX = 130


def stats(v):
    s = sorted(v)
    n = len(s)
    med = s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])
    return med, s[0], s[-1]


def line(name, values):
    med, lo, hi = stats(values)
    print(f"{name}: {med:.4g} [{lo:.4g}, {hi:.4g}]", flush=True)
    return med


def main():
    a = parse_args()
    llvm_major = check_llvm(a.libllvm)
    import numpy as np
    try:
        import drjit as dr
        import mitsuba as mi
    except ImportError as e:
        fail(f"cannot import Mitsuba 3 / Dr.Jit ({e}): pip install mitsuba")
    try:
        mi.set_variant("llvm_ad_rgb")
    except Exception as e:  # the variant needs the LLVM backend
        fail(f"Mitsuba's llvm_ad_rgb variant is unavailable with {a.libllvm}: {e}")
    dr.set_thread_count(1)
    import adaptenv as ae

    print(f"mitsuba: {mi.__version__}")
    print(f"drjit: {dr.__version__}")
    print(f"llvm_major: {llvm_major}")
    print(f"drjit_threads: {dr.thread_count()}")
    print(f"adaptenv_isa: {ae.isa_name(ae.batch_isa())}")
    print(f"repeat: {a.repeat}")
    print(f"samples: {a.samples}")
    print(f"loadavg_start: {os.getloadavg()[0]:.2f}", flush=True)

    worst = {}
    N = a.samples
    with tempfile.TemporaryDirectory() as tmp:
        for (w, h) in a.sizes:
            need = w * h * BYTES_PER_PX / 1048576.0 + 512
            avail = mib_available()
            if avail is not None and avail < need:
                print(f"skipped_{w}x{h}_memory_mib_needed: {need:.0f} (available {avail:.0f})")
                continue
            for name in a.maps:
                pfm = os.path.join(tmp, f"{name}_{w}x{h}.pfm")
                subprocess.run([a.bench, "--dump-map", name, f"{w}x{h}", pfm], check=True)
                img = read_pfm(pfm, np)
                os.remove(pfm)
                prefix = f"{name}_{w}x{h}"

                t0 = time.process_time()
                sampler = ae.Sampler(ae.EnvMap(img, num_threads=1), num_threads=1)
                ae_build = time.process_time() - t0
                t0 = time.process_time()
                emitter = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(img)})
                dr.eval(emitter)
                mi_build = time.process_time() - t0
                del img
                print(f"{prefix}_build_cpu_ms_adaptenv_with_envmap: {1e3 * ae_build:.4g}")
                print(f"{prefix}_build_cpu_ms_mitsuba: {1e3 * mi_build:.4g}")

                rng = np.random.default_rng(2024)
                u = rng.random((N, 2), dtype=np.float32)
                z = rng.uniform(-1.0, 1.0, N)
                phi = rng.uniform(0.0, 2 * np.pi, N)
                sz = np.sqrt(np.maximum(0.0, 1.0 - z * z))
                rnd = np.stack([sz * np.cos(phi), z, sz * np.sin(phi)], axis=1).astype(np.float32)
                mu = mi.Point2f(u[:, 0], u[:, 1])
                it = dr.zeros(mi.Interaction3f, N)
                rds = dr.zeros(mi.DirectionSample3f, N)
                rds.d = mi.Vector3f(rnd[:, 0], rnd[:, 1], rnd[:, 2])
                dr.eval(mu, it, rds)

                def ae_round():
                    t = []
                    c0 = time.process_time()
                    x = sampler.sample(u)
                    c1 = time.process_time()
                    p_own = sampler.pdf(x["direction"])
                    c2 = time.process_time()
                    p_rnd = sampler.pdf(rnd)
                    c3 = time.process_time()
                    t = [c1 - c0, c2 - c1, c3 - c2]
                    return t, (x, p_own, p_rnd)

                def mi_round():
                    c0 = time.process_time()
                    ds, _ = emitter.sample_direction(it, mu)
                    dr.eval(ds.d, ds.pdf)
                    dr.sync_thread()
                    c1 = time.process_time()
                    p_own = emitter.pdf_direction(it, ds)
                    dr.eval(p_own)
                    dr.sync_thread()
                    c2 = time.process_time()
                    p_rnd = emitter.pdf_direction(it, rds)
                    dr.eval(p_rnd)
                    dr.sync_thread()
                    c3 = time.process_time()
                    return [c1 - c0, c2 - c1, c3 - c2], (ds, p_own, p_rnd)

                ae_round()
                mi_round()  # compiles Mitsuba's kernels (cached afterwards)
                ta, tm = [], []
                for r in range(a.repeat):
                    if r % 2 == 0:
                        ta.append(ae_round()[0])
                        tm.append(mi_round()[0])
                    else:
                        tm.append(mi_round()[0])
                        ta.append(ae_round()[0])

                for k, what in enumerate(["sample", "pdf_own", "pdf_random"]):
                    ra = [N / 1e6 / t[k] for t in ta]
                    rm = [N / 1e6 / t[k] for t in tm]
                    line(f"{prefix}_batch_{what}_msps_adaptenv", ra)
                    line(f"{prefix}_batch_{what}_msps_mitsuba", rm)
                    med = line(f"{prefix}_batch_{what}_over_mitsuba",
                               [tm[r][k] / ta[r][k] for r in range(a.repeat)])
                    key = f"batch_{what}_over_mitsuba"
                    if key not in worst or med < worst[key][0]:
                        worst[key] = (med, prefix)

                # pdf(sample) against the sample's pdf, and where the samples go
                (_, (x, ae_back, _)) = ae_round()
                (_, (ds, mi_back, _)) = mi_round()
                mi_pdf = np.array(ds.pdf)
                mi_back = np.array(mi_back)
                for who, sp, bp in (("adaptenv", x["pdf"], ae_back), ("mitsuba", mi_pdf, mi_back)):
                    mis = np.count_nonzero(~(np.abs(bp - sp) <= 1e-3 * sp))
                    print(f"{prefix}_mismatch_ppm_{who}: {1e6 * mis / N:.4g}")
                    print(f"{prefix}_unequal_ppm_{who}: {1e6 * np.count_nonzero(bp != sp) / N:.4g}")
                # both samplers see the map the same way up: total variation
                # between their samples' histograms on 16 x 8 lat-long cells
                def hist(d):
                    uu = (0.5 - np.arctan2(d[:, 0], d[:, 2]) / (2 * np.pi)) % 1.0
                    vv = np.arccos(np.clip(d[:, 1], -1, 1)) / np.pi
                    cell = np.minimum((vv * 8).astype(int), 7) * 16 + np.minimum((uu * 16).astype(int), 15)
                    return np.bincount(cell, minlength=128) / len(d)
                tv = 0.5 * np.abs(hist(x["direction"].astype(np.float64))
                                  - hist(np.array(ds.d, dtype=np.float64).T)).sum()
                print(f"{prefix}_coarse_histogram_tv_distance: {tv:.4g}", flush=True)
                del sampler, emitter, ds, x, mu, it, rds

    print(f"loadavg_end: {os.getloadavg()[0]:.2f}")
    for key, (med, where) in worst.items():
        met = "met" if med >= TARGET else "not met"
        print(f"summary_worst_{key}: {med:.3f} at {where} (target >= {TARGET:.2f}: {met})")


if __name__ == "__main__":
    main()
