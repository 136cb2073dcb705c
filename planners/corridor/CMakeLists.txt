find_path(QHULL_INCLUDE_DIR libqhull_r/qhull_ra.h REQUIRED)
find_library(QHULL_R_LIBRARY qhull_r REQUIRED)

aloft_library(corridor
  SOURCES cubes.cc convex_cluster.cc cluster_gpu.cc taught_corridor.cc
  DEPS aloft::search aloft::map aloft::common
  PRIVATE_DEPS ${QHULL_R_LIBRARY})
target_include_directories(aloft_corridor SYSTEM PRIVATE ${QHULL_INCLUDE_DIR})

if(ALOFT_HAVE_CUDA)
  # The kernel alone, compiled by nvcc (no Abseil, no Eigen), linked with
  # the static CUDA runtime so that no CUDA library path is needed to run.
  add_library(aloft_corridor_cuda STATIC cluster_cuda.cu)
  target_include_directories(aloft_corridor_cuda PRIVATE ${PROJECT_SOURCE_DIR})
  set_target_properties(aloft_corridor_cuda PROPERTIES CUDA_STANDARD 17 CUDA_STANDARD_REQUIRED ON
                                                       POSITION_INDEPENDENT_CODE ON)
  target_compile_options(aloft_corridor_cuda PRIVATE -Xcompiler=-Wall,-Wextra)
  if(ALOFT_WERROR)
    target_compile_options(aloft_corridor_cuda PRIVATE -Werror=all-warnings -Xcompiler=-Werror)
  endif()
  target_link_libraries(aloft_corridor_cuda PRIVATE CUDA::cudart_static)
  target_link_libraries(aloft_corridor PRIVATE aloft_corridor_cuda CUDA::cudart_static)
  target_compile_definitions(aloft_corridor PRIVATE ALOFT_HAVE_CUDA=1)
endif()
