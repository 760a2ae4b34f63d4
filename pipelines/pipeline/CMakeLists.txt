# mvs2_pipeline and mvs2-pipeline: photos in, fused cloud and report out (pipeline.h, report.h; docs/PIPELINE.md).
mvs2_library(mvs2_pipeline
  SOURCES
    dense_stages.cc
    input_stages.cc
    pipeline.cc
    presets.cc
    report.cc
    runner.cc
    stage_record.cc
  PUBLIC_LIBS mvs2_core mvs2_colmap_plugin mvs2_fusion mvs2_network mvs2_stereo_fusion mvs2_patch_match_stereo
  PRIVATE_LIBS ${OpenCV_LIBS})
target_include_directories(mvs2_pipeline SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

add_executable(mvs2-pipeline main.cc)
target_link_libraries(mvs2-pipeline PRIVATE mvs2_pipeline Boost::program_options)
set_target_properties(mvs2-pipeline PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${MVS2_BIN_DIR})
mvs2_target_warnings(mvs2-pipeline)

if(MVS2_BUILD_TESTS)
  mvs2_test(report_test
    SOURCES
      report_test.cc
    LIBS mvs2_pipeline mvs2_synth)
  # Runs the real mvs2-pipeline binary; writes its own small checkpoint (network/checkpoint.h).
  mvs2_test(pipeline_test
    SOURCES
      pipeline_test.cc
    LIBS mvs2_pipeline mvs2_synth mvs2_network ${TORCH_LIBRARIES} ${OpenCV_LIBS})
  target_include_directories(pipeline_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  add_dependencies(pipeline_test mvs2-pipeline mvs2)
endif()
