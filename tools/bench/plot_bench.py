#!/usr/bin/env python3
"""Draws the results of `tierflow bench` as PNG curves.

    tools/bench/plot_bench.py BENCH_DIR [-o PLOT_DIR]      (default PLOT_DIR: BENCH_DIR/plots)

Reads every BENCH_DIR/SUITE.json that `tierflow bench` wrote (tables with named columns, the
metadata of the run) and writes PNG files into PLOT_DIR:
  - SUITE.frames.WORK.png for each curve family of a suite's "frames" table (one per work and swept
    variable): time against image size, particles, labels or generations on log axes, one colour
    per method, the frame time (host wall) solid and the kernel time (profiling events) dashed in
    that colour, the thesis' numbers (chapter 6 tables) as open markers where the thesis measured
    the same thing, and the device's launch floor (dispatcher suite) as a horizontal line;
  - SUITE.TABLE.png for the other tables: a speed-for-accuracy curve (time against error) for
    tables with an error column, else curves of the table's time columns against its first swept
    numeric column, one line per setting of the others (tables with nothing swept are skipped).
The device, driver and git revision go in each figure's footer, so a plot is never separated
from what it measured. Needs matplotlib (Debian: python3-matplotlib).
"""

import argparse
import json
import pathlib
import re
import sys
import textwrap

try:
    import matplotlib

    matplotlib.use("Agg")  # no display needed
    import matplotlib.pyplot as plt
    import matplotlib.ticker
except ImportError:
    sys.exit("plot_bench.py: error: matplotlib is missing (apt-get install python3-matplotlib)")

FIGURE_SIZE = (7.0, 4.6)  # inches; titles are wrapped to this width
TITLE_CHARACTERS = 78     # per line at the title's font size on FIGURE_SIZE's width

# Frame (host wall) and kernel (profiling events) columns of the same quantity, drawn as one
# colour, solid and dashed.
FRAME_KERNEL_PAIRS = (("ms_per_frame", "device_ms"), ("ms_per_frame", "kernel_ms"),
                      ("us_per_generation", "device_us_per_generation"), ("wall s", "device s"),
                      ("seconds", "kernel s"), ("packages host ms", "packages kernel ms"),
                      ("sweep host ms", "sweep kernel ms"), ("frame_ms", "kernel_ms"))
# Single value columns, in order of preference, for tables without a pair.
VALUE_COLUMNS = ("ms_per_frame", "us_per_generation", "us_per_task", "packages_per_s", "tasks_per_s", "seconds",
                 "device_ms", "mrays_per_s", "packages ms")
TIME_COLUMNS = ("ms_per_frame", "seconds", "device_ms", "packages ms")

# The thesis' numbers (../shared/reference/softshell-thesis.md, chapter 6; GeForce GTX 470).
# Table 6.1 (dragon): ms per frame at square images 64 .. 1024 (the diagonal of the table),
# Softshell (the packages method) and plain CUDA (the sweep of Sundén et al.).
THESIS_ILLUMINATION_DRAGON = {
    "packages": {64: 11.7, 128: 29.5, 256: 110.3, 512: 430.4, 1024: 1844.9},
    "sweep": {64: 152.8, 128: 311.5, 256: 742.7, 512: 1534.3, 1024: 3118.3},
}
# Tables 6.3 (dragon, 1.25M cells), 6.4 (dragon, 300k cells), 6.5 (ablation, 1.22M cells): ms per
# frame over the particle budget (millions), without tier three (off) and with it (regrouped).
_PARTICLES_MILLIONS = (50, 100, 200, 500, 1000, 2000, 3000, 4000)
THESIS_PBVR = {
    "6.3": {"off": (59, 96, 162, 330, 590, 1095, 1560, 2015), "regrouped": (142, 174, 230, 382, 621, 1090, 1523, 1942)},
    "6.4": {"off": (31, 56, 95, 209, 375, 695, 998, 1320), "regrouped": (35, 58, 98, 211, 371, 691, 980, 1230)},
    "6.5": {"off": (95, 148, 264, 530, 927, 1680, 2400, 3180), "regrouped": (140, 142, 144, 148, 161, 185, 212, 243)},
}


def pbvr_thesis_table(work):
    """The thesis table of the grid a PBVR work names: head meshes are the dragon's stand-ins,
    the ablation grid and the procedural graded grids (1000:1 volumes) the ablation's."""
    if "head-1250k" in work:
        return "6.3"
    if "head-300k" in work:
        return "6.4"
    if "ablation" in work or "graded" in work:
        return "6.5"
    return None


