# libFuzzer targets, one per parser (fuzz_<format>.cpp calls cadfit::parse_<format> on the
# fuzzer's bytes and catches cadfit::Error; fuzz_png the PNG decoder, fuzz_yolo the YOLO reader).
# Built only with Clang, which ships libFuzzer; with any other compiler this folder adds
# nothing. Each target also gets a short CTest run (fuzz_<name>_smoke: 10 s, label fuzz). A
# longer run, e.g. 5 minutes a parser:
#   ./cadfit_fuzz_ply -max_total_time=300 -rss_limit_mb=2048 corpus_dir/
option(CADFIT_FUZZ_TARGETS "Build the libFuzzer targets and their smoke tests (Clang only)" ON)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang" OR NOT CADFIT_FUZZ_TARGETS)
  return()
endif()
file(GLOB cadfit_fuzz_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
foreach(src ${cadfit_fuzz_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(cadfit_${name} ${src})
  target_link_libraries(cadfit_${name} PRIVATE cadfit::cadfit cadfit_project_options)
  target_compile_options(cadfit_${name} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
  target_link_options(cadfit_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  if(name STREQUAL "fuzz_png")
    find_package(PNG)
    if(NOT PNG_FOUND)
      set_target_properties(cadfit_${name} PROPERTIES EXCLUDE_FROM_ALL ON)
      continue()
    endif()
    target_link_libraries(cadfit_${name} PRIVATE PNG::PNG)
  endif()
  add_test(NAME ${name}_smoke COMMAND cadfit_${name} -max_total_time=10 -rss_limit_mb=2048
                                      -seed=1)
  set_tests_properties(${name}_smoke PROPERTIES TIMEOUT 120 LABELS fuzz)
endforeach()
