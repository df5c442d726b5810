"""Random configurations of the whole API, through the Python module: no crash, every
result finite, every error one of the library's.

    PYTHONPATH=build/python /usr/bin/python3 fuzz/random_configurations.py [SEED] [RUNS] [-v]

Three kinds of runs, in turn:
- one-shot: deform() on a capsule, the procedural cactus, an icosphere with a one-bone
  skeleton, a capsule with a separate small sphere, or the paper's cactus with its tree
  skeleton (when ../shared is beside the checkout), with a random method and options and
  a random constraint set (a few vertices, one, all, all but one, half, a random subset),
  the other half of it moved by a random rotation and translation;
- editor: one Deformer, its constraint set changed now and then, warm-started frames of
  0-3 iterations with the targets moved at random;
- at rest: deform() with a random set of vertices held where they are, or all moved by
  one translation of up to 100 sizes, whose exact answer is the rest shape so moved for
  every method and option (the volume at scale 1; the soft weight drawn from 1e-6 to 1e3):
  the result must be within 1e-6 of the size of it (1e-4 for the least-squares form, which
  squares the weights' spread), unless that form warned that its solve is off.
On the shape large enough for the two-thread solve, each run is repeated on one thread
and must give the same result bit for bit (and must not fail where two threads solved).
The options drawn include the correlation's (spacing factor, rays, joint points), the
skeleton's weights, the refresh periods and a tolerance. With a volume option, the report
must meet its target or warn that it does not; the misses are counted by constraint kind
(every vertex constrained, or nearly, cannot hold it, nor can a drag far beyond the
shape's reach). `-v` as a third argument prints each miss and each refusal with its
options.
Prints each failure, the library's refusals by kind, and a final count; exit status 1
when there was a failure (a crash ends the run with its signal). Session 23: seeds 1-4,
3,300 runs, all solved, no failure; on the build before (1fc2a25), seed 1 ended in a
segfault (exit status 139): every vertex constrained with a volume constraint, now
Volume.EveryVertexConstrainedGivesTheTargetsAndAWarning. Session 44 (the options above,
the volume check and the at-rest runs added): seeds 12-21 found a free part's volume lost
under soft constraints (Volume.AFreePartThatFollowsKeepsItsVolumeAndTheWholeMeetsTheTarget)
and per-bone soft runs thrown far from rest (SoftConstraints.AWeakAnchorAtRestLeavesTheShapeAtRest);
then the at-rest translations found the volume frame's digits and per-bone regions open at
branches (Volume.AShapeMovedFarFromItsRestFrameKeepsItsVolumesDigits,
VolumeRegions.ARigidMotionKeepsTheVolumesOfRegionsOpenAtABranch) and --steps with 0
iterations (RobustCli.StepsWithoutIterationsGiveTheInitialGuessOfTheTargets); after the
fixes, seeds 22-25, 6,000 runs, no failure. Session 45 (the least-squares form held to 1e-4
of the size at any distance, no longer 1e-4 of the coordinates' size): seed 4502 found a
part that follows another 7e-4 off, 900 sizes away
(LeastSquaresForm.AShapeMovedFarIsSolvedAsWellAsAtHome); after the fix, seeds 4502-4510,
13,500 runs, no failure. Session 46 (per-bone frame about the median corner; the
least-squares form's refinement, the stretch warning): seeds 4512-4525, 21,000 runs, no failure.
"""
import json
import pathlib
import random
import sys

import numpy as np
import skelarap as sk

seed = int(sys.argv[1]) if len(sys.argv) > 1 else 1
runs = int(sys.argv[2]) if len(sys.argv) > 2 else 200
VERBOSE = len(sys.argv) > 3 and sys.argv[3] == "-v"  # print each volume target missed
rng = random.Random(seed)


def two_components(segments=12, rings=20):
    a, b = sk.make_capsule(1, 8, segments, rings), sk.make_icosphere(0.3, 1)
    V = np.vstack([a.V, b.V + [0, 2, 4]])
    return sk.Mesh(V, np.vstack([a.F, b.F + len(a.V)]))


