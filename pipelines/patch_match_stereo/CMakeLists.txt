# mvs2_patch_match_stereo: `mvs2 patch_match_stereo`, the network's maps for a dense workspace (LibTorch through
# mvs2_network; OpenCV private, for resizing).
mvs2_library(mvs2_patch_match_stereo
  SOURCES
    patch_match_stereo.cc
  PUBLIC_LIBS mvs2_core mvs2_colmap_plugin mvs2_network
  PRIVATE_LIBS ${OpenCV_LIBS})
target_include_directories(mvs2_patch_match_stereo SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

if(MVS2_BUILD_TESTS)
  # Its tests write their own small checkpoint (network/checkpoint.h).
  mvs2_test(patch_match_stereo_test
    SOURCES
      colmap_options_test.cc
      patch_match_stereo_test.cc
    LIBS mvs2_patch_match_stereo mvs2_synth mvs2_network ${TORCH_LIBRARIES})
  # The committed models/mvs2_default.pt against an untrained model on a held-out scene (issue 7).
  mvs2_test(default_weights_test
    SOURCES
      default_weights_test.cc
    LIBS mvs2_patch_match_stereo mvs2_eval mvs2_synth mvs2_network ${TORCH_LIBRARIES})
  # Its COLMAP drop-in tests run the built `mvs2` (pipelines/commands/).
  add_dependencies(patch_match_stereo_test mvs2)
endif()
