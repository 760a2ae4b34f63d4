# pipelines/: the only layer that knows every other one. One room per concern, each a folder and a CMake target
# (docs/ARCHITECTURE.md draws them; tests/layering_test.cc fails when an include crosses an arrow not drawn).
# Rooms are added bottom-up: a room uses only those above it in this list, never one below.
find_package(Boost 1.74 REQUIRED COMPONENTS program_options)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs imgproc)
find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree search)
find_package(Torch REQUIRED)

# The executables stay in build/pipelines/, where scripts, tests and users find them, and `mvs2` finds
# `mvs2-network` beside it.
set(MVS2_BIN_DIR ${PROJECT_BINARY_DIR}/pipelines)

add_subdirectory(synth)
add_subdirectory(eval)
add_subdirectory(stereo_fusion)
add_subdirectory(patch_match_stereo)
add_subdirectory(training)
add_subdirectory(pipeline)
add_subdirectory(commands)