def is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def slug(text):
    """A file-name part: lower case, runs of other characters as one '-'."""
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:48] or "x"


def wrapped(text, width=TITLE_CHARACTERS):
    return "\n".join(textwrap.wrap(text, width)) or text


def footer(metadata):
    parts = [metadata.get("device", ""), "driver " + metadata.get("driver", ""),
             metadata.get("build_type", ""), "rev " + metadata.get("git_revision", "")]
    if metadata.get("quick"):
        parts.append("quick")
    return " | ".join(part for part in parts if part.strip())


def new_figure():
    return plt.subplots(figsize=FIGURE_SIZE)


def finish(figure, axes, title, metadata, out):
    """Wrapped title, footer and file: the same for every plot; the layout keeps the title whole."""
    axes.set_title(wrapped(title), fontsize=9)
    figure.text(0.01, 0.01, wrapped(footer(metadata), 120), fontsize=6, alpha=0.7)
    axes.grid(True, which="both", alpha=0.3)
    handles, labels = axes.get_legend_handles_labels()
    if labels:
        axes.legend(fontsize=7, loc="best")
    figure.tight_layout(rect=(0, 0.035, 1, 1))
    figure.savefig(out, dpi=100)
    plt.close(figure)
    return True


def log_axes(axes, xs, ys):
    """Log axes where the values allow; the swept values themselves as the x ticks (a few of them
    span too little of a decade for matplotlib's own log ticks to be readable)."""
    if xs and min(xs) > 0:
        axes.set_xscale("log")
        ticks = sorted(set(xs))
        if len(ticks) <= 6:
            axes.set_xticks(ticks)
            axes.set_xticklabels([f"{t:g}" for t in ticks], fontsize=8)
            axes.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    if ys and min(ys) > 0:
        axes.set_yscale("log")


def draw_floor(axes, floor, unit):
    """The launch floor as a horizontal line, labelled."""
    if floor is None:
        return
    axes.axhline(floor, color="0.35", linestyle=":", linewidth=1.2,
                 label=f"launch floor {floor:.3g} {unit} (one launch + clFinish)")


def frame_family_plots(suite, table, metadata, floor_us, out_dir):
    """One figure per (work, variable) of a frames table; yields the paths written."""
    families = {}
    for row in table["rows"]:
        if is_number(row.get("value")) and is_number(row.get("frame_ms")) and is_number(row.get("kernel_ms")):
            families.setdefault((row["work"], row["variable"]), []).append(row)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    works = [work for work, _ in families]
    for (work, variable), rows in families.items():
        per_generation = variable == "generations"  # a chain: the cost of one generation
        unit = "us" if per_generation else "ms"
        scale = (lambda r, v: 1e3 * v / r["value"]) if per_generation else (lambda r, v: v)
        figure, axes = new_figure()
        methods = list(dict.fromkeys(r["method"] for r in rows))
        xs, ys = [], []
        for m, method in enumerate(methods):
            members = sorted((r for r in rows if r["method"] == method), key=lambda r: r["value"])
            colour = colours[m % len(colours)]
            x = [r["value"] for r in members]
            frame = [scale(r, r["frame_ms"]) for r in members]
            kernel = [scale(r, r["kernel_ms"]) for r in members]
            mode = members[-1].get("executor_mode", "")
            axes.plot(x, frame, color=colour, marker="o", markersize=4, label=f"{method}: frame ({mode})")
            if any(k > 0 for k in kernel):
                axes.plot(x, kernel, color=colour, linestyle="--", marker=".", label=f"{method}: kernels")
            xs += x
            ys += [v for v in frame + kernel if v > 0]
            thesis_x, thesis_y = thesis_markers(axes, suite, work, method, colour)
            xs += thesis_x
            ys += thesis_y
        if floor_us is not None:
            floor = floor_us if per_generation else floor_us * 1e-3
            draw_floor(axes, floor, unit)
            ys.append(floor)
        log_axes(axes, xs, ys)
        axes.set_xlabel(variable)
        axes.set_ylabel(f"{unit} per generation" if per_generation else "ms per frame")
        name = slug(work) if works.count(work) == 1 else f"{slug(work)}.{slug(variable)}"
        target = out_dir / f"{suite}.frames.{name}.png"
        title = f"{work}: {'time per generation' if per_generation else 'warm frame'} against {variable}"
        if finish(figure, axes, title, metadata, target):
            yield target


