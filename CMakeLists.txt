cmake_minimum_required(VERSION 3.25)
project(aloft VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(ALOFT_BUILD_TESTS "Build the test suite" ON)
option(ALOFT_BUILD_BENCHMARKS "Build the (slow, opt-in) benchmarks" OFF)
option(ALOFT_WERROR "Treat warnings in aloft's own code as errors" ON)
option(ALOFT_BUILD_FUZZERS "Build tests/fuzz as libFuzzer targets (clang; scripts/fuzz.sh)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

# The convex cluster kernel for the GPU (planners/corridor/cluster_cuda.cu):
# optional, built where nvcc is found; nothing else needs it, and without a
# CUDA device at run time ClusterBackend::kCuda answers UNAVAILABLE.
set(ALOFT_CUDA AUTO CACHE STRING "CUDA corridor kernel: AUTO (where nvcc is found), ON (required) or OFF")
set_property(CACHE ALOFT_CUDA PROPERTY STRINGS AUTO ON OFF)
set(ALOFT_HAVE_CUDA OFF)
if(NOT ALOFT_CUDA STREQUAL "OFF")
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    # Turing to Hopper as machine code, Hopper also as PTX for later GPUs.
    if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
      set(CMAKE_CUDA_ARCHITECTURES 75-real 80-real 90)
    endif()
    enable_language(CUDA)
    find_package(CUDAToolkit REQUIRED)
    set(ALOFT_HAVE_CUDA ON)
    if(CCACHE_PROGRAM)
      set(CMAKE_CUDA_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
    endif()
  elseif(ALOFT_CUDA STREQUAL "ON")
    message(FATAL_ERROR "ALOFT_CUDA=ON, but no CUDA compiler was found (set CMAKE_CUDA_COMPILER or put nvcc on PATH)")
  endif()
endif()
message(STATUS "aloft: CUDA corridor kernel: ${ALOFT_HAVE_CUDA}")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(absl REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC REQUIRED)
find_package(spdlog REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED)  # SHA-256 of bearer tokens (server/auth.cc)
find_package(SQLite3 REQUIRED)  # the session store (server/store/sqlite_store.cc)
find_package(ZLIB REQUIRED)     # its compressed records
find_package(PkgConfig REQUIRED)
pkg_check_modules(HIREDIS REQUIRED IMPORTED_TARGET hiredis)  # the shared session store (redis_store.cc)
find_package(NLopt REQUIRED)
find_package(Ceres REQUIRED)
# Prometheus metrics of aloftd (server/metrics.cc only).
find_package(prometheus-cpp REQUIRED)
# PCL for the point clouds files and sensors bring (io: PCD/PLY, filters:
# CropBox/VoxelGrid). Only these three libraries are linked: PCL_LIBRARIES
# would add VTK, Qt and OpenNI to every binary. (PCL's config looks for MPI
# through VTK's and reports it missing; nothing here needs it.)
find_package(PCL 1.13 REQUIRED COMPONENTS common io filters)
# /usr/include as a system directory would break libstdc++'s #include_next.
set(ALOFT_PCL_INCLUDE_DIRS ${PCL_INCLUDE_DIRS})
list(REMOVE_ITEM ALOFT_PCL_INCLUDE_DIRS /usr/include)
add_library(aloft_pcl INTERFACE)
target_include_directories(aloft_pcl SYSTEM INTERFACE ${ALOFT_PCL_INCLUDE_DIRS})
target_compile_definitions(aloft_pcl INTERFACE ${PCL_DEFINITIONS})
target_link_libraries(aloft_pcl INTERFACE ${PCL_IO_LIBRARY} ${PCL_FILTERS_LIBRARY} ${PCL_COMMON_LIBRARY})

include(cmake/aloft.cmake)

add_subdirectory(proto)
add_subdirectory(planners)
add_subdirectory(server)
add_subdirectory(clients)
add_subdirectory(load_tests)

if(ALOFT_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
