# Runs cadfit-demo --write-inputs, then cadfit-rgbd on the files it wrote (YOLO polygons and the
# mask folder), and checks each detection: the right class, all 15 models ranked, and (mask
# folder: the same masks as the demo) the same best_model as the demo's own scale-ICP run.
# Arguments: -DDEMO=... -DRGBD=... -DWORK_DIR=...
cmake_minimum_required(VERSION 3.20)
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR})
set(seed 2)
# --score evidence --score-search 0 --axis-turns 0 --flip-starts 0 --support off --finish-models 0
# --leader-presearch 0 --duel-keep-unsettled off --duel-search-turns 0 --fine-search 0
# --merge-starts 0: the demo fits and scores as cadfit-rgbd does (the score search, the axis
# starts, the flip starts, the support plane, the choice of models to finish, the leader starts'
# pre-search, the duel's unsettled incumbent and its searched turns, the fine search and the
# merging of starts are off in the library and in cadfit-rgbd; the demo turns them on by
# default). (The demo's axis search is CPD's only.) cadfit-rgbd's support plane and grazing rule
# (on there by default, for real sensors) are turned off below: the demo renders exact depth.
execute_process(COMMAND ${DEMO} --out ${WORK_DIR}/demo --seed ${seed} --objects 2 --methods sicp --score evidence
                        --score-search 0 --axis-turns 0 --flip-starts 0 --support off --finish-models 0
                        --leader-presearch 0 --duel-keep-unsettled off --duel-search-turns 0
                        --fine-search 0 --merge-starts 0 --write-inputs ${WORK_DIR}/inputs
                RESULT_VARIABLE rc)
if(NOT EXISTS ${WORK_DIR}/inputs/truth.txt)
  message(FATAL_ERROR "cadfit-demo did not write its inputs (exit ${rc})")
endif()
file(READ ${WORK_DIR}/inputs/intrinsics.txt intrinsics)
string(STRIP "${intrinsics}" intrinsics)
file(STRINGS ${WORK_DIR}/inputs/truth.txt truth)
foreach(det detections.txt masks)
  execute_process(COMMAND ${RGBD} --depth ${WORK_DIR}/inputs/depth.png --color ${WORK_DIR}/inputs/color.png
                          --detections ${WORK_DIR}/inputs/${det} --names ${WORK_DIR}/inputs/names.txt
                          --intrinsics ${intrinsics} --depth-scale 0.001 --models ${WORK_DIR}/inputs/models
                          --support off --grazing 0
                          --json ${WORK_DIR}/${det}.json --scene ${WORK_DIR}/${det}.ply --picture ${WORK_DIR}/${det}.png
                  RESULT_VARIABLE rc ERROR_VARIABLE err)
  # Exit 1 is cadfit-rgbd's answer to a chosen fit that did not converge even after the settle
  # solve (seed 2's mug_04, placed upside down, score 0.10): allowed with that stderr line only.
  if(NOT rc EQUAL 0 AND NOT (rc EQUAL 1 AND err MATCHES "status not_converged"))
    message(FATAL_ERROR "cadfit-rgbd --detections ${det} exited ${rc}: ${err}")
  endif()
  foreach(f ${det}.ply ${det}.png)
    if(NOT EXISTS ${WORK_DIR}/${f})
      message(FATAL_ERROR "cadfit-rgbd did not write ${f}")
    endif()
  endforeach()
  file(READ ${WORK_DIR}/${det}.json json)
  string(JSON n LENGTH "${json}" detections)
  list(LENGTH truth expected)
  if(NOT n EQUAL expected)
    message(FATAL_ERROR "${det}: ${n} detections in the JSON, expected ${expected}")
  endif()
  math(EXPR last "${n} - 1")
  file(READ ${WORK_DIR}/demo/report.json report)
  foreach(i RANGE ${last})
    list(GET truth ${i} line)
    string(REPLACE " " ";" parts "${line}")
    list(GET parts 1 cls)
    if(det STREQUAL "masks")
      string(JSON model GET "${report}" methods sicp objects ${i} best_model)
    else()
      string(JSON best GET "${json}" detections ${i} best_model)
      set(model ${best})
    endif()
    string(JSON best GET "${json}" detections ${i} best_model)
    string(JSON got_cls GET "${json}" detections ${i} class)
    string(JSON ranking LENGTH "${json}" detections ${i} ranking)
    if(NOT got_cls STREQUAL cls OR NOT best STREQUAL model)
      message(FATAL_ERROR "${det}: detection ${i} is ${got_cls}/${best}, expected ${cls}/${model}")
    endif()
    if(NOT ranking EQUAL 15)
      message(FATAL_ERROR "${det}: detection ${i} ranks ${ranking} models, expected 15")
    endif()
  endforeach()
  message(STATUS "${det}: ${n} detections, classes right, mask-folder best models as the demo's")
endforeach()

# Bad input: a corrupt mask PNG fails that detection (an "error" field), the others still run.
file(COPY ${WORK_DIR}/inputs/masks/ DESTINATION ${WORK_DIR}/bad_masks)
file(GLOB masks ${WORK_DIR}/bad_masks/0_*.png)
list(GET masks 0 first)
file(WRITE ${first} "not a png")
execute_process(COMMAND ${RGBD} --depth ${WORK_DIR}/inputs/depth.png --detections ${WORK_DIR}/bad_masks
                        --names ${WORK_DIR}/inputs/names.txt --intrinsics ${intrinsics} --depth-scale 0.001
                        --models ${WORK_DIR}/inputs/models --json ${WORK_DIR}/bad.json
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 1)
  message(FATAL_ERROR "corrupt mask: cadfit-rgbd exited ${rc}, expected 1")
endif()
file(READ ${WORK_DIR}/bad.json json)
string(JSON err GET "${json}" detections 0 error)
string(JSON best GET "${json}" detections 1 best_model)
message(STATUS "corrupt mask: '${err}'; detection 1 still fitted (${best})")
# fx <= 0: one line on stderr, exit 2.
execute_process(COMMAND ${RGBD} --depth ${WORK_DIR}/inputs/depth.png --detections ${WORK_DIR}/inputs/masks
                        --names ${WORK_DIR}/inputs/names.txt --intrinsics 0,525,319.5,239.5 --depth-scale 0.001
                        --models ${WORK_DIR}/inputs/models RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "fx")
  message(FATAL_ERROR "fx = 0: exit ${rc}, stderr '${err}'")
endif()
