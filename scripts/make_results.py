#!/usr/bin/env python3
"""Writes docs/results.md from the JSON lines of bench/skelarap_bench.

    make_results.py --protocol P.jsonl --experiments E.jsonl [--sweep S.jsonl]
                    [--experiments-spec data/experiments.json] [--machine M.json]
                    [--drags D.jsonl] [--commands C.txt] -o docs/results.md

Python 3 standard library only. Every figure in the output comes from the input
files; the notes compare the numbers as they are, so they stay true when the
numbers change.
"""

import argparse
import json
import os
import sys
from bench_lines import read_lines  # scripts/bench_lines.py

SKELETON = "skeleton-arap"  # the two-way method, the library default
SPEC = {}  # model name -> its entry of data/experiments.json


def pct(x, digits=2):
    return "—" if x is None else ("%.*f%%" % (digits, 100 * x))


def ms(seconds, digits=3):
    return "—" if not seconds else ("%.*f" % (digits, 1e3 * seconds))


def after(row, it):
    return row.get("after", {}).get(str(it))


def err(row, it, key):
    a = after(row, it)
    if a is None:
        a = after(row, 0)  # LSE: no iterations
    return None if a is None else a.get(key)


def folded(row, it):
    """The folded edges after `it` iterations (creases: metrics.h folded_edges), or — when
    the bench output predates the key."""
    n = err(row, it, "folded_edges")
    return "—" if n is None else "%d" % n


def group_by(rows, key):
    out = {}
    for r in rows:
        out.setdefault(r[key], []).append(r)
    return out


def find(rows, variant):
    for r in rows:
        if r.get("variant", r.get("method")) == variant:
            return r
    return None


def ratio_text(a, b):
    if a is None or b is None:
        return "n/a"
    if b == 0:
        return "n/a (ARAP keeps the volume exactly)"
    return "%.2f×" % (a / b)


def md_table(header, rows, align=None):
    align = align or ["---"] + ["---:"] * (len(header) - 1)
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def experiment_section(name, rows, spec):
    """A Table-1-like table: one row per method at the model's table iteration count,
    then the volume error over the iterations."""
    lines = []
    first = rows[0]
    table_it = first.get("table_iterations", 100)
    note = spec.get(name, {}).get("note", "")
    skel = next((r.get("skeleton") for r in rows if r.get("skeleton")), None)
    lines.append("### %s" % name)
    lines.append("")
    desc = "%s, %s vertices, %s faces; constraints `%s`" % (
        first["mesh"], format(first["vertices"], ","), format(first["faces"], ","), first["constraints"])
    if skel:
        desc += "; skeleton `%s`" % skel
    lines.append(desc + ".")
    if note:
        note = note[0].upper() + note[1:]
        lines.append(note if note.endswith(".") else note + ".")
    sk = find(rows, SKELETON)
    if sk:
        lines.append("Skeleton correlation: %d points kept, %d dropped, %d skeleton edges, spacing %.4g (%.2g× the mean edge length), %d rays." % (
            sk["skeleton_points"], sk["skeleton_points_dropped"], sk["skeleton_edges"], sk["spacing"],
            sk.get("spacing_vs_mean_edge", 0), sk["rays"]))
    lines.append("")
    header = ["method", "volume error", "edge error", "skeleton edge error", "handle error", "folded edges",
              "setup (ms)", "ms / iteration", "time vs ARAP"]
    body = []
    for r in rows:
        it = 0 if r["method"] == "lse" else table_it
        ratio = r.get("time_per_iteration_vs_arap")
        vs = "1 (reference)" if r["variant"] == "arap" else ("%+.0f%%" % (100 * (ratio - 1)) if ratio else "—")
        sk_err = err(r, it, "skeleton_edge_error")
        body.append([
            "`%s`" % r["variant"],
            pct(err(r, it, "volume_error")),
            pct(err(r, it, "edge_error")),
            pct(sk_err) if sk_err is not None else "—",
            "%.1e" % err(r, it, "handle_error"),
            folded(r, it),
            "%.1f" % (1e3 * r["setup_seconds"]),
            ms(r.get("seconds_per_iteration")) if r["method"] != "lse" else "—",
            vs if r["method"] != "lse" else "—",
        ])
    lines.append("After %d iteration%s (LSE: the linear solve, no iterations):" % (table_it, "" if table_it == 1 else "s"))
    lines.append("")
    lines.append(md_table(header, body))
    lines.append("")
    its = sorted({int(k) for r in rows for k in r.get("after", {}) if k != "0"})
    header = ["method"] + ["volume @%d" % i for i in its] + ["edge @%d" % i for i in its]
    body = []
    for r in rows:
        if r["method"] == "lse":
            continue
        body.append(["`%s`" % r["variant"]] + [pct(err(r, i, "volume_error")) for i in its] +
                    [pct(err(r, i, "edge_error")) for i in its])
    lines.append("Over the iterations:")
    lines.append("")
    lines.append(md_table(header, body))
    lines.append("")
    lines += experiment_notes(rows, table_it, its)
    lines.append("")
    return lines


