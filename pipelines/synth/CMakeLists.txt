# mvs2_synth: rendered scenes with exact ground truth (`mvs2 synth`; docs/SYNTH_AND_EVAL.md).
mvs2_library(mvs2_synth
  SOURCES
    camera_path.cc
    geometry.cc
    render.cc
    scene.cc
    texture.cc
    workspace.cc
    writer.cc
  PUBLIC_LIBS mvs2_core mvs2_colmap_plugin)

if(MVS2_BUILD_TESTS)
  mvs2_test(synth_test
    SOURCES
      geometry_test.cc
      render_test.cc
      sfm_test.cc
    LIBS mvs2_synth)
endif()
