"""Tests of the Python module: the bindings pass arrays and options through to the
library unchanged, report what the library reports, and turn bad input into the
library's exceptions with their messages. Run by CTest (tests/CMakeLists.txt) with
the module's folder on PYTHONPATH."""
import base64
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import unittest
from pathlib import Path

import numpy as np
import skelarap as sk

SOURCE_DIR = Path(os.environ.get("SKELARAP_SOURCE_DIR", Path(__file__).resolve().parents[2]))
SHARED_DIR = Path(os.environ.get("SKELARAP_SHARED_DIR", SOURCE_DIR.parent / "shared"))
CLI = os.environ.get("SKELARAP_CLI", "")

BEND = """{ "groups": [
  { "name": "base", "select": { "box": { "min": [-2, -2, -2], "max": [2, 2, 0] } } },
  { "name": "top",  "select": { "box": { "min": [-2, -2, 8], "max": [2, 2, 10] } }, "translate": [5, 0, -3] } ] }"""


def rotation(axis, degrees):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(degrees)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


class TestCase(unittest.TestCase):
    def assertRaisesWith(self, exc, text, fn, *args, **kwargs):
        with self.assertRaises(exc) as ctx:
            fn(*args, **kwargs)
        self.assertIn(text, str(ctx.exception))
        return ctx.exception


