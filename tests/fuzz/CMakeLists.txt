# libFuzzer targets, one per parser (fuzz_<format>.cpp calls cadfit::parse_<format> on the
# fuzzer's bytes and catches cadfit::Error). Built only with Clang, which ships libFuzzer;
# with any other compiler this folder adds nothing. Run e.g.
#   ./fuzz_ply -max_total_time=60 corpus_dir/
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  return()
endif()
file(GLOB cadfit_fuzz_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
foreach(src ${cadfit_fuzz_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(cadfit_${name} ${src})
  target_link_libraries(cadfit_${name} PRIVATE cadfit::cadfit cadfit_project_options)
  target_compile_options(cadfit_${name} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
  target_link_options(cadfit_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()
