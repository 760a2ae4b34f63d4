find_package(Torch REQUIRED)

# LibTorch stays PRIVATE: the public, torch-free API is depth_inference.h (and network_options.h).
mvs2_library(mvs2_network
  SOURCES
    checkpoint.cc
    consistency.cc
    depth_inference.cc
    device.cc
    feature_net.cc
    homography.cc
    layers.cc
    mvs2_net.cc
    network_options.cc
    photometric.cc
    refinement.cc
    regression.cc
    regularizer.cc
    tensor_convert.cc
  PUBLIC_LIBS mvs2_core
  PRIVATE_LIBS ${TORCH_LIBRARIES})

if(MVS2_BUILD_TESTS)
  mvs2_test(network_test
    SOURCES
      checkpoint_test.cc
      consistency_test.cc
      depth_inference_test.cc
      device_test.cc
      homography_test.cc
      model_test.cc
      network_options_test.cc
      testing_scene.cc
      training_test.cc
    LIBS mvs2_network ${TORCH_LIBRARIES})
endif()
