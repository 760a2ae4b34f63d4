find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs imgproc)
find_package(Ceres REQUIRED)

mvs2_library(mvs2_colmap_plugin
  SOURCES
    alignment.cc
    colmap_runner.cc
    dense_io.cc
    depth_range.cc
    model_stats.cc
    sparse_model.cc
    view_selection.cc
  PUBLIC_LIBS mvs2_core
  PRIVATE_LIBS ${OpenCV_LIBS} Ceres::ceres)
target_include_directories(mvs2_colmap_plugin SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

if(MVS2_BUILD_TESTS)
  mvs2_test(colmap_plugin_test
    SOURCES
      alignment_test.cc
      colmap_runner_test.cc
      dense_io_colmap_test.cc
      dense_io_test.cc
      depth_range_test.cc
      sparse_model_test.cc
      testing.cc
      view_selection_test.cc
    LIBS mvs2_colmap_plugin)
endif()

if(MVS2_BUILD_TESTS)
  # Command-line tests: they run the built pipelines/mvs2.
  mvs2_test(colmap_plugin_cli_test
    SOURCES
      cli_model_test.cc
      testing.cc
    LIBS mvs2_colmap_plugin)
  add_dependencies(colmap_plugin_cli_test mvs2)
endif()
