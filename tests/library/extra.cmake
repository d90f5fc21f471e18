# frame_manifest.hpp lives with the example programs (examples/common).
target_include_directories(cadfit_test_library PRIVATE ${PROJECT_SOURCE_DIR}/examples/common)
