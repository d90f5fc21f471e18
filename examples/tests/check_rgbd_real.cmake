# Runs cadfit-rgbd with its default flags on a YCB-Video frame of the shared data and checks its
# JSON (issue 15's real-frame goal, as the tool reaches it): exit 0, one entry per detection, and
# for each the class's YCB mesh chosen among the whole class folder, its scale within 3% of 1,
# status ok. The class folders are made at test time in WORK_DIR, as symbolic links into the
# shared data (bottle: the YCB mustard bottle and every Sweet Home 3D bottle; can: the YCB tomato
# soup can and every Sweet Home 3D cup), so nothing of the shared data is copied.
#   -DRGBD=exe -DDATA=shared/data -DDETECTIONS=ycb_video_00000N.txt -DFRAME=00000N
#   -DMETHOD=sicp|cpd -DWORK_DIR=dir [-DEXTRA_ARGS="--flag;value;..."] (appended to the command)
# Without the shared data the test prints "shared data absent, test skipped" (CTest's
# SKIP_REGULAR_EXPRESSION makes that a skip); under CI (environment CI=true) it fails instead,
# as tests/support/data.hpp does for the C++ tests.
cmake_minimum_required(VERSION 3.20)
set(frames ${DATA}/rgbd/ycb_video_posecnn_demo)
set(ycb ${DATA}/meshes/ycb/robosandbox_google16k)
set(sh3d ${DATA}/meshes/sweethome3d)
set(depth ${frames}/${FRAME}-depth.png)
# class name, its YCB mesh (the right answer), the Sweet Home 3D folder of its distractors
set(classes "bottle|006_mustard_bottle_visual|bottles" "can|005_tomato_soup_can_visual|cups")
foreach(f ${depth} ${ycb}/006_mustard_bottle_visual.obj ${ycb}/005_tomato_soup_can_visual.obj
          ${sh3d}/bottles ${sh3d}/cups)
  if(NOT EXISTS ${f})
    if("$ENV{CI}" STREQUAL "true")
      message(FATAL_ERROR "shared data absent under CI (CI=true): ${f}")
    endif()
    message(STATUS "shared data absent, test skipped: ${f}")
    return()
  endif()
endforeach()

file(REMOVE_RECURSE ${WORK_DIR})
set(names "")
foreach(entry ${classes})
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 0 cls)
  list(GET parts 1 truth)
  list(GET parts 2 folder)
  set(truth_${cls} ${truth})  # read back per detection below
  string(APPEND names "${cls}\n")
  file(MAKE_DIRECTORY ${WORK_DIR}/models/${cls})
  file(GLOB distractors ${sh3d}/${folder}/*/*.obj)
  list(LENGTH distractors n)
  if(n EQUAL 0)
    message(FATAL_ERROR "no Sweet Home 3D meshes in ${sh3d}/${folder}")
  endif()
  foreach(mesh ${ycb}/${truth}.obj ${distractors})
    get_filename_component(name ${mesh} NAME)
    if(EXISTS ${WORK_DIR}/models/${cls}/${name})
      message(FATAL_ERROR "two meshes named ${name} in class ${cls}")
    endif()
    file(CREATE_LINK ${mesh} ${WORK_DIR}/models/${cls}/${name} SYMBOLIC)
  endforeach()
  math(EXPR n "${n} + 1")
  message(STATUS "class ${cls}: ${n} models (${truth} and ${sh3d}/${folder}/*/*.obj)")
endforeach()
file(WRITE ${WORK_DIR}/names.txt "${names}")

set(json_file ${WORK_DIR}/${FRAME}_${METHOD}.json)
execute_process(COMMAND ${RGBD} --depth ${depth} --detections ${DETECTIONS}
                        --names ${WORK_DIR}/names.txt --intrinsics 1066.778,1067.487,312.9869,241.3109
                        --depth-scale 0.0001 --models ${WORK_DIR}/models --method ${METHOD}
                        --threads 1 --json ${json_file} ${EXTRA_ARGS}
                RESULT_VARIABLE rc ERROR_VARIABLE err)
set(failures "")
if(NOT rc EQUAL 0)
  list(APPEND failures "exit code ${rc}, expected 0")
endif()
if(NOT EXISTS ${json_file})
  message(FATAL_ERROR "cadfit-rgbd wrote no JSON (exit ${rc}): ${err}")
endif()
file(READ ${json_file} json)
file(STRINGS ${DETECTIONS} lines REGEX "^[0-9]")
list(LENGTH lines expected)
string(JSON n LENGTH "${json}" detections)
if(NOT n EQUAL expected)
  message(FATAL_ERROR "${n} detections in the JSON, expected ${expected} (${DETECTIONS})")
endif()
math(EXPR last "${n} - 1")
foreach(i RANGE ${last})
  string(JSON cls GET "${json}" detections ${i} class)
  string(JSON best ERROR_VARIABLE jerr GET "${json}" detections ${i} best_model)
  if(jerr)
    string(JSON e ERROR_VARIABLE jerr2 GET "${json}" detections ${i} error)
    list(APPEND failures "detection ${i} (${cls}): no best model: ${e}")
    continue()
  endif()
  string(JSON scale GET "${json}" detections ${i} scale)
  string(JSON status GET "${json}" detections ${i} status)
  string(JSON score GET "${json}" detections ${i} score)
  string(JSON margin GET "${json}" detections ${i} margin)
  set(truth "${truth_${cls}}")
  get_filename_component(best_name ${best} NAME)
  message(STATUS "detection ${i} (${cls}): ${best_name}, scale ${scale}, score ${score}, "
                 "margin ${margin}, status ${status}")
  if(NOT best_name STREQUAL truth)
    list(APPEND failures "detection ${i} (${cls}): best model ${best_name}, expected ${truth}")
  endif()
  # CMake has no floating-point arithmetic: awk checks |scale - 1| <= 0.03.
  execute_process(COMMAND awk -v s=${scale}
                          "BEGIN { d = s - 1; if (d < 0) d = -d; exit (d <= 0.03) ? 0 : 1 }"
                  RESULT_VARIABLE cmp)
  if(NOT cmp EQUAL 0)
    list(APPEND failures "detection ${i} (${cls}): scale ${scale}, expected 1 +- 0.03")
  endif()
  if(NOT status STREQUAL "ok")
    list(APPEND failures "detection ${i} (${cls}): status ${status}, expected ok")
  endif()
endforeach()
if(failures)
  string(REPLACE ";" "\n  " failures "${failures}")
  message(FATAL_ERROR "cadfit-rgbd ${FRAME} --method ${METHOD}:\n  ${failures}\nstderr: ${err}")
endif()
message(STATUS "ok: ${FRAME} --method ${METHOD}, ${n} detections")
