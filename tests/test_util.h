#pragma once
// Shared helpers of the test suite.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <skelarap/constraints.h>
#include <skelarap/io.h>
#include <skelarap/mesh.h>
#include <skelarap/shapes.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <random>
#include <string>
#include <unistd.h>

namespace skelarap::test {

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

/// A random rotation from a fixed seed.
inline Eigen::Matrix3d random_rotation(unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  return q.normalized().toRotationMatrix();
}

/// Max row distance of two position matrices.
inline double max_distance(const Eigen::MatrixX3d& A, const Eigen::MatrixX3d& B) {
  return (A - B).rowwise().norm().maxCoeff();
}

}  // namespace skelarap::test
