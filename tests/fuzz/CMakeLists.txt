# Fuzz targets. With ALOFT_BUILD_FUZZERS (clang, scripts/fuzz.sh) each is a
# libFuzzer binary; in every other build each replays its checked-in
# corpus (corpus/<target>/) and the inputs of past findings
# (regressions/<target>/) as a ctest, so that no finding comes back.
set(ALOFT_FUZZ_DEPS_request_fuzz aloft::server_core gRPC::grpc++)
set(ALOFT_FUZZ_DEPS_decoder_fuzz aloft::server_core aloft::client aloft::map)

foreach(target request_fuzz decoder_fuzz)
  if(ALOFT_BUILD_FUZZERS)
    add_executable(${target} ${target}.cc)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${target}_replay ${target}.cc replay_main.cc)
    set(target ${target}_replay)
  endif()
  string(REGEX REPLACE "_replay$" "" name ${target})
  target_link_libraries(${target} PRIVATE ${ALOFT_FUZZ_DEPS_${name}})
  aloft_warnings(${target})
  if(NOT ALOFT_BUILD_FUZZERS)
    add_test(NAME ${target} COMMAND ${target} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}
                                              ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    set_tests_properties(${target} PROPERTIES TIMEOUT 300)
  endif()
endforeach()

# Writes the seed corpus (checked in under corpus/): one well-formed input
# per RPC and per decoder.
if(ALOFT_BUILD_FUZZERS OR ALOFT_BUILD_BENCHMARKS)
  add_executable(make_fuzz_seeds make_seeds.cc)
  target_link_libraries(make_fuzz_seeds PRIVATE aloft::server_core aloft::client aloft::map)
  aloft_warnings(make_fuzz_seeds)
endif()
