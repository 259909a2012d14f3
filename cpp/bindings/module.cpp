// romo._core: the compiled kernels. One binding file per kernel family.
#include <pybind11/pybind11.h>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace py = pybind11;

namespace romo::bind {
void bind_sinkhorn(py::module_& m);
void bind_knn(py::module_& m);
void bind_tracklets(py::module_& m);
void bind_kinematics(py::module_& m);
void bind_skinning(py::module_& m);
void bind_rigid(py::module_& m);
}  // namespace romo::bind

PYBIND11_MODULE(_core, m) {
  m.doc() = "romo's compiled kernels (C++17, Eigen, nanoflann, OpenMP). Arrays in and out are numpy; "
            "float kernels take float32 or float64 and answer in the same precision.";
  m.def("has_openmp", [] {
#ifdef _OPENMP
    return true;
#else
    return false;
#endif
  }, "Whether the kernels were built with OpenMP (parallel over frames).");
  m.def("get_num_threads", [] {
#ifdef _OPENMP
    return omp_get_max_threads();
#else
    return 1;
#endif
  }, "Number of threads the kernels use (OMP_NUM_THREADS by default).");
  m.def("set_num_threads", [](int n) {
    if (n < 1) throw py::value_error("set_num_threads: expected n >= 1, got " + std::to_string(n));
#ifdef _OPENMP
    omp_set_num_threads(n);
#endif
  }, py::arg("n"), "Set the number of threads the kernels use (no effect without OpenMP).");
  romo::bind::bind_sinkhorn(m);
  romo::bind::bind_knn(m);
  romo::bind::bind_tracklets(m);
  romo::bind::bind_kinematics(m);
  romo::bind::bind_skinning(m);
  romo::bind::bind_rigid(m);
}
