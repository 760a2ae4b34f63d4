# mvs2_eval: the depth and cloud metrics of `mvs2 eval` (PCL k-d trees, private: `mvs2` loads no PCL io).
mvs2_library(mvs2_eval
  SOURCES
    cloud.cc
    depth.cc
  PUBLIC_LIBS mvs2_core mvs2_colmap_plugin
  PRIVATE_LIBS ${PCL_LIBRARIES})
target_include_directories(mvs2_eval SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})

if(MVS2_BUILD_TESTS)
  mvs2_test(eval_test
    SOURCES
      cloud_test.cc
      depth_test.cc
    LIBS mvs2_eval mvs2_synth)
endif()
