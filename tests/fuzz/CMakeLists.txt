# The fuzzed readers as functions over bytes (targets.h): linked by the regression test in every build and, with
# -DMVS2_FUZZ=ON (clang), by one libFuzzer executable per target and the seed writer. See README.md.
add_library(mvs2_fuzz_targets STATIC targets.cc)
# libtiff: the header check of the image target's known bug (targets.cc, kKnownBugPixels).
find_package(TIFF REQUIRED)
target_link_libraries(mvs2_fuzz_targets PUBLIC mvs2_colmap_plugin PRIVATE TIFF::TIFF)
mvs2_target_warnings(mvs2_fuzz_targets)

if(MVS2_FUZZ)
  set(MVS2_FUZZ_TARGETS sparse_bin sparse_txt dense_map patch_match_cfg fusion_cfg ply fused_ply consistency_graph
      image)
  foreach(name IN LISTS MVS2_FUZZ_TARGETS)
    add_executable(fuzz_${name} fuzz_${name}.cc)
    target_link_libraries(fuzz_${name} PRIVATE mvs2_fuzz_targets)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    mvs2_target_warnings(fuzz_${name})
  endforeach()
  add_executable(make_seeds make_seeds.cc)
  target_link_libraries(make_seeds PRIVATE mvs2_fuzz_targets)
  mvs2_target_warnings(make_seeds)
endif()

if(MVS2_BUILD_TESTS)
  mvs2_test(fuzz_regression_test
    SOURCES
      regression_test.cc
    LIBS mvs2_fuzz_targets)
endif()