SHAPES = [
    (sk.make_capsule(1, 8, 12, 20), sk.capsule_skeleton(8)),
    (sk.make_cactus(6), sk.cactus_skeleton()),
    (sk.make_icosphere(1, 2), sk.Skeleton([[0, 0, -0.5], [0, 0, 0.5]], [[0, 1]])),
    (two_components(), sk.capsule_skeleton(8)),
    # 2,572 vertices: above the 2,000 free nodes from which the solve is split over two
    # threads at a top separator (sparse_cholesky.cpp) unless most are constrained, with
    # another component beside the largest.
    (two_components(32, 64), sk.capsule_skeleton(8)),
]
SPLIT_VERTICES = 2000
# The paper's cactus with its tree skeleton, when ../shared is beside the checkout.
_root = pathlib.Path(__file__).resolve().parent.parent
_cactus = _root.parent / "shared" / "meshes" / "cactus.off"
if _cactus.exists():
    SHAPES.append((sk.read_mesh(str(_cactus)).mesh, sk.read_skeleton(str(_root / "data" / "cactus.skeleton.json"))))


last_kind = None  # the kind of the last constraint_set(), for the volume check


def constraint_set(V):
    global last_kind
    n = len(V)
    kind = last_kind = rng.choice(["few", "one", "all", "all but one", "half", "subset"])
    if kind == "few":
        return rng.sample(range(n), 3)
    if kind == "one":
        return [rng.randrange(n)]
    if kind == "all":
        return list(range(n))
    if kind == "all but one":
        left_out = rng.randrange(n)
        return [i for i in range(n) if i != left_out]
    if kind == "half":
        return [i for i in range(n) if V[i, 2] < np.median(V[:, 2])] or [0]
    return rng.sample(range(n), rng.randrange(1, n))


last_options = None  # the last method_options(), for the verbose refusals


def method_options():
    global last_options
    method = rng.choice(["lse", "arap", "skeleton-arap"])
    o = dict(method=method, weights=rng.choice(["cotangent", "uniform"]),
             global_step=rng.choice(["classical", "least-squares"]), constraint_weight=rng.choice([0, 0, 1e-2, 1e3]))
    if method != "lse":
        o["volume"] = rng.choice(["off", "global"] + (["per-bone"] if method == "skeleton-arap" else []))
        if o["volume"] != "off":
            o["volume_scale"] = rng.choice([1, 0.5, 1.3])
        o["initial_guess"] = rng.choice(["laplace", "lse"])
    if method == "skeleton-arap":
        o["coupling"] = rng.choice(["two-way", "one-way"])
        if o["coupling"] == "two-way":
            o.update(axis_weight=rng.choice([0, 5]), poisson_ratio=rng.choice([0, 0.5]),
                     knot_spacing=rng.choice([0, 0.5, 0.5, 3]), fan_refresh=rng.choice([1, 1, 7]),
                     fan_normalization=rng.choice([0, 8, 8, 100]))
        o["skeleton_weight"] = rng.choice([1, 1, 1e-3, 100])
    if o.get("volume", "off") != "off":
        o["volume_refresh"] = rng.choice([1, 10, 10, 1000])
    # (global since session 50, per-bone since 51: the seeds before drew other runs after this point)
    if o.get("volume") in ("global", "per-bone"):
        o["volume_lag"] = rng.choice([False, True])
    last_options = o
    return o


def correlation_options():
    """The skeleton correlation's options, as deform() and Deformer() take them."""
    return dict(spacing_factor=rng.choice([1, 1, 0.5, 4]), rays=rng.choice([16, 16, 3, 64]),
                joint_points=rng.random() < 0.25)


