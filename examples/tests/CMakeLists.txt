# Command-line tests of the example programs (registered when tests are built).
if(NOT CADFIT_BUILD_TESTS)
  return()
endif()
set(data ${PROJECT_SOURCE_DIR}/../shared/data)
set(runner ${CMAKE_CURRENT_SOURCE_DIR}/run_tool.cmake)

# cadfit-align on PCL's bun0 -> bun4 (ORACLES.md A1: PCL's matrix, each element +-1e-3).
add_test(NAME tool_align_bunny COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${data}/pcl/bun0.pcd;${data}/pcl/bun4.pcd;--max-distance;0.05"
  -DEXPECT_RC=0 "-DREQUIRE_FILES=${data}/pcl/bun0.pcd"
  "-DJSON_CHECKS=method|icp|eq;transform/0/0|0.8806|1e-3;transform/0/2|-0.4724|1e-3;transform/2/0|0.4732|1e-3;transform/0/3|0.03453|1e-3;transform/2/3|0.04116|1e-3;scale|1|1e-12;converged|ON|eq"
  -P ${runner})
# Scale-ICP from 24 starts on libpointmatcher's scaled car scan (ORACLES.md H4: scale 1.04).
add_test(NAME tool_align_scaled COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${data}/libpointmatcher/car_cloud400.csv;${data}/libpointmatcher/car_cloud400_scaled.csv;--method;sicp;--trim;0.75;--scale-min;0.5;--scale-max;2;--max-iterations;150"
  -DEXPECT_RC=0 "-DREQUIRE_FILES=${data}/libpointmatcher/car_cloud400.csv"
  "-DJSON_CHECKS=scale|1.04|1e-3;transform/0/3|2|0.05" -P ${runner})
# CPD with multi-start on the bunny vertices shifted by (1, 1, 1) (ORACLES.md F4).
add_test(NAME tool_align_cpd COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${data}/pycpd/bunny_source.txt;${data}/pycpd/bunny_target.txt;--method;cpd-rigid;--init;cube24"
  -DEXPECT_RC=0 "-DREQUIRE_FILES=${data}/pycpd/bunny_source.txt"
  "-DJSON_CHECKS=transform/0/3|-1|1e-3;transform/1/3|-1|1e-3;transform/2/3|-1|1e-3;scale|1|1e-3;starts/0/rotation_index|0|eq" -P ${runner})
# Units without flags (issue 13): the same surface in mm and in m, scale-ICP from 24 starts, no
# --scale-min/--scale-max: the relative scale window finds 1/1000 and 1000 exactly.
add_test(NAME tool_align_units_mm_to_m COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${CMAKE_CURRENT_SOURCE_DIR}/inputs/surface_mm.xyz;${CMAKE_CURRENT_SOURCE_DIR}/inputs/surface.xyz;--method;sicp;--init;cube24"
  -DEXPECT_RC=0 "-DJSON_CHECKS=scale|0.001|1e-7;status|ok|eq;scale_window/0|0.00025|2e-5" -P ${runner})
add_test(NAME tool_align_units_m_to_mm COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${CMAKE_CURRENT_SOURCE_DIR}/inputs/surface.xyz;${CMAKE_CURRENT_SOURCE_DIR}/inputs/surface_mm.xyz;--method;sicp;--init;cube24"
  -DEXPECT_RC=0 "-DJSON_CHECKS=scale|1000|1e-3;status|ok|eq" -P ${runner})
# Unit-free (issue 17): the same surface given in units 1e12 and 1e-12 times the model's fits
# with scale 1e-12 and 1e12 (relative 1e-9) and the identity rotation.
add_test(NAME tool_align_units_1e12 COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${CMAKE_CURRENT_SOURCE_DIR}/inputs/surface_1e12.xyz;${CMAKE_CURRENT_SOURCE_DIR}/inputs/surface.xyz;--method;sicp;--init;cube24"
  -DEXPECT_RC=0 "-DJSON_CHECKS=scale|1e-12|1e-21;status|ok|eq;starts/0/rotation_index|0|eq" -P ${runner})
add_test(NAME tool_align_units_1e-12 COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${CMAKE_CURRENT_SOURCE_DIR}/inputs/surface_1e-12.xyz;${CMAKE_CURRENT_SOURCE_DIR}/inputs/surface.xyz;--method;sicp;--init;cube24"
  -DEXPECT_RC=0 "-DJSON_CHECKS=scale|1e12|1e3;status|ok|eq;starts/0/rotation_index|0|eq" -P ${runner})
