# mvs2_pipeline and mvs2-pipeline: photos in, fused cloud and report out (pipeline.h, report.h; docs/PIPELINE.md).

# report.html's 3D viewer (viewer/viewer.js) runs on three.js from the npm registry, pinned in
# viewer/package-lock.json and installed by scripts/install_deps.sh (npm ci). Both are compiled into the
# library, so the report is one self-contained file and the binary needs nothing beside it.
set(MVS2_VIEWER_NODE_MODULES "${CMAKE_CURRENT_SOURCE_DIR}/viewer/node_modules" CACHE PATH
    "node_modules folder holding the pinned three.js of the report viewer")
file(READ "${CMAKE_CURRENT_SOURCE_DIR}/viewer/package-lock.json" _viewer_lock)
string(JSON _three_pinned GET "${_viewer_lock}" packages node_modules/three version)
set(_three "${MVS2_VIEWER_NODE_MODULES}/three")
if(NOT EXISTS "${_three}/package.json")
  message(FATAL_ERROR "The report viewer needs three.js ${_three_pinned} in ${_three}: run scripts/install_deps.sh "
                      "(it runs npm ci in pipelines/pipeline/viewer), or set MVS2_VIEWER_NODE_MODULES")
endif()
file(READ "${_three}/package.json" _three_package)
string(JSON _three_version GET "${_three_package}" version)
if(NOT _three_version STREQUAL _three_pinned)
  message(FATAL_ERROR "${_three} holds three.js ${_three_version}, but viewer/package-lock.json pins "
                      "${_three_pinned}: run scripts/install_deps.sh (npm ci in pipelines/pipeline/viewer)")
endif()
set(_viewer_inputs
  "three_module=${_three}/build/three.module.min.js"
  "orbit_controls=${_three}/examples/jsm/controls/OrbitControls.js"
  "three_license=${_three}/LICENSE"
  "viewer_js=${CMAKE_CURRENT_SOURCE_DIR}/viewer/viewer.js")
set(_viewer_files)
foreach(pair IN LISTS _viewer_inputs)
  string(REGEX REPLACE "^[^=]*=" "" _file "${pair}")
  list(APPEND _viewer_files "${_file}")
endforeach()
string(REPLACE ";" "|" _viewer_arg "${_viewer_inputs}")
add_custom_command(
  OUTPUT "${CMAKE_CURRENT_BINARY_DIR}/viewer_assets.cc"
  COMMAND "${CMAKE_COMMAND}" "-DOUTPUT=${CMAKE_CURRENT_BINARY_DIR}/viewer_assets.cc" "-DFILES=${_viewer_arg}"
          -P "${CMAKE_CURRENT_SOURCE_DIR}/viewer/embed_assets.cmake"
  DEPENDS ${_viewer_files} "${CMAKE_CURRENT_SOURCE_DIR}/viewer/embed_assets.cmake"
  COMMENT "Embedding the report viewer and three.js ${_three_version}"
  VERBATIM)
configure_file(viewer/viewer_version.h.in "${CMAKE_CURRENT_BINARY_DIR}/viewer_version.h" @ONLY)

mvs2_library(mvs2_pipeline
  SOURCES
    dense_stages.cc
    input_stages.cc
    memory_plan.cc
    pipeline.cc
    presets.cc
    report.cc
    report_viewer.cc
    "${CMAKE_CURRENT_BINARY_DIR}/viewer_assets.cc"
    runner.cc
    slurm.cc
    stage_record.cc
  PUBLIC_LIBS mvs2_core mvs2_colmap_plugin mvs2_fusion mvs2_network mvs2_stereo_fusion mvs2_patch_match_stereo
  PRIVATE_LIBS ${OpenCV_LIBS})
target_include_directories(mvs2_pipeline SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_include_directories(mvs2_pipeline PRIVATE "${CMAKE_CURRENT_BINARY_DIR}")

add_executable(mvs2-pipeline main.cc)
target_link_libraries(mvs2-pipeline PRIVATE mvs2_pipeline Boost::program_options)
set_target_properties(mvs2-pipeline PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${MVS2_BIN_DIR})
mvs2_target_warnings(mvs2-pipeline)

if(MVS2_BUILD_TESTS)
  mvs2_test(report_test
    SOURCES
      report_test.cc
    LIBS mvs2_pipeline mvs2_synth)
  mvs2_test(memory_plan_test
    SOURCES
      memory_plan_test.cc
    LIBS mvs2_pipeline)
  mvs2_test(presets_test
    SOURCES
      presets_test.cc
    LIBS mvs2_pipeline)
  # Runs the real mvs2-pipeline binary; writes its own small checkpoint (network/checkpoint.h).
  mvs2_test(pipeline_test
    SOURCES
      pipeline_test.cc
    LIBS mvs2_pipeline mvs2_synth mvs2_network mvs2_colmap_plugin_testing ${TORCH_LIBRARIES} ${OpenCV_LIBS})
  target_include_directories(pipeline_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  add_dependencies(pipeline_test mvs2-pipeline mvs2)
  # The matchers against exhaustive matching with the real colmap on a rendered scene.
  mvs2_test(matching_test
    SOURCES
      matching_test.cc
    LIBS mvs2_synth mvs2_colmap_plugin)
  # The real binary killed at random moments, on a full disk and on read-only folders (mounts need root).
  mvs2_test(soak_test
    SOURCES
      soak_test.cc
    LIBS mvs2_pipeline mvs2_synth mvs2_network ${TORCH_LIBRARIES})
  add_dependencies(soak_test mvs2-pipeline)
  # --executor slurm on a one-node Slurm cluster started by the test (tests/slurm_cluster.h).
  mvs2_test(slurm_test
    SOURCES
      slurm_test.cc
    LIBS mvs2_pipeline mvs2_synth mvs2_network ${TORCH_LIBRARIES})
  add_dependencies(slurm_test mvs2-pipeline)
endif()