def one_shot(mesh, skeleton):
    V = np.asarray(mesh.V)
    chosen = constraint_set(V)
    half = max(1, len(chosen) // 2)
    groups = [{"name": "fixed", "select": {"vertices": chosen[:half]}}]
    if len(chosen) > half:
        groups.append({"name": "moved", "select": {"vertices": chosen[half:]},
                       "translate": [rng.uniform(-5, 5) for _ in range(3)],
                       "rotate": {"axis": [rng.uniform(-1, 1) for _ in range(3)], "degrees": rng.uniform(-360, 360)}})
    o = method_options()
    if o["method"] == "skeleton-arap":
        o.update(correlation_options())
    iterations = rng.choice([0, 1, 3, 10])
    r = sk.deform(mesh, sk.parse_constraints(json.dumps({"groups": groups})),
                  skeleton if o["method"] == "skeleton-arap" else None, iterations=iterations,
                  anderson=rng.choice([0, 4, 8]) if o["method"] != "lse" else 4, steps=rng.choice([1, 1, 4]),
                  tolerance=rng.choice([0, 0, 1e-6]), **o)
    if o.get("volume", "off") != "off" and iterations > 0:
        check_volume_target(r.report(), o)
    return np.asarray(r.U), o


volume_misses = {}  # volume options off their target (> 1e-8), by constraint kind and option


def check_volume_target(report, o):
    """The volume constraint meets its target after any iteration (issue 4) unless every
    vertex but a few is constrained; a miss must be warned about (deform.cpp), and is
    counted here by kind, so that a run shows where the target is not reached."""
    miss = report["volume_target_error"] > 1e-8
    if miss and not any("off its target" in w for w in report.get("warnings", [])):
        raise AssertionError(f"volume {report['volume_target_error']:.3g} off target without a warning")
    if miss:
        key = f"{o['volume']}, constraints {last_kind}"
        volume_misses[key] = volume_misses.get(key, 0) + 1
        if VERBOSE:
            print(f"volume {report['volume_target_error']:.3g} off target: {o}, constraints {last_kind}, "
                  f"{report['iterations']} iterations, warnings {report.get('warnings')}")


def editor(mesh, skeleton):
    V = np.asarray(mesh.V)
    o = method_options()
    o.pop("volume_scale", None)
    edges = sk.correlate_skeleton(mesh, skeleton, **correlation_options()) if o["method"] == "skeleton-arap" else None
    d = sk.Deformer(mesh, edges, **o)
    U = None
    for frame in range(rng.randrange(3, 15)):
        if frame == 0 or rng.random() < 0.3:
            chosen = constraint_set(V)
            d.set_constraints(chosen)
            base = V[chosen].copy()
        moved = (np.arange(len(chosen))[:, None] % 2) * np.array([rng.uniform(-4, 4) for _ in range(3)])
        U, _ = d.solve(base + moved, U, iterations=rng.choice([0, 1, 3]), anderson=rng.choice([0, 4]))
        U = np.asarray(U)
        if not np.isfinite(U).all():
            break
    return U, o


def at_rest(mesh, skeleton):
    """Every vertex of a random set held at its rest position: the rest shape is the exact
    answer of every method and option (the volume at scale 1), so the result must be it
    to round-off, unless the least-squares form warned that it cannot solve that well."""
    V = np.asarray(mesh.V)
    chosen = constraint_set(V)
    o = method_options()
    if o["method"] == "skeleton-arap":
        o.update(correlation_options())
    o["volume_scale"] = 1
    o["constraint_weight"] = rng.choice([0, 1e-6, 1e-2, 1e3])
    iterations, anderson = rng.choice([0, 1, 3, 10]), rng.choice([0, 4, 8]) if o["method"] != "lse" else 4
    size = np.linalg.norm(V.max(0) - V.min(0))
    # Half the runs move every held vertex by one translation, up to 100 sizes: the
    # translated rest shape is then the exact answer (translations are in every method's
    # null space).
    shift = np.array([rng.uniform(-100, 100) * size for _ in range(3)]) if rng.random() < 0.5 else np.zeros(3)
    group = {"name": "rest", "select": {"vertices": chosen}}
    if shift.any():
        group["translate"] = shift.tolist()
    # (In steps, a translation is not exact: each step's iterations start from the last
    # step's shape with the handles far ahead of it, and ARAP is not convex.)
    steps = 1 if shift.any() else rng.choice([1, 1, 4])
    r = sk.deform(mesh, sk.parse_constraints(json.dumps({"groups": [group]})),
                  skeleton if o["method"] == "skeleton-arap" else None, iterations=iterations, anderson=anderson,
                  steps=steps, **o)
    U = np.asarray(r.U)
    off = np.abs(U - (V + shift)).max() / size
    # The least-squares form squares the weights' spread; it warns from 1e-4 of the size
    # (checked at rest; moved far it solves for the positions less the targets' mean, as
    # well as at home: until session 45 its round-off grew with the coordinates, and
    # λ = 100 translated by 170 sizes came out 6e-4 of the shape's size off).
    squared = o["method"] == "lse" or o.get("global_step") == "least-squares" or o.get("initial_guess") == "lse"
    warned = any("least-squares form's solve" in w for w in r.report().get("warnings", []))
    if off > (1e-4 if squared else 1e-6) and not warned:
        raise AssertionError(f"the rest shape moved by {off:.3g} of its size with {o}, constraints {last_kind} "
                             f"({len(chosen)} vertices{': ' + str(list(chosen)) if len(chosen) <= 20 else ''}, "
                             f"translated by {shift.tolist()}), {iterations} iterations, "
                             f"anderson {anderson}, {steps} steps")
    return U, o


def same_on_one_thread(kind, mesh, skeleton, state, U):
    """The run again from the same random state on one thread: the two-part solve and the
    parallel loops must give the same result bit for bit (their work is split, not
    reordered). Any error here is a failure, a refusal too: the first run was solved."""
    rng.setstate(state)
    sk.set_max_threads(1)
    try:
        U1, _ = kind(mesh, skeleton)
    except Exception as e:
        return f"one thread failed where two solved: {e!r}"
    finally:
        sk.set_max_threads(0)
    if not np.array_equal(U, U1):
        return f"one thread gave another result (max difference {np.abs(U - U1).max():.3g})"
    return None


failures = 0
refused = {}  # the library's errors, by their first words
for run in range(runs):
    mesh, skeleton = rng.choice(SHAPES)
    kind = (one_shot, editor, at_rest)[run % 3]
    state = rng.getstate()
    try:
        U, o = kind(mesh, skeleton)
    except sk.Error as e:  # the library's own errors are answers, not failures: counted
        key = " ".join(str(e).split()[:6])
        if VERBOSE:
            print(f"run {run} ({kind.__name__}, shape {SHAPES.index((mesh, skeleton))}) refused: {e}; "
                  f"options {last_options}, constraints {last_kind}")
        refused[key] = refused.get(key, 0) + 1
        continue
    except Exception as e:  # anything else is a defect
        failures += 1
        print(f"run {run} ({kind.__name__}, shape {SHAPES.index((mesh, skeleton))}): {e!r}")
        continue
    problem = "non-finite result" if not np.isfinite(U).all() else None
    if problem is None and len(mesh.V) > SPLIT_VERTICES:
        problem = same_on_one_thread(kind, mesh, skeleton, state, U)
    if problem:
        failures += 1
        print(f"run {run} ({kind.__name__}): {problem} with {o}")
for key, count in sorted(refused.items(), key=lambda kv: -kv[1]):
    print(f"refused {count}x: {key} ...")
for key, count in sorted(volume_misses.items(), key=lambda kv: -kv[1]):
    print(f"volume off its target (warned) {count}x: {key}")
print(f"{runs} runs (seed {seed}), {runs - sum(refused.values())} solved, {failures} failures")
sys.exit(1 if failures else 0)