def experiment_notes(rows, table_it, its):
    """Plain statements derived from the numbers."""
    out = []
    arap, sk, one = find(rows, "arap"), find(rows, SKELETON), find(rows, "skeleton-arap-one-way")
    lse = find(rows, "lse")
    if arap and sk:
        parts = []
        for i in its:
            a, s = err(arap, i, "volume_error"), err(sk, i, "volume_error")
            if a is None or s is None:
                continue
            parts.append("%d: %s vs %s (%s)" % (i, pct(s), pct(a), ratio_text(s, a)))
        out.append("- Two-way skeleton-ARAP vs plain ARAP, volume error after " + "; ".join(parts) + ".")
        worse = [i for i in its if err(sk, i, "volume_error") is not None and
                 err(sk, i, "volume_error") >= err(arap, i, "volume_error")]
        if worse:
            out.append("- **Skeleton-ARAP does not beat plain ARAP on volume after %s iteration%s.**" % (
                ", ".join(str(i) for i in worse), "" if worse == [1] else "s"))
        last = its[-1]
        ea, es = err(arap, last, "edge_error"), err(sk, last, "edge_error")
        if ea and es:
            out.append("- Edge error after %d: %s with the skeleton vs %s for ARAP (the skeleton trades surface edge length for cross sections)." % (
                last, pct(es), pct(ea)))
    if arap and one:
        same = all(abs((err(one, i, "volume_error") or 0) - (err(arap, i, "volume_error") or 0)) < 1e-9 for i in its)
        if same:
            out.append("- The paper's literal one-way coupling reproduces plain ARAP's surface to the digit (the skeleton rows are met by the skeleton points alone).")
        else:
            out.append("- The one-way coupling differs from plain ARAP here (unexpected: see docs/methods.md, the skeleton coupling).")
    vol = find(rows, "skeleton-arap+volume")
    avol = find(rows, "arap+volume")
    if avol and arap:
        last = its[-1]
        out.append("- `--volume global` holds the volume to round-off (%s) at an edge error of %s vs %s without it." % (
            pct(err(avol, last, "volume_error"), 4), pct(err(avol, last, "edge_error")), pct(err(arap, last, "edge_error"))))
    pb = find(rows, "skeleton-arap+per-bone")
    if pb and sk:
        parts = ["%s after %d" % (pct(err(pb, i, "region_volume_error_max"), 4), i) for i in its
                 if err(pb, i, "region_volume_error_max") is not None]
        out.append("- `--volume per-bone` holds every bone region's volume (largest region error %s) at an edge error of %s vs %s "
                   "for two-way skeleton-ARAP without it." % ("; ".join(parts), pct(err(pb, its[-1], "edge_error")),
                                                              pct(err(sk, its[-1], "edge_error"))))
    if lse:
        out.append("- LSE (the paper's linear baseline) loses %s of the volume." % pct(err(lse, 0, "volume_error")))
    if sk and sk.get("time_per_iteration_vs_arap"):
        out.append("- Time per iteration: skeleton-ARAP %s ms vs ARAP %s ms, %+.0f%% (paper: about +3%%)." % (
            ms(sk["seconds_per_iteration"]), ms(arap["seconds_per_iteration"]), 100 * (sk["time_per_iteration_vs_arap"] - 1)))
    return out


def protocol_section(rows):
    lines = []
    by_mesh = group_by(rows, "mesh")
    order = sorted(by_mesh, key=lambda m: by_mesh[m][0]["vertices"])
    lines.append("Summary (after 100 iterations; LSE: the linear solve):")
    lines.append("")
    methods = []
    for m in order:
        for r in by_mesh[m]:
            if r["method"] not in methods:
                methods.append(r["method"])
    header = ["mesh", "vertices"] + ["%s volume" % m for m in methods] + ["ARAP ms/it", "skeleton ms/it (vs ARAP)"]
    body = []
    for m in order:
        rs = by_mesh[m]
        cells = [m, format(rs[0]["vertices"], ",")]
        for meth in methods:
            r = find(rs, meth)
            it = 0 if meth == "lse" else 100
            cells.append(pct(err(r, it, "volume_error")) if r else "—")
        a, s = find(rs, "arap"), find(rs, SKELETON)
        cells.append(ms(a["seconds_per_iteration"]) if a else "—")
        cells.append("%s (%.2f×)" % (ms(s["seconds_per_iteration"]), s["time_per_iteration_vs_arap"])
                     if s and s.get("time_per_iteration_vs_arap") else "—")
        body.append(cells)
    lines.append(md_table(header, body))
    lines.append("")
    for m in order:
        rs = by_mesh[m]
        lines.append("#### %s (%s vertices)" % (m, format(rs[0]["vertices"], ",")))
        lines.append("")
        header = ["method", "setup (ms)", "ms / iteration", "vs ARAP"]
        for i in (3, 10, 100):
            header += ["volume @%d" % i, "edge @%d" % i]
        header += ["handle @100", "folded @10"]
        body = []
        for r in rs:
            lse = r["method"] == "lse"
            cells = ["`%s`" % r["method"], "%.1f" % (1e3 * r["setup_seconds"]),
                     "—" if lse else ms(r["seconds_per_iteration"]),
                     "%.2f×" % r["time_per_iteration_vs_arap"] if r.get("time_per_iteration_vs_arap") else ("1" if r["method"] == "arap" else "—")]
            for i in (3, 10, 100):
                it = 0 if lse else i
                cells += [pct(err(r, it, "volume_error")), pct(err(r, it, "edge_error"))]
            cells.append("%.1e" % err(r, 0 if lse else 100, "handle_error"))
            cells.append(folded(r, 0 if lse else 10))
            body.append(cells)
        lines.append(md_table(header, body))
        lines.append("")
    return lines


def sweep_section(rows):
    lines = []
    by_model = group_by(rows, "experiment")
    for name, rs in by_model.items():
        lines.append("#### %s" % name)
        lines.append("")
        arap = find(rs, "arap")
        header = ["variant", "λ", "axis", "spacing (× mean edge)", "rays", "points", "volume @3", "volume @10",
                  "volume @100", "@100 vs ARAP", "@10 < ARAP", "edge @100", "factor entries vs ARAP",
                  "time / it. vs ARAP"]
        body = []
        for r in rs:
            sk = r["method"] == "skeleton-arap"
            v100 = err(r, 100, "volume_error")
            a100 = err(arap, 100, "volume_error") if arap else None
            a10 = err(arap, 10, "volume_error") if arap else None
            body.append([
                "`%s`" % r["variant"],
                "%g" % r["skeleton_weight"] if sk else "—",
                "%g" % r["axis_weight"] if sk else "—",
                "%.2g" % r["spacing_vs_mean_edge"] if sk else "—",
                "%d" % r["rays"] if sk else "—",
                "%d" % r["skeleton_points"] if sk else "—",
                pct(err(r, 3, "volume_error")), pct(err(r, 10, "volume_error")), pct(v100),
                ratio_text(v100, a100) if r["variant"] != "arap" else "1",
                ("yes" if err(r, 10, "volume_error") < a10 else "no") if (a10 is not None and r["variant"] != "arap") else "—",
                pct(err(r, 100, "edge_error")),
                "%.3f×" % (r["factor_nonzeros"] / arap["factor_nonzeros"]) if arap else "n/a",
                "%.2f×" % (r["seconds_per_iteration"] / arap["seconds_per_iteration"]) if arap else "n/a",
            ])
        lines.append(md_table(header, body))
        lines.append("")
        if arap:
            target = [r for r in rs if r["method"] == "skeleton-arap" and
                      err(r, 100, "volume_error") <= 0.6 * err(arap, 100, "volume_error") and
                      err(r, 10, "volume_error") < err(arap, 10, "volume_error")]
            fast = [r["variant"] for r in target if r["seconds_per_iteration"] <= 1.03 * arap["seconds_per_iteration"]]
            lines.append("Meets the volume target (≤ 0.6× ARAP's volume error at 100 iterations and below ARAP at 10): "
                         "%s; and also the time target (≤ 1.03× ARAP's time per iteration): %s." % (
                ", ".join("`%s`" % r["variant"] for r in target) if target else "**none of the variants**",
                ", ".join("`%s`" % t for t in fast) if fast else "**none**"))
            lines.append("")
    return lines


