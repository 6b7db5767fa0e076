#!/usr/bin/env python3
"""Loads an environment map, learns a light grid from a few synthetic
occluders, and plots (PNG) the map, classical and adaptive sample points, and
one cell's tile distribution next to the classical one.

    python3 light_grid_demo.py [OUT_DIR] [--exr PATH] [--samples N] [--cell C]

OUT_DIR defaults to out/ (created). Without --exr a procedural sun-and-sky map
is used. The scene: a camera at the origin inside a box open towards +X and
the sky, with a wall that hides the sun from the points seen on the left half
of the image; learning points are the camera-space cell centres at distance 1.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

import adaptenv as ae


def procedural_sky(w: int = 512, h: int = 256) -> np.ndarray:
    theta = (np.arange(h) + 0.5) / h * np.pi
    phi = np.pi * (1.0 - 2.0 * (np.arange(w) + 0.5) / w)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    d = np.stack([st * np.sin(phi), np.broadcast_to(ct, (h, w)), st * np.cos(phi)], axis=-1)
    up = d[..., 1]
    img = np.where(up > 0, 0.3 + 0.7 * up, 0.08)[..., None] * np.array([0.55, 0.75, 1.0])
    sun = np.array([-0.5, 0.45, 0.74])
    sun /= np.linalg.norm(sun)
    img[(d @ sun) > np.cos(np.radians(2.5))] = 4000.0
    return img.astype(np.float32)


def occlusion(point: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Visibility x cosine (normal +Y) of shadow rays from `point`: the ground
    (dir.y <= 0) is hidden, and points with x < 0 have a wall on their -X side
    that hides every direction with dir.x < 0.2."""
    v = np.maximum(dirs[:, 1], 0.0)
    if point[0] < 0:
        v = np.where(dirs[:, 0] < 0.2, 0.0, v)
    return v.astype(np.float32)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out_dir", nargs="?", default="out", help="folder for the PNG (default out/)")
    ap.add_argument("--exr", help="an OpenEXR lat-long map instead of the procedural sky")
    ap.add_argument("--samples", type=int, default=3000, help="sample points to plot")
    ap.add_argument("--points", type=int, default=8, help="learning points per cell")
    ap.add_argument("--cell", type=int, default=None, help="cell whose distribution is plotted")
    args = ap.parse_args(argv)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.colors
    import matplotlib.pyplot as plt

    envmap = ae.EnvMap.from_exr(args.exr) if args.exr else ae.EnvMap(procedural_sky())
    sampler = ae.Sampler(envmap)
    grid = ae.LightGrid(sampler, cells_x=20, cells_y=10)

    # Learning: one learning point per (cell, p), at distance 1 along the cell centre.
    cx, cy = grid.info.cells_x, grid.info.cells_y
    h_cells = (np.arange(cy) + 0.5) / cy * np.pi
    p_cells = np.pi * (1.0 - 2.0 * (np.arange(cx) + 0.5) / cx)
    for row in range(cy):
        for col in range(cx):
            point = np.array([np.sin(h_cells[row]) * np.sin(p_cells[col]), np.cos(h_cells[row]),
                              np.sin(h_cells[row]) * np.cos(p_cells[col])])
            cell = grid.cell_of_point(point)
            for p in range(args.points):
                grid.learn_point(cell, seed=(cell << 16) + p, visibility=lambda d, q=point: occlusion(q, d))
    grid.commit()
    info = grid.info
    print(f"grid: {info.cells_adaptive} adaptive cells, {info.cells_occluded} occluded, "
          f"{info.cells_no_gain} no gain; {info.learning_rays} learning rays; "
          f"{info.committed_bytes} committed bytes")

    cell = args.cell
    if cell is None:  # an adaptive cell behind the wall, near the horizon
        cell = grid.cell_of_point([-0.9, 0.2, 0.3])
    state = grid.cell_info(cell).state

    rng = np.random.default_rng(1)
    u = rng.random((args.samples, 2), dtype=np.float32)
    classical = sampler.sample(u)
    adaptive = grid.sample(cell, u)

    h, w = envmap.shape
    yy, xx = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    dirs = envmap.pixel_to_direction(xx + 0.5, yy + 0.5)
    rgb = envmap.eval(dirs.reshape(-1, 3)).reshape(h, w, 3)
    shown = np.clip((rgb / (1.0 + rgb)) ** (1 / 2.2), 0, 1)  # Reinhard + gamma

    info_s = sampler.info
    tiles = info_s.tile_rows, info_s.tile_cols
    p_classical = sampler.tile_probabilities().reshape(tiles)
    p_cell = grid.tile_probabilities(cell).reshape(tiles)
    positive = np.concatenate([p_classical[p_classical > 0], p_cell[p_cell > 0]])
    norm = matplotlib.colors.LogNorm(vmin=positive.min(), vmax=positive.max())

    fig, ax = plt.subplots(2, 2, figsize=(13, 7))
    ax[0, 0].imshow(shown, extent=(0, w, h, 0))
    ax[0, 0].set_title("environment map (tone-mapped)")
    for a, s, title in ((ax[0, 1], classical, "classical samples"),
                        (ax[1, 0], adaptive, f"adaptive samples, cell {cell} ({state.name.lower()})")):
        a.imshow(shown, extent=(0, w, h, 0), alpha=0.6)
        a.scatter(s["pixel_x"] + 0.5, s["pixel_y"] + 0.5, s=2, c="red")
        a.set_title(title)
    im = ax[1, 1].imshow(np.hstack([p_classical, np.full((tiles[0], 1), np.nan), p_cell]),
                         cmap="magma", norm=norm)
    ax[1, 1].set_title(f"tile probabilities (log): classical | cell {cell}")
    fig.colorbar(im, ax=ax[1, 1], shrink=0.8)
    for a in ax.flat:
        a.set_xticks([])
        a.set_yticks([])
    fig.tight_layout()
    os.makedirs(args.out_dir, exist_ok=True)
    path = os.path.join(args.out_dir, "light_grid_demo.png")
    fig.savefig(path, dpi=90)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
