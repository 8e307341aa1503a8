#!/usr/bin/env python3
"""Draws the results of `tierflow bench` as PNG files.

    tools/bench/plot_bench.py BENCH_DIR [-o PLOT_DIR]      (default PLOT_DIR: BENCH_DIR/plots)

Reads every BENCH_DIR/SUITE.json that `tierflow bench` wrote (tables with named columns, the
metadata of the run) and writes one PNG per table, PLOT_DIR/SUITE.TABLE.png:
  - a speed-for-accuracy curve (time against error, log scale, each point labelled with its
    knob) for tables with an "rmse" column;
  - otherwise a bar chart of the table's first timing or rate column, a bar per row labelled by
    the row's text and integer columns.
The device, driver and git revision go in each figure's footer, so a plot is never separated
from what it measured. Needs matplotlib (Debian: python3-matplotlib).
"""

import argparse
import json
import pathlib
import sys
import warnings

try:
    import matplotlib

    matplotlib.use("Agg")  # no display needed
    import matplotlib.pyplot as plt

    # Long row labels can defeat tight_layout; the figure is still complete and readable.
    warnings.filterwarnings("ignore", message="Tight layout not applied")
except ImportError:
    sys.exit("plot_bench.py: error: matplotlib is missing (apt-get install python3-matplotlib)")

# Preferred value columns, in order: the first one a table has is drawn.
VALUE_COLUMNS = ("ms_per_frame", "us_per_generation", "us_per_task", "packages_per_s", "tasks_per_s", "seconds",
                 "device_ms", "mrays_per_s")
TIME_COLUMNS = ("ms_per_frame", "seconds", "device_ms")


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


def footer(metadata):
    parts = [metadata.get("device", ""), "driver " + metadata.get("driver", ""),
             metadata.get("build_type", ""), "rev " + metadata.get("git_revision", "")]
    if metadata.get("quick"):
        parts.append("quick")
    return " | ".join(part for part in parts if part.strip())



def finish(figure, axes, table, metadata, out):
    """Title, footer and file: the same for every plot."""
    axes.set_title(table["title"], fontsize=9, wrap=True)
    figure.text(0.01, 0.01, footer(metadata), fontsize=6, alpha=0.7)
    figure.tight_layout(rect=(0, 0.03, 1, 1))
    figure.savefig(out, dpi=120)
    plt.close(figure)
    return True

def is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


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
    figure, axes = plt.subplots(figsize=(6, 4.2))
    for key, members in series.items():
        label = ", ".join(f"{k} {v}" for k, v in zip(knobs[1:], key)) or None
        axes.plot([r[time] for r in members], [r[error] for r in members], marker="o", label=label)
        for r in members:
            axes.annotate(f"{knobs[0]} {r[knobs[0]]}", (r[time], r[error]), textcoords="offset points",
                          xytext=(4, 4), fontsize=7)
    if len(series) > 1:
        axes.legend(fontsize=7)
    axes.set_xlabel(time.replace("_", " "))
    axes.set_ylabel(error)
    axes.set_yscale("log")
    axes.grid(True, which="both", alpha=0.3)
    return finish(figure, axes, table, metadata, out)


def bar_plot(table, metadata, out):
    columns = table["columns"]
    value = next((c for c in VALUE_COLUMNS if c in columns), None) or time_column(columns)
    if value is None:
        value = next((c for c in columns if table["rows"] and isinstance(table["rows"][0].get(c), float)), None)
    if value is None or not table["rows"]:
        return False
    labels, values = [], []
    for row in table["rows"]:
        if not is_number(row.get(value)):
            continue
        label = ", ".join(f"{row[c]}" if isinstance(row[c], str) else f"{c} {row[c]}"
                          for c in columns if c != value and (isinstance(row[c], str) or isinstance(row[c], int)))
        labels.append(label)
        values.append(row[value])
    if not values:
        return False
    figure, axes = plt.subplots(figsize=(7, 0.35 * len(values) + 1.6))
    positions = range(len(values))
    axes.barh(list(positions), values)
    axes.set_yticks(list(positions))
    axes.set_yticklabels(labels, fontsize=7)
    axes.invert_yaxis()
    axes.set_xlabel(value.replace("_", " "))
    if min(values) > 0 and max(values) / min(values) > 100:
        axes.set_xscale("log")
    axes.grid(True, axis="x", alpha=0.3)
    return finish(figure, axes, table, metadata, out)


def main():
    parser = argparse.ArgumentParser(description="Draw tierflow bench results as PNG")
    parser.add_argument("bench_dir", type=pathlib.Path)
    parser.add_argument("-o", "--out", type=pathlib.Path, help="folder for the PNG files (default BENCH_DIR/plots)")
    arguments = parser.parse_args()
    if not arguments.bench_dir.is_dir():
        sys.exit(f"plot_bench.py: error: {arguments.bench_dir}: not a folder")
    out = arguments.out or arguments.bench_dir / "plots"
    out.mkdir(parents=True, exist_ok=True)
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
            target = out / f"{suite}.{table['id']}.png"
            has_error = error_column(table["columns"]) is not None
            drawn = accuracy_plot(table, metadata, target) if has_error else False
            drawn = drawn or bar_plot(table, metadata, target)
            if drawn:
                written += 1
                print(f"wrote {target}")
    if written == 0:
        sys.exit(f"plot_bench.py: error: {arguments.bench_dir}: no tables to plot")


if __name__ == "__main__":
    main()