def convergence_section(rows):
    """Plain vs Anderson-accelerated local-global iterations to 1e-6 of the converged energy."""
    L = ["Iterations (and wall time) to come within %g (relative) of the converged energy E*, the lower of the "
         "two schemes' final energies after up to %d iterations each (`skelarap_bench --experiments "
         "data/convergence.json --convergence %d`). Targets of issue 5: Anderson at most half the plain "
         "scheme's iterations, and at most a third for plain ARAP on the capsules. Anderson's wall time includes "
         "its rejected steps and its trend extrapolation's trials (every 10 iterations, without the volume "
         "constraint; `SolveOptions::extrapolate`), one local step each." % (
             rows[0]["relative"], rows[0]["cap"], rows[0]["cap"]), ""]
    header = ["model", "method", "vertices", "plain: iterations / s", "Anderson: iterations / s", "rejected steps",
              "extrapolation trials / taken", "iterations ratio", "time ratio", "final energies (plain / Anderson)"]
    body = []
    for r in rows:
        p, a = r["plain"], r["anderson"]
        def it(x):
            return "%s / %s" % (x["iterations"], "%.3f" % x["seconds"]) if x["iterations"] is not None else \
                "not within %d" % r["cap"]
        if "iteration_ratio" in r:
            ratios = ["%.3f" % r["iteration_ratio"], "%.3f" % r["time_ratio"]]
        elif p["iterations"] is None and a["iterations"] is not None:  # an upper bound
            ratios = ["< %.3f" % (a["iterations"] / r["cap"]), "—"]
        else:
            ratios = ["—", "—"]
        body.append([r["experiment"], "`%s`" % r["variant"], format(r["vertices"], ","), it(p), it(a), a["rejected_steps"],
                     "%d / %d" % (a.get("extrapolation_trials", 0), a.get("extrapolations", 0)), ratios[0], ratios[1],
                     "%.6g / %.6g" % (p["final_energy"], a["final_energy"])])
    L.append(md_table(header, body))
    L.append("")
    return L


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--protocol", required=True)
    ap.add_argument("--experiments", required=True)
    ap.add_argument("--sweep")
    ap.add_argument("--convergence", help="skelarap_bench --convergence lines")
    ap.add_argument("--resolution", help="skelarap_bench --experiments data/cactus_resolution.json lines")
    ap.add_argument("--drags", help="skelarap_bench --drags lines")
    ap.add_argument("--experiments-spec", help="data/experiments.json (for the notes of each model)")
    ap.add_argument("--machine", help="JSON object: nproc, cpu, date, threads, compiler, commit, load")
    ap.add_argument("--commands", help="text file with the commands that were run")
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args()

    protocol = read_lines(args.protocol)
    experiments = read_lines(args.experiments)
    sweep = read_lines(args.sweep) if args.sweep else []
    convergence = read_lines(args.convergence) if args.convergence else []
    resolution = read_lines(args.resolution) if args.resolution else []
    drags = read_lines(args.drags) if args.drags else []
    if not protocol or not experiments:
        sys.exit("make_results.py: no protocol or experiment lines (did the bench run?)")
    spec = {}
    if args.experiments_spec:
        with open(args.experiments_spec) as f:
            spec = {m["name"]: m for m in json.load(f).get("models", [])}
    SPEC.update(spec)
    machine = {}
    if args.machine:
        with open(args.machine) as f:
            machine = json.load(f)
    commands = open(args.commands).read().strip() if args.commands else ""

    L = []
    L.append("# Results: LSE, ARAP and skeleton-ARAP on the paper's experiments")
    L.append("")
    L.append("Generated by `scripts/make_results.sh` (do not edit by hand: rerun it). "
             "It reproduces Table 1 of the skeleton paper (`../shared/paper/skeleton-volume-arap.txt`: relative "
             "volume and edge-length errors, time per iteration) on the cactus, the horse, the 5k cactus and the "
             "protocol's capsule bend, and runs the protocol of `../shared/bench/PROTOCOL.md`.")
    L.append("")
    L.append("## Machine and run")
    L.append("")
    for key, label in [("date", "date (UTC)"), ("cpu", "CPU"), ("nproc", "nproc"), ("threads", "threads"),
                       ("load", "load average before the run"), ("compiler", "compiler"), ("build_type", "build"),
                       ("solver", "sparse solver"), ("commit", "source")]:
        if key in machine:
            L.append("- %s: %s" % (label, machine[key]))
    if "solver" not in machine and protocol and protocol[0].get("solver"):
        L.append("- sparse solver: %s" % protocol[0]["solver"])
    L.append("")
    L.append("Errors: volume error |V′−V|/V (enclosed volume), edge error sqrt(mean(((l′−l)/l)²)) over surface "
             "edges, skeleton edge error the same over skeleton edges, handle error the largest distance of a "
             "constrained vertex from its target (hard constraints: round-off), folded edges the surface edges "
             "whose two triangles turned more than 90° further apart than at rest (creases; the protocol's handles "
             "move without turning, which creases the tube at their edge).")
    L.append("Times: in the experiment tables, *ms / iteration* is the fastest single iteration (each one is "
             "timed on its own: the 100 of the error measurement, then timing rounds of warm-started iterations "
             "interleaved over the variants of the model), the cost without interference from other jobs on a "
             "shared machine; *time vs ARAP* compares it with plain ARAP on the same model in the same run. "
             "Repeated runs on a busy shared machine still move these ratios by several percentage points. "
             "The fastest iteration leaves out work done every few iterations: with the volume constraint, the "
             "direction's refresh (one more solve, every 10th global step) is in none of the fastest ones, so "
             "the experiment tables understate that option's cost; the protocol tables, whose times include it, "
             "are the ones its target is checked on. The protocol tables use the protocol bench's own figure, "
             "the median over timing rounds of 10 warm-started iterations (rejected accelerated steps and "
             "refreshes included), which is more exposed to other jobs. Setup = skeleton correlation + weights "
             "+ factorization.")
    L.append("")
    L.append("## What the numbers show")
    L.append("")
    L += overall_notes(experiments, protocol, sweep)
    L.append("")
    L.append("## Targets")
    L.append("")
    L += targets_section(protocol, experiments, convergence, drags)
    L.append("## Table 1, per model")
    L.append("")
    L.append("Methods: `lse` linear Laplacian editing; `arap` Sorkine & Alexa; `skeleton-arap-one-way` the paper's "
             "system (5) taken literally; `skeleton-arap` the library default (two-way coupling, λ = 1, fan "
             "normalization 8, no axis edges, Poisson ratio 0.5, spacing = mean edge length, 16 rays, knots half a bone radius "
             "apart); `skeleton-arap-all-points` the same with every skeleton point its own unknown of the global step "
             "(`--knot-spacing 0`, the default until session 30); `skeleton-arap-nu0` the "
             "same with the paper's fixed fans (`--poisson-ratio 0`); `+axis10` adds axis edges of weight 10; `+volume` adds "
             "the exact volume constraint (`--volume global`, beyond the paper); `+per-bone` holds the volume of "
             "every bone's region (`--volume per-bone`). All ARAP variants run the default Anderson-accelerated "
             "iteration (window 4) from the default initial guess (L x = L p, rotations = I), except the `-plain` "
             "ones, which run the plain local-global scheme of Sorkine & Alexa.")
    L.append("")
    L += summary_section(experiments)
    for name, rows in group_by(experiments, "experiment").items():
        L += experiment_section(name, rows, spec)
    L.append("## Protocol (capsule bend, `../shared/bench/PROTOCOL.md`)")
    L.append("")
    L += protocol_section(protocol)
    if resolution:
        L.append("## Mesh resolution (the cactus, subdivided)")
        L.append("")
        L += resolution_section(resolution)
    if convergence:
        L.append("## Convergence: plain vs Anderson-accelerated iterations")
        L.append("")
        L += convergence_section(convergence)
    if sweep:
        L.append("## Parameter sweep of two-way skeleton-ARAP")
        L.append("")
        L.append("One factor at a time around the defaults (λ = 1, fan normalization 8, axis weight 0, Poisson ratio 0.5, spacing 1× the "
                 "mean edge length, 16 rays), with plain ARAP for comparison (`data/sweep.json`). *Factor entries* "
                 "and *time / it.* are against ARAP's in the same run (its timing rounds, one core). The skeleton's "
                 "time overhead is mostly the factor's fill, which grows with the number of skeleton points, not "
                 "with the rays: a point's fan circles its tube, so a nested-dissection separator that cuts a short "
                 "piece of tube lengthwise must hold every point of that piece. Wider spacing is the lever: the "
                 "`spacing=` rows show what it costs in volume at 3 and 10 iterations.")
        L.append("")
        L += sweep_section(sweep)
    # Figures made by scripts/make_figures.sh (rest | LSE | ARAP | skeleton-ARAP | skeleton edges).
    figures_dir = os.path.join(os.path.dirname(os.path.abspath(args.output)), "figures")
    figures = sorted(f for f in os.listdir(figures_dir) if f.endswith(".png")) if os.path.isdir(figures_dir) else []
    if figures:
        L.append("## Figures")
        L.append("")
        L.append("Made by `scripts/make_figures.sh` with `skelarap render --panels`: rest | LSE | ARAP | "
                 "skeleton-ARAP | skeleton edges, one camera for all panels.")
        L.append("")
        for f in figures:
            L.append("![%s](figures/%s)" % (os.path.splitext(f)[0], f))
            L.append("")
    if commands:
        L.append("## Commands")
        L.append("")
        L.append("```sh")
        L.append(commands)
        L.append("```")
        L.append("")
    text = "\n".join(L).rstrip() + "\n"
    tmp = args.output + ".tmp"
    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, args.output)
    print("wrote %s (%d lines)" % (args.output, text.count("\n")))


