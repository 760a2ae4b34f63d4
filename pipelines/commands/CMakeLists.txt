# The command-line front end: `mvs2` and `mvs2-network`. Each cli_*.cc parses one group of subcommands and calls
# a typed function of a room below; the registry (command.h) and main.cc are compiled into both programs.
# `mvs2` does not link LibTorch (about 1.5-2 s to load): the network's commands (network_commands.h) are handed
# over by exec to `mvs2-network`, built beside it, so every other command starts at once.
add_executable(mvs2
  main.cc
  command.cc
  # colmap_plugin commands
  cli_model.cc
  cli_sfm.cc
  # synthetic scenes and evaluation
  cli_synth.cc
  cli_eval.cc
  # fusion commands
  cli_fusion.cc
  # network commands, run by mvs2-network
  cli_network_delegate.cc
)
target_link_libraries(mvs2 PRIVATE mvs2_colmap_plugin mvs2_synth mvs2_eval mvs2_stereo_fusion Boost::program_options)
set_target_properties(mvs2 PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${MVS2_BIN_DIR})
mvs2_target_warnings(mvs2)

# mvs2-network: the network's subcommands (patch_match_stereo, train), started by `mvs2` (network_commands.h).
add_executable(mvs2-network
  main.cc
  command.cc
  cli_patch_match.cc
  cli_train.cc
)
target_link_libraries(mvs2-network PRIVATE mvs2_patch_match_stereo mvs2_training Boost::program_options)
set_target_properties(mvs2-network PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${MVS2_BIN_DIR})
mvs2_target_warnings(mvs2-network)
# Building mvs2 builds the program it hands the network's commands to.
add_dependencies(mvs2 mvs2-network)

if(MVS2_BUILD_TESTS)
  # These run the built programs.
  mvs2_test(commands_test
    SOURCES
      cli_model_test.cc
      cli_synth_eval_test.cc
    LIBS mvs2_colmap_plugin_testing)
  add_dependencies(commands_test mvs2)
endif()
