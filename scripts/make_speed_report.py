#!/usr/bin/env python3
"""Writes docs/speed.md and docs/figures/speed.png from the JSON lines of
bench/skelarap_bench and bench/cgal_bench (run by scripts/make_speed_report.sh).

    make_speed_report.py --skelarap S.jsonl --cgal C.jsonl [--convergence V.jsonl]
                         [--machine M.json] [--commands C.txt]
                         -o docs/speed.md [--figure docs/figures/speed.png]

The plot uses matplotlib when it is importable, else gnuplot, else it is skipped with a
warning. Every figure in the output comes from the input files, and the notes only
compare those numbers, so they stay true when the numbers change.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from bench_lines import read_lines  # scripts/bench_lines.py

# The targets of issue 5 ("speed to the limit").
TARGETS = {
    "ms_per_iteration": {70802: 4.0, 4034: 0.2},
    "setup_seconds": {70802: 0.3},
    "speedup_vs_cgal": {70802: 15.0, 4034: 10.0},
    "peak_rss_mb": 300.0,
}
LARGEST = 70802


def ms(seconds, digits=3):
    return "—" if seconds is None else "%.*f" % (digits, 1e3 * seconds)


def sec(seconds, digits=3):
    return "—" if seconds is None else "%.*f" % (digits, seconds)


def pct(x, digits=2):
    return "—" if x is None else "%.*f%%" % (digits, 100 * x)


def num(x, digits=1):
    return "—" if x is None else "%.*f" % (digits, x)


def thousands(n):
    return "{:,}".format(n)


def err(after, it, key):
    a = (after or {}).get(str(it))
    return None if a is None else a.get(key)


def verdict(ok):
    return "met" if ok else "**not met**"


def plot_matplotlib(path, series, targets):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5), dpi=110)
    for s in series:
        xs, ys = zip(*s["points"])
        ax.plot(xs, ys, s.get("style", "o-"), label=s["label"], color=s.get("color"), linewidth=s.get("width", 1.6),
                markersize=s.get("size", 5), alpha=s.get("alpha", 1.0))
    for t in targets:
        ax.plot([t["x"]], [t["y"]], t["marker"], color=t["color"], markersize=11, markeredgewidth=1.8,
                markerfacecolor=t.get("face", t["color"]), label=t["label"], linestyle="none")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("vertices")
    ax.set_ylabel("time per iteration (ms)")
    ax.set_title("Capsule bend (PROTOCOL.md): ARAP time per iteration")
    ax.grid(True, which="both", alpha=0.3)
    # One legend entry per label (the target markers repeat theirs).
    handles, labels = ax.get_legend_handles_labels()
    seen = {}
    for h, l in zip(handles, labels):
        seen.setdefault(l, h)
    ax.legend(seen.values(), seen.keys(), fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_gnuplot(path, series, targets):
    gnuplot = shutil.which("gnuplot")
    if not gnuplot:
        return False
    with tempfile.TemporaryDirectory() as tmp:
        plots = []
        for i, s in enumerate(series):
            f = os.path.join(tmp, "s%d.dat" % i)
            with open(f, "w") as out:
                out.writelines("%g %g\n" % p for p in s["points"])
            plots.append("'%s' with linespoints title '%s'" % (f, s["label"]))
        for i, t in enumerate(targets):
            f = os.path.join(tmp, "t%d.dat" % i)
            with open(f, "w") as out:
                out.write("%g %g\n" % (t["x"], t["y"]))
            plots.append("'%s' with points pt 3 ps 2 title '%s'" % (f, t["label"]))
        script = "\n".join([
            "set terminal pngcairo size 770,550",
            "set output '%s'" % path,
            "set logscale xy", "set grid", "set key top left",
            "set xlabel 'vertices'", "set ylabel 'time per iteration (ms)'",
            "set title 'Capsule bend (PROTOCOL.md): ARAP time per iteration'",
            "plot " + ", ".join(plots), ""])
        subprocess.run([gnuplot], input=script, text=True, check=True)
    return True


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skelarap", required=True, help="skelarap_bench --methods arap arap-plain skeleton-arap arap-volume")
    ap.add_argument("--cgal", required=True, help="cgal_bench")
    ap.add_argument("--memory", help="skelarap_bench --methods arap: the peak memory of a process running ARAP alone")
    ap.add_argument("--convergence", help="cgal_bench with long --checkpoints on one capsule")
    ap.add_argument("--anchors-check", help="cgal_bench --cgal-anchors control (the other mapping), to compare")
    ap.add_argument("--machine")
    ap.add_argument("--commands")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--figure", help="PNG to write (its path in the markdown is relative to the output)")
    a = ap.parse_args()

    own = read_lines(a.skelarap)
    cgal_rows = read_lines(a.cgal)
    compare = {r["vertices"]: r for r in cgal_rows if r.get("compare") == "arap/cgal-arap"}
    if not compare:
        sys.exit("make_speed_report.py: %s has no comparison lines" % a.cgal)
    by_method = {}
    for r in own:
        if "method" in r and "vertices" in r:
            by_method.setdefault(r["method"], {})[r["vertices"]] = r
    sizes = sorted(compare)
    machine = json.load(open(a.machine)) if a.machine else {}
    commands = open(a.commands).read().strip().splitlines() if a.commands else []
    anchors = next(iter(compare.values())).get("cgal_anchors", "outside-roi")
    rounds = next(iter(compare.values())).get("timing_rounds")

    def own_field(method, n, key):
        return by_method.get(method, {}).get(n, {}).get(key)

    # The memory target is for a process running ARAP: the bench's main run keeps every
    # variant's deformer alive for its interleaved timing rounds, so it is measured apart.
    memory_rows = read_lines(a.memory) if a.memory else [r for m in by_method.values() for r in m.values()]
    peak_own = [r.get("peak_rss_mb") for r in memory_rows if r.get("peak_rss_mb") is not None]
    peak_own_max = max(peak_own) if peak_own else None

    L = []
    L.append("# Speed: skelarap against CGAL's Surface_mesh_deformation")
    L.append("")
    L.append("Generated by `scripts/make_speed_report.sh` (do not edit by hand: rerun it; the figure "
             "`figures/speed.png` comes from the same run). The benchmark is the capsule bend of "
             "`../shared/bench/PROTOCOL.md` (anchors z ≤ 0, handles z ≥ 8 translated by (5, 0, −3)). "
             "skelarap's ARAP and CGAL's `Surface_mesh_deformation<…, CGAL::ORIGINAL_ARAP>` (CGAL's default "
             "solver: Eigen SparseLU with COLAMD ordering; Eigen polar closest rotations) run in the same "
             "process, `bench/cgal_bench`, one capsule after the other, alternating between the two methods, "
             "so that the ratios hold on a noisy, shared machine.")
    L.append("")
    L.append("## Machine and run")
    L.append("")
    for key, label in [("date", "date (UTC)"), ("cpu", "CPU"), ("nproc", "nproc"), ("threads", "threads"),
                       ("load", "load average"), ("compiler", "compiler"), ("build_type", "build"),
                       ("cgal", "CGAL"), ("commit", "source")]:
        if key in machine:
            L.append("- %s: %s" % (label, machine[key]))
    solver = own_field("arap", sizes[0], "solver") or next((r.get("solver") for r in cgal_rows if r.get("method") == "arap"), None)
    if solver:
        L.append("- skelarap's sparse solver: %s" % solver)
    L.append("")
    L.append("How it is timed. *ms / iteration* (one local + one global step) is the median over %s timing "
             "rounds of warm-started iterations, the two methods alternating round by round with the same "
             "iteration count (at least 10, more on small meshes so that a round lasts about 50 ms). *Setup* is "
             "the median of 3 alternating setups from the rest mesh and the constraint set to ready-to-iterate "
             "(skelarap: `Deformer` + `set_constraints`; CGAL: constructor (weights) + region of interest + "
             "control vertices + targets + `preprocess()` (Laplacian, factorization); converting the mesh to a "
             "`CGAL::Surface_mesh` is not counted). The errors are measured with skelarap's own metrics "
             "(`include/skelarap/metrics.h`) on both results. *Peak memory* is the peak resident set of "
             "a `skelarap_bench --methods arap` run (ARAP alone, every capsule up to the largest); *+RSS* is the resident memory that one method's setup and first solve added inside "
             "`cgal_bench`." % (rounds if rounds else "several"))
    L.append("")

    # --- targets ---
    L.append("## Targets (issue 5)")
    L.append("")
    L.append("| target | measured | |")
    L.append("|---|---|---|")
    checks = []
    for n, t in sorted(TARGETS["ms_per_iteration"].items(), reverse=True):
        if n in compare:
            v = 1e3 * compare[n]["skelarap_seconds_per_iteration"]
            checks.append(("ARAP ≤ %g ms / iteration at %s vertices" % (t, thousands(n)), "%.3f ms" % v, v <= t))
    for n, t in TARGETS["setup_seconds"].items():
        if n in compare:
            v = compare[n]["skelarap_setup_seconds"]
            checks.append(("setup ≤ %g s at %s vertices" % (t, thousands(n)), "%.3f s" % v, v <= t))
    for n, t in sorted(TARGETS["speedup_vs_cgal"].items(), reverse=True):
        if n in compare:
            v = compare[n]["speedup"]
            checks.append(("≥ %g× faster per iteration than CGAL at %s vertices" % (t, thousands(n)), "%.2f×" % v, v >= t))
    if peak_own_max is not None:
        checks.append(("peak memory ≤ %g MB (a process running ARAP on every capsule: `skelarap_bench --methods arap`)" % TARGETS["peak_rss_mb"],
                       "%.0f MB" % peak_own_max, peak_own_max <= TARGETS["peak_rss_mb"]))
    for label, value, ok in checks:
        L.append("| %s | %s | %s |" % (label, value, verdict(ok)))
    L.append("")
    met = sum(1 for c in checks if c[2])
    L.append("%d of %d targets met." % (met, len(checks)))
    L.append("")

    # --- main table ---
    L.append("## skelarap ARAP vs CGAL ARAP, same run")
    L.append("")
    L.append("| vertices | skelarap ms / it. | CGAL ms / it. | CGAL / skelarap | skelarap setup (s) | CGAL setup (s) "
             "| CGAL / skelarap setup | skelarap +RSS (MB) | CGAL +RSS (MB) | cgal_bench peak (MB) |")
    L.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in sizes:
        c = compare[n]
        L.append("| %s | %s | %s | %.2f× | %s | %s | %.2f× | %s | %s | %s |" % (
            thousands(n), ms(c["skelarap_seconds_per_iteration"]), ms(c["cgal_seconds_per_iteration"]), c["speedup"],
            sec(c["skelarap_setup_seconds"]), sec(c["cgal_setup_seconds"]), c.get("setup_speedup", 0),
            num(c.get("skelarap_rss_growth_mb")), num(c.get("cgal_rss_growth_mb")), num(c.get("peak_rss_mb"), 0)))
    L.append("")
    L.append("Fastest round instead of the median (ms / iteration, skelarap / CGAL): " + "; ".join(
        "%s: %s / %s" % (thousands(n), ms(compare[n].get("skelarap_min_seconds_per_iteration")),
                         ms(compare[n].get("cgal_min_seconds_per_iteration"))) for n in sizes) + ".")
    L.append("")

    # --- skelarap_bench's methods ---
    L.append("## skelarap's methods (skelarap_bench, a separate run)")
    L.append("")
    L.append("The protocol bench's own figures: *ms / it.* is the median of its timing rounds (warm-started solves "
             "of 10 iterations, interleaved over the variants), setup once, peak memory of the process so far (it "
             "keeps every variant's deformer alive for the rounds). `arap` runs the default Anderson-accelerated iteration (rejected steps cost an extra local step "
             "each), `arap-plain` the plain local-global scheme (what the CGAL comparison above runs).")
    L.append("")
    methods = [m for m in ("arap", "arap-plain", "skeleton-arap", "arap-volume") if m in by_method]
    head = "| vertices | " + " | ".join("%s ms / it. | %s setup (s)" % (m, m) for m in methods) + " | peak (MB) |"
    L.append(head)
    L.append("|---:|" + "---:|---:|" * len(methods) + "---:|")
    for n in sorted({n for m in methods for n in by_method[m]}):
        cells = []
        for m in methods:
            cells += [ms(own_field(m, n, "seconds_per_iteration")), sec(own_field(m, n, "setup_seconds"))]
        peaks = [own_field(m, n, "peak_rss_mb") for m in methods if own_field(m, n, "peak_rss_mb") is not None]
        L.append("| %s | %s | %s |" % (thousands(n), " | ".join(cells), num(max(peaks) if peaks else None, 0)))
    L.append("")

    # --- errors ---
    L.append("## Errors of the two ARAPs")
    L.append("")
    L.append("| vertices | iterations | skelarap volume err. | CGAL volume err. | skelarap edge err. | CGAL edge err. "
             "| skelarap handle err. | CGAL handle err. |")
    L.append("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in sizes:
        c = compare[n]
        for it in sorted(c["skelarap_after"], key=int):
            sa, ca = c["skelarap_after"], c["cgal_after"]
            L.append("| %s | %s | %s | %s | %s | %s | %.1e | %.1e |" % (
                thousands(n), it, pct(err(sa, it, "volume_error")), pct(err(ca, it, "volume_error")),
                pct(err(sa, it, "edge_error")), pct(err(ca, it, "edge_error")),
                err(sa, it, "handle_error") or 0, err(ca, it, "handle_error") or 0))
    L.append("")
    L.append("Both minimize the same energy (cotangent weights (cot α + cot β)/2, hard constraints, the rotated "
             "right-hand side of Sorkine & Alexa) and start the same way: skelarap's default initial guess is the "
             "classical solve L x = δ with R = I, which is CGAL's first global step; then both run the plain "
             "local-global iteration (skelarap with `anderson_window = 0` here). skelarap counts that start "
             "apart from its n iterations, so after n iterations it has had one rotation update more than CGAL.")
    conv = [r for r in read_lines(a.convergence) if r.get("compare") == "arap/cgal-arap"]
    if conv:
        c = conv[0]
        its = sorted(c["skelarap_after"], key=int)
        L.append("")
        L.append("Longer runs on %s vertices (volume error, edge error; skelarap / CGAL): %s." % (
            thousands(c["vertices"]), "; ".join(
                "%s it.: %s / %s, %s / %s" % (it, pct(err(c["skelarap_after"], it, "volume_error"), 3),
                                               pct(err(c["cgal_after"], it, "volume_error"), 3),
                                               pct(err(c["skelarap_after"], it, "edge_error"), 3),
                                               pct(err(c["cgal_after"], it, "edge_error"), 3)) for it in its)))
        last = its[-1]
        dv = abs(err(c["skelarap_after"], last, "volume_error") - err(c["cgal_after"], last, "volume_error"))
        de = abs(err(c["skelarap_after"], last, "edge_error") - err(c["cgal_after"], last, "edge_error"))
        first = its[0]
        dv0 = abs(err(c["skelarap_after"], first, "volume_error") - err(c["cgal_after"], first, "volume_error"))
        L.append("After %s iterations the two volume errors differ by %.4f percentage points and the edge errors by "
                 "%.4f (after %s: %.2f points)%s." % (
                     last, 100 * dv, 100 * de, first, 100 * dv0,
                     ": both converge to the same deformation" if dv < 1e-3 and de < 1e-3 else
                     ": they have not met yet"))
    L.append("")

    # --- notes ---
    L.append("## What the numbers show")
    L.append("")
    sp = [(n, compare[n]["speedup"]) for n in sizes]
    L.append("- Per iteration skelarap's ARAP is %s CGAL's, from %.2f× (%s vertices) to %.2f× (%s vertices) in this run." % (
        "faster than" if all(s > 1 for _, s in sp) else "not everywhere faster than",
        min(s for _, s in sp), thousands(min(sp, key=lambda x: x[1])[0]),
        max(s for _, s in sp), thousands(max(sp, key=lambda x: x[1])[0])))
    ss = [(n, compare[n].get("setup_speedup", 0)) for n in sizes]
    slower = [thousands(n) for n, s in ss if s < 1]
    if slower:
        L.append("- Setup: skelarap's is slower than CGAL's on %s vertices (CGAL / skelarap setup %s)." % (
            ", ".join(slower), ", ".join("%.2f×" % s for _, s in ss)))
    else:
        L.append("- Setup: skelarap's is faster than CGAL's on every capsule (%s)." % ", ".join("%.2f×" % s for _, s in ss))
    if LARGEST in compare:
        c = compare[LARGEST]
        L.append("- At %s vertices skelarap needs %.1f ms per iteration and %.2f s of setup, %.1f× and %.1f× the "
                 "targets (%g ms, %g s)." % (
                     thousands(LARGEST), 1e3 * c["skelarap_seconds_per_iteration"], c["skelarap_setup_seconds"],
                     1e3 * c["skelarap_seconds_per_iteration"] / TARGETS["ms_per_iteration"][LARGEST],
                     c["skelarap_setup_seconds"] / TARGETS["setup_seconds"][LARGEST],
                     TARGETS["ms_per_iteration"][LARGEST], TARGETS["setup_seconds"][LARGEST]))
    if conv:
        c = conv[0]
        its = sorted(c["skelarap_after"], key=int)
        if len(its) > 1:
            last, first = its[-1], its[0]
            ds = abs(err(c["skelarap_after"], first, "volume_error") - err(c["skelarap_after"], last, "volume_error"))
            dc = abs(err(c["cgal_after"], first, "volume_error") - err(c["cgal_after"], last, "volume_error"))
            L.append("- Convergence (%s vertices): after %s iterations skelarap's volume error is %.2f percentage points "
                     "from its value after %s, CGAL's %.2f points from its own. %s" % (
                         thousands(c["vertices"]), first, 100 * ds, last, 100 * dc,
                         "Per iteration skelarap is nearer the converged shape, so to the same accuracy the ratio "
                         "of times is larger than the per-iteration ratio." if ds < dc else
                         "Per iteration CGAL is nearer the converged shape, so to the same accuracy the ratio of "
                         "times is smaller than the per-iteration ratio."))
    check = {r["vertices"]: r for r in read_lines(a.anchors_check) if r.get("compare") == "arap/cgal-arap"}
    other = "control" if anchors == "outside-roi" else "outside-roi"
    how = {"outside-roi": "the anchors are left out of CGAL's region of interest, CGAL's documented way of fixing "
                          "vertices (the ones next to the region become fixed rows of its system, the others are not touched)",
           "control": "every vertex is in the region of interest and the anchors are control vertices kept at their "
                      "rest positions (a slightly larger system)"}
    line = "- CGAL's anchors (`--cgal-anchors %s`): %s." % (anchors, how.get(anchors, anchors))
    common = [n for n in sizes if n in check and check[n].get("cgal_anchors") == other]
    if common:
        worst = max(abs(err(compare[n]["cgal_after"], it, key) - err(check[n]["cgal_after"], it, key))
                    for n in common for it in compare[n]["cgal_after"] for key in ("volume_error", "edge_error"))
        line += (" The other mapping (`--cgal-anchors %s`: %s) gives errors within %.1e of these on %s vertices, "
                 "CGAL ms / iteration there (a separate, shorter run) %s." % (other, how[other], worst, ", ".join(thousands(n) for n in common),
                                              ", ".join("%s vs %s" % (ms(check[n]["cgal_seconds_per_iteration"]),
                                                                      ms(compare[n]["cgal_seconds_per_iteration"]))
                                                        for n in common)))
    L.append(line)
    two_part = [n for n in sizes if own_field("arap-plain", n, "solve_parts") == 2]
    serial = [n for n in sizes if own_field("arap-plain", n, "solve_parts") == 1]
    solves = "CGAL's global step is a sequential sparse back-substitution (3 right-hand sides)"
    if two_part:
        solves += ("; skelarap's runs its triangular solves in two parts of the elimination tree on two threads, then "
                   "the separator, on %s vertices (`solve_parts` of the protocol bench's `arap-plain` lines)%s" % (
                       ", ".join(thousands(n) for n in two_part),
                       ", serially on %s (a factor too small to pay for the threads)" % ", ".join(thousands(n) for n in serial)
                       if serial else ""))
    L.append("- Threads: skelarap's local step runs on every core (oneTBB), CGAL's is sequential. " + solves + ".")
    L.append("")

    if a.figure:
        rel = os.path.relpath(a.figure, os.path.dirname(os.path.abspath(a.output)) or ".")
        series = [
            {"label": "skelarap ARAP (cgal_bench, median)", "points": [(n, 1e3 * compare[n]["skelarap_seconds_per_iteration"]) for n in sizes],
             "style": "o-", "color": "tab:blue", "width": 2.2},
            {"label": "CGAL ORIGINAL_ARAP (cgal_bench, median)", "points": [(n, 1e3 * compare[n]["cgal_seconds_per_iteration"]) for n in sizes],
             "style": "s-", "color": "tab:orange", "width": 2.2},
        ]
        extra = {"skeleton-arap": "tab:green", "arap-volume": "tab:purple"}
        for m, color in extra.items():
            pts = sorted((n, 1e3 * r["seconds_per_iteration"]) for n, r in by_method.get(m, {}).items() if r.get("seconds_per_iteration"))
            if pts:
                series.append({"label": "skelarap %s (skelarap_bench, median round)" % m, "points": pts, "style": ".--",
                               "color": color, "width": 1.0, "alpha": 0.8})
        targets = [{"label": "target (ms / iteration)", "x": n, "y": t, "marker": "*", "color": "tab:red"}
                   for n, t in TARGETS["ms_per_iteration"].items()]
        targets += [{"label": "target: CGAL / %g×" % t, "x": n, "y": 1e3 * compare[n]["cgal_seconds_per_iteration"] / t,
                     "marker": "v", "color": "tab:red", "face": "none"}
                    for n, t in TARGETS["speedup_vs_cgal"].items() if n in compare]
        os.makedirs(os.path.dirname(os.path.abspath(a.figure)), exist_ok=True)
        made = False
        try:
            plot_matplotlib(a.figure, series, targets)
            made = True
        except ImportError:
            made = plot_gnuplot(a.figure, series, targets)
        if made:
            L.insert(L.index("## skelarap ARAP vs CGAL ARAP, same run") + 2,
                     "![time per iteration against vertex count, log-log](%s)\n" % rel)
        else:
            print("make_speed_report.py: neither matplotlib nor gnuplot: no figure (apt-get install python3-matplotlib)",
                  file=sys.stderr)

    if commands:
        L.append("## Commands")
        L.append("")
        L.append("```")
        L.extend(commands)
        L.append("```")
        L.append("")

    with open(a.output, "w") as f:
        f.write("\n".join(L))


if __name__ == "__main__":
    main()