class Capsule(TestCase):
    @classmethod
    def setUpClass(cls):
        cls.mesh = sk.make_capsule(segments=16, rings=24)
        cls.bend = sk.parse_constraints(BEND)
        cls.constraints = cls.bend.resolve(cls.mesh)

    def test_mesh_arrays_round_trip(self):
        self.assertEqual(self.mesh.V.shape, (self.mesh.vertex_count, 3))
        self.assertEqual(self.mesh.F.shape, (self.mesh.face_count, 3))
        copy = sk.Mesh(self.mesh.V, self.mesh.F)
        np.testing.assert_array_equal(copy.V, self.mesh.V)
        np.testing.assert_array_equal(copy.F, self.mesh.F)
        # Lists and other dtypes convert; integer positions are numbers too.
        sk.Mesh(self.mesh.V.tolist(), self.mesh.F.astype(np.int64).tolist())
        # V and F are copies: changing them in place would change nothing, so numpy refuses;
        # setting a whole array works.
        with self.assertRaises(ValueError):
            copy.V[:, 2] *= 2
        with self.assertRaises(ValueError):
            copy.F[0, 0] = 1
        V = copy.V.copy()
        V[:, 2] *= 2
        copy.V = V
        np.testing.assert_array_equal(copy.V[:, 2], 2 * self.mesh.V[:, 2])

    def test_deformer_and_deform_give_the_same_result(self):
        one_shot = sk.deform(self.mesh, self.bend, method="arap", iterations=10)
        d = sk.Deformer(self.mesh, method="arap")
        self.assertEqual(list(d.solve_part_entries), [0, 0, 0])  # no factor yet
        d.set_constraints(self.constraints.vertices)
        self.assertEqual(sum(d.solve_part_entries), d.factor_nonzeros)
        U, report = d.solve(self.constraints.targets, iterations=10)
        np.testing.assert_array_equal(U, one_shot.U)
        self.assertEqual(report.iterations, 10)
        self.assertLess(one_shot.handle_error, 1e-9)
        np.testing.assert_allclose(U[self.constraints.vertices], self.constraints.targets, atol=1e-9)
        # The bend loses volume (ARAP does: 11-14% on the protocol's capsules).
        self.assertGreater(one_shot.volume_error, 0.02)

    def test_report_is_the_cli_report(self):
        r = sk.deform(self.mesh, self.bend, method="skeleton-arap", skeleton=sk.capsule_skeleton(), iterations=5)
        rep = r.report()
        self.assertEqual(rep["method"], "skeleton-arap")
        self.assertEqual(rep["vertices"], self.mesh.vertex_count)
        self.assertEqual(rep["iterations"], 5)
        self.assertEqual(rep["volume_error"], r.volume_error)
        self.assertEqual(rep["edge_error"], r.edge_error)
        self.assertEqual(rep["skeleton_points"], r.skeleton_edges.points.shape[0])
        self.assertEqual(rep["skeleton_edges"], r.skeleton_edges.edges.shape[0])
        self.assertEqual(rep["skeleton_edge_error"], r.skeleton_edge_error)
        self.assertEqual(rep["cross_section_area_error"], r.cross_section_area_error)
        self.assertEqual(len(rep["energy"]), 6)

    @unittest.skipUnless(CLI and (SHARED_DIR / "bench").is_dir(), "needs the CLI and ../shared")
    def test_same_figures_as_the_cli_on_the_protocol_capsule(self):
        mesh_path = SHARED_DIR / "bench/meshes/capsule_1794.off"
        constraints_path = SHARED_DIR / "bench/capsule_bend.constraints.json"
        skeleton_path = SHARED_DIR / "bench/capsule.skeleton.json"
        cli = subprocess.run([CLI, "deform", str(mesh_path), "-c", str(constraints_path), "-m", "skeleton-arap",
                              "-s", str(skeleton_path), "-n", "10"], check=True, capture_output=True, text=True)
        expected = json.loads(cli.stdout)
        mesh = sk.read_mesh(mesh_path).mesh
        got = sk.deform(mesh, constraints_path, method="skeleton-arap", skeleton=skeleton_path, iterations=10).report()
        for key in ("volume_error", "edge_error", "handle_error", "skeleton_points", "skeleton_edges", "skeleton_edge_error"):
            self.assertEqual(got[key], expected[key], key)

    def test_diagnose_mesh_gives_the_edge_lengths(self):
        # The mean is the default skeleton spacing's unit (correlate_skeleton's spacing).
        lengths = np.linalg.norm(np.diff(self.mesh.V[sk.unique_edges(self.mesh)], axis=1)[:, 0], axis=1)
        got = sk.diagnose_mesh(self.mesh)["edge_length"]
        self.assertAlmostEqual(got["mean"], lengths.mean(), delta=1e-12)
        self.assertEqual(got["median"], np.sort(lengths)[len(lengths) // 2])
        self.assertEqual(got["longest"], lengths.max())
        a, b = got["longest_edge"]
        self.assertAlmostEqual(np.linalg.norm(self.mesh.V[a] - self.mesh.V[b]), lengths.max(), delta=1e-15)
        self.assertAlmostEqual(sk.correlate_skeleton(self.mesh, sk.capsule_skeleton()).spacing, got["mean"], delta=1e-12)

    def test_orient_faces_turns_an_inside_out_part(self):
        # The capsule beside a sphere whose faces wind inward: info names it, and
        # orient_faces turns it (as `skelarap convert --orient` does).
        sphere = sk.make_icosphere(1.0, 2)
        V = np.vstack([self.mesh.V, np.asarray(sphere.V) + [5.0, 0.0, 4.0]])
        F = np.vstack([self.mesh.F, np.asarray(sphere.F)[:, ::-1] + len(self.mesh.V)])
        mixed = sk.Mesh(V, F)
        self.assertTrue(any("inside-out" in p for p in sk.diagnose_mesh(mixed)["problems"]))
        o = sk.orient_faces(mixed)
        self.assertEqual(o["reversed_count"], len(sphere.F))
        self.assertEqual(o["turned_parts"], 1)
        self.assertEqual(list(o["reversed"]), [False] * len(self.mesh.F) + [True] * len(sphere.F))
        self.assertEqual(sk.diagnose_mesh(sk.Mesh(V, o["F"]))["problems"], [])
        # A file's polygons turn in place, to be written.
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "mixed.obj"
            sk.write_mesh(path, mixed)
            f = sk.read_mesh(path)
            self.assertEqual(f.orient()["turned_parts"], 1)
            f.write(Path(folder) / "oriented.obj", f.V)
            self.assertEqual(sk.diagnose_mesh(sk.read_mesh(Path(folder) / "oriented.obj").mesh)["problems"], [])

    def test_warm_start_continues_the_plain_iteration(self):
        d = sk.Deformer(self.mesh)
        d.set_constraints(self.constraints.vertices)
        U10, _ = d.solve(self.constraints.targets, iterations=10, anderson=0)
        U5, _ = d.solve(self.constraints.targets, iterations=5, anderson=0)
        U55, _ = d.solve(self.constraints.targets, U5, iterations=5, anderson=0)
        np.testing.assert_allclose(U55, U10, atol=1e-12)
        self.assertGreater(np.abs(U5 - U10).max(), 1e-4)

    def test_warm_starts_past_the_trend_trials_are_one_solve_when_none_is_taken(self):
        # The report counts the trend extrapolation's trials and the ones taken; a trial
        # not taken leaves no trace, so 5 + 20 accelerated iterations are the 25 of one
        # solve, though only that one tries the trend (at its 20th iteration).
        edges = sk.correlate_skeleton(self.mesh, sk.capsule_skeleton())
        d = sk.Deformer(self.mesh, edges, method="skeleton-arap")
        d.set_constraints(self.constraints.vertices)
        U25, whole = d.solve(self.constraints.targets, iterations=25)
        self.assertGreater(whole.extrapolation_trials, 0)
        self.assertEqual(whole.extrapolations, 0)
        U5, _ = d.solve(self.constraints.targets, iterations=5)
        U20, rest = d.solve(self.constraints.targets, U5, iterations=20)
        self.assertTrue(rest.continued_history)
        self.assertEqual(rest.extrapolation_trials, 0)
        self.assertEqual(np.abs(U20 - U25).max(), 0.0)

    def test_a_drag_there_and_back_comes_back_to_the_rest_shape(self):
        # An editor's session: the top dragged 1.6 diagonals along a half circle (down
        # through the base) and back in 120 warm-started frames of 3 iterations. ARAP is
        # not convex, so the way back may lag (measured: 1.1-2.2% of the diagonal), but
        # no state of the warm start may keep it from the rest shape, and no frame's
        # energy may rise (fixed fans: nu = 0).
        V = self.mesh.V
        diagonal = np.linalg.norm(V.max(axis=0) - V.min(axis=0))
        rest = V[self.constraints.vertices]
        top = rest[:, 2] > 1
        edges = sk.correlate_skeleton(self.mesh, sk.capsule_skeleton())
        path = [0.8 * diagonal * np.array([np.sin(a), 0, np.cos(a) - 1]) for a in np.linspace(0, np.pi, 60)]
        for method, options in (("arap", {}), ("arap", {"volume": "global"}), ("skeleton-arap", {"poisson_ratio": 0})):
            for anderson in (0, 4):
                label = f"{method} {options} anderson={anderson}"
                d = sk.Deformer(self.mesh, edges if method == "skeleton-arap" else None, method=method, **options)
                d.set_constraints(self.constraints.vertices)
                U, _ = d.solve(rest, iterations=3, anderson=anderson)
                for offset in path + path[::-1]:
                    targets = rest.copy()
                    targets[top] += offset
                    U, report = d.solve(targets, U, iterations=3, anderson=anderson)
                    self.assertTrue(np.isfinite(U).all(), label)
                    e = np.array(report.energy)
                    self.assertTrue(np.all(e[1:] <= e[:-1] * (1 + 1e-12) + 1e-12 * diagonal ** 2), label)
                self.assertLess(np.linalg.norm(U - V, axis=1).max(), 0.05 * diagonal, label)
                U, _ = d.solve(rest, U, iterations=300, anderson=anderson)
                self.assertLess(np.linalg.norm(U - V, axis=1).max(), 1e-5 * diagonal, label)

    def test_a_full_turn_is_the_rest_shape_unless_skeleton_arap_is_dragged_there(self):
        # Targets are positions: the top turned 360 degrees about the axis has its rest
        # positions as targets, and every method gives the rest shape back. Dragged
        # there in warm-started steps of 10 degrees, ARAP (rotations fit per vertex to
        # the positions, no count of turns) unwinds to the rest shape again; skeleton-ARAP,
        # whose fans turn with the skeleton, keeps a full twist (measured: the middle ring
        # turned 135 degrees plain, 171 with Anderson, at 360).
        V = self.mesh.V
        diagonal = np.linalg.norm(V.max(axis=0) - V.min(axis=0))
        rest = V[self.constraints.vertices]
        top = rest[:, 2] > 1
        middle = np.abs(V[:, 2] - 4) < 0.3
        edges = sk.correlate_skeleton(self.mesh, sk.capsule_skeleton())

        def turned(degrees):
            targets = rest.copy()
            targets[top] = (rest[top] - [0, 0, 8]) @ rotation([0, 0, 1], degrees).T + [0, 0, 8]
            return targets

        for method in ("arap", "skeleton-arap"):
            for anderson in (0, 4):
                label = f"{method} anderson={anderson}"
                d = sk.Deformer(self.mesh, edges if method == "skeleton-arap" else None, method=method)
                d.set_constraints(self.constraints.vertices)
                U, _ = d.solve(turned(360), iterations=20, anderson=anderson)
                self.assertLess(np.linalg.norm(U - V, axis=1).max(), 1e-9 * diagonal, label)
                for degrees in range(10, 370, 10):
                    U, _ = d.solve(turned(degrees), U, iterations=10, anderson=anderson)
                ring = np.mean((U[middle, 0] + 1j * U[middle, 1]) / (V[middle, 0] + 1j * V[middle, 1]))
                turn = abs(np.degrees(np.angle(ring)))
                if method == "arap":
                    self.assertLess(turn, 10, label)
                    self.assertLess(np.linalg.norm(U - V, axis=1).max(), 0.01 * diagonal, label)
                else:
                    self.assertGreater(turn, 90, label)

    def test_steps_follow_the_motion_of_a_full_turn(self):
        # deform(steps=36) drags the top round in 36 warm-started steps, as the loop above
        # does by hand; one step is the rest shape. targets_part_way gives the steps' targets.
        twist = sk.parse_constraints("""{ "groups": [
          { "name": "base", "select": { "box": { "min": [-2, -2, -2], "max": [2, 2, 0] } } },
          { "name": "top", "select": { "box": { "min": [-2, -2, 8], "max": [2, 2, 10] } },
            "rotate": { "axis": [0, 0, 1], "degrees": 360, "center": [0, 0, 8] } } ] }""")
        V = self.mesh.V
        c = twist.resolve(self.mesh)
        half = sk.targets_part_way(c, V, 0.5)
        rest = V[c.vertices]
        top = rest[:, 2] > 1
        np.testing.assert_allclose(half[top][:, :2], -rest[top][:, :2], atol=1e-12)  # turned 180 degrees
        np.testing.assert_array_equal(half[~top], rest[~top])
        np.testing.assert_array_equal(sk.targets_part_way(c, V, 1.0), c.targets)
        # V is checked as every array argument is: named, not passed through into the targets.
        self.assertRaisesWith(sk.InvalidInput, "V: expected", sk.targets_part_way, c, V[:, :2], 0.5)
        nan_rest = V.copy()
        nan_rest[c.vertices[0], 2] = np.nan
        self.assertRaisesWith(sk.InvalidInput, "constrained vertex %d is at" % c.vertices[0], sk.targets_part_way, c, nan_rest, 0.5)
        middle = np.abs(V[:, 2] - 4) < 0.3
        diagonal = np.linalg.norm(V.max(axis=0) - V.min(axis=0))
        options = dict(skeleton=sk.capsule_skeleton(), method="skeleton-arap", iterations=10)
        once = sk.deform(self.mesh, twist, **options)
        self.assertLess(np.linalg.norm(once.U - V, axis=1).max(), 1e-6 * diagonal)
        stepped = sk.deform(self.mesh, twist, steps=36, **options)
        ring = np.mean((stepped.U[middle, 0] + 1j * stepped.U[middle, 1]) / (V[middle, 0] + 1j * V[middle, 1]))
        self.assertGreater(abs(np.degrees(np.angle(ring))), 90)
        self.assertEqual(stepped.report()["steps"], 36)
        self.assertEqual(stepped.solve.iterations, 360)
        with self.assertRaisesRegex(sk.InvalidInput, "steps"):
            sk.deform(self.mesh, twist, steps=0, **options)
        with self.assertRaisesRegex(sk.InvalidInput, r"\[0, 1\]"):
            sk.targets_part_way(c, V, 2.0)

    def test_rigid_motion_of_all_constraints_is_rigid(self):
        R = rotation([1, 2, 3], 40)
        t = np.array([0.5, -1.0, 2.0])
        targets = self.mesh.V[self.constraints.vertices] @ R.T + t
        expected = self.mesh.V @ R.T + t
        diagonal = np.linalg.norm(self.mesh.V.max(axis=0) - self.mesh.V.min(axis=0))
        for method, extra in (("arap", {}), ("skeleton-arap", {"skeleton": sk.capsule_skeleton()})):
            # Run to convergence: the start (L x = L p, rotations = I) is not rotated.
            r = sk.deform(self.mesh, sk.ResolvedConstraints(self.constraints.vertices, targets), method=method,
                          iterations=2000, tolerance=1e-14, **extra)
            np.testing.assert_allclose(r.U, expected, atol=1e-6 * diagonal, err_msg=method)
            self.assertLess(r.solve.energy[-1], 1e-10)

    def test_a_part_without_constraints_follows_or_is_refused(self):
        ball = sk.make_icosphere(radius=0.5, levels=1)
        n = self.mesh.V.shape[0]
        both = sk.Mesh(np.vstack([self.mesh.V, ball.V + [3, 0, 4]]), np.vstack([self.mesh.F, ball.F + n]).astype(np.int32))
        t = np.array([0.5, -1.0, 2.0])
        moved = sk.ResolvedConstraints(self.constraints.vertices, self.mesh.V[self.constraints.vertices] + t)
        r = sk.deform(both, moved, method="arap", iterations=50)
        np.testing.assert_allclose(r.U[n:], both.V[n:] + t, atol=1e-6)  # the ball went along
        self.assertTrue(any("follows the nearest" in w for w in r.warnings))
        self.assertEqual(r.report()["free_components"], "follow")
        d = sk.Deformer(both)
        d.set_constraints(self.constraints.vertices)
        self.assertEqual(len(d.warnings), 1)
        with self.assertRaises(sk.InvalidInput) as refused:
            sk.deform(both, moved, free_components="error")
        self.assertIn("has no constrained vertex", str(refused.exception))

    def test_volume_is_held_and_scaled(self):
        for scale in (1.0, 1.1):
            r = sk.deform(self.mesh, self.bend, method="arap", volume="global", volume_scale=scale, iterations=10)
            self.assertLess(abs(r.volume / (scale * r.volume_rest) - 1), 1e-10)
            self.assertAlmostEqual(sk.signed_volume(self.mesh, r.U), r.volume, places=12)

    def test_poisson_ratio_keeps_more_volume_than_fixed_fans(self):
        args = dict(method="skeleton-arap", skeleton=sk.capsule_skeleton(), iterations=100)
        fixed = sk.deform(self.mesh, self.bend, poisson_ratio=0, **args)
        default = sk.deform(self.mesh, self.bend, **args)
        self.assertLess(default.volume_error, 0.8 * fixed.volume_error)
        self.assertEqual(default.report()["poisson_ratio"], 0.5)
        self.assertEqual(fixed.report()["poisson_ratio"], 0)
        with self.assertRaises(sk.InvalidInput) as ctx:
            sk.deform(self.mesh, self.bend, poisson_ratio=0.7, **args)
        self.assertIn("Poisson ratio", str(ctx.exception))

    def test_axis_knots_are_the_default_and_keep_the_volume(self):
        mesh = sk.make_capsule(1, 8, 24, 48)
        args = dict(method="skeleton-arap", skeleton=sk.capsule_skeleton(), iterations=30)
        knots = sk.deform(mesh, self.bend, **args)
        every = sk.deform(mesh, self.bend, knot_spacing=0, **args)
        self.assertEqual(knots.report()["knot_spacing"], 0.5)
        self.assertEqual(every.report()["skeleton_unknowns"], every.report()["skeleton_points"])
        self.assertLess(knots.report()["skeleton_unknowns"], knots.report()["skeleton_points"])
        self.assertLess(abs(knots.volume_error - every.volume_error), 0.1 * every.volume_error)
        with self.assertRaises(sk.InvalidInput) as ctx:
            sk.deform(mesh, self.bend, knot_spacing=-1, **args)
        self.assertIn("knot spacing", str(ctx.exception))

    def test_per_bone_volume_on_a_two_bone_skeleton(self):
        two_bones = sk.Skeleton([[0, 0, 0], [0, 0, 3], [0, 0, 8]], [[0, 1], [1, 2]])
        r = sk.deform(self.mesh, self.bend, method="skeleton-arap", skeleton=two_bones, volume="per-bone", iterations=10)
        self.assertEqual(len(r.region_volume_errors), 2)
        self.assertLess(max(r.region_volume_errors), 1e-4)
        self.assertEqual(len(r.report()["volume_regions"]), 2)
        # Newton's evaluations of the region volumes: at least one per global step (11).
        self.assertGreaterEqual(r.solve.volume_evaluations, 11)
        self.assertEqual(r.report()["volume_evaluations"], r.solve.volume_evaluations)
        # Each region as the closed surface it holds: their volumes are the whole result's.
        surfaces, face_region = r.region_surfaces()
        self.assertEqual(len(face_region), len(surfaces.F))
        self.assertEqual(sorted(set(face_region.tolist())), [0, 1])
        self.assertEqual(len(surfaces.V), len(self.mesh.V) + 1)  # and the cut loop's apex
        parts = [sk.signed_volume(sk.Mesh(surfaces.V, surfaces.F[face_region == k])) for k in (0, 1)]
        self.assertAlmostEqual(sum(parts) / r.volume, 1, delta=1e-12)
        # region_volumes(V): of U, each region's closed surface; of the rest mesh, the targets.
        np.testing.assert_allclose(r.region_volumes(r.U), parts, rtol=1e-12)
        rest = r.region_volumes(self.mesh.V)
        np.testing.assert_allclose(np.abs(r.region_volumes(r.U) - rest) / np.abs(rest), r.region_volume_errors, atol=1e-15)
        # At a volume scale of 1.1: the change from rest (as volume_error) and the error
        # against the target (as volume_target_error), both per region.
        scaled = sk.deform(self.mesh, self.bend, method="skeleton-arap", skeleton=two_bones, volume="per-bone",
                           volume_scale=1.1, iterations=10)
        np.testing.assert_allclose(scaled.region_volume_errors, [0.1, 0.1], atol=1e-10)
        self.assertLess(max(scaled.region_volume_target_errors), 1e-10)
        self.assertEqual([g["volume_target_error"] for g in scaled.report()["volume_regions"]],
                         list(scaled.region_volume_target_errors))
        with self.assertRaises(sk.InvalidInput):
            r.region_volumes(self.mesh.V[:10])
        for call in (lambda a: a.region_surfaces(), lambda a: a.region_volumes(self.mesh.V)):
            with self.assertRaises(sk.InvalidInput) as ctx:
                call(sk.deform(self.mesh, self.bend, method="arap", iterations=1))
            self.assertIn("per-bone", str(ctx.exception))

    def test_deformations_on_two_threads_repeat_the_sequential_ones(self):
        # The GIL is released while solving; the results must not depend on that.
        mesh = sk.make_capsule(segments=64, rings=96)
        variants = [dict(method="arap"), dict(method="skeleton-arap", skeleton=sk.capsule_skeleton()),
                    dict(method="arap", volume="global")]
        expected = [sk.deform(mesh, self.bend, iterations=3, **v).U for v in variants]
        differing = []

        def work():
            for _ in range(2):
                for k, v in enumerate(variants):
                    if not np.array_equal(sk.deform(mesh, self.bend, iterations=3, **v).U, expected[k]):
                        differing.append(k)

        threads = [threading.Thread(target=work) for _ in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(differing, [])


    def test_a_weak_soft_anchor_at_rest_leaves_the_shape_at_rest(self):
        # Round-off in the soft system's translations left it up to 1.8 from rest at
        # w = 1e-6 on this size of capsule (C++: SoftConstraints.*).
        mesh = sk.make_capsule(segments=32, rings=64)
        for method in ["lse", "arap", "skeleton-arap"]:
            d = sk.Deformer(mesh, skeleton=sk.capsule_skeleton() if method == "skeleton-arap" else None,
                            method=method, constraint_weight=1e-6)
            d.set_constraints([5])
            U, _ = d.solve(mesh.V[[5]], iterations=3)
            self.assertLess(np.abs(U - mesh.V).max(), 1e-7, method)

    def test_an_inaccurate_least_squares_solve_is_refined_or_in_the_warnings(self):
        # (C++: LeastSquaresForm.AnInaccurateSolveIsRefinedOrWarnedAbout.) At a skeleton
        # weight of 1e5 refinement brings the solve back; at 1e6 it cannot, and says so.
        mesh = sk.make_capsule(segments=12, rings=20)
        d = sk.Deformer(mesh, skeleton=sk.capsule_skeleton(), method="skeleton-arap", global_step="least-squares",
                        skeleton_weight=1e5)
        d.set_constraints([5])
        self.assertFalse(any("least-squares" in w for w in d.warnings), d.warnings)
        self.assertTrue(any("times the default stiffness" in w for w in d.warnings), d.warnings)
        self.assertGreaterEqual(d.least_squares_refinements, 1)
        r = sk.deform(mesh, sk.ResolvedConstraints([5], mesh.V[[5]]), sk.capsule_skeleton(), method="skeleton-arap",
                      global_step="least-squares", skeleton_weight=1e5, iterations=2)
        self.assertEqual(r.report()["least_squares_refinements"], d.least_squares_refinements)
        self.assertLess(np.abs(r.U - mesh.V).max(), 1e-7)
        d = sk.Deformer(mesh, skeleton=sk.capsule_skeleton(), method="skeleton-arap", global_step="least-squares",
                        skeleton_weight=1e6)
        d.set_constraints([5])
        self.assertTrue(any("the least-squares form's solve is off by up to" in w for w in d.warnings), d.warnings)
        r = sk.deform(mesh, sk.ResolvedConstraints([5], mesh.V[[5]]), sk.capsule_skeleton(), method="skeleton-arap",
                      global_step="least-squares", skeleton_weight=1e6, iterations=2)
        self.assertTrue(any("the least-squares form's solve" in w for w in r.report()["warnings"]))
        d = sk.Deformer(mesh, skeleton=sk.capsule_skeleton(), method="skeleton-arap", global_step="least-squares")
        d.set_constraints([5])
        self.assertEqual(d.least_squares_refinements, 0)
        self.assertEqual(d.warnings, [])  # at the default skeleton weight the check passes


class OneDeformerOnTwoThreads(unittest.TestCase):
    def test_concurrent_solves_take_turns(self):
        # Solves on one Deformer used to race in its work space; now they take its lock.
        mesh = sk.make_capsule(segments=32, rings=48)
        c = sk.parse_constraints(BEND).resolve(mesh)
        d = sk.Deformer(mesh)
        d.set_constraints(c.vertices)
        expected, _ = d.solve(c.targets, iterations=30)
        got = [None, None]

        def work(k):
            got[k], _ = d.solve(c.targets, iterations=30)

        threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        for U in got:
            np.testing.assert_array_equal(U, expected)


class ThreadCap(TestCase):
    def test_a_cap_of_one_thread_gives_the_same_result(self):
        mesh = sk.make_capsule(segments=48, rings=96)
        bend = sk.parse_constraints(BEND)
        before = sk.max_threads()
        try:
            results = []
            for cap in (0, 1):
                sk.set_max_threads(cap)
                self.assertEqual(sk.max_threads(), 1 if cap == 1 else before)
                r = sk.deform(mesh, bend, method="arap", iterations=8)
                self.assertEqual(r.report()["threads"], sk.max_threads())
                results.append(r.U)
            np.testing.assert_array_equal(results[0], results[1])
        finally:
            sk.set_max_threads(0)
        self.assertEqual(sk.max_threads(), before)
        self.assertRaisesWith(sk.InvalidInput, "must be an integer >= 0", sk.set_max_threads, -1)


class Correlation(unittest.TestCase):
    def test_skeleton_edges_join_points_to_vertices(self):
        mesh = sk.make_capsule(segments=16, rings=24)
        s = sk.correlate_skeleton(mesh, sk.capsule_skeleton(), rays=8)
        S = s.points.shape[0]
        self.assertGreater(S, 3)
        self.assertEqual(s.edges.shape[1], 2)
        self.assertTrue(((s.edges[:, 0] >= 0) & (s.edges[:, 0] < S)).all())
        self.assertTrue(((s.edges[:, 1] >= 0) & (s.edges[:, 1] < mesh.vertex_count)).all())
        self.assertEqual(len(s.weights), s.edges.shape[0])
        self.assertTrue((s.weights > 0).all())
        # The points lie on the axis (x = y = 0) between its ends.
        np.testing.assert_allclose(s.points[:, :2], 0, atol=1e-12)
        self.assertTrue(((s.points[:, 2] > 0) & (s.points[:, 2] < 8)).all())
        d = sk.Deformer(mesh, s, method="skeleton-arap")
        self.assertEqual(d.skeleton_point_count, S)
        # spacing_factor: the spacing as a multiple of the mean edge length.
        wide = sk.correlate_skeleton(mesh, sk.capsule_skeleton(), rays=8, spacing_factor=3)
        self.assertAlmostEqual(wide.spacing, 3 * s.spacing, places=12)
        self.assertLess(wide.points.shape[0], S / 2)

    def test_cactus_with_its_branched_skeleton(self):
        cactus = sk.make_cactus()
        s = sk.correlate_skeleton(cactus, sk.cactus_skeleton())
        self.assertEqual(len(s.point_bone), s.points.shape[0])
        self.assertGreater(len(set(s.point_bone)), 2)  # points on the trunk and on both arms
        # Joint points (off by default): one point on each shared joint (the arms' roots and
        # elbows), with edges in every direction, the bones' points unchanged; deform() takes
        # the same keyword.
        self.assertTrue(all(j == -1 for j in s.point_joint))
        with_joints = sk.correlate_skeleton(cactus, sk.cactus_skeleton(), joint_points=True)
        joints = [j for j in with_joints.point_joint if j >= 0]
        self.assertEqual(len(joints), len(set(joints)))
        self.assertGreaterEqual(len(joints), 2)
        self.assertEqual(with_joints.points.shape[0], s.points.shape[0] + len(joints))
        self.assertGreater(len(with_joints.edges), len(s.edges))
        base = {"name": "base", "select": {"box": {"min": [-9, -9, -9], "max": [9, 9, 0]}}}
        bend = sk.ConstraintSet({"groups": [base, {"name": "top", "select": {"box": {"min": [-9, -9, 8], "max": [9, 9, 9]}},
                                                  "translate": [2, 0, -1]}]})
        r = sk.deform(cactus, bend, method="skeleton-arap", skeleton=sk.cactus_skeleton(), joint_points=True, iterations=3)
        self.assertEqual(r.report()["joint_points"], len(joints))
        self.assertEqual(sk.deform(cactus, bend, method="skeleton-arap", skeleton=sk.cactus_skeleton(),
                                   iterations=3).report()["joint_points"], 0)


class Files(TestCase):
    def test_write_and_read_back(self):
        mesh = sk.make_icosphere(levels=1)
        rows = lambda V: V[np.lexsort(V.T[::-1])]  # STL, FBX, COLLADA keep no vertex order (corners are welded)
        formats = ["obj", "off", "ply", "stl"]
        if sk.have_scene_formats():
            formats += ["gltf", "glb", "fbx", "dae"]  # through assimp, in single precision
        with tempfile.TemporaryDirectory() as tmp:
            for ext in formats:
                path = Path(tmp) / f"sphere.{ext}"
                sk.write_mesh(path, mesh)
                back = sk.read_mesh(path)
                self.assertEqual(back.V.shape, mesh.V.shape, ext)
                np.testing.assert_allclose(rows(back.V), rows(mesh.V), atol=1e-6, err_msg=ext)
                # MeshFile.write keeps the file's faces with new positions.
                back.write(Path(tmp) / f"moved.{ext}", back.V + 1)
                moved = sk.read_mesh(Path(tmp) / f"moved.{ext}")
                np.testing.assert_allclose(moved.V, back.V + 1, atol=1e-6, err_msg=ext)
                np.testing.assert_array_equal(moved.F, back.F)

    @unittest.skipUnless(sk.have_scene_formats(), "built without assimp")
    def test_a_hand_written_rigged_gltf(self):
        # A tetrahedron skinned to two bones, written by hand (glTF 2.0, data URI): "root"
        # at the origin binds vertices 0-2, "tip" at z = 1 (child of root) binds vertex 3.
        positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
        joints = np.array([[0, 0, 0, 0]] * 3 + [[1, 0, 0, 0]], np.uint16)
        weights = np.array([[1, 0, 0, 0]] * 4, np.float32)
        indices = np.array([0, 2, 1, 0, 1, 3, 1, 2, 3, 2, 0, 3], np.uint16)
        inverse_bind = np.stack([np.eye(4), np.eye(4)]).astype(np.float32)
        inverse_bind[1, 2, 3] = -1  # the tip's bind pose is a translation by z = 1
        blobs = [positions.tobytes(), joints.tobytes(), weights.tobytes(), indices.tobytes(),
                 np.ascontiguousarray(inverse_bind.transpose(0, 2, 1)).tobytes()]  # glTF matrices are column-major
        views, data = [], b""
        for blob in blobs:
            views.append({"buffer": 0, "byteOffset": len(data), "byteLength": len(blob)})
            data += blob + b"\0" * (-len(blob) % 4)
        gltf = {
            "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
            "nodes": [{"name": "body", "mesh": 0, "skin": 0}, {"name": "root", "children": [2]},
                      {"name": "tip", "translation": [0, 0, 1]}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2}, "indices": 3}]}],
            "skins": [{"joints": [1, 2], "inverseBindMatrices": 4}],
            "accessors": [
                {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 1]},
                {"bufferView": 1, "componentType": 5123, "count": 4, "type": "VEC4"},
                {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC4"},
                {"bufferView": 3, "componentType": 5123, "count": 12, "type": "SCALAR"},
                {"bufferView": 4, "componentType": 5126, "count": 2, "type": "MAT4"}],
            "bufferViews": views,
            "buffers": [{"byteLength": len(data),
                         "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode()}]}
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "tetra.gltf"
            path.write_text(json.dumps(gltf))
            f = sk.read_mesh(path)
            self.assertEqual(f.V.shape, (4, 3))
            self.assertEqual(sorted(f.bones), ["root", "tip"])
            origin, vertices, w = f.bones["tip"]
            np.testing.assert_allclose(origin, [0, 0, 1], atol=1e-6)
            self.assertEqual(sorted(f.V[vertices].tolist()), [[0, 0, 1]])
            np.testing.assert_allclose(w, [1.0])
            self.assertEqual(len(f.bones["root"][1]), 3)
            rig = sk.rig_skeleton(f)
            self.assertEqual(len(rig.bones), 1)
            np.testing.assert_allclose(sorted(rig.joints[:, 2].tolist()), [0, 1], atol=1e-6)
            c = sk.parse_constraints('{"groups":[{"name":"base","select":{"bone":"root"}},'
                                     '{"name":"tip","select":{"bone":"tip"},"translate":[0,0,0.5]}]}').resolve(f)
            self.assertEqual(len(c.vertices), 4)
            moved = c.targets[np.isin(c.vertices, vertices)]
            np.testing.assert_allclose(moved, [[0, 0, 1.5]], atol=1e-6)
            # deform() takes the MeshFile, whose rig serves the bone selectors; its .mesh
            # (a Mesh, no rig) gets an error that says what to pass instead.
            bones = sk.parse_constraints('{"groups":[{"name":"base","select":{"bone":"root"}},'
                                         '{"name":"tip","select":{"bone":"tip"},"translate":[0,0,0.5]}]}')
            r = sk.deform(f, bones, method="arap", iterations=3)
            np.testing.assert_allclose(r.U[3], [0, 0, 1.5], atol=1e-6)
            # skeleton="rig" is the MeshFile's rig, as the CLI's -s rig ("not at hand here" until now).
            def outcome(skeleton):
                try:
                    return sk.deform(f, bones, method="skeleton-arap", skeleton=skeleton, iterations=3).U.tolist()
                except sk.Error as e:
                    return str(e)
            self.assertNotIn("not at hand", str(outcome("rig")))
            self.assertEqual(outcome("rig"), outcome(rig))
            self.assertRaisesWith(sk.InvalidInput, "pass the MeshFile that read_mesh() returned", sk.deform, f.mesh, bones)
            self.assertRaisesWith(sk.InvalidInput, "pass the MeshFile that read_mesh() returned", bones.resolve, f.mesh)
            self.assertRaisesWith(sk.InvalidInput, "mesh: expected a Mesh or the MeshFile of read_mesh()", sk.deform,
                                  "not a mesh", bones)

    def test_skeleton_json_round_trip(self):
        s = sk.cactus_skeleton()
        back = sk.parse_skeleton(s.to_json())
        np.testing.assert_array_equal(back.joints, s.joints)
        np.testing.assert_array_equal(back.bones, s.bones)

    def test_a_skeleton_without_bones_says_so(self):
        # An empty list was refused as an array "of shape (0,)".
        self.assertRaisesWith(sk.InvalidInput, "skeleton: no bones (a skeleton needs at least one bone)", sk.Skeleton,
                              [[0, 0, 0], [0, 0, 8]], [])


class Errors(TestCase):
    def setUp(self):
        self.mesh = sk.make_capsule(segments=8, rings=8)

    def test_exception_classes(self):
        for name in ("InvalidInput", "IoError", "MeshError", "SolverError"):
            self.assertTrue(issubclass(getattr(sk, name), sk.Error), name)
        self.assertTrue(issubclass(sk.InvalidInput, ValueError))
        self.assertTrue(issubclass(sk.IoError, OSError))

    def test_bad_arrays_name_the_argument(self):
        self.assertRaisesWith(sk.InvalidInput, "V: expected an array of shape (n, 3), got shape (10, 2)", sk.Mesh,
                              np.zeros((10, 2)), self.mesh.F)
        self.assertRaisesWith(sk.InvalidInput, "F: expected integer vertex indices", sk.Mesh, self.mesh.V,
                              self.mesh.F.astype(float))
        F = self.mesh.F.copy()
        F[3, 1] = self.mesh.vertex_count + 5
        self.assertRaisesWith(sk.InvalidInput, "face 3", sk.Mesh, self.mesh.V, F)
        V = self.mesh.V.copy()
        V[7, 2] = np.nan
        self.assertRaisesWith(sk.InvalidInput, "vertex 7", sk.Mesh, V, self.mesh.F)
        d = sk.Deformer(self.mesh)
        self.assertRaisesWith(sk.InvalidInput, "out of range", d.set_constraints, [0, 1, 10**6])
        d.set_constraints([0, 1])
        self.assertRaisesWith(sk.InvalidInput, "targets: expected an array of shape (n, 3)", d.solve, np.zeros(6))
        self.assertRaisesWith(sk.InvalidInput, "U must have one row per vertex (N x 3) and be finite: 3 rows", d.solve,
                              np.zeros((2, 3)), np.zeros((3, 3)))
        self.assertRaisesWith(sk.InvalidInput, "constrained vertex 1 (row 1) is not finite", d.solve,
                              [[0, 0, 0], [0, np.inf, 0]])

    def test_energy_checks_U(self):
        d = sk.Deformer(self.mesh)
        d.set_constraints([0, 1])
        rule = "U must have one row per vertex (N x 3) and be finite"
        self.assertRaisesWith(sk.InvalidInput, rule + ": 0 rows", d.energy, np.zeros((0, 3)))  # was a crash
        self.assertRaisesWith(sk.InvalidInput, rule + ": 3 rows", d.energy, np.zeros((3, 3)))  # read past U
        U = self.mesh.V.copy()
        U[5, 1] = np.nan
        self.assertRaisesWith(sk.InvalidInput, rule + ": row 5 is", d.energy, U)  # was a silent wrong value
        self.assertLess(d.energy(self.mesh.V), 1e-9)  # the rest shape costs nothing

    def test_positions_beyond_the_coordinate_range_are_refused_naming_the_vertex(self):
        # Finite but beyond +-1e100: energy() was inf, and a warm start threw SolverError after the
        # solve and left the skeleton points non-finite, so that every later warm start threw too.
        capsule = sk.make_capsule(1, 8, 16, 24)
        c = sk.parse_constraints(BEND).resolve(capsule)
        d = sk.Deformer(capsule, sk.correlate_skeleton(capsule, sk.capsule_skeleton()), method="skeleton-arap")
        d.set_constraints(c.vertices)
        U, _ = d.solve(c.targets, iterations=3)
        free = next(v for v in range(capsule.vertex_count) if v not in set(c.vertices))
        far = U.copy()
        far[free, 0] = 1e200
        self.assertRaisesWith(sk.InvalidInput, "energy(): vertex %d is" % free, d.energy, far)
        self.assertRaisesWith(sk.InvalidInput, "the warm start: vertex %d is" % free, d.solve, c.targets, far, iterations=3)
        again, report = d.solve(c.targets, U, iterations=3)
        self.assertTrue(np.isfinite(again).all())
        self.assertEqual(report.handle_error, 0)

    def test_signed_volume_checks_V(self):
        rule = "V must have one row per vertex (N x 3) and be finite"
        self.assertRaisesWith(sk.InvalidInput, rule + ": 1 row,", sk.signed_volume, self.mesh, self.mesh.V[:1])
        V = self.mesh.V.copy()
        V[2, 0] = np.inf
        self.assertRaisesWith(sk.InvalidInput, rule + ": row 2 is (inf", sk.signed_volume, self.mesh, V)
        self.assertEqual(sk.signed_volume(self.mesh, self.mesh.V), sk.signed_volume(self.mesh))

    def test_a_mesh_broken_through_its_setters_is_checked_where_it_is_used(self):
        # The setters check each array alone (set V, then F); every function reading the pair checks it.
        broken = sk.make_capsule(segments=8, rings=8)
        F = broken.F.copy()  # (read-only: a change in place would not reach the mesh)
        F[0, 0] = 10**7
        broken.F = F
        bend = sk.parse_constraints(BEND)
        out_of_range = "face 0 has vertex index 10000000 out of range"
        for call in (lambda: sk.signed_volume(broken), lambda: sk.signed_volume(broken, broken.V),
                     lambda: sk.unique_edges(broken), lambda: bend.resolve(broken), lambda: sk.deform(broken, bend),
                     lambda: sk.Deformer(broken), lambda: sk.correlate_skeleton(broken, sk.capsule_skeleton()),
                     lambda: sk.extract_skeleton(broken) if sk.skeleton_extraction_available() else sk.signed_volume(broken)):
            self.assertRaisesWith(sk.InvalidInput, out_of_range, call)
        # diagnose_mesh is for bad meshes: it reports the face and reads no further.
        self.assertIn("face 0 has a vertex index out of range (10000000", sk.diagnose_mesh(broken)["problems"][0])
        fewer = sk.make_capsule(segments=8, rings=8)
        fewer.V = fewer.V[:10]
        self.assertRaisesWith(sk.InvalidInput, "out of range [0, 10)", sk.signed_volume, fewer)

    def test_shape_parameters_out_of_range(self):
        nan = float("nan")
        for call, text in ((lambda: sk.make_capsule(segments=-5), "make_capsule: segments must be at least 3"),
                           (lambda: sk.make_capsule(rings=0), "make_capsule: rings must be at least 1"),
                           (lambda: sk.make_capsule(radius=-1), "make_capsule: radius must be a finite number > 0, got -1"),
                           (lambda: sk.make_capsule(radius=nan), "radius must be a finite number > 0, got nan"),
                           (lambda: sk.make_capsule(length=0), "make_capsule: length must be a finite number > 0"),
                           (lambda: sk.make_sphere(segments=-4), "make_sphere: segments must be at least 3"),
                           (lambda: sk.make_sphere(rings=1), "make_sphere: rings must be at least 2"),
                           (lambda: sk.make_icosphere(levels=-1), "make_icosphere: levels must be in [0, 13]"),
                           (lambda: sk.make_grid(-3), "make_grid: n must be at least 1"),
                           (lambda: sk.make_grid(0), "make_grid: n must be at least 1"),
                           (lambda: sk.capsule_skeleton(0), "capsule_skeleton: length must be a finite number > 0, got 0"),
                           (lambda: sk.capsule_skeleton(nan), "capsule_skeleton: length must be a finite number > 0, got nan"),
                           (lambda: sk.make_cactus(0), "make_cactus: resolution must be in [4, 200]"),
                           (lambda: sk.make_cactus(10**6), "make_cactus: resolution must be in [4, 200] cells across the trunk, got 1000000")):
            self.assertRaisesWith(sk.InvalidInput, text, call)
        self.assertEqual(sk.make_grid(1).face_count, 2)

    def test_index_pairs_are_checked_as_faces_are(self):
        joints = [[0, 0, 0], [0, 0, 8], [0, 0, 9]]
        self.assertRaisesWith(sk.InvalidInput, "bones: expected integer joint indices, got dtype float64", sk.Skeleton,
                              joints, [[0, 1.9]])  # was truncated to [0, 1]
        self.assertRaisesWith(sk.InvalidInput, "bones: bone 1 has the index 4294967297, not a joint index", sk.Skeleton,
                              joints, [[0, 1], [1, 2**32 + 1]])  # was wrapped to 1
        self.assertRaisesWith(sk.InvalidInput, "bones: bone 0 has the index -1", sk.Skeleton, joints, [[-1, 1]])
        self.assertRaisesWith(sk.InvalidInput, "bones: expected an array of shape (n, 2), got shape (3,)", sk.Skeleton,
                              joints, [0, 1, 2])
        np.testing.assert_array_equal(sk.Skeleton(joints, np.array([[0, 1], [1, 2]], np.uint8)).bones, [[0, 1], [1, 2]])
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "lines.obj"
            points = [[0, 0, 0], [1, 0, 0]]
            self.assertRaisesWith(sk.InvalidInput, "segments: expected integer point indices", sk.write_line_set, path,
                                  points, [[0, 1.0]])
            self.assertRaisesWith(sk.InvalidInput, "segments: segment 0 has the index 1099511627776, not a point index",
                                  sk.write_line_set, path, points, [[0, 2**40]])
            sk.write_line_set(path, points, [[0, 1]])
            self.assertIn("l 1 2", path.read_text())
            self.assertRaisesWith(sk.InvalidInput, "a line set is written as OBJ, so its name must end in .obj",
                                  sk.write_line_set, Path(tmp) / "lines.off", points, [[0, 1]])
            self.assertFalse((Path(tmp) / "lines.off").exists())

    def test_unsigned_indices_are_named_as_they_are(self):
        F = self.mesh.F.astype(np.uint64)
        F[0, 0] = 2**63 + 1
        self.assertRaisesWith(sk.InvalidInput, "F: face 0 has the index 9223372036854775809, not a vertex index", sk.Mesh,
                              self.mesh.V, F)
        self.assertRaisesWith(sk.InvalidInput, "vertices[1] = 18446744073709551615 is not a vertex index",
                              sk.ResolvedConstraints, np.array([0, 2**64 - 1], np.uint64), np.zeros((2, 3)))

    def test_the_skeleton_argument(self):
        bend = sk.parse_constraints(BEND)
        for method in ("lse", "arap", "skeleton-arap"):  # its type is checked whatever the method
            self.assertRaisesWith(sk.InvalidInput, "skeleton: expected a Skeleton", sk.deform, self.mesh, bend,
                                  method=method, skeleton=42)
        unused = 'is not used: only method="skeleton-arap" uses a skeleton'
        r = sk.deform(self.mesh, bend, method="arap", skeleton=sk.capsule_skeleton(), iterations=1)
        self.assertIn("skeleton " + unused, r.warnings)
        self.assertIn("skeleton " + unused, r.report()["warnings"])
        r = sk.deform(self.mesh, bend, method="lse", skeleton="no_such_skeleton.json")  # not read, as in the CLI
        self.assertIn("skeleton=no_such_skeleton.json " + unused, r.warnings)
        self.assertEqual(sk.deform(self.mesh, bend, method="arap", iterations=1).warnings, [])
        # Other keywords the method does not use, when set, as the CLI's options.
        r = sk.deform(self.mesh, bend, method="arap", iterations=1, poisson_ratio=0.3, rays=8, volume_scale=1.2)
        self.assertEqual(r.warnings, ['rays is not used: only method="skeleton-arap" has a skeleton',
                                      'poisson_ratio is not used: only method="skeleton-arap" has a skeleton',
                                      "volume_scale is not used: there is no volume constraint (volume=)"])
        r = sk.deform(self.mesh, bend, method="lse", anderson=2)
        self.assertEqual(r.warnings, ['anderson is not used: method="lse" is one linear solve, not iterations'])
        r = sk.deform(self.mesh, bend, method="lse", iterations=50)
        self.assertEqual(r.warnings, ['iterations is not used: method="lse" is one linear solve, not iterations'])
        # The CLI's warnings of steps that change nothing (Python had none).
        self.assertIn('steps=3 with method="lse": the method is linear',
                      " ".join(sk.deform(self.mesh, bend, method="lse", steps=3).warnings))
        self.assertIn("steps=3 with iterations=0: no iteration carries",
                      " ".join(sk.deform(self.mesh, bend, method="arap", iterations=0, steps=3).warnings))
        r = sk.deform(self.mesh, bend, method="skeleton-arap", skeleton=sk.capsule_skeleton(), iterations=1,
                      coupling="one-way", axis_weight=5)
        self.assertIn("axis_weight is not used: one-way coupling", " ".join(r.warnings))
        r = sk.deform(self.mesh, bend, method="skeleton-arap", skeleton=sk.capsule_skeleton(), iterations=1,
                      poisson_ratio=0.3, volume="global", volume_scale=1.2, anderson=2)
        self.assertFalse([w for w in r.warnings if "is not used" in w], r.warnings)
        edges = sk.correlate_skeleton(self.mesh, sk.capsule_skeleton(), rays=8)
        d = sk.Deformer(self.mesh, edges, method="arap")
        self.assertEqual(d.warnings, ["skeleton_edges " + unused.replace("is not", "are not")])
        self.assertEqual(d.skeleton_point_count, 0)
        self.assertEqual(sk.Deformer(self.mesh, edges, method="skeleton-arap").warnings, [])
        self.assertEqual(sk.Deformer(self.mesh, method="arap", poisson_ratio=0.3).warnings,
                         ['poisson_ratio is not used: only method="skeleton-arap" has a skeleton'])

    def test_a_deformer_takes_a_skeleton_as_deform_does(self):
        # skeleton= as deform() takes it (a Skeleton, a file, "auto"), correlated with the
        # correlation's keywords; Deformer.skeleton_edges has the result, and the solve is
        # deform()'s to the bit.
        constraints = sk.parse_constraints(BEND).resolve(self.mesh)
        d = sk.Deformer(self.mesh, skeleton=sk.capsule_skeleton(), method="skeleton-arap", rays=12)
        expected = sk.correlate_skeleton(self.mesh, sk.capsule_skeleton(), rays=12)
        np.testing.assert_array_equal(d.skeleton_edges.edges, expected.edges)
        np.testing.assert_array_equal(d.skeleton_edges.weights, expected.weights)
        d.set_constraints(constraints.vertices)
        U, _ = d.solve(constraints.targets)
        r = sk.deform(self.mesh, constraints, method="skeleton-arap", skeleton=sk.capsule_skeleton(), rays=12)
        self.assertEqual(np.abs(U - r.U).max(), 0.0)
        with tempfile.TemporaryDirectory() as folder:
            path = os.path.join(folder, "capsule.skeleton.json")
            sk.capsule_skeleton().write(path)
            from_file = sk.Deformer(self.mesh, skeleton=path, method="skeleton-arap", rays=12)
            np.testing.assert_array_equal(from_file.skeleton_edges.edges, expected.edges)
            self.assertRaisesWith(sk.IoError, "missing.json", sk.Deformer, self.mesh,
                                  skeleton=os.path.join(folder, "missing.json"), method="skeleton-arap")
        if sk.skeleton_extraction_available():
            self.assertGreater(sk.Deformer(self.mesh, skeleton="auto", method="skeleton-arap").skeleton_point_count, 0)
        given = sk.Deformer(self.mesh, expected, method="skeleton-arap")
        np.testing.assert_array_equal(given.skeleton_edges.edges, expected.edges)
        self.assertIsNone(sk.Deformer(self.mesh).skeleton_edges)
        self.assertRaisesWith(sk.InvalidInput, "needs a skeleton", sk.Deformer, self.mesh, method="skeleton-arap")
        self.assertRaisesWith(sk.InvalidInput, "give one", sk.Deformer, self.mesh, expected,
                              skeleton=sk.capsule_skeleton(), method="skeleton-arap")
        self.assertRaisesWith(sk.InvalidInput, "skeleton: expected a Skeleton", sk.Deformer, self.mesh, skeleton=42,
                              method="skeleton-arap")
        self.assertRaisesWith(sk.InvalidInput, "skeleton: an empty path", sk.Deformer, self.mesh, skeleton="",
                              method="skeleton-arap")
        self.assertEqual(sk.Deformer(self.mesh, skeleton=sk.capsule_skeleton()).warnings,
                         ['skeleton is not used: only method="skeleton-arap" uses a skeleton'])
        self.assertIn("not used with skeleton_edges",
                      " ".join(sk.Deformer(self.mesh, expected, method="skeleton-arap", rays=8).warnings))

    def test_docstrings_list_every_keyword(self):
        method_keywords = ["method", "weights", "global_step", "constraint_weight", "coupling", "skeleton_weight",
                           "fan_normalization", "axis_weight", "poisson_ratio", "fan_refresh", "volume", "volume_scale",
                           "volume_refresh", "volume_lag", "initial_guess", "free_components"]
        for keyword in ["iterations", "tolerance", "anderson", "spacing", "spacing_factor", "rays"] + method_keywords:
            self.assertIn(f"\n  {keyword}: ", sk.deform.__doc__, keyword)
        for keyword in ["skeleton_edges", "skeleton", "spacing", "spacing_factor", "rays", "joint_points"] + method_keywords:
            self.assertIn(f"\n  {keyword}: ", sk.Deformer.__init__.__doc__, keyword)
        for fn in (sk.Deformer.energy, sk.Skeleton.__init__, sk.signed_volume, sk.make_capsule, sk.make_sphere,
                   sk.make_icosphere, sk.make_grid, sk.make_cactus, sk.capsule_skeleton):
            self.assertGreater(len(fn.__doc__.split("\n", 1)[-1]), 40, fn.__name__)
        # Every property says what it holds (help() showed 26 of them bare).
        import inspect
        for name, cls in inspect.getmembers(sk, inspect.isclass):
            for attribute, value in vars(cls).items():
                if isinstance(value, property):
                    self.assertTrue((value.__doc__ or "").strip(), f"{name}.{attribute}")

    def test_bad_options(self):
        self.assertRaisesWith(sk.InvalidInput, "skeleton-arap", sk.deform, self.mesh, sk.parse_constraints(BEND),
                              method="arapp")
        self.assertRaisesWith(sk.InvalidInput, "needs a skeleton", sk.deform, self.mesh, sk.parse_constraints(BEND),
                              method="skeleton-arap")
        self.assertRaisesWith(sk.InvalidInput, "anderson", sk.deform, self.mesh, sk.parse_constraints(BEND), anderson=9)
        self.assertRaisesWith(sk.InvalidInput, "skeleton: expected a Skeleton", sk.deform, self.mesh,
                              sk.parse_constraints(BEND), method="skeleton-arap", skeleton=42)
        self.assertRaisesWith(sk.InvalidInput, "constraints: expected", sk.deform, self.mesh, 42)
        # Checked with the volume off too, as the CLI does (they were accepted with a warning).
        self.assertRaisesWith(sk.InvalidInput, "the volume scale must be a finite number > 0", sk.deform, self.mesh,
                              sk.parse_constraints(BEND), volume_scale=0)
        self.assertRaisesWith(sk.InvalidInput, "the volume refresh must be at least 1", sk.Deformer, self.mesh,
                              volume_refresh=0)
        self.assertRaisesWith(sk.InvalidInput, "spacing and spacing_factor: give one", sk.deform, self.mesh,
                              sk.parse_constraints(BEND), method="skeleton-arap", skeleton=sk.capsule_skeleton(),
                              spacing=0.5, spacing_factor=2)
        r = sk.deform(self.mesh, sk.parse_constraints(BEND), iterations=1, method="skeleton-arap",
                      skeleton=sk.capsule_skeleton(), volume_lag=True)
        self.assertIn('volume_lag is not used: there is no volume constraint (volume=)', r.warnings)

    def test_volume_on_an_open_mesh_is_refused(self):
        grid = sk.make_grid(4)
        self.assertRaisesWith(sk.MeshError, "volume", sk.Deformer, grid, volume="global")

    def test_files(self):
        e = self.assertRaisesWith(sk.IoError, "no_such_mesh.obj", sk.read_mesh, "no_such_mesh.obj")
        self.assertIsInstance(e, OSError)
        with tempfile.TemporaryDirectory() as tmp:
            bad = Path(tmp) / "bad.obj"
            bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n")
            self.assertRaisesWith(sk.InvalidInput, "bad.obj:4", sk.read_mesh, bad)
            good = Path(tmp) / "good.obj"
            good.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
            self.assertRaisesWith(sk.InvalidInput, "good.obj: no rig", sk.rig_skeleton, sk.read_mesh(good))
            good.unlink()
            # A failed write leaves nothing behind.
            with self.assertRaises(sk.IoError):
                sk.write_mesh(Path(tmp) / "missing_folder" / "out.obj", self.mesh)
            self.assertEqual(sorted(p.name for p in Path(tmp).iterdir()), ["bad.obj"])

    def test_a_write_that_cannot_be_made_names_the_folder(self):
        # It said "No such file or directory" (the temporary file's errno).
        points = np.zeros((2, 3))
        with tempfile.TemporaryDirectory() as tmp:
            missing = Path(tmp) / "missing"
            back = sk.read_mesh(self._written(Path(tmp) / "m.obj"))
            for write, name in ((lambda p: sk.write_mesh(p, self.mesh), "out.obj"),
                                (lambda p: back.write(p, back.V), "out.off"),
                                (lambda p: sk.write_line_set(p, points, [[0, 1]]), "lines.obj")):
                e = self.assertRaisesWith(sk.IoError, f"{missing / name}: the folder {missing} does not exist",
                                          write, missing / name)
                self.assertIsInstance(e, OSError)
            self.assertEqual(sorted(p.name for p in Path(tmp).iterdir()), ["m.obj"])

    def test_constraints_and_skeletons_are_written_and_read_back(self):
        # They had only to_json(): users wrote them with open(), which leaves a partial file
        # when the write fails. write() checks the folder and replaces the file whole.
        constraints = sk.parse_constraints('{"groups": [{"name": "a", "select": {"vertices": [0, 1]}}]}')
        skeleton = sk.Skeleton([[0, 0, 0], [0, 0, 1]], [[0, 1]])
        with tempfile.TemporaryDirectory() as tmp:
            constraints.write(Path(tmp) / "c.json")
            skeleton.write(Path(tmp) / "s.json")
            self.assertEqual(sk.read_constraints(Path(tmp) / "c.json").group_names, ["a"])
            np.testing.assert_array_equal(sk.read_skeleton(Path(tmp) / "s.json").joints, skeleton.joints)
            missing = Path(tmp) / "missing"
            for write, name in ((constraints.write, "c.json"), (skeleton.write, "s.json")):
                self.assertRaisesWith(sk.IoError, f"{missing / name}: the folder {missing} does not exist", write,
                                      missing / name)
            # JSON under another format's name (c.obj) is refused, as the CLI and the viewer
            # refuse it (it was written).
            for write, name, what in ((constraints.write, "c.obj", "constraints"), (skeleton.write, "s.obj", "skeleton")):
                self.assertRaisesWith(sk.InvalidInput, f"{what} {Path(tmp) / name}: it is written as JSON", write,
                                      Path(tmp) / name)
            self.assertEqual(sorted(p.name for p in Path(tmp).iterdir()), ["c.json", "s.json"])

    def test_a_mesh_file_is_not_written_over_the_files_it_was_read_from(self):
        # MeshFile.write replaced the file it was read from, and a .gltf's buffer: the CLI's
        # rule (no output replaces an input) holds here too, naming both files.
        with tempfile.TemporaryDirectory() as tmp:
            path = self._written(Path(tmp) / "m.obj")
            before = path.read_bytes()
            f = sk.read_mesh(path)
            for target in (path, Path(tmp) / "." / "m.obj"):
                self.assertRaisesWith(sk.InvalidInput, f"output mesh {target} is the input mesh {path}: an output may not "
                                      "replace an input; give another file name", f.write, target, f.V + 1)
            self.assertEqual(path.read_bytes(), before)
            f.write(Path(tmp) / "moved.obj", f.V + 1)  # another name is written
            if sk.have_scene_formats():
                model, data = Path(tmp) / "model.gltf", Path(tmp) / "data.bin"
                sk.write_mesh(model, self.mesh)
                (Path(tmp) / "model.bin").rename(data)
                model.write_text(model.read_text().replace('"model.bin"', '"data.bin"'))
                scene, data_before = sk.read_mesh(model), data.read_bytes()
                self.assertRaisesWith(sk.InvalidInput, f"{data} (written with the output mesh {Path(tmp) / 'data.gltf'}) is a "
                                      f"file that the input mesh {model} reads", scene.write, Path(tmp) / "data.gltf", scene.V)
                self.assertEqual(data.read_bytes(), data_before)
                self.assertFalse((Path(tmp) / "data.gltf").exists())

    def test_a_device_is_written_in_place(self):
        # A link to /dev/full was replaced by the file (the full disk went unnoticed) and one
        # to /dev/null too: a device or a pipe is written as it is, a rename would replace it.
        with tempfile.TemporaryDirectory() as tmp:
            full, null = Path(tmp) / "full.obj", Path(tmp) / "null.obj"
            full.symlink_to("/dev/full")
            null.symlink_to("/dev/null")
            self.assertRaisesWith(sk.IoError, f"cannot write {full}: No space left on device", sk.write_mesh, full, self.mesh)
            sk.write_line_set(null, np.zeros((2, 3)), [[0, 1]])
            self.assertTrue(full.is_symlink() and null.is_symlink())
            self.assertEqual(sorted(p.name for p in Path(tmp).iterdir()), ["full.obj", "null.obj"])

    def _written(self, path):
        sk.write_mesh(path, self.mesh)
        return path

    def test_bad_skeleton(self):
        self.assertRaisesWith(sk.InvalidInput, "bone 0", sk.parse_skeleton, '{"joints": [[0,0,0],[0,0,1]], "bones": [[0,5]]}')
        self.assertRaisesWith(sk.InvalidInput, "bone", sk.Skeleton, [[0, 0, 0], [0, 0, 0]], [[0, 1]])
        outside = sk.Skeleton([[10, 10, 0], [10, 10, 8]], [[0, 1]])
        self.assertRaisesWith(sk.InvalidInput, "outside", sk.correlate_skeleton, self.mesh, outside)


class Measures(TestCase):
    """The report's figures of any positions, as an animation reads them every frame."""

    def setUp(self):
        self.mesh = sk.make_capsule(segments=16, rings=24)
        self.bend = sk.parse_constraints(BEND)
        self.c = self.bend.resolve(self.mesh)

    def test_measure_deformation_gives_the_report_figures(self):
        r = sk.deform(self.mesh, self.bend, iterations=5)
        meter = sk.DeformationMeter(self.mesh)
        for e in (sk.measure_deformation(self.mesh, r.U, self.c.vertices, self.c.targets),
                  meter.measure(r.U, self.c.vertices, self.c.targets)):
            self.assertEqual(e.volume_error, r.volume_error)
            self.assertEqual(e.edge_error, r.edge_error)
            self.assertEqual(e.handle_error, r.handle_error)
            self.assertEqual(e.folded_edges, r.report()["folded_edges"])
            self.assertEqual(e.volume_rest, r.volume_rest)
            self.assertIn("volume error", repr(e))
        # Without the constraints: no handle error; the rest shape has no error at all.
        self.assertEqual(meter.measure(r.U).handle_error, 0)
        rest = meter.measure(self.mesh.V)
        self.assertEqual((rest.volume_error, rest.edge_error, rest.folded_edges), (0, 0, 0))

    def test_an_open_mesh_has_no_volume_figures(self):
        # The capsule with two faces taken out encloses no volume: its "volume error" was a
        # number that measured nothing. Now None, here and in the report, with a warning.
        open_mesh = sk.Mesh(self.mesh.V, self.mesh.F[:-2])
        r = sk.deform(open_mesh, self.bend, iterations=3)
        self.assertIsNone(r.volume_error)
        self.assertIsNone(r.volume)
        self.assertIsNone(r.report()["volume_error"])
        self.assertTrue(any("an open surface encloses no volume" in w for w in r.warnings), r.warnings)
        e = sk.DeformationMeter(open_mesh).measure(r.U)
        self.assertFalse(e.volume_defined)
        self.assertIsNone(e.volume_rest)
        self.assertIn("volume error none", repr(e))
        self.assertTrue(sk.DeformationMeter(self.mesh).measure(self.mesh.V).volume_defined)

    def test_measures_check_their_arguments(self):
        meter = sk.DeformationMeter(self.mesh)
        for measure in (lambda *a: sk.measure_deformation(self.mesh, *a), meter.measure):
            self.assertRaisesWith(sk.InvalidInput, "U must have one row per vertex", measure, self.mesh.V[:-1])
            self.assertRaisesWith(sk.InvalidInput, "give both", measure, self.mesh.V, self.c.vertices)
            V = self.mesh.V.copy()
            V[4, 1] = np.nan
            self.assertRaisesWith(sk.InvalidInput, "row 4", measure, V)
            self.assertRaisesWith(sk.InvalidInput, "target", measure, self.mesh.V, self.c.vertices, self.c.targets[:-1])
            # A NaN target dropped out of the maximum: a handle error of 0 for a target nowhere.
            targets = self.c.targets.copy()
            targets[3, 0] = np.nan
            self.assertRaisesWith(sk.InvalidInput, "(row 3)", measure, self.mesh.V, self.c.vertices, targets)


class ReturnedArrays(TestCase):
    def test_arrays_made_anew_at_each_access_are_read_only(self):
        # A change in place of such a copy changed nothing, silently (`r.U[:] = 0` left r.U
        # as it was); like Mesh.V, they refuse it, and a copy can be changed.
        mesh = sk.make_capsule(segments=16, rings=24)
        r = sk.deform(mesh, sk.parse_constraints(BEND), method="skeleton-arap", skeleton=sk.capsule_skeleton(), iterations=2)
        edges = r.skeleton_edges
        d = sk.Deformer(mesh, edges, method="skeleton-arap")
        for name, array in (("U", r.U), ("skeleton_positions", r.skeleton_positions), ("bones", sk.capsule_skeleton().bones),
                            ("edges", edges.edges), ("weights", edges.weights), ("axis_edges", edges.axis_edges),
                            ("Deformer.skeleton_positions", d.skeleton_positions)):
            self.assertFalse(array.flags.writeable, name)
            with self.assertRaises(ValueError, msg=name):
                array[...] = 0
            copy = array.copy()
            copy[...] = 0
            self.assertFalse(copy.any(), name)
        self.assertTrue(r.U.any())


class Progress(TestCase):
    """A long solve can be followed and stopped: a progress callback, Ctrl-C."""

    def setUp(self):
        self.mesh = sk.make_capsule(segments=8, rings=8)
        self.c = sk.parse_constraints(BEND).resolve(self.mesh)
        self.d = sk.Deformer(self.mesh)
        self.d.set_constraints(self.c.vertices)

    def test_progress_is_called_after_every_iteration(self):
        seen = []
        U, report = self.d.solve(self.c.targets, iterations=7, anderson=0, progress=lambda it, e: seen.append((it, e)))
        self.assertEqual([it for it, _ in seen], list(range(7)))
        self.assertEqual([e for _, e in seen], report.energy[:7])
        r = sk.deform(self.mesh, self.c, iterations=4, progress=lambda it, e: seen.append(it))
        self.assertEqual(seen[7:], [0, 1, 2, 3])
        self.assertRaisesWith(sk.InvalidInput, "progress: expected a callable", self.d.solve, self.c.targets, progress=3)

    def test_an_exception_of_the_callback_stops_the_solve_and_reaches_the_caller(self):
        expected, _ = self.d.solve(self.c.targets, iterations=10)
        done = []

        def stop_at_3(it, energy):
            done.append(it)
            if it == 3:
                raise RuntimeError("enough")

        for solve in (lambda: self.d.solve(self.c.targets, iterations=1000, progress=stop_at_3),
                      lambda: sk.deform(self.mesh, self.c, iterations=1000, progress=stop_at_3)):
            done.clear()
            self.assertRaisesWith(RuntimeError, "enough", solve)
            self.assertEqual(done, [0, 1, 2, 3])
        # The deformer is as after any failed solve: a cold start gives what it gave.
        U, _ = self.d.solve(self.c.targets, iterations=10)
        np.testing.assert_array_equal(U, expected)

    def test_a_call_into_the_deformer_from_its_own_callback_is_refused_not_a_hang(self):
        # The callback runs inside solve(), which holds the deformer's lock: waiting for
        # it hung the interpreter for good.
        expected, _ = self.d.solve(self.c.targets, iterations=6, anderson=0)
        calls = {"energy": lambda: self.d.energy(self.mesh.V),
                 "solve": lambda: self.d.solve(self.c.targets, iterations=1),
                 "set_constraints": lambda: self.d.set_constraints(self.c.vertices),
                 "skeleton_positions": lambda: self.d.skeleton_positions}
        for name, call in calls.items():
            done = []

            def calling(it, energy):
                done.append(it)
                call()

            with self.subTest(name):
                self.assertRaisesWith(sk.InvalidInput, "this Deformer is in its solve() (the call came from solve's "
                                      "progress callback): call it after solve() returns",
                                      self.d.solve, self.c.targets, iterations=6, anderson=0, progress=calling)
                self.assertEqual(done, [0])
                U, _ = self.d.solve(self.c.targets, iterations=6, anderson=0)
                np.testing.assert_array_equal(U, expected)
        # Another deformer is free to use.
        other = sk.Deformer(self.mesh)
        other.set_constraints(self.c.vertices)
        energies = []
        self.d.solve(self.c.targets, iterations=2, progress=lambda it, e: energies.append(other.energy(self.mesh.V)))
        self.assertEqual(len(energies), 2)

    @unittest.skipUnless(hasattr(BaseException, "add_note"), "the note needs Python 3.11")
    def test_ctrl_c_stops_a_long_solve_without_a_callback(self):
        # Before, the solve (the GIL released) ran to its end and only then did Python see
        # the signal. The note says how far it went: well before the end.
        _, report = self.d.solve(self.c.targets, iterations=200)
        iterations = int(20 / report.seconds_per_iteration)  # some 20 s to the end
        previous = signal.signal(signal.SIGINT, signal.default_int_handler)
        timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
        try:
            timer.start()
            with self.assertRaises(KeyboardInterrupt) as ctx:
                self.d.solve(self.c.targets, iterations=iterations)
        finally:
            timer.cancel()
            signal.signal(signal.SIGINT, previous)
        notes = getattr(ctx.exception, "__notes__", [])
        self.assertEqual(len(notes), 1, notes)
        done, of = map(int, notes[0].removeprefix("skelarap: the solve stopped after ").removesuffix(" iterations").split(" of "))
        self.assertEqual(of, iterations)
        self.assertLess(done, iterations // 2)
        # And the deformer goes on.
        U, report = self.d.solve(self.c.targets, iterations=3)
        self.assertEqual(report.iterations, 3)


    @unittest.skipUnless(sk.skeleton_extraction_available(), "the extraction needs CGAL")
    def test_the_skeleton_extraction_can_be_followed_and_stopped(self):
        # The flow ran to its end (7 s on the armadillo) whatever Python asked; now each
        # step calls progress(steps), and its exception (or Ctrl-C's) stops it. A later
        # extraction gives the same skeleton to the bit.
        cactus = sk.make_cactus()
        steps = []
        expected = sk.extract_skeleton(cactus, progress=steps.append)
        self.assertGreater(len(steps), 3)
        self.assertEqual(steps, list(range(1, len(steps) + 1)))

        def stop_at_3(done):
            if done == 3:
                raise RuntimeError("enough")

        self.assertRaisesWith(RuntimeError, "enough", sk.extract_skeleton, cactus, progress=stop_at_3)
        again = sk.extract_skeleton(cactus)
        np.testing.assert_array_equal(again.joints, expected.joints)
        np.testing.assert_array_equal(again.bones, expected.bones)
        self.assertRaisesWith(sk.InvalidInput, "progress: expected a callable (steps) or None",
                              sk.extract_skeleton, cactus, progress=3)

    @unittest.skipUnless(sk.skeleton_extraction_available(), "the extraction needs CGAL")
    def test_ctrl_c_stops_the_extraction_of_skeleton_auto(self):
        # deform(skeleton="auto") and Deformer(skeleton="auto") extract with a flow that
        # checks for Ctrl-C: the signal, 0.3 s in, stops them well before the extraction's
        # end (some 4.5 s on the armadillo; without the check Python saw the signal only
        # then). The check runs between CGAL's steps, and the armadillo's first contraction
        # step is 40% of the whole (55% under the sanitizers): the bound is half-way from
        # the end of that step to the end, not half the whole (which a loaded sanitizer run
        # missed, 19.6 s against 17.8).
        path = SHARED_DIR / "meshes" / "armadillo.obj"
        if not path.exists():
            self.skipTest(f"missing {path}")
        armadillo = sk.read_mesh(str(path)).mesh
        start = time.perf_counter()
        step_ends = []
        sk.extract_skeleton(armadillo, progress=lambda steps: step_ends.append(time.perf_counter() - start))
        whole = time.perf_counter() - start
        bound = step_ends[0] + (whole - step_ends[0]) / 2
        hands = sk.ResolvedConstraints([0], armadillo.V[[0]])
        for run in (lambda: sk.deform(armadillo, hands, method="skeleton-arap", skeleton="auto"),
                    lambda: sk.Deformer(armadillo, skeleton="auto", method="skeleton-arap")):
            previous = signal.signal(signal.SIGINT, signal.default_int_handler)
            timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
            try:
                start = time.perf_counter()
                timer.start()
                with self.assertRaises(KeyboardInterrupt):
                    run()
                self.assertLess(time.perf_counter() - start, bound)
            finally:
                timer.cancel()
                signal.signal(signal.SIGINT, previous)


class Discoverability(TestCase):
    """What a user sees in a REPL: reprs, signatures with Python names, docstrings."""

    def test_reprs_say_what_the_object_is(self):
        mesh = sk.make_capsule(segments=8, rings=8)
        bend = sk.parse_constraints(BEND)
        c = bend.resolve(mesh)
        d = sk.Deformer(mesh)
        self.assertEqual(repr(d), "<skelarap.Deformer arap, 90 vertices, no constraints set>")
        d.set_constraints(c.vertices)
        _, report = d.solve(c.targets, iterations=3, anderson=0)
        edges = sk.correlate_skeleton(mesh, sk.capsule_skeleton())
        r = sk.deform(mesh, bend, iterations=2)
        expected = {
            mesh: "<skelarap.Mesh 90 vertices, 176 faces>",
            sk.capsule_skeleton(): "<skelarap.Skeleton 2 joints, 1 bone>",
            bend: "<skelarap.ConstraintSet 2 groups: base (anchor), top>",
            c: f"<skelarap.ResolvedConstraints {len(c.vertices)} constrained vertices in 2 groups>",
            report: "<skelarap.SolveReport 3 iterations, energy ",
            edges: f"<skelarap.SkeletonEdges {len(edges.points)} points, {len(edges.edges)} edges, spacing ",
            r: "<skelarap.DeformResult 90 vertices, volume error ",
            d: "<skelarap.Deformer arap, 90 vertices>",
        }
        for obj, start in expected.items():
            self.assertTrue(repr(obj).startswith(start), (repr(obj), start))
        if (SHARED_DIR / "bench").is_dir():
            f = sk.read_mesh(SHARED_DIR / "bench/meshes/capsule_434.off")
            self.assertEqual(repr(f), "<skelarap.MeshFile 'capsule_434.off': 434 vertices, 864 faces>")

    def test_signatures_name_python_types_and_everything_is_documented(self):
        for name in dir(sk):
            obj = getattr(sk, name)
            if name.startswith("__") or not callable(obj):
                continue
            self.assertTrue((obj.__doc__ or "").strip(), name)
            members = [getattr(obj, k) for k in vars(obj) if not k.startswith("_")] if isinstance(obj, type) else [obj]
            for member in members:
                doc = getattr(member, "__doc__", "") or ""
                self.assertNotIn("skelarap::", doc, f"{name}: {doc[:120]}")
                self.assertNotIn(": handle", doc, f"{name}: {doc[:120]}")  # (Mesh(V: handle, F: handle))
                if callable(member) and not isinstance(obj, type):
                    self.assertGreater(len(doc.split("\n", 1)[-1].strip()), 20, name)  # more than the signature

    def test_none_for_an_array_is_named_as_none(self):
        # numpy made None an object array of shape (): "got shape ()".
        self.assertRaisesWith(sk.InvalidInput, "V: expected an array of shape (n, 3), got None", sk.Mesh, None,
                              [[0, 1, 2]])

    def test_index_errors_say_how_to_get_indices(self):
        mesh = sk.make_capsule(segments=8, rings=8)
        self.assertRaisesWith(sk.InvalidInput, ".astype(int)", sk.Mesh, mesh.V, mesh.F.astype(float))
        self.assertRaisesWith(sk.InvalidInput, "(with fractions: not indices)", sk.Mesh, mesh.V, mesh.F + 0.5)
        d = sk.Deformer(mesh)
        self.assertRaisesWith(sk.InvalidInput, "np.flatnonzero(mask)", d.set_constraints, mesh.V[:, 2] > 7)


class ConstraintsInCode(TestCase):
    def test_a_constraint_set_from_a_dict_with_numpy_values(self):
        mesh = sk.make_capsule(segments=16, rings=24)
        V = mesh.V
        top = np.flatnonzero(V[:, 2] > 8)
        built = sk.ConstraintSet({"groups": [
            {"name": "base", "select": {"box": {"min": np.array([-2, -2, -2]), "max": [2, 2, 0]}}},
            {"name": "top", "select": {"vertices": top}, "translate": np.array([5.0, 0, -3])},
            {"name": "tip", "select": {"vertices": [np.int64(top[0] - 1)]}}]})
        self.assertEqual(built.group_names, ["base", "top", "tip"])
        c = built.resolve(mesh)
        np.testing.assert_array_equal(c.targets[np.array(c.group) == 1], V[top] + [5, 0, -3])
        again = sk.ConstraintSet(built.to_dict())
        self.assertEqual(again.to_json(), built.to_json())
        self.assertRaisesWith(sk.InvalidInput, "top", sk.ConstraintSet,
                              {"groups": [{"name": "top", "select": {"vertices": top}, "translate": [1, 2]}]})
        self.assertRaisesWith(TypeError, "is not a JSON value", sk.ConstraintSet, {"groups": [{"select": {"vertices": {1, 2}}}]})
        # NaN and inf, which json.dumps writes as words no JSON reader takes: named as a file's are.
        self.assertRaisesWith(sk.InvalidInput, 'group "top".translate[0] (nan) is not a finite number', sk.ConstraintSet,
                              {"groups": [{"name": "top", "select": {"vertices": top}, "translate": [np.nan, 0, 0]}]})
        self.assertRaisesWith(sk.InvalidInput, 'group "group 1".select.sphere.radius (inf) is not a finite number',
                              sk.ConstraintSet, {"groups": [{"name": "top", "select": {"vertices": top}},
                                                            {"select": {"sphere": {"center": [0, 0, 0], "radius": np.float32("inf")}}}]})
        # A boolean mask where the indices were meant: named, with the way to its indices.
        self.assertRaisesWith(sk.InvalidInput, 'group "top".select.vertices: element 0 is false', sk.ConstraintSet,
                              {"groups": [{"name": "top", "select": {"vertices": V[:, 2] > 8}}]})
        self.assertRaisesWith(sk.InvalidInput, "np.flatnonzero(mask)", sk.ConstraintSet,
                              {"groups": [{"name": "top", "select": {"vertices": V[:, 2] > 8}}]})
        # A "comment" (a string) is ignored wherever it is; anything else there is refused.
        commented = sk.ConstraintSet({"comment": "by hand", "groups": [
            {"comment": "the base", "name": "base", "select": {"vertices": [0], "comment": "one vertex"}}]})
        self.assertEqual(commented.group_names, ["base"])
        self.assertRaisesWith(sk.InvalidInput, 'group "base".comment: must be a string', sk.ConstraintSet,
                              {"groups": [{"comment": 1, "name": "base", "select": {"vertices": [0]}}]})


    def test_a_set_read_from_a_file_is_named_by_it_when_resolved(self):
        # Read first and resolved later (or passed to deform), its messages said
        # "constraints", not the file at fault.
        mesh = sk.make_capsule(segments=16, rings=24)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "far.json"
            path.write_text('{"groups": [{"name": "far", "select": {"box": {"min": [50, 50, 50], "max": [60, 60, 60]}}}]}')
            far = sk.read_constraints(path)
            self.assertEqual(far.source, str(path))
            self.assertRaisesWith(sk.InvalidInput, f'{path}: group "far" selects no vertex', far.resolve, mesh)
            self.assertRaisesWith(sk.InvalidInput, f'{path}: group "far" selects no vertex', sk.deform, mesh, far)
        self.assertRaisesWith(sk.InvalidInput, 'constraints: group "far" selects no vertex', sk.ConstraintSet(
            {"groups": [{"name": "far", "select": {"box": {"min": [50, 50, 50], "max": [60, 60, 60]}}}]}).resolve, mesh)


class Example(unittest.TestCase):
    def test_the_readme_example_runs(self):
        with tempfile.TemporaryDirectory() as tmp:
            out = subprocess.run([sys.executable, str(SOURCE_DIR / "examples/python/bend_capsule.py"), tmp],
                                 check=True, capture_output=True, text=True, env=os.environ.copy())
            self.assertIn("skeleton-arap", out.stdout)
            self.assertIn("frame 5", out.stdout)
            for name in ("arap.obj", "skeleton-arap.obj"):
                self.assertGreater(sk.read_mesh(Path(tmp) / name).mesh.vertex_count, 100)

    @unittest.skipUnless((SHARED_DIR / "bench").is_dir(), "needs ../shared")
    def test_the_readme_snippet_runs(self):
        readme = (SOURCE_DIR / "README.md").read_text()
        start = readme.index("```python\n", readme.index("## Python")) + len("```python\n")
        snippet = readme[start:readme.index("```", start)].replace("../shared", str(SHARED_DIR))
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run([sys.executable, "-c", snippet], check=True, cwd=tmp, capture_output=True, text=True)
            self.assertGreater(sk.read_mesh(Path(tmp) / "bent.obj").mesh.vertex_count, 4000)


if __name__ == "__main__":
    unittest.main()