def targets_section(protocol, experiments, convergence, drags):
    """The measurable targets of issues 3 and 4 (and issue 5's per-method ones), each with
    the figure measured in this run and whether it is met. Speed against CGAL is in speed.md."""
    rows = []

    def row(issue, target, where, measured, ok):
        status = ok if isinstance(ok, str) else ("met" if ok else "**not met**")
        rows.append([issue, target, where, measured, status])

    by_mesh = group_by(protocol, "mesh")
    meshes = sorted(by_mesh, key=lambda m: by_mesh[m][0]["vertices"])
    models = group_by(experiments, "experiment")

    def ratio(a, b):
        return a / b if a is not None and b else None

    # Issue 3: the default two-way method against plain ARAP.
    for name in ("capsule_4034", "cactus"):
        rs = models.get(name)
        if not rs:
            continue
        a, sk = find(rs, "arap"), find(rs, SKELETON)
        if not (a and sk):
            continue
        r100 = ratio(err(sk, 100, "volume_error"), err(a, 100, "volume_error"))
        if r100 is not None:
            row("3", "volume loss ≤ 0.6× ARAP's after 100 iterations", name, "%.2f×" % r100, r100 <= 0.6)
        v10s, v10a = err(sk, 10, "volume_error"), err(a, 10, "volume_error")
        if v10s is not None and v10a is not None:
            row("3", "volume loss below ARAP's after 10 iterations", name, "%s vs %s" % (pct(v10s), pct(v10a)), v10s < v10a)
        t = sk.get("time_per_iteration_vs_arap")
        if t:
            row("3, 5", "time per iteration ≤ 1.03× ARAP's", name, "%.2f×" % t, t <= 1.03)
    overheads = []
    for m in meshes:
        a, sk = find(by_mesh[m], "arap"), find(by_mesh[m], SKELETON)
        t = ratio(sk and sk.get("seconds_per_iteration"), a and a.get("seconds_per_iteration"))
        if t:
            overheads.append((t, by_mesh[m][0]["vertices"]))
    if overheads:
        worst = max(overheads)
        row("5", "skeleton-ARAP time per iteration ≤ 1.03× ARAP's", "capsules (protocol)",
            "%.2f–%.2f× (worst at %s vertices)" % (min(overheads)[0], worst[0], format(worst[1], ",")), worst[0] <= 1.03)

    # Issue 4: the volume constraint.
    worst_volume, where = 0.0, ""
    for source, rs_all in (("protocol", protocol), ("experiments", experiments)):
        for r in rs_all:
            name = r.get("variant", r.get("method"))
            if not (name.endswith("volume") or name.endswith("per-bone")):
                continue
            for k in r.get("after", {}):
                v = r["after"][k].get("volume_error")
                if v is not None and v > worst_volume:
                    worst_volume, where = v, "%s %s @%s" % (r.get("experiment", r.get("mesh")), name, k)
    row("4", "volume error ≤ 1e-10 (checkpoints 3, 10, 100)", "every volume variant, all models",
        "%.1e (largest: %s)" % (worst_volume, where) if where else "%.1e" % worst_volume, worst_volume <= 1e-10)

    # Edge error with the option against the same method without it.
    pairs_protocol = [("arap-volume", "arap"), ("skeleton-arap-volume", SKELETON), ("arap-plain-volume", "arap-plain")]
    pairs_experiments = [("arap+volume", "arap"), ("skeleton-arap+volume", SKELETON)]
    # Each case as (ratio, where, ratio after 100 iterations): as both variants converge
    # the ratio tends to that of the two converged shapes.
    def edge_ratio(a, b, it):
        return ratio(a and err(a, it, "edge_error"), b and err(b, it, "edge_error"))
    def single_ratio(a, b, it):
        # One solve of `it` iterations from the initial guess (bench key single_solve; absent
        # without Anderson, where it equals the warm-started checkpoint).
        def one(r):
            return r and (r.get("single_solve", {}).get(str(it), {}).get("edge_error") or err(r, it, "edge_error"))
        return ratio(one(a), one(b))
    for it in (3, 10, 100):
        cases, singles = [], []
        def add(a, b, where):
            q = edge_ratio(a, b, it)
            if q:
                cases.append((q, where, edge_ratio(a, b, 100)))
            q1 = single_ratio(a, b, it)
            if q1 and any(r and str(it) in r.get("single_solve", {}) for r in (a, b)):
                singles.append((q1, where))
        for m in meshes:
            for with_, without in pairs_protocol:
                add(find(by_mesh[m], with_), find(by_mesh[m], without), "%s %s" % (format(by_mesh[m][0]["vertices"], ","), with_))
        for name in ("cactus", "horse"):
            for with_, without in pairs_experiments:
                rs = models.get(name, [])
                add(find(rs, with_), find(rs, without), "%s %s" % (name, with_))
        if not cases:
            continue
        first = lambda c: c[0]
        over = sorted((c for c in cases if c[0] > 1.1), key=first, reverse=True)
        measured = "%.2f–%.2f×" % (min(cases, key=first)[0], max(cases, key=first)[0])
        if it == 100:
            row("4", "edge error with the option vs without, after 100 iterations (no bound; the issue expects "
                "about 1.3× for ARAP)", "capsules, cactus, horse",
                measured + " (largest: %s)" % max(cases, key=first)[1], "reported")
        else:
            if over:
                measured += "; above 1.1: " + ", ".join(
                    "%s %.3f×" % (w, q) + (" (%.2f× after 100)" % q100 if q100 else "") for q, w, q100 in over)
            plain = [c[0] for c in cases if c[1].endswith(" arap-plain-volume")]
            if plain:
                measured += "; the plain scheme's pairs (arap-plain-volume): at most %.3f×" % max(plain)
            if it != 3 and singles:  # (the first checkpoint is itself a solve from the initial guess)
                over_single = sorted((c for c in singles if c[0] > 1.1), key=first, reverse=True)
                measured += "; one solve of %d from the initial guess instead: %.2f–%.2f×%s" % (
                    it, min(singles, key=first)[0], max(singles, key=first)[0],
                    ", above 1.1: " + ", ".join("%s %.3f×" % (w, q) for q, w in over_single) if over_single else "")
            row("4", "edge error with the option ≤ 1.1× without it, after %d iterations" % it,
                "capsules, cactus, horse", measured, not over)
    times = []
    for m in meshes:
        for with_, without in pairs_protocol:
            a, b = find(by_mesh[m], with_), find(by_mesh[m], without)
            q = ratio(a and a.get("seconds_per_iteration"), b and b.get("seconds_per_iteration"))
            if q:
                times.append((q, "%s %s" % (format(by_mesh[m][0]["vertices"], ","), with_)))
    if times:
        worst = max(times)
        row("4, 5", "time per iteration with the option ≤ 1.3× without it", "capsules (protocol)",
            "%.2f–%.2f× (worst: %s)" % (min(times)[0], worst[0], worst[1]), worst[0] <= 1.3)
    per_bone = []
    for m in meshes:
        a, b = find(by_mesh[m], "skeleton-arap-two-bone-per-bone"), find(by_mesh[m], "skeleton-arap-two-bone")
        q = ratio(a and a.get("seconds_per_iteration"), b and b.get("seconds_per_iteration"))
        if q:
            per_bone.append((q, format(by_mesh[m][0]["vertices"], ",")))
    if per_bone:
        # Not bounded by the issue (its time bound is the global option's), but the user pays it.
        row("4", "per-bone: time per iteration vs the same skeleton without the option (no bound)",
            "two-bone capsules (protocol)", "%.2f–%.2f× (worst: %s vertices)" % (min(per_bone)[0], max(per_bone)[0], max(per_bone)[1]),
            "reported")
    for it, bound in ((3, 1e-3), (10, 1e-4)):
        worst = None
        for m in meshes:
            r = find(by_mesh[m], "skeleton-arap-two-bone-per-bone")
            a = r and after(r, it)
            if a and a.get("region_volume_errors"):
                w = max(a["region_volume_errors"])
                worst = w if worst is None else max(worst, w)
        if worst is not None:
            row("4", "per-bone: every region's volume error ≤ %g after %d iterations" % (bound, it),
                "two-bone capsules (protocol)", "%.1e" % worst, worst <= bound)
    if drags:
        finite = all(d["finite"] == d["drags"] for d in drags)
        vol = max(max(d.get("max_volume_error", 0), d.get("max_region_volume_error", 0)) for d in drags)
        row("4", "random drags (`--drags`): all finite, at the target volume",
            ", ".join(sorted({"%s %s" % (d["mesh"], d["method"]) for d in drags})),
            "%d drags each, %s finite, largest volume error %.1e" % (drags[0]["drags"], "all" if finite else "NOT all", vol),
            finite and vol <= 1e-10)

    # Issue 5's convergence targets (the table below has every line).
    half, third, unreached = [], [], []
    for r in convergence:
        q = r.get("iteration_ratio")
        if r["variant"] not in ("arap", SKELETON):
            continue
        if q is None:
            if r["plain"].get("iterations") is None and r["anderson"].get("iterations") is not None:
                q = r["anderson"]["iterations"] / r["cap"]  # an upper bound: plain did not get there
            else:
                if r["anderson"].get("iterations") is None:  # Anderson ended away from E*: a miss
                    unreached.append("%s %s (final energy %.6g vs %.6g)" % (
                        r["experiment"], r["variant"], r["anderson"]["final_energy"], r["converged_energy"]))
                continue
        half.append((q, "%s %s" % (r["experiment"], r["variant"])))
        if r["variant"] == "arap" and r["experiment"].startswith("capsule"):
            third.append((q, r["experiment"]))
    if half:
        over = sorted((c for c in half if c[0] > 0.5), reverse=True)
        row("5", "Anderson: ≤ 0.5× the plain scheme's iterations to 1e-6 of E* (ARAP, skeleton-ARAP)",
            "every model of the convergence table", "worst %.3f× (%s)" % max(half) +
            ("; above 0.5: " + ", ".join("%s %.3f×" % (w, q) for q, w in over) if over else "") +
            ("; Anderson not within %d iterations of E*: %s" % (convergence[0]["cap"], ", ".join(unreached))
             if unreached else ""), not over and not unreached)
    if third:
        row("5", "Anderson: ≤ 1/3 of the plain scheme's iterations, plain ARAP on the capsules", "capsules",
            "worst %.3f× (%s)" % max(third), max(third)[0] <= 1 / 3)

    met = sum(1 for r in rows if r[-1] == "met")
    bounded = sum(1 for r in rows if r[-1] != "reported")
    L = ["Each target of the issues that this run measures, with the figure and whether it is met (speed "
         "against CGAL and the absolute times: `docs/speed.md`). Ratios compare two variants of the same run. "
         "A \"<\" figure for the convergence means the plain scheme did not reach 1e-6 within the cap, so the "
         "ratio is an upper bound. Issue 4's edge-error ratios above 1.1 carry, in brackets, the same pair's ratio after "
         "100 iterations, where both shapes are close to converged: the constrained shape's own cost. The ratio "
         "climbs from about 1.04 after the first iterations toward that one, the sooner the faster the iteration "
         "converges (test Volume.EdgeErrorRatioClimbsTowardTheConvergedShapesOne), so where the converged ratio is "
         "above 1.1 a bound at 10 iterations is met by converging slowly: the row also gives the plain local-global "
         "scheme's pairs. (The checkpoints are 3 + 7 warm-started iterations, which continue Anderson's history "
         "(SolveOptions::warm_start) and so equal one solve of 10 iterations, what `deform -n 10` does; the row also "
         "gives that solve's ratios, a check.)", ""]
    L.append(md_table(["issue", "target", "where", "measured", ""], rows, ["---", "---", "---", "---", "---"]))
    L.append("")
    L.append("%d of %d targets met." % (met, bounded))
    L.append("")
    return L


