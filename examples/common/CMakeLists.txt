# Helpers shared by the example programs: command line (CLI11) and JSON (nlohmann-json) in
# app.hpp, header-only, and the solver
# entry points compiled once (solve.cpp instantiates every --method solver).
add_library(cadfit_examples_common INTERFACE)
target_include_directories(cadfit_examples_common INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cadfit_examples_common INTERFACE cadfit::cadfit cadfit_sim cadfit_project_options
  CLI11::CLI11 nlohmann_json::nlohmann_json)

add_library(cadfit_examples_solvers STATIC solve.cpp)
target_link_libraries(cadfit_examples_solvers PUBLIC cadfit_examples_common)
