# Helpers shared by every aloft target.

# Warnings for aloft's own code (generated code and third-party headers are
# compiled without -Werror: they are not ours to fix).
function(aloft_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow
                         -Wnon-virtual-dtor -Wconversion -Wno-sign-conversion)
  if(ALOFT_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# aloft_library(<name> SOURCES ... DEPS ...) -> target aloft_<name>, alias aloft::<name>
function(aloft_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(aloft_${name} ${ARG_SOURCES})
  add_library(aloft::${name} ALIAS aloft_${name})
  target_include_directories(aloft_${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(aloft_${name} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  aloft_warnings(aloft_${name})
endfunction()

# aloft_add_test(<name> <source>... [DEPS ...] [LABELS ...] [TIMEOUT s])
# One GoogleTest executable registered with ctest as one test.
function(aloft_add_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "DEPS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gmock GTest::gtest_main)
  aloft_warnings(${name})
  add_test(NAME ${name} COMMAND ${name})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  set_tests_properties(${name} PROPERTIES TIMEOUT ${ARG_TIMEOUT} LABELS "${ARG_LABELS}")
endfunction()