# The default gate (issue 13): without --max-distance, 10 x the target's point spacing refines
# the best ungated starts; reported in the JSON. PCL's bun4 -> bun0 converges with it.
add_test(NAME tool_align_default_gate COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${data}/pcl/bun4.pcd;${data}/pcl/bun0.pcd"
  -DEXPECT_RC=0 "-DREQUIRE_FILES=${data}/pcl/bun4.pcd"
  "-DJSON_CHECKS=status|ok|eq;converged|ON|eq;max_distance|0.0601|1e-3" -P ${runner})
# The Stanford scans bun045 -> bun000 from 24 starts with no gate given (coarse-to-fine, derived
# gate): bun.conf's pose (ORACLES.md J: R = R(q)^T, t = t_045; R(0,0) 0.82635, R(0,2) 0.56306,
# t (-0.0520, -0.0004, -0.0109)). Point-to-plane lands within 0.1 deg; point-to-point with
# Anderson acceleration converges within its 50 iterations, 0.4 deg off (its known bias).
set(bun ${data}/stanford_bunny/scans)
add_test(NAME tool_align_bunny_scans_plane COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${bun}/bun045.ply;${bun}/bun000.ply;--method;icp-plane;--init;cube24"
  -DEXPECT_RC=0 "-DREQUIRE_FILES=${bun}/bun045.ply"
  "-DJSON_CHECKS=status|ok|eq;transform/0/0|0.82635|2e-3;transform/0/2|0.56306|2e-3;transform/2/0|-0.56314|2e-3;transform/0/3|-0.0520|1.5e-3;transform/2/3|-0.0109|1.5e-3" -P ${runner})
add_test(NAME tool_align_bunny_scans_anderson COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${bun}/bun045.ply;${bun}/bun000.ply;--method;icp;--anderson;--init;cube24"
  -DEXPECT_RC=0 "-DREQUIRE_FILES=${bun}/bun045.ply"
  "-DJSON_CHECKS=status|ok|eq;transform/0/0|0.82635|8e-3;transform/0/2|0.56306|8e-3;transform/0/3|-0.0520|2e-3" -P ${runner})
# Every format and encoding read right (issue 14): the 99-point surface of inputs/ in each,
# aligned onto its XYZ copy from the identity, must give all 99 points and the identity back
# (an encoding read wrong moves or drops points, and the rmse or the count shows it).
foreach(f surface.xyz surface.csv surface.ply surface_le.ply surface_be.ply surface_normals.ply
          surface_normals.xyz surface.pcd surface_bin.pcd surface_lzf.pcd surface.off surface.obj
          surface.stl surface_bin.stl surface.vtk)
  string(REPLACE "." "_" t ${f})
  add_test(NAME tool_align_format_${t} COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:cadfit-align>;${CMAKE_CURRENT_SOURCE_DIR}/inputs/${f};${CMAKE_CURRENT_SOURCE_DIR}/inputs/surface.xyz"
    -DEXPECT_RC=0
    "-DJSON_CHECKS=source_points|99|eq;target_points|99|eq;rmse|0|1e-6;transform/0/0|1|1e-6;transform/0/3|0|1e-6;transform/2/3|0|1e-6"
    -P ${runner})
