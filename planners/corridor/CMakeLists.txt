find_path(QHULL_INCLUDE_DIR libqhull_r/qhull_ra.h REQUIRED)
find_library(QHULL_R_LIBRARY qhull_r REQUIRED)

aloft_library(corridor
  SOURCES cubes.cc convex_cluster.cc taught_corridor.cc
  DEPS aloft::search aloft::map aloft::common
  PRIVATE_DEPS ${QHULL_R_LIBRARY})
target_include_directories(aloft_corridor SYSTEM PRIVATE ${QHULL_INCLUDE_DIR})

if(ALOFT_HAVE_CUDA)
  # The kernel alone, compiled by nvcc (no Abseil, no Eigen).
  add_library(aloft_corridor_kernel STATIC cluster_cuda.cu)
  target_include_directories(aloft_corridor_kernel PRIVATE ${PROJECT_SOURCE_DIR})
  set_target_properties(aloft_corridor_kernel PROPERTIES CUDA_STANDARD 17 CUDA_STANDARD_REQUIRED ON
                                                         POSITION_INDEPENDENT_CODE ON)
  target_compile_options(aloft_corridor_kernel PRIVATE -Xcompiler=-Wall,-Wextra)
  if(ALOFT_WERROR)
    target_compile_options(aloft_corridor_kernel PRIVATE -Werror=all-warnings -Xcompiler=-Werror)
  endif()
  # aloft::corridor_cuda: the device for ConvexClusterOptions::device, with
  # the static CUDA runtime (no CUDA library path needed to run). Linked
  # only by the programs that ask for a GPU, never by aloftd: the runtime's
  # static TLS comes out of every thread's stack, and the metrics server's
  # small ones then overflow.
  aloft_library(corridor_cuda SOURCES cluster_cuda_device.cc
    DEPS aloft::corridor
    PRIVATE_DEPS aloft_corridor_kernel CUDA::cudart_static)
  target_compile_definitions(aloft_corridor_cuda INTERFACE ALOFT_HAVE_CUDA=1)
endif()
