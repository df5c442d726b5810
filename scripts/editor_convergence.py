"""Iterations the editor needs to settle once the handle stops, with Anderson's history
continued across its steps (SolveOptions::warm_start) and restarted at every step.

    PYTHONPATH=build/python /usr/bin/python3 scripts/editor_convergence.py [SHARED_DIR]

The editor (apps/viewer/live_deformer.cpp) solves in steps of 2 warm-started
iterations toward the same targets. Each step here continues the last one (the same
targets, the U it returned); for the restarted runs one free vertex of U is moved by one
ulp before each step, which makes the warm start another one (as before session 34,
when every step restarted the history). Prints, per model and method, the iterations
after which the energy stays within 1e-4 and 1e-6 of the lowest energy either run
reached in 1,200 iterations ("-": not within 1200; skeleton-ARAP's fan scales move the
energy by more than 1e-6 as they are refreshed).
"""
import sys
from pathlib import Path

import numpy as np
import skelarap as sk

root = Path(__file__).resolve().parent.parent
shared = Path(sys.argv[1]) if len(sys.argv) > 1 else root.parent / "shared"
MODELS = [
    ("capsule_4034", shared / "bench/meshes/capsule_4034.off", shared / "bench/capsule_bend.constraints.json",
     shared / "bench/capsule.skeleton.json"),
    ("cactus", shared / "meshes/cactus.off", root / "data/cactus.constraints.json", root / "data/cactus.skeleton.json"),
    ("horse", shared / "meshes/horse_tri.off", root / "data/horse.constraints.json", root / "data/horse.skeleton.json"),
]
ITERATIONS, STEP = 1200, 2


def energies(mesh, constraints, method, edges, restart):
    d = sk.Deformer(mesh, edges if method == "skeleton-arap" else None, method=method)
    d.set_constraints(constraints.vertices)
    U, report = d.solve(constraints.targets, None, iterations=STEP)
    e = list(report.energy[:-1])
    free = np.setdiff1d(np.arange(mesh.vertex_count), constraints.vertices)[0]
    while len(e) < ITERATIONS:
        if restart:
            U = U.copy()
            U[free, 0] = np.nextafter(U[free, 0], np.inf)
        U, report = d.solve(constraints.targets, U, iterations=STEP)
        assert report.continued_history != restart
        e += list(report.energy[:-1])
    return np.array(e)


def settled_after(e, best, relative):
    within = np.abs(e - best) <= relative * best
    if not within[-1]:
        return "-"
    outside = np.flatnonzero(~within)
    return str(outside[-1] + 1 if outside.size else 0)


print("| model | method | to 1e-4: restarted → continued | to 1e-6: restarted → continued |")
print("|---|---|---|---|")
for name, mesh_file, constraints_file, skeleton_file in MODELS:
    mesh = sk.read_mesh(mesh_file).mesh
    constraints = sk.read_constraints(constraints_file).resolve(mesh)
    edges = sk.correlate_skeleton(mesh, sk.read_skeleton(skeleton_file))
    for method in ("arap", "skeleton-arap"):
        restarted = energies(mesh, constraints, method, edges, True)
        continued = energies(mesh, constraints, method, edges, False)
        best = min(restarted.min(), continued.min())
        cells = ["%s → %s" % (settled_after(restarted, best, r), settled_after(continued, best, r)) for r in (1e-4, 1e-6)]
        print("| %s | %s | %s | %s |" % (name, method, cells[0], cells[1]), flush=True)
