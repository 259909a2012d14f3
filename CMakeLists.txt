cmake_minimum_required(VERSION 3.18)
project(romo_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

# Eigen: any version >= 3.3 (Eigen 5 exists, so the version is checked here, not pinned).
find_package(Eigen3 CONFIG QUIET)
if(NOT Eigen3_FOUND)
  message(FATAL_ERROR "Eigen3 (>= 3.3) not found. Install it with one of:\n"
    "  Debian/Ubuntu: sudo apt-get install libeigen3-dev\n"
    "  conda:         conda install -c conda-forge eigen\n"
    "  Homebrew:      brew install eigen")
endif()
if(Eigen3_VERSION VERSION_LESS 3.3)
  message(FATAL_ERROR "Eigen3 ${Eigen3_VERSION} is too old: romo needs >= 3.3")
endif()

# nanoflann >= 1.4 (Debian's 1.4.3 reports itself as 1.4.2).
find_package(nanoflann CONFIG QUIET)
if(NOT nanoflann_FOUND)
  message(FATAL_ERROR "nanoflann (>= 1.4) not found. Install it with one of:\n"
    "  Debian/Ubuntu: sudo apt-get install libnanoflann-dev\n"
    "  conda:         conda install -c conda-forge nanoflann\n"
    "  Homebrew:      brew install nanoflann")
endif()
if(nanoflann_VERSION VERSION_LESS 1.4)
  message(FATAL_ERROR "nanoflann ${nanoflann_VERSION} is too old: romo needs >= 1.4")
endif()

option(ROMO_OPENMP "Parallelise kernels over frames with OpenMP" ON)

pybind11_add_module(_core
  cpp/sinkhorn.cpp cpp/knn.cpp cpp/tracklets.cpp cpp/kinematics.cpp cpp/skinning.cpp cpp/rigid.cpp
  cpp/bindings/module.cpp cpp/bindings/sinkhorn.cpp cpp/bindings/knn.cpp
  cpp/bindings/tracklets.cpp cpp/bindings/kinematics.cpp cpp/bindings/skinning.cpp cpp/bindings/rigid.cpp)
target_include_directories(_core PRIVATE cpp)
target_link_libraries(_core PRIVATE Eigen3::Eigen nanoflann::nanoflann)
target_compile_definitions(_core PRIVATE EIGEN_MPL2_ONLY)

if(ROMO_OPENMP)
  find_package(OpenMP COMPONENTS CXX)
  if(OpenMP_CXX_FOUND)
    target_link_libraries(_core PRIVATE OpenMP::OpenMP_CXX)
  else()
    message(WARNING "OpenMP not found: romo._core is built single-threaded")
  endif()
endif()

install(TARGETS _core DESTINATION romo)
