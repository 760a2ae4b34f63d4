# The shared test main and helpers; test executables link it through mvs2_test().
add_library(mvs2_test_main STATIC test_main.cc test_util.cc slurm_cluster.cc)
target_include_directories(mvs2_test_main PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mvs2_test_main PUBLIC GTest::gtest GTest::gmock mvs2_core)
mvs2_target_warnings(mvs2_test_main)

# The picture of docs/ARCHITECTURE.md against the includes of the whole tree.
mvs2_test(layering_test
  SOURCES
    layering_test.cc
  LIBS mvs2_core)