def thesis_markers(axes, suite, work, method, colour):
    """The thesis' numbers of the same method as open markers; returns their x and y values."""
    points = {}
    label = None
    if suite == "illumination" and "dragon" in work and method in THESIS_ILLUMINATION_DRAGON:
        points = THESIS_ILLUMINATION_DRAGON[method]
        label = f"thesis table 6.1 ({'Softshell' if method == 'packages' else 'CUDA sweep'}, GTX 470)"
    elif suite == "pbvr":
        table = pbvr_thesis_table(work)
        if table and (method == "off" or method.startswith("chunks")):
            times = THESIS_PBVR[table]["off" if method == "off" else "regrouped"]
            points = {1e6 * p: t for p, t in zip(_PARTICLES_MILLIONS, times)}
            label = f"thesis table {table} ({'without' if method == 'off' else 'with'} T3, GTX 470)"
    if not points:
        return [], []
    axes.plot(list(points), list(points.values()), linestyle="none", marker="D", markersize=6,
              markerfacecolor="none", markeredgecolor=colour, label=label)
    return list(points), list(points.values())


def accuracy_plot(table, metadata, out):
    columns = table["columns"]
    error = error_column(columns)
    time = time_column(columns)
    if time is None:
        return False
    # The knobs are the columns before the time; rows that share every knob but the first form
    # one curve (the first knob varying along it), the others stand as their own points.
    knobs = columns[:min(columns.index(time), columns.index(error))] or columns[:1]
    rows = [r for r in table["rows"] if is_number(r.get(time)) and is_number(r.get(error)) and r[error] > 0]
    if not rows:
        return False
    series = {}
    for r in rows:
        series.setdefault(tuple(r.get(k) for k in knobs[1:]), []).append(r)
    figure, axes = new_figure()
    for key, members in series.items():
        label = ", ".join(f"{k} {v}" for k, v in zip(knobs[1:], key)) or None
        axes.plot([r[time] for r in members], [r[error] for r in members], marker="o", label=label)
        for r in members:
            axes.annotate(f"{knobs[0]} {r[knobs[0]]}", (r[time], r[error]), textcoords="offset points",
                          xytext=(4, 4), fontsize=7)
    axes.set_xlabel(time.replace("_", " "))
    axes.set_ylabel(error)
    axes.set_yscale("log")
    return finish(figure, axes, table["title"], metadata, out)


def error_column(columns):
    """The first column that holds an image error (rmse, "rmse vs fine", "error ...")."""
    return next((c for c in columns if "rmse" in c.lower() or c.lower().startswith("error")), None)


def time_column(columns):
    """A preferred time column, else the first whose name says milliseconds (host before kernel)."""
    preferred = next((c for c in TIME_COLUMNS if c in columns), None)
    if preferred:
        return preferred
    in_ms = [c for c in columns if "ms" in c.lower().replace("_", " ").split()]
    host = [c for c in in_ms if "host" in c.lower()]
    return (host or in_ms or [None])[0]


def curve_plot(table, metadata, floor_us, out):
    """The table's frame/kernel pairs (or its first value column) against its first swept numeric
    knob, one colour per setting of the other knobs; False where nothing is swept."""
    columns, rows = table["columns"], table["rows"]
    pairs = [p for p in FRAME_KERNEL_PAIRS if p[0] in columns and p[1] in columns]
    values = [p[0] for p in pairs] or [next((c for c in VALUE_COLUMNS if c in columns), None)]
    if values[0] is None or not rows:
        return False
    knobs = columns[:min(columns.index(v) for v in values)]
    x = next((c for c in knobs if all(is_number(r.get(c)) for r in rows) and len({r[c] for r in rows}) > 1), None)
    if x is None:
        return False
    # Knobs that follow from x (the height of square images) would split every curve into points.
    others = [c for c in knobs if c != x and len({(r[x], r.get(c)) for r in rows}) > len({r[x] for r in rows})]
    series = {}
    for r in rows:
        series.setdefault(tuple(r.get(c) for c in others), []).append(r)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    figure, axes = new_figure()
    xs, ys, colour_index = [], [], 0
    for key, members in series.items():
        members = sorted(members, key=lambda r: r[x])
        name = ", ".join(f"{v}" if isinstance(v, str) else f"{c} {v}" for c, v in zip(others, key))
        for frame_column, kernel_column in pairs or [(values[0], None)]:
            colour = colours[colour_index % len(colours)]
            colour_index += 1
            points = [(r[x], r[frame_column]) for r in members if is_number(r.get(frame_column))]
            if not points:
                continue
            prefix = f"{name}: " if name else ""
            axes.plot(*zip(*points), color=colour, marker="o", markersize=4, label=f"{prefix}{frame_column}")
            xs += [p[0] for p in points]
            ys += [p[1] for p in points if p[1] > 0]
            kernel = [(r[x], r[kernel_column]) for r in members if kernel_column and is_number(r.get(kernel_column))]
            if kernel and any(k[1] > 0 for k in kernel):
                axes.plot(*zip(*kernel), color=colour, linestyle="--", marker=".", label=f"{prefix}{kernel_column}")
                ys += [k[1] for k in kernel if k[1] > 0]
    if not xs:
        plt.close(figure)
        return False
    if floor_us is not None and values[0].startswith(("us_per_generation", "ms_per_frame")):
        floor = floor_us if values[0].startswith("us") else floor_us * 1e-3
        draw_floor(axes, floor, "us" if values[0].startswith("us") else "ms")
        ys.append(floor)
    log_axes(axes, xs, ys)
    axes.set_xlabel(x.replace("_", " "))
    axes.set_ylabel(values[0].replace("_", " ") if len(values) == 1 else "time (solid: frame, dashed: kernels)")
    return finish(figure, axes, table["title"], metadata, out)


