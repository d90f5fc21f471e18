# Helpers shared by the example programs (command line, JSON).
add_library(cadfit_examples_common INTERFACE)
target_include_directories(cadfit_examples_common INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cadfit_examples_common INTERFACE cadfit::cadfit cadfit_project_options)
