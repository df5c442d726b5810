"""Iterations to converge under a volume constraint, with the direction refreshed every
10th step (the default), the same with --volume-lag, and refreshed at every step.

    PYTHONPATH=build/python /usr/bin/python3 scripts/volume_convergence.py global|per-bone [SHARED_DIR]

Anderson (window 4). For each model and volume scale: the reference energy E* is that
of 3,000 iterations with a refresh at every step; each variant runs 1,500 iterations and
the row gives the first iteration whose energy is within 1e-6 (relative) of E* ("-": none
within 1,500), then the edge error after 10 iterations, the figure an editor sees.
global: ARAP; per-bone: skeleton-ARAP with each model's skeleton (the capsules' axis split
into two bones at z = 3). About 10 minutes per constraint on one core.
"""
import sys
from pathlib import Path

import numpy as np
import skelarap as sk

root = Path(__file__).resolve().parent.parent
volume = sys.argv[1] if len(sys.argv) > 1 else "global"
shared = Path(sys.argv[2]) if len(sys.argv) > 2 else root.parent / "shared"
TWO_BONES = sk.parse_skeleton('{"joints":[[0,0,0],[0,0,3],[0,0,8]],"bones":[[0,1],[1,2]]}')
MODELS = [
    ("cactus", shared / "meshes/cactus.off", root / "data/cactus.constraints.json", root / "data/cactus.skeleton.json"),
    ("horse", shared / "meshes/horse_tri.off", root / "data/horse.constraints.json", root / "data/horse.skeleton.json"),
    ("capsule_1794", shared / "bench/meshes/capsule_1794.off", shared / "bench/capsule_bend.constraints.json", TWO_BONES),
    ("capsule_4034", shared / "bench/meshes/capsule_4034.off", shared / "bench/capsule_bend.constraints.json", TWO_BONES),
]
SCALES = [1.0, 1.2] if volume == "per-bone" else [1.0, 1.5]
VARIANTS = [("default", 10, False), ("--volume-lag", 10, True), ("refresh every step", 1, False)]


def solve(mesh_file, constraints, skeleton, scale, refresh, lag, iterations):
    options = dict(method="skeleton-arap", skeleton=skeleton) if volume == "per-bone" else dict(method="arap")
    d = sk.Deformer(mesh_file.mesh, volume=volume, volume_scale=scale, volume_refresh=refresh, volume_lag=lag, **options)
    d.set_constraints(constraints.vertices)
    energy = []
    U, _ = d.solve(constraints.targets, iterations=iterations, anderson=4, progress=lambda i, e: energy.append(e))
    return np.array(energy), U


print(f"volume={volume}: iterations to 1e-6 of E* / edge error after 10 iterations")
print("| model, volume scale | " + " | ".join(name for name, _, _ in VARIANTS) + " |")
for name, mesh_path, constraints_path, skeleton in MODELS:
    mesh_file = sk.read_mesh(str(mesh_path))
    constraints = sk.read_constraints(str(constraints_path)).resolve(mesh_file)
    meter = sk.DeformationMeter(mesh_file.mesh)
    n = mesh_file.mesh.V.shape[0]
    skeleton = skeleton if isinstance(skeleton, sk.Skeleton) else str(skeleton)
    for scale in SCALES:
        reference, _ = solve(mesh_file, constraints, skeleton, scale, 1, False, 3000)
        best = reference[-1]
        cells = []
        for _, refresh, lag in VARIANTS:
            energy, _ = solve(mesh_file, constraints, skeleton, scale, refresh, lag, 1500)
            within = np.nonzero(np.abs(energy - best) <= 1e-6 * best)[0]
            _, U10 = solve(mesh_file, constraints, skeleton, scale, refresh, lag, 10)
            edge = meter.measure(U10[:n]).edge_error
            cells.append(f"{within[0] + 1 if len(within) else '-'} / {100 * edge:.2f}%")
        print(f"| {name}, {scale:g} | " + " | ".join(cells) + " |", flush=True)
