# mvs2_stereo_fusion: `mvs2 stereo_fusion`, COLMAP's StereoFusion flags over fusion/ for a dense workspace.
mvs2_library(mvs2_stereo_fusion
  SOURCES
    stereo_fusion.cc
  PUBLIC_LIBS mvs2_core mvs2_colmap_plugin mvs2_fusion)

if(MVS2_BUILD_TESTS)
  mvs2_test(stereo_fusion_test
    SOURCES
      stereo_fusion_test.cc
    LIBS mvs2_stereo_fusion mvs2_eval mvs2_synth)
  # Its COLMAP drop-in tests run the built `mvs2` (pipelines/commands/).
  add_dependencies(stereo_fusion_test mvs2)
endif()
