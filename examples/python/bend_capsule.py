"""Bend the built-in capsule with ARAP and skeleton-ARAP, then drag the handle
interactively the way an editor does: one Deformer, warm-started frames.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/bend_capsule.py [OUT_DIR]

Writes OUT_DIR/arap.obj and OUT_DIR/skeleton-arap.obj (default: out/python, beside
out/demo of scripts/demo.sh)
and prints each method's report figures and the frames' times.
"""
import sys
from pathlib import Path

import numpy as np
import skelarap as sk

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/python")
out.mkdir(parents=True, exist_ok=True)
capsule = sk.make_capsule()            # radius 1, z from -1 to 9, 2,530 vertices
skeleton = sk.capsule_skeleton()       # the axis from (0,0,0) to (0,0,8)
bend = sk.parse_constraints("""{ "groups": [
  { "name": "base", "select": { "box": { "min": [-2, -2, -2], "max": [2, 2, 0] } } },
  { "name": "top",  "select": { "box": { "min": [-2, -2, 8], "max": [2, 2, 10] } }, "translate": [5, 0, -3] } ] }""")

# One call per deformation, as `skelarap deform` runs it.
for method in ("arap", "skeleton-arap"):
    result = sk.deform(capsule, bend, method=method, skeleton=skeleton if method == "skeleton-arap" else None,
                       iterations=10)
    sk.write_mesh(out / f"{method}.obj", sk.Mesh(result.U, capsule.F))
    r = result.report()
    print(f"{method:14s} volume error {r['volume_error']:.4f}  edge error {r['edge_error']:.4f}  "
          f"{1e3 * r['seconds_per_iteration']:.3f} ms/iteration")

# Interactive use: set up once, then a few warm-started iterations per frame.
constraints = bend.resolve(capsule)
top = np.array(constraints.group) == 1            # the handle's rows of the targets
deformer = sk.Deformer(capsule, method="arap")
deformer.set_constraints(constraints.vertices)
rest_targets = capsule.V[constraints.vertices]
U = None
for frame in range(1, 6):
    targets = rest_targets.copy()
    targets[top] += np.array([1.0, 0.0, -0.6]) * frame   # the handle dragged a step further
    U, report = deformer.solve(targets, U, iterations=3)
    print(f"frame {frame}: handle at x = {targets[top][:, 0].mean():.2f}, "
          f"{1e3 * report.seconds:.2f} ms, energy {report.energy[-1]:.4g}")