def resolution_section(rows):
    """The cactus refined by midpoint subdivision (data/cactus_resolution.json): volume errors of ARAP
    and skeleton-ARAP, and their ratio, per model and checkpoint."""
    lines = ["The 620-vertex cactus refined by planar midpoint subdivision (each triangle split in 4: the same "
             "surface, volume, constraint boxes and skeleton; `data/cactus_resolution.json`), against the "
             "5,261-vertex cactus. Volume error of ARAP / skeleton-ARAP (two-way, defaults), and skeleton / ARAP.",
             ""]
    table = []
    for name, rs in group_by(rows, "experiment").items():
        a, sk = find(rs, "arap"), find(rs, SKELETON)
        if not a or not sk:
            continue
        cells = [name, format(a["vertices"], ",")]
        for it in (3, 10, 100):
            va, vs = err(a, it, "volume_error"), err(sk, it, "volume_error")
            cells.append("%s / %s (%s)" % (pct(va), pct(vs), ("%.2f×" % (vs / va)) if va else "–"))
        table.append(cells)
    lines.append(md_table(["model", "vertices", "3 it.", "10 it.", "100 it."], table,
                          ["---", "---:", "---", "---", "---"]))
    lines.append("")
    return lines


def summary_section(experiments):
    """One line per model: the three methods of the paper's Table 1."""
    L = ["Summary, the paper's three methods, after each model's `table_iterations` (data/experiments.json; the "
         "paper uses 100 for the cactus and 3 for the horse and its real-time claim at 5k vertices). *Bend*: the "
         "angle of the length-keeping bend that the handle translation corresponds to.", ""]
    header = ["model", "bend", "iterations", "LSE volume / edge", "ARAP volume / edge", "skeleton-ARAP volume / edge",
              "skeleton / ARAP volume", "skeleton time vs ARAP"]
    body = []
    for name, rows in group_by(experiments, "experiment").items():
        it = rows[0].get("table_iterations", 100)
        lse, arap, sk = find(rows, "lse"), find(rows, "arap"), find(rows, SKELETON)
        def ve(r, i):
            return "%s / %s" % (pct(err(r, i, "volume_error")), pct(err(r, i, "edge_error"))) if r else "—"
        bend = SPEC.get(name, {}).get("bend_degrees")
        body.append([name, "%g°" % bend if bend else "—", it, ve(lse, 0), ve(arap, it), ve(sk, it),
                     ratio_text(err(sk, it, "volume_error"), err(arap, it, "volume_error")) if sk and arap else "—",
                     "%+.0f%%" % (100 * (sk["time_per_iteration_vs_arap"] - 1)) if sk and sk.get("time_per_iteration_vs_arap") else "—"])
    L.append(md_table(header, body))
    L.append("")
    return L


