#!/usr/bin/env bash
# Install the Debian 12 packages meld needs to build its tests, examples and benchmarks.
set -euo pipefail
# SuiteSparse (CHOLMOD, UMFPACK) on OpenBLAS is optional for the library (found with find_package,
# switched off when absent); installed here because the examples' default solver for unsymmetric
# tangents is UMFPACK when present, about 3 times faster than Eigen's SparseLU on refined EFG zones.
# OpenBLAS's OpenMP variant shares meld's OpenMP threads instead of starting its own.
# python3-vtk9: tests/io/test_vtu.cpp reads the written .vtu/.pvd back with VTK's own reader.
# PETSc (petsc-dev: PETSc 3.18 with MUMPS and hypre, on Open MPI) is optional too (found through
# pkg-config): --solver petsc, and the tests of meld::Petsc (tests/petsc/); openmpi-bin is the MPI
# runtime (mpirun), pkg-config finds PETSc. libmetis-dev (METIS 5) partitions the cells of distributed
# runs (optional: coordinate bisection without it; Debian's PETSc has no METIS of its own).
packages=(cmake g++ make libeigen3-dev libnanoflann-dev doctest-dev libbenchmark-dev
  libsuitesparse-dev libopenblas-openmp-dev python3-vtk9 petsc-dev openmpi-bin pkg-config libmetis-dev)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
fi
