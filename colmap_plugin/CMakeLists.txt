find_package(Ceres REQUIRED)
# Image files through the codec libraries themselves (image_codecs.h): OpenCV's imgcodecs loads ~130 libraries.
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)
find_package(TIFF REQUIRED)
# The images table of colmap's database.db (known-pose triangulation, colmap_runner.h).
find_package(SQLite3 REQUIRED)

mvs2_library(mvs2_colmap_plugin
  SOURCES
    alignment.cc
    colmap_runner.cc
    consistency_graph.cc
    dense_io.cc
    depth_range.cc
    exif_gps.cc
    image_codecs.cc
    model_stats.cc
    ply_io.cc
    sparse_model.cc
    view_selection.cc
  PUBLIC_LIBS mvs2_core
  PRIVATE_LIBS Ceres::ceres PNG::PNG JPEG::JPEG TIFF::TIFF SQLite::SQLite3)

if(MVS2_BUILD_TESTS)
  # testing.h: generated models and model comparison for the tests of this layer and of those above it.
  add_library(mvs2_colmap_plugin_testing STATIC testing.cc)
  target_link_libraries(mvs2_colmap_plugin_testing PUBLIC mvs2_colmap_plugin mvs2_test_main)
  mvs2_target_warnings(mvs2_colmap_plugin_testing)
  mvs2_test(colmap_plugin_test
    SOURCES
      alignment_test.cc
      colmap_runner_test.cc
      consistency_graph_test.cc
      dense_io_colmap_test.cc
      dense_io_test.cc
      depth_range_test.cc
      sparse_model_test.cc
      view_selection_test.cc
    LIBS mvs2_colmap_plugin_testing)
  # OpenCV's imgcodecs is the reference decoder and encoder of these tests; PLY reader tests beside them.
  find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs)
  mvs2_test(image_codecs_test
    SOURCES
      image_codecs_test.cc
    LIBS mvs2_colmap_plugin mvs2_colmap_plugin_testing opencv_core opencv_imgcodecs PNG::PNG)
  target_include_directories(image_codecs_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
endif()
