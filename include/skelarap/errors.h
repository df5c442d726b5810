#pragma once
/// \file errors.h
/// Typed exceptions thrown by skelarap. Every message names the file and line,
/// or the vertex, face, edge, group or bone at fault.

#include <stdexcept>
#include <string>

namespace skelarap {

/// Base class of all skelarap errors.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Malformed or inconsistent input: a bad file, a bad constraint or skeleton.
class InvalidInput : public Error {
 public:
  using Error::Error;
};

/// Reading or writing a file failed (missing, unreadable, unwritable).
class IoError : public Error {
 public:
  using Error::Error;
};

/// The mesh cannot be used for the requested operation (e.g. a volume on an open mesh).
class MeshError : public Error {
 public:
  using Error::Error;
};

/// A factorization or solve failed, or produced non-finite values.
class SolverError : public Error {
 public:
  using Error::Error;
};

}  // namespace skelarap
