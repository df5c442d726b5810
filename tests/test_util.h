#pragma once
// Shared helpers of the test suite.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <skelarap/constraints.h>
#include <skelarap/deformer.h>
#include <skelarap/io.h>
#include <skelarap/mesh.h>
#include <skelarap/shapes.h>
#include <skelarap/skeleton.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cstdio>
#include <sys/wait.h>
#include <filesystem>
#include <random>
#include <string>
#include <unistd.h>
#include <vector>

namespace skelarap::test {

/// `b` appended to `a` (b's indices shifted): a mesh of two parts.
inline Mesh concatenate(const Mesh& a, const Mesh& b) {
  Mesh m;
  m.V.resize(a.V.rows() + b.V.rows(), 3);
  m.V << a.V, b.V;
  m.F.resize(a.F.rows() + b.F.rows(), 3);
  m.F << a.F, (b.F.array() + static_cast<int>(a.V.rows())).matrix();
  return m;
}

/// A solve from the initial guess until the energy changes by less than 1e-10 relative
/// (at most 3,000 iterations), with Anderson's window `window` (0: the plain scheme).
inline SolveReport solve_until_converged(const Mesh& m, const DeformOptions& o, const ResolvedConstraints& c, int window,
                                         Eigen::MatrixX3d& U, const SkeletonEdges* skeleton = nullptr) {
  Deformer d(m, o, skeleton);
  d.set_constraints(c.vertices);
  SolveOptions so;
  so.iterations = 3000;
  so.tolerance = 1e-10;
  so.anderson_window = window;
  return d.solve(c.targets, U, so);
}

inline std::filesystem::path shared_dir() { return SKELARAP_SHARED_DIR; }

/// A real mesh from ../shared; skips the test when ../shared is not there.
#define SKELARAP_SHARED_MESH(var, relative)                                          \
  const std::filesystem::path var##_path = ::skelarap::test::shared_dir() / relative; \
  if (!std::filesystem::exists(var##_path)) GTEST_SKIP() << "missing " << var##_path; \
  const ::skelarap::Mesh var = ::skelarap::read_mesh(var##_path).mesh

/// The capsule bend of ../shared/bench/PROTOCOL.md on a given mesh.
inline ResolvedConstraints capsule_bend(const Mesh& m) {
  return resolve_constraints(parse_constraints(R"({"groups":[
      {"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
      {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},"translate":[5,0,-3]}]})"),
                             m.V);
}

/// c with every vertex of m whose z lies in [z_lo, z_hi] added, held at its rest position
/// (a group of its own, without a motion).
inline ResolvedConstraints holding_in_place(const Mesh& m, ResolvedConstraints c, double z_lo, double z_hi) {
  const int held = static_cast<int>(c.group_sizes.size());
  c.group_sizes.push_back(0);
  c.motions.emplace_back();
  for (int i = 0; i < m.vertex_count(); ++i)
    if (m.V(i, 2) >= z_lo && m.V(i, 2) <= z_hi) {
      c.vertices.push_back(i);
      c.group.push_back(held);
      ++c.group_sizes.back();
      c.targets.conservativeResize(c.targets.rows() + 1, 3);
      c.targets.bottomRows(1) = m.V.row(i);
    }
  return c;
}

/// A straight chain skeleton on the z axis: joints at the given heights, a bone
/// between each two consecutive ones (e.g. {0, 4, 8}: the capsule axis in two bones).
inline Skeleton z_axis_chain(const std::vector<double>& heights) {
  Skeleton s;
  s.joints.setZero(static_cast<Eigen::Index>(heights.size()), 3);
  for (size_t k = 0; k < heights.size(); ++k) {
    s.joints(static_cast<Eigen::Index>(k), 2) = heights[k];
    if (k > 0) s.bones.push_back({static_cast<int>(k) - 1, static_cast<int>(k)});
  }
  return s;
}

/// A fresh empty folder under the system temp dir, removed at destruction.
struct TempDir {
  std::filesystem::path path;
  TempDir() {
    static int counter = 0;
    path = std::filesystem::temp_directory_path() /
           ("skelarap-test-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() { std::filesystem::remove_all(path); }
  std::filesystem::path operator/(const std::string& name) const { return path / name; }
};

/// Names in a folder, sorted (to see that nothing, not even a temporary, was added).
inline std::vector<std::string> folder_entries(const std::filesystem::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

/// A random rotation from a fixed seed.
inline Eigen::Matrix3d random_rotation(unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  return q.normalized().toRotationMatrix();
}

/// Both ends of the capsule along z (z < 0.5 and z > 7.5) moved by one rigid motion:
/// the constrained vertices, their targets, and the rigidly moved mesh that every
/// method must then return.
struct RigidMotionCase {
  std::vector<int> vertices;
  Eigen::MatrixX3d targets, expected;
};
inline RigidMotionCase rigid_motion_of_capsule_ends(const Mesh& m, unsigned seed, const Eigen::RowVector3d& translation) {
  RigidMotionCase c;
  c.expected = (m.V * random_rotation(seed).transpose()).rowwise() + translation;
  for (int i = 0; i < m.vertex_count(); ++i)
    if (m.V(i, 2) < 0.5 || m.V(i, 2) > 7.5) c.vertices.push_back(i);
  c.targets.resize(static_cast<Eigen::Index>(c.vertices.size()), 3);
  for (size_t k = 0; k < c.vertices.size(); ++k) c.targets.row(static_cast<Eigen::Index>(k)) = c.expected.row(c.vertices[k]);
  return c;
}
/// The deformer's result for the case after iterating to convergence.
inline Eigen::MatrixX3d solve_to_convergence(Deformer& d, const RigidMotionCase& c) {
  d.set_constraints(c.vertices);
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.iterations = 2000;
  so.tolerance = 1e-14;
  d.solve(c.targets, U, so);
  return U;
}

/// Output and exit status of a shell command.
struct CliRun {
  int status = -1;
  std::string output;  // stdout and stderr
};

/// The string quoted for the shell.
inline std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}
inline std::string quote(const std::filesystem::path& p) { return quote(p.string()); }

/// Runs a shell command, capturing stdout and stderr.
inline CliRun run_command(const std::string& command) {
  CliRun r;
  FILE* p = popen((command + " 2>&1").c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buffer;
  size_t n;
  while ((n = fread(buffer.data(), 1, buffer.size(), p)) > 0) r.output.append(buffer.data(), n);
  const int status = pclose(p);
  r.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

/// Runs the skelarap CLI built with the tests (SKELARAP_CLI_PATH) with `args`.
inline CliRun cli(const std::string& args) { return run_command(quote(std::string(SKELARAP_CLI_PATH)) + " " + args); }

/// Max row distance of two position matrices.
inline double max_distance(const Eigen::MatrixX3d& A, const Eigen::MatrixX3d& B) {
  return (A - B).rowwise().norm().maxCoeff();
}

/// The mesh, the constraints' targets or the skeleton moved by t (the tests of precision
/// far from the origin).
// Six times face f's signed volume about o, in long double: a reference sum for the
// volume's round-off.
inline long double long_double_triple(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F, Eigen::Index f,
                                      const Eigen::RowVector3d& o) {
  long double p[3][3];
  for (int k = 0; k < 3; ++k)
    for (int c = 0; c < 3; ++c) p[k][c] = static_cast<long double>(V(F(f, k), c)) - o[c];
  return p[0][0] * (p[1][1] * p[2][2] - p[1][2] * p[2][1]) - p[0][1] * (p[1][0] * p[2][2] - p[1][2] * p[2][0]) +
         p[0][2] * (p[1][0] * p[2][1] - p[1][1] * p[2][0]);
}

inline Mesh translated(Mesh m, const Eigen::RowVector3d& t) {
  m.V.rowwise() += t;
  return m;
}
inline ResolvedConstraints translated(ResolvedConstraints c, const Eigen::RowVector3d& t) {
  c.targets.rowwise() += t;
  return c;
}
inline Skeleton translated(Skeleton s, const Eigen::RowVector3d& t) {
  s.joints.rowwise() += t;
  return s;
}

}  // namespace skelarap::test
