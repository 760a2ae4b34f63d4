# Benchmarks: executables, not tests. Run by hand; results go to docs/BENCHMARKS.md.
find_package(Torch REQUIRED)

add_executable(network_bench network_bench.cc)
target_link_libraries(network_bench PRIVATE mvs2_network mvs2_core ${TORCH_LIBRARIES})
mvs2_target_warnings(network_bench)

# bench/fusion_bench: colmap stereo_fusion against mvs2 stereo_fusion on the same maps (needs build/pipelines/mvs2).
find_package(Boost 1.74 REQUIRED COMPONENTS program_options)
add_executable(fusion_bench fusion_bench.cc)
target_link_libraries(fusion_bench PRIVATE mvs2_synth mvs2_eval Boost::program_options)
mvs2_target_warnings(fusion_bench)
add_dependencies(fusion_bench mvs2)

# bench/depth_bench: the trained network against the untrained one and the plane sweep on rendered scenes,
# with the adaptation curve (issue 7); scripts: bench/run_depth_bench.sh.
add_executable(depth_bench depth_bench.cc)
target_link_libraries(depth_bench PRIVATE mvs2_eval mvs2_network Boost::program_options)
mvs2_target_warnings(depth_bench)

# bench/scene_tools: exact Middlebury cameras as a COLMAP model, and the fraction of a cloud inside a box, for
# bench/run_pipeline_bench.sh (issue 8).
add_executable(scene_tools scene_tools.cc)
target_link_libraries(scene_tools PRIVATE mvs2_colmap_plugin)
mvs2_target_warnings(scene_tools)
