# Every examples/<name>/ with a CMakeLists.txt is one example program.
find_package(PNG)
# The tools' command lines and JSON output (examples only; the library stays Eigen + nanoflann).
find_package(CLI11 CONFIG QUIET)
find_package(nlohmann_json 3.2 CONFIG QUIET)
if(NOT CLI11_FOUND OR NOT nlohmann_json_FOUND)
  message(FATAL_ERROR "cadfit examples need CLI11 (found: ${CLI11_FOUND}) and nlohmann-json "
    "(found: ${nlohmann_json_FOUND}): install libcli11-dev and nlohmann-json3-dev "
    "(cmake/install_deps.sh), point CMAKE_PREFIX_PATH at them, or configure with "
    "-DCADFIT_BUILD_EXAMPLES=OFF")
endif()
file(GLOB cadfit_example_dirs LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${cadfit_example_dirs})
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
