find_package(Boost 1.74 REQUIRED COMPONENTS program_options)

# The `mvs2` tool: each cli_*.cc registers its subcommands with MVS2_COMMAND.
add_executable(mvs2
  mvs2_main.cc
  command.cc
  # colmap_plugin commands
  cli_model.cc
  cli_sfm.cc
  # synthetic scenes and evaluation
  cli_synth.cc
  cli_eval.cc
  # fusion commands
  cli_fusion.cc
)
target_link_libraries(mvs2 PRIVATE mvs2_colmap_plugin Boost::program_options)
target_include_directories(mvs2 PRIVATE ${PROJECT_SOURCE_DIR})
mvs2_target_warnings(mvs2)

# Synthetic scenes with exact ground truth, and the evaluation tools (mvs2 synth, mvs2 eval).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs imgproc)
find_package(PCL 1.13 REQUIRED COMPONENTS common io kdtree search)
mvs2_library(mvs2_pipelines
  SOURCES
    eval_cloud.cc
    eval_depth.cc
    stereo_fusion.cc
    synth_camera_path.cc
    synth_geometry.cc
    synth_render.cc
    synth_scene.cc
    synth_texture.cc
    synth_workspace.cc
    synth_writer.cc
  PUBLIC_LIBS mvs2_core mvs2_colmap_plugin mvs2_fusion
  PRIVATE_LIBS ${OpenCV_LIBS} ${PCL_LIBRARIES})
target_include_directories(mvs2_pipelines SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS} ${PCL_INCLUDE_DIRS})
target_link_libraries(mvs2 PRIVATE mvs2_pipelines)

if(MVS2_BUILD_TESTS)
  mvs2_test(synth_eval_test
    SOURCES
      cli_synth_eval_test.cc
      eval_cloud_test.cc
      eval_depth_test.cc
      synth_geometry_test.cc
      synth_render_test.cc
    LIBS mvs2_pipelines ${OpenCV_LIBS})
  target_include_directories(synth_eval_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  # The CLI tests run the real binary.
  add_dependencies(synth_eval_test mvs2)
  mvs2_test(stereo_fusion_test
    SOURCES
      stereo_fusion_test.cc
      synth_sfm_test.cc
    LIBS mvs2_pipelines)
  add_dependencies(stereo_fusion_test mvs2)
endif()
