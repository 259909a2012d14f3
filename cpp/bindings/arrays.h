// Boundary checks shared by the binding files: every array is checked once
// here (dtype, shape, contiguity, finiteness), so the kernels can trust it.
#pragma once
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <sstream>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

namespace romo::bind {
namespace py = pybind11;

enum class Precision { f32, f64 };

// An array argument: anything numpy.asarray takes (lists too), converted
// without changing its dtype; the checks below then name what is wrong.
struct ArrayLike : py::array {
  ArrayLike() = default;
  explicit ArrayLike(py::array a) : py::array(std::move(a)) {}
};

// Optional array arguments (None allowed) and pairs of arrays returned: typed
// so that the generated stubs read `ArrayLike | None` and `tuple[...]`.
using OptArray = std::optional<ArrayLike>;
using Pair = std::tuple<py::array, py::array>;
using Triple = std::tuple<py::array, py::array, py::array>;

inline std::string shape_str(const py::array& a) {
  std::ostringstream s;
  s << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s << (i ? ", " : "") << a.shape(i);
  s << (a.ndim() == 1 ? ",)" : ")");
  return s.str();
}

[[noreturn]] inline void fail(const std::string& msg) { throw py::value_error(msg); }

// float32 or float64, nothing else (no silent casts of ints or halves). By kind and
// size, not by identity with numpy's dtype objects: an unpickled array (from
// multiprocessing, joblib, a pickle file) has an equal dtype that is another object,
// and one in the other byte order is read through a native copy (contiguous).
inline Precision precision_of(const py::array& a, const char* name) {
  const py::dtype dt = a.dtype();
  if (dt.kind() == 'f' && dt.itemsize() == 4) return Precision::f32;
  if (dt.kind() == 'f' && dt.itemsize() == 8) return Precision::f64;
  fail(std::string(name) + ": expected a float32 or float64 array, got dtype " +
       std::string(py::str(a.dtype())));
}

inline void same_precision(const py::array& a, const char* name, Precision p) {
  if (precision_of(a, name) != p)
    fail(std::string(name) + ": dtype " + std::string(py::str(a.dtype())) +
         " differs from the first array's; pass all float arrays in one precision");
}

// C-contiguous view of `a` with the dtype checked by the caller (copies only
// when `a` is strided).
template <class T>
py::array_t<T, py::array::c_style> contiguous(const py::array& a) {
  return py::array_t<T, py::array::c_style>::ensure(a);
}

// `expected` uses -1 for "any size"; `dims` names the axes for the message.
inline void check_shape(const py::array& a, const char* name, const std::vector<py::ssize_t>& expected,
                        const char* dims) {
  bool ok = a.ndim() == static_cast<py::ssize_t>(expected.size());
  for (size_t i = 0; ok && i < expected.size(); ++i) ok = expected[i] < 0 || a.shape(i) == expected[i];
  if (!ok) fail(std::string(name) + ": expected shape " + dims + ", got " + shape_str(a));
}

template <class T>
void check_finite(const T* x, py::ssize_t n, const char* name) {
  for (py::ssize_t i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) fail(std::string(name) + ": contains NaN or inf (at flat index " + std::to_string(i) + ")");
}

// Integer arrays (counts, offsets, parents, ids): any integer dtype, read as int64.
inline py::array_t<int64_t, py::array::c_style> int64_array(const py::array& a, const char* name) {
  if (a.dtype().kind() != 'i' && a.dtype().kind() != 'u')
    fail(std::string(name) + ": expected an integer array, got dtype " + std::string(py::str(a.dtype())));
  return py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(a);
}

// Per-item valid counts: None means all `full` valid; else (B,) ints in [0, full].
inline std::vector<int64_t> counts_or_full(const OptArray& counts, py::ssize_t B, int64_t full, const char* name) {
  if (!counts.has_value()) return std::vector<int64_t>(B, full);
  const auto c = int64_array(*counts, name);
  check_shape(c, name, {B}, "(B,)");
  std::vector<int64_t> out(c.data(), c.data() + B);
  for (py::ssize_t b = 0; b < B; ++b)
    if (out[b] < 0 || out[b] > full)
      fail(std::string(name) + "[" + std::to_string(b) + "] = " + std::to_string(out[b]) + ": expected 0 <= count <= " +
           std::to_string(full));
  return out;
}

template <class T>
py::array_t<T> empty(std::vector<py::ssize_t> shape) {
  return py::array_t<T>(shape);
}

}  // namespace romo::bind

namespace pybind11::detail {
template <>
struct type_caster<romo::bind::ArrayLike> {
  PYBIND11_TYPE_CASTER(romo::bind::ArrayLike, const_name("numpy.typing.ArrayLike"));
  bool load(handle src, bool) {
    if (src.is_none()) return false;
    array a = array::ensure(src);  // clears the Python error when it cannot convert
    if (!a) return false;
    value = romo::bind::ArrayLike(std::move(a));
    return true;
  }
  static handle cast(const romo::bind::ArrayLike& a, return_value_policy, handle) { return a.inc_ref(); }
};
}  // namespace pybind11::detail
