# mvs2_training: `mvs2 train` (the run, its data sampled from COLMAP workspaces, the report with its plots).
mvs2_library(mvs2_training
  SOURCES
    train.cc
    train_data.cc
    training_report.cc
  PUBLIC_LIBS mvs2_core mvs2_colmap_plugin mvs2_network
  PRIVATE_LIBS ${OpenCV_LIBS})
target_include_directories(mvs2_training SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

if(MVS2_BUILD_TESTS)
  mvs2_test(train_test
    SOURCES
      train_test.cc
    LIBS mvs2_training mvs2_synth)
  # Runs the real `mvs2 train`.
  add_dependencies(train_test mvs2)
endif()
