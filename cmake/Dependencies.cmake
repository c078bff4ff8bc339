# Every third-party dependency of bayesid, in one place. The Debian packages that
# provide them are listed in cmake/debian-packages.txt, which ./run installs.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED COMPONENTS filesystem program_options)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Ceres 2.0 REQUIRED)
find_package(doctest REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
find_package(Threads REQUIRED)
# The numerical core's dense kernels (framework/src/dense.cpp): OpenBLAS itself, not the
# libblas.so.3 alternative (which may be the reference BLAS or ATLAS, slower than Eigen).
find_library(BAYESID_OPENBLAS NAMES openblas)
if(NOT BAYESID_OPENBLAS)
  message(FATAL_ERROR "OpenBLAS not found (Debian: libopenblas-pthread-dev, or any libopenblas*-dev flavour)")
endif()
# MPI for distributed studies (`mpirun -np R bayesid study`): optional; without it a
# study runs on threads in one process (and --shard/--merge spread it by hand).
set(MPI_CXX_SKIP_MPICXX ON)  # the C API only (the C++ bindings are deprecated)
find_package(MPI COMPONENTS CXX QUIET)
option(BAYESID_MPI "Distribute studies over MPI ranks (needs libopenmpi-dev)" ${MPI_CXX_FOUND})
if(BAYESID_MPI AND NOT MPI_CXX_FOUND)
  message(FATAL_ERROR "BAYESID_MPI is ON but no MPI was found (Debian: libopenmpi-dev openmpi-bin)")
endif()
# Rigid-body dynamics (framework/rbd): URDF robots through urdfdom (its errors come through
# console_bridge); KDL's Newton–Euler solver is the independent reference in tests/rbd.
pkg_check_modules(URDFDOM REQUIRED IMPORTED_TARGET urdfdom console_bridge)
pkg_check_modules(OROCOS_KDL REQUIRED IMPORTED_TARGET orocos-kdl)
# MATLAB .mat files (plugins/robotdata): libmatio.
pkg_check_modules(MATIO REQUIRED IMPORTED_TARGET matio)
