cmake_minimum_required(VERSION 3.22)  # ENVIRONMENT_MODIFICATION in tests
# C is enabled because PCL's configuration probes C; see DEVELOPERS notes.
project(mvs2 VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

# PCL drags in VTK, which we never use and which breaks configuration.
set(CMAKE_DISABLE_FIND_PACKAGE_VTK ON)

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

# -DMVS2_FUZZ=ON: a build of the libFuzzer targets of tests/fuzz only (core, colmap_plugin and the targets, with
# ASan and UBSan), not of the project; scripts/fuzz.sh configures it in build-fuzz/.
option(MVS2_FUZZ "Build only the libFuzzer targets of tests/fuzz (needs clang)" OFF)
if(MVS2_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "MVS2_FUZZ=ON needs clang (libFuzzer), but the C++ compiler is ${CMAKE_CXX_COMPILER_ID} "
                        "(${CMAKE_CXX_COMPILER}): configure a fresh build folder with CC=clang CXX=clang++")
  endif()
  set(MVS2_BUILD_TESTS OFF)  # no GoogleTest here; the regression test runs in the normal build
  # Coverage instrumentation for every object; the fuzz_* executables add libFuzzer's main when they link.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

option(MVS2_BUILD_TESTS "Build the unit and integration tests" ON)

# Project-wide warnings, applied per target so third-party code is not affected.
function(mvs2_target_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra)
endfunction()

# mvs2_library(NAME SOURCES ... PUBLIC_LIBS ... PRIVATE_LIBS ...)
function(mvs2_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_LIBS;PRIVATE_LIBS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC ${ARG_PUBLIC_LIBS} PRIVATE ${ARG_PRIVATE_LIBS})
  mvs2_target_warnings(${name})
endfunction()

if(MVS2_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # mvs2_test(NAME SOURCES ... LIBS ...): one GoogleTest executable with the shared main.
  function(mvs2_test name)
    cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
    add_executable(${name} ${ARG_SOURCES})
    target_link_libraries(${name} PRIVATE mvs2_test_main ${ARG_LIBS})
    mvs2_target_warnings(${name})
    gtest_discover_tests(${name}
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
      DISCOVERY_TIMEOUT 60
      PROPERTIES ENVIRONMENT "MVS2_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
                 ENVIRONMENT_MODIFICATION "MVS2_BUILD_DIR=set:${PROJECT_BINARY_DIR}")
  endfunction()
  add_subdirectory(tests)
endif()

add_subdirectory(core)
add_subdirectory(colmap_plugin)
if(MVS2_FUZZ OR MVS2_BUILD_TESTS)
  add_subdirectory(tests/fuzz)
endif()
if(MVS2_FUZZ)
  return()
endif()
add_subdirectory(fusion)
add_subdirectory(network)
add_subdirectory(bench)
add_subdirectory(pipelines)