def edge_share(rows):
    """Skeleton edges per surface edge (closed triangle mesh: 3F/2 edges)."""
    sk = find(rows, SKELETON)
    if not sk or not sk.get("skeleton_edges"):
        return 0
    return sk["skeleton_edges"] / (1.5 * sk["faces"])


def overall_notes(experiments, protocol, sweep):
    L = []
    models = group_by(experiments, "experiment")
    wins, losses = [], []
    for name, rows in models.items():
        it = rows[0].get("table_iterations", 100)
        arap, sk = find(rows, "arap"), find(rows, SKELETON)
        if not (arap and sk):
            continue
        a, s = err(arap, it, "volume_error"), err(sk, it, "volume_error")
        (wins if s < a else losses).append((name, it, s, a))
    if wins:
        L.append("- Two-way skeleton-ARAP loses less volume than plain ARAP after the model's table iterations on: " +
                 "; ".join("%s (%d it.: %s vs %s, %s)" % (n, i, pct(s), pct(a), ratio_text(s, a)) for n, i, s, a in wins) + ".")
    if losses:
        L.append("- **It does not beat plain ARAP** on: " +
                 "; ".join("%s (%d it.: %s vs %s)" % (n, i, pct(s), pct(a)) for n, i, s, a in losses) + ".")
    big, small = [], []
    for name, rows in models.items():
        arap, sk = find(rows, "arap"), find(rows, SKELETON)
        if arap and sk and err(arap, 100, "volume_error") and err(sk, 100, "volume_error") is not None:
            r = err(sk, 100, "volume_error") / err(arap, 100, "volume_error")
            (big if r <= 0.6 else small).append("%s %.2f×" % (name, r))
    if big:
        L.append("- A large gain (≤ 0.6× ARAP's volume error after 100 iterations): " + ", ".join(big) + ".")
    if small:
        L.append("- A small gain or none (> 0.6× after 100 iterations): " + ", ".join(small) + ".")
    fans = []
    for name, rows in models.items():
        sk = find(rows, SKELETON)
        if sk and sk.get("skeleton_points") and err(sk, 100, "skeleton_edge_error") is not None:
            fans.append("%s %.1f vertices per fan, skeleton edge error %s" % (
                name, sk["skeleton_edges"] / sk["skeleton_points"], pct(err(sk, 100, "skeleton_edge_error"))))
    if fans:
        nu0 = []  # the paper's fixed fans (skeleton-arap-nu0) against the default Poisson ratio
        for name, rows in models.items():
            sk, fixed = find(rows, SKELETON), find(rows, SKELETON + "-nu0")
            if sk and fixed and err(sk, 100, "volume_error") is not None and err(fixed, 100, "volume_error") is not None:
                nu0.append("%s %s → %s" % (name, pct(err(fixed, 100, "volume_error")), pct(err(sk, 100, "volume_error"))))
        L.append("- Cross sections after 100 iterations: " + "; ".join(fans) + ". With the paper's fixed fans "
                 "(`skeleton-arap-nu0`) the skeleton edges keep their lengths and the volume still goes: "
                 "[cactus_study.md](cactus_study.md) (per-slice volumes, `bench/volume_slices`) finds the 620-vertex "
                 "cactus's loss in the trunk, whose centre line gets about 3% shorter (the handle is translated "
                 "without rotation, which forces an S-shaped trunk shorter than at rest), and a length-keeping "
                 "energy cannot let the cross sections grow to make up for it. The default Poisson ratio 0.5 "
                 "scales each fan by its stretch along the skeleton to the power −0.5 (the fans grow: hence the "
                 "larger skeleton edge errors, measured against the rest lengths); volume error after 100 "
                 "iterations, fixed fans → default: " + ("; ".join(nu0) if nu0 else "n/a") + ".")
    knots = []  # the default knots against every skeleton point an unknown (skeleton-arap-all-points)
    for name, rows in models.items():
        sk, every, arap = find(rows, SKELETON), find(rows, SKELETON + "-all-points"), find(rows, "arap")
        if not (sk and every and arap and sk.get("skeleton_unknowns")):
            continue
        vols = "/".join("%s → %s" % (pct(err(every, k, "volume_error")), pct(err(sk, k, "volume_error")))
                        for k in (3, 10, 100) if err(sk, k, "volume_error") is not None)
        times = ""
        if sk.get("time_per_iteration_vs_arap") and every.get("time_per_iteration_vs_arap"):
            times = ", time %.2f× → %.2f× ARAP's" % (every["time_per_iteration_vs_arap"], sk["time_per_iteration_vs_arap"])
        knots.append("%s %d of %d points, factor %.3f× → %.3f× ARAP's%s, volume error after 3/10/100 %s" % (
            name, sk["skeleton_unknowns"], sk["skeleton_points"], every["factor_nonzeros"] / arap["factor_nonzeros"],
            sk["factor_nonzeros"] / arap["factor_nonzeros"], times, vols))
    if knots:
        L.append("- Axis knots (the default, beyond the paper): the global step solves for knots half a bone radius "
                 "apart and puts the other skeleton points on the lines between them. Every point an unknown "
                 "(`skeleton-arap-all-points`) → knots: " + "; ".join(knots) + ".")
    pairs = [("cactus", "cactus_5k"), ("cactus-bend90", "cactus_5k-bend90")]
    res = []
    for coarse, fine in pairs:
        if coarse in models and fine in models:
            rc = [find(models[coarse], m) for m in ("arap", SKELETON)]
            rf = [find(models[fine], m) for m in ("arap", SKELETON)]
            if all(rc) and all(rf):
                res.append("%s %s vs %s %s" % (
                    coarse, ratio_text(err(rc[1], 100, "volume_error"), err(rc[0], 100, "volume_error")),
                    fine, ratio_text(err(rf[1], 100, "volume_error"), err(rf[0], 100, "volume_error"))))
    if res:
        L.append("- Mesh resolution, the same bend on the 620- and the 5,261-vertex cactus (skeleton / ARAP volume "
                 "error after 100 iterations): " + "; ".join(res) + ". See *Mesh resolution* below: on the "
                 "midpoint-subdivided cactus the ratio falls because plain ARAP loses more on finer meshes (it "
                 "pinches the lower trunk), not because skeleton-ARAP gains.")
    by_mesh = group_by(protocol, "mesh")
    res = []
    for m in sorted(by_mesh, key=lambda m: by_mesh[m][0]["vertices"]):
        a, sk = find(by_mesh[m], "arap"), find(by_mesh[m], SKELETON)
        if a and sk and err(a, 100, "volume_error"):
            res.append("%s vertices %s" % (format(a["vertices"], ","), ratio_text(err(sk, 100, "volume_error"), err(a, 100, "volume_error"))))
    if res:
        L.append("- Resolution on the protocol's capsules (skeleton / ARAP volume error after 100 iterations): " +
                 ", ".join(res) + ".")
    early = []
    for name, rows in models.items():
        arap, sk = find(rows, "arap"), find(rows, SKELETON)
        if arap and sk and err(sk, 3, "volume_error") is not None and err(sk, 3, "volume_error") > err(arap, 3, "volume_error"):
            early.append("%s (%s vs %s)" % (name, pct(err(sk, 3, "volume_error")), pct(err(arap, 3, "volume_error"))))
    if early:
        L.append("- After only 3 iterations the two-way skeleton is *worse* than ARAP on: " + ", ".join(early) +
                 ". Both start from the same initial guess (L x = L p with all rotations = I, whose cross sections "
                 "are sheared and shrunken). The Poisson ratio's fan scales are set from the first iteration on, "
                 "from that guess's skeleton; set from the fourth instead (the default until session 14), the horse "
                 "lost 0.31% after 3 iterations, but the capsule bend 12.9% instead of 3.4% (docs/methods.md, Poisson's "
                 "ratio). This matters for the paper's horse figure and the real-time claim, which use 3 iterations.")
    def overheads(field):  # "model +x%, ..." of skeleton-ARAP's time ratio to ARAP in `field`, or None
        pairs = [(n, find(r, SKELETON)[field]) for n, r in models.items() if find(r, SKELETON) and find(r, SKELETON).get(field)]
        return ", ".join("%s %+.0f%%" % (n, 100 * (x - 1)) for n, x in pairs) if pairs else None

    ovh = overheads("time_per_iteration_vs_arap")
    if ovh:
        L.append("- Time per iteration of skeleton-ARAP vs ARAP (fastest iteration, same run): " + ovh +
                 ". The paper reports about +3%. The extra work is the skeleton edges in the local step and the "
                 "right-hand side, and the extra fill of the factor; skeleton edges per surface edge: " +
                 ", ".join("%s %.0f%%" % (n, 100 * edge_share(r)) for n, r in models.items() if edge_share(r)) + ".")
    med = overheads("median_time_per_iteration_vs_arap")
    if med:
        L.append("- The same from the medians of the same timed iterations (`median_time_per_iteration_vs_arap`): " + med +
                 ". The two statistics disagree by several percentage points on some models (on the 4,034-vertex "
                 "capsule, pinned to one core, two runs in session 38: +16% from the fastest iterations, +8% and "
                 "+10% from the medians), so neither is the overhead to a percent.")
    same, differ = [], []
    for name, rows in models.items():
        arap, one = find(rows, "arap"), find(rows, "skeleton-arap-one-way")
        if not (arap and one):
            continue
        its = [k for k in arap.get("after", {})]
        d = max(abs(err(one, int(k), "volume_error") - err(arap, int(k), "volume_error")) for k in its)
        (same if d < 1e-9 else differ).append(name)
    if same:
        L.append("- The one-way coupling (the paper's equation (5) as written) gives plain ARAP's figures to the "
                 "digit on %s: the skeleton rows are met by the skeleton points alone, the surface does not see "
                 "them. The gains above are the two-way coupling's." % ("every model" if not differ else ", ".join(same)))
    if differ:
        L.append("- The one-way coupling differs from plain ARAP on: %s (unexpected)." % ", ".join(differ))
    worst_vol, edge_cost = 0.0, []
    for name, rows in models.items():
        arap, av = find(rows, "arap"), find(rows, "arap+volume")
        if not (arap and av):
            continue
        for k in av.get("after", {}):
            worst_vol = max(worst_vol, err(av, int(k), "volume_error"))
        edge_cost.append("%s %s vs %s" % (name, pct(err(av, 100, "edge_error")), pct(err(arap, 100, "edge_error"))))
    if edge_cost:
        L.append("- `--volume global` (beyond the paper) holds the volume on every model (largest volume error "
                 "%.1e) at an edge error after 100 iterations of %s (with vs without)." % (worst_vol, "; ".join(edge_cost)))
    if sweep:
        met, missed = [], []
        for name, rows in group_by(sweep, "experiment").items():
            arap = find(rows, "arap")
            if not arap:
                continue
            ok = [r["variant"] for r in rows if r["method"] == "skeleton-arap" and
                  err(r, 100, "volume_error") <= 0.6 * err(arap, 100, "volume_error") and
                  err(r, 10, "volume_error") < err(arap, 10, "volume_error")]
            (met if ok else missed).append("%s (%s)" % (name, ", ".join(ok)) if ok else name)
        if met:
            L.append("- Sweep, the issue's target (≤ 0.6× ARAP's volume error at 100 iterations, below ARAP at 10) "
                     "is met on: " + "; ".join(met) + ".")
        if missed:
            L.append("- **Sweep: no single-factor change meets the target on: " + ", ".join(missed) + ".**")
    return L


if __name__ == "__main__":
    main()
