find_package(Boost 1.74 REQUIRED COMPONENTS program_options)

# The `mvs2` tool: each cli_*.cc registers its subcommands with MVS2_COMMAND.
add_executable(mvs2
  mvs2_main.cc
  command.cc
  # colmap_plugin commands
  cli_model.cc
)
target_link_libraries(mvs2 PRIVATE mvs2_colmap_plugin Boost::program_options)
target_include_directories(mvs2 PRIVATE ${PROJECT_SOURCE_DIR})
mvs2_target_warnings(mvs2)
