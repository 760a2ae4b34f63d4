find_package(PCL 1.13 REQUIRED COMPONENTS common filters kdtree search)

mvs2_library(mvs2_fusion
  SOURCES
    fusion.cc
    huge_pages.cc
    point_filters.cc
  PUBLIC_LIBS mvs2_core
  PRIVATE_LIBS ${PCL_LIBRARIES})
target_include_directories(mvs2_fusion SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(mvs2_fusion PRIVATE ${PCL_DEFINITIONS})

if(MVS2_BUILD_TESTS)
  mvs2_test(fusion_test
    SOURCES
      fusion_test.cc
      huge_pages_test.cc
      point_filters_test.cc
    LIBS mvs2_fusion)
endif()
