find_package(Torch REQUIRED)

# LibTorch stays PRIVATE: the public, torch-free API is depth_inference.h (and network_options.h).
mvs2_library(mvs2_network
  SOURCES
    adaptation.cc
    checkpoint.cc
    consistency.cc
    default_weights.cc
    depth_inference.cc
    depth_refinement.cc
    device.cc
    feature_net.cc
    geometric_filter.cc
    homography.cc
    large_block_allocator.cc
    layers.cc
    loss_options.cc
    losses.cc
    mvs2_net.cc
    network_options.cc
    photometric.cc
    plane_sweep.cc
    refinement.cc
    regression.cc
    regularizer.cc
    scene_inference.cc
    tensor_convert.cc
    training.cc
  PUBLIC_LIBS mvs2_core
  PRIVATE_LIBS ${TORCH_LIBRARIES})
# Where DefaultWeightsPath() looks first: the checkout this library is built from.
set_source_files_properties(default_weights.cc PROPERTIES
  COMPILE_DEFINITIONS "MVS2_DEFAULT_WEIGHTS_SOURCE=\"${PROJECT_SOURCE_DIR}/models/mvs2_default.pt\"")

if(MVS2_BUILD_TESTS)
  mvs2_test(network_test
    SOURCES
      checkpoint_test.cc
      consistency_test.cc
      depth_inference_test.cc
      depth_refinement_test.cc
      device_test.cc
      homography_test.cc
      large_block_allocator_test.cc
      losses_test.cc
      model_test.cc
      network_options_test.cc
      plane_sweep_test.cc
      scene_inference_test.cc
      testing_scene.cc
      training_test.cc
    LIBS mvs2_network ${TORCH_LIBRARIES})
endif()

if(MVS2_BUILD_TESTS)
  # The trainer (network/training.h): its own executable, so its few-second runs can be picked alone.
  mvs2_test(trainer_test
    SOURCES
      testing_scene.cc
      trainer_test.cc
    LIBS mvs2_network ${TORCH_LIBRARIES})
endif()
