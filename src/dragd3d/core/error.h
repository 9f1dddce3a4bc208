// Typed exceptions for every failure a user can cause or meet. Library code throws these; only
// app/ catches them, prints the message on one line and exits non-zero.
#pragma once

#include <stdexcept>
#include <string>

namespace dragd3d {

/// Base of every dragd3d error. `what()` is a complete, one-line message that names the file,
/// field or index and what was expected.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A user mistake in an argument, a field of a specification or an index.
class InvalidInput : public Error {
 public:
  using Error::Error;
};

/// A file that cannot be opened, read, parsed or written.
class IoError : public Error {
 public:
  using Error::Error;
};

/// A mesh whose connectivity does not allow the requested operation.
class TopologyError : public Error {
 public:
  using Error::Error;
};

/// A numerical solver that failed (factorisation not positive definite, ...).
class SolverError : public Error {
 public:
  using Error::Error;
};

/// A model folder, config or checkpoint that cannot be loaded.
class ModelLoadError : public Error {
 public:
  using Error::Error;
};

}  // namespace dragd3d
