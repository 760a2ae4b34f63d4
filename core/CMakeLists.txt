mvs2_library(mvs2_core
  SOURCES
    camera.cc
    depth_geometry.cc
    error.cc
    file_io.cc
    pose.cc
    progress.cc
    startup.cc
    strings.cc
    thread_pool.cc
    view.cc
  PUBLIC_LIBS Eigen3::Eigen Threads::Threads)

if(MVS2_BUILD_TESTS)
  mvs2_test(core_test
    SOURCES
      camera_test.cc
      depth_geometry_test.cc
      error_test.cc
      file_io_test.cc
      map_test.cc
      pose_test.cc
      progress_test.cc
      startup_test.cc
      strings_test.cc
      thread_pool_test.cc
      view_test.cc
    LIBS mvs2_core)
endif()
