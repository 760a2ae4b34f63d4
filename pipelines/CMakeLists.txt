find_package(Boost 1.74 REQUIRED COMPONENTS program_options)

# The `mvs2` tool: each cli_*.cc registers its subcommands with MVS2_COMMAND. It does not link LibTorch (about
# 1.5-2 s to load): the network's commands (network_commands.h) are handed over by exec to `mvs2-network`, built
# beside it, so every other command starts at once.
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
  # network commands, run by mvs2-network
  cli_network_delegate.cc
)
target_link_libraries(mvs2 PRIVATE mvs2_colmap_plugin Boost::program_options)
target_include_directories(mvs2 PRIVATE ${PROJECT_SOURCE_DIR})
mvs2_target_warnings(mvs2)

# Synthetic scenes with exact ground truth, and the evaluation tools (mvs2 synth, mvs2 eval).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs imgproc)
# No PCL io (it loads VTK) and no OpenCV in mvs2_pipelines: `mvs2` starts in a few milliseconds (PLY and images
# through colmap_plugin/ply_io.h and image_codecs.h).
find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree search)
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
  PRIVATE_LIBS ${PCL_LIBRARIES})
target_include_directories(mvs2_pipelines SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(mvs2 PRIVATE mvs2_pipelines)

# `mvs2 patch_match_stereo`: the network's depth maps for a COLMAP dense workspace (with test-time adaptation).
mvs2_library(mvs2_depth
  SOURCES
    patch_match_stereo.cc
  PUBLIC_LIBS mvs2_core mvs2_colmap_plugin mvs2_network
  PRIVATE_LIBS ${OpenCV_LIBS})
target_include_directories(mvs2_depth SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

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
  # Its tests write their own small checkpoint (network/checkpoint.h).
  find_package(Torch REQUIRED)
  mvs2_test(patch_match_stereo_test
    SOURCES
      patch_match_stereo_test.cc
    LIBS mvs2_depth mvs2_pipelines mvs2_network ${TORCH_LIBRARIES})
  add_dependencies(patch_match_stereo_test mvs2)
  # The committed models/mvs2_default.pt against an untrained model on a held-out scene (issue 7).
  mvs2_test(default_weights_test
    SOURCES
      default_weights_test.cc
    LIBS mvs2_depth mvs2_pipelines mvs2_network ${TORCH_LIBRARIES})
endif()

# mvs2-pipeline: photos in, fused cloud and report out (pipeline.h, report.h).
mvs2_library(mvs2_pipeline
  SOURCES
    pipeline.cc
    report.cc
  PUBLIC_LIBS mvs2_pipelines mvs2_depth mvs2_network
  PRIVATE_LIBS ${OpenCV_LIBS})
target_include_directories(mvs2_pipeline SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
add_executable(mvs2-pipeline pipeline_main.cc)
target_link_libraries(mvs2-pipeline PRIVATE mvs2_pipeline Boost::program_options)
mvs2_target_warnings(mvs2-pipeline)

if(MVS2_BUILD_TESTS)
  mvs2_test(report_test
    SOURCES
      report_test.cc
    LIBS mvs2_pipeline)
  # Runs the real mvs2-pipeline binary; writes its own small checkpoint (network/checkpoint.h).
  mvs2_test(pipeline_test
    SOURCES
      pipeline_test.cc
    LIBS mvs2_pipeline mvs2_network ${TORCH_LIBRARIES} ${OpenCV_LIBS})
  target_include_directories(pipeline_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  add_dependencies(pipeline_test mvs2-pipeline mvs2)
endif()

# Training of the network (mvs2 train): data sampling from COLMAP workspaces, the report with its plots.
mvs2_library(mvs2_training
  SOURCES
    train_data.cc
    training_report.cc
  PUBLIC_LIBS mvs2_core mvs2_colmap_plugin mvs2_network
  PRIVATE_LIBS ${OpenCV_LIBS})
target_include_directories(mvs2_training SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

# mvs2-network: the network's subcommands (patch_match_stereo, train), started by `mvs2` (network_commands.h).
add_executable(mvs2-network
  mvs2_main.cc
  command.cc
  cli_patch_match.cc
  cli_train.cc
)
target_link_libraries(mvs2-network PRIVATE mvs2_depth mvs2_training Boost::program_options)
target_include_directories(mvs2-network PRIVATE ${PROJECT_SOURCE_DIR})
mvs2_target_warnings(mvs2-network)
# Building mvs2 builds the program it hands the network's commands to.
add_dependencies(mvs2 mvs2-network)
if(MVS2_BUILD_TESTS)
  mvs2_test(train_test
    SOURCES
      train_test.cc
    LIBS mvs2_training mvs2_pipelines)
  add_dependencies(train_test mvs2)
endif()