def memory_plot(table, metadata, out):
    """Dykstra's memory per pixel over L, this implementation's lines and thesis table 6.6's
    values (eq. 6.2 times 4 and 8 bytes) as open markers."""
    rows = [r for r in table["rows"] if is_number(r.get("L"))]
    if not rows:
        return False
    figure, axes = new_figure()
    L = [r["L"] for r in rows]
    for column in table["columns"]:
        points = [(r["L"], r[column]) for r in rows if is_number(r.get(column)) and r[column] > 0]
        if column in ("L", "thesis values", "active share") or not points:
            continue
        if column.startswith("thesis"):  # thesis table 6.6
            axes.plot(*zip(*points), linestyle="none", marker="D", markerfacecolor="none",
                      label=f"{column} (table 6.6)")
        else:
            axes.plot(*zip(*points), marker="o", markersize=4, label=column)
    log_axes(axes, L, [1])
    axes.set_xlabel("labels L")
    axes.set_ylabel("bytes per pixel")
    return finish(figure, axes, table["title"], metadata, out)


def launch_floor_us(bench_dir):
    """The launch floor the dispatcher suite measured on this device, in us; None without it."""
    try:
        document = json.loads((bench_dir / "dispatcher.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    floor = document.get("extra", {}).get("launch_floor_us")
    return floor if is_number(floor) and floor > 0 else None


def main():
    parser = argparse.ArgumentParser(description="Draw tierflow bench results as PNG curves")
    parser.add_argument("bench_dir", type=pathlib.Path)
    parser.add_argument("-o", "--out", type=pathlib.Path, help="folder for the PNG files (default BENCH_DIR/plots)")
    arguments = parser.parse_args()
    if not arguments.bench_dir.is_dir():
        sys.exit(f"plot_bench.py: error: {arguments.bench_dir}: not a folder")
    out = arguments.out or arguments.bench_dir / "plots"
    out.mkdir(parents=True, exist_ok=True)
    floor_us = launch_floor_us(arguments.bench_dir)
    written = 0
    for path in sorted(arguments.bench_dir.glob("*.json")):
        if path.name == "bench.json":
            continue
        try:
            document = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as problem:
            sys.exit(f"plot_bench.py: error: {path}: {problem}")
        if not isinstance(document, dict) or "tables" not in document:
            print(f"plot_bench.py: {path.name}: no tables, skipped")
            continue
        metadata = document.get("metadata", {})
        suite = document.get("suite", path.stem)
        for table in document["tables"]:
            if table["id"] == "frames":
                for target in frame_family_plots(suite, table, metadata, floor_us, out):
                    written += 1
                    print(f"wrote {target}")
                continue
            target = out / f"{suite}.{table['id']}.png"
            if suite == "dykstra" and table["id"] == "memory":
                drawn = memory_plot(table, metadata, target)
            else:
                drawn = error_column(table["columns"]) is not None and accuracy_plot(table, metadata, target)
                drawn = drawn or curve_plot(table, metadata, floor_us, target)
            if drawn:
                written += 1
                print(f"wrote {target}")
            else:
                print(f"plot_bench.py: {suite}.{table['id']}: nothing swept to draw a curve over, skipped")
    if written == 0:
        sys.exit(f"plot_bench.py: error: {arguments.bench_dir}: no tables to plot")


if __name__ == "__main__":
    main()