endforeach()
# Bad files and flags: one line on stderr, exit code 2.
add_test(NAME tool_align_missing_file COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;missing.ply;missing2.ply" -DEXPECT_RC=2 -DEXPECT_STDERR=missing.ply -P ${runner})
add_test(NAME tool_align_bad_flag COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;a.ply;b.ply;--method;nope" -DEXPECT_RC=2 -DEXPECT_STDERR=--method -P ${runner})
add_test(NAME tool_align_bad_number COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-align>;a.ply;b.ply;--max-distance;abc" -DEXPECT_RC=2 -DEXPECT_STDERR=--max-distance -P ${runner})
# cadfit-retrieve: the pycpd bunny (bun_zipper_res4 vertices + (1,1,1)) ranks the res4 mesh first.
add_test(NAME tool_retrieve_bunny COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-retrieve>;${data}/pycpd/bunny_source.txt;${data}/stanford_bunny/reconstruction"
  -DEXPECT_RC=0 "-DREQUIRE_FILES=${data}/pycpd/bunny_source.txt"
  "-DJSON_CHECKS=ranking/0/score|1|0.02;ranking/0/scale|1|0.01" -P ${runner})
add_test(NAME tool_retrieve_empty_dir COMMAND ${CMAKE_COMMAND}
  "-DCOMMAND=$<TARGET_FILE:cadfit-retrieve>;${data}/pycpd/bunny_source.txt;${CMAKE_CURRENT_SOURCE_DIR}/inputs/no_meshes"
  -DEXPECT_RC=2 "-DREQUIRE_FILES=${data}/pycpd/bunny_source.txt" -DEXPECT_STDERR=mesh -P ${runner})

# cadfit-rgbd itself, with its default flags, on the YCB-Video frames 000001 (mustard bottle,
# occluded soup can) and 000002 (soup can lying), both methods, against the whole class folders
# (9 bottles, 8 cans and cups; check_rgbd_real.cmake links them in the build tree): issue 15's
# goal, each detection's YCB mesh first with its scale within 3% of 1, status ok, exit 0. Skipped
# without the shared data (failed under CI=true). 9-39 s each in release (42 s of CPU for the
# four); the ASan job builds no examples, so it runs none of them. With the tool's old flags
# (--support off --grazing 0 --settle-overlap 1) three of the four fail: 000001 scale-ICP exits 1
# (the bottle not_converged, the can at scale 0.942), 000001 CPD's can at 0.951, 000002 CPD
# exits 1 (plasticCup chosen, not_converged); 000002 scale-ICP passes (1.021, margin 0.015).
if(TARGET cadfit-rgbd)
  foreach(frame 000001 000002)
    foreach(method sicp cpd)
      set(t tool_rgbd_ycb_${frame}_${method})
      add_test(NAME ${t} COMMAND ${CMAKE_COMMAND} -DRGBD=$<TARGET_FILE:cadfit-rgbd> -DDATA=${data}
               -DDETECTIONS=${PROJECT_SOURCE_DIR}/tests/pipeline_rgbd/ycb_video_${frame}.txt
               -DFRAME=${frame} -DMETHOD=${method} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/${t}
               -P ${CMAKE_CURRENT_SOURCE_DIR}/check_rgbd_real.cmake)
      set_tests_properties(${t} PROPERTIES TIMEOUT 300 COST 20 LABELS rgbd_ycb
                           SKIP_REGULAR_EXPRESSION "shared data absent, test skipped")
    endforeach()
  endforeach()
endif()

# The catalogue of bad and unusual inputs (issue 14) as a test suite: every line of
# cli_cases.txt is one test cli_<case> that runs a tool and checks its exit code and a regular
# expression over its stderr (exit 2 must print exactly one line). The small inputs are in
# inputs/ (made by inputs/make_inputs.py); a case naming @DATA@ is skipped without the shared data.
set(cli_inputs ${CMAKE_CURRENT_SOURCE_DIR}/inputs)
set(cli_out ${CMAKE_CURRENT_BINARY_DIR}/cli-out)
file(MAKE_DIRECTORY ${cli_out})
file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/cli_cases.txt cli_lines)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli_cases.txt)
set(cli_tools align retrieve rgbd planes demo)
foreach(line IN LISTS cli_lines)
  if(line MATCHES "^[ \t]*(#|$)")
    continue()
  endif()
  string(REPLACE "|" ";" fields "${line}")
  list(LENGTH fields n)
  if(NOT n EQUAL 5)
    message(FATAL_ERROR "cli_cases.txt: expected 'case | tool | args | exit code | regex': ${line}")
  endif()
  list(GET fields 0 case)
  list(GET fields 1 tool)
  list(GET fields 2 case_args)
  list(GET fields 3 rc)
  list(GET fields 4 regex)
  foreach(v case tool case_args rc regex)
    string(STRIP "${${v}}" ${v})
  endforeach()
  if(NOT tool IN_LIST cli_tools)
    message(FATAL_ERROR "cli_cases.txt: unknown tool '${tool}' in case ${case}")
  endif()
  if(NOT TARGET cadfit-${tool})
    continue()  # e.g. cadfit-rgbd without libpng
  endif()
  string(REPLACE "@IN@" "${cli_inputs}" case_args "${case_args}")
  string(REPLACE "@OUT@" "${cli_out}" case_args "${case_args}")
  string(REPLACE "@DATA@" "${data}" case_args "${case_args}")
  separate_arguments(case_args UNIX_COMMAND "${case_args}")
  set(required "")
  foreach(a IN LISTS case_args)
    if(a MATCHES "^${data}/")
      list(APPEND required ${a})
    endif()
  endforeach()
  add_test(NAME cli_${case} COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:cadfit-${tool}>;${case_args}" -DEXPECT_RC=${rc}
    "-DEXPECT_STDERR=${regex}" "-DREQUIRE_FILES=${required}" -P ${runner})
  set_tests_properties(cli_${case} PROPERTIES TIMEOUT 60 LABELS cli)
endforeach()
