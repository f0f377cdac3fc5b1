#!/usr/bin/python3
"""Draws a study's plots.json (written by `sltwin study`) as PNG files.

Usage: plot_study.py PLOTS.json OUT_DIR. Each plot is written to a temporary name and renamed.
Needs Debian's python3-matplotlib (run with /usr/bin/python3).
"""
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def values(v):
    return [math.nan if x is None else x for x in v]


def save(fig, out_dir, name):
    """Writes the figure under a temporary name, then renames it into place."""
    fig.tight_layout()
    final = os.path.join(out_dir, name)
    tmp = final + ".tmp.png"
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, final)


def draw_image(p, out_dir):
    im = p["image"]
    rows = [values(r) for r in im["rows"]]
    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=150)
    shown = ax.imshow(rows, cmap=im["cmap"], vmin=im["vmin"], vmax=im["vmax"], interpolation="nearest")
    bar = fig.colorbar(shown, ax=ax, shrink=0.85)
    bar.set_label(im["label"])
    ax.set_xlabel(p["xlabel"])
    ax.set_ylabel(p["ylabel"])
    ax.set_title(p["title"], fontsize=10)
    step = im.get("pixel_step", 1)
    if step != 1:
        ticks = ax.get_xticks()
        ax.set_xticks([t for t in ticks if 0 <= t < len(rows[0])])
        ax.set_xticklabels([str(int(t * step)) for t in ax.get_xticks()])
        ticks = ax.get_yticks()
        ax.set_yticks([t for t in ticks if 0 <= t < len(rows)])
        ax.set_yticklabels([str(int(t * step)) for t in ax.get_yticks()])
    save(fig, out_dir, p["file"])


def draw(p, out_dir):
    if "image" in p:
        draw_image(p, out_dir)
        return
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=150)
    for s in p["series"]:
        x, y = values(s["x"]), values(s["y"])
        if not x:
            continue
        err = values(s["yerr"]) if s["yerr"] else None
        if err:
            ax.errorbar(x, y, yerr=err, fmt=s["style"], label=s["label"], capsize=3, markersize=5)
        else:
            ax.plot(x, y, s["style"], label=s["label"], markersize=5)
    for h in p["hlines"]:
        ax.axhline(h["y"], color="0.5", linestyle="-.", linewidth=0.8, label=h["label"])
    if p["logx"]:
        ax.set_xscale("log")
    if p["logy"]:
        ax.set_yscale("log")
    ax.set_xlabel(p["xlabel"])
    ax.set_ylabel(p["ylabel"])
    ax.set_title(p["title"], fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, out_dir, p["file"])


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: plot_study.py PLOTS.json OUT_DIR")
    with open(sys.argv[1]) as f:
        plots = json.load(f)
    for p in plots:
        draw(p, sys.argv[2])


if __name__ == "__main__":
    main()
