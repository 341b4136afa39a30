# Coverage-guided fuzzers of the harness's flat-file parsers and the STM32F4 host-link decoder,
# under AddressSanitizer + UndefinedBehaviorSanitizer (gcc: -fsanitize-coverage=trace-pc,
# the engine is fuzz_driver.c). A project of its own, never part of the harness build:
#
#   cmake -S firmware_harness/tests/fuzz -B /tmp/fuzz [-DLFJC_GENERATED_DIR=generated_c]
#   cmake --build /tmp/fuzz -j2
#   /tmp/fuzz/fuzz_scenario -max_time 60 SEED_DIR     (tests/test_fuzz_parsers.py makes seeds)
#
# Targets: fuzz_scenario, fuzz_gains, fuzz_gains_single (the float tree, generated_c/single),
# fuzz_rig_profile, fuzz_link; with LFJC_FUZZ_PLANTED_GAINS_C set, fuzz_gains_planted runs
# that copy of src/gains.c instead (a parser with a known bug, to show the fuzzer finds it).
cmake_minimum_required(VERSION 3.20)
project(lfjc_fuzz C)

get_filename_component(LFJC_HARNESS_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
set(LFJC_GENERATED_DIR "${LFJC_HARNESS_DIR}/../generated_c" CACHE PATH
    "Directory with the generated lfjc_*.h/.c (double precision; its single/ is the float tree)")
get_filename_component(LFJC_GENERATED_DIR "${LFJC_GENERATED_DIR}" ABSOLUTE)
set(LFJC_FUZZ_PLANTED_GAINS_C "" CACHE FILEPATH "A copy of src/gains.c with a planted bug (fuzz_gains_planted)")
if(NOT EXISTS "${LFJC_GENERATED_DIR}/lfjc_api.h")
  message(FATAL_ERROR "LFJC_GENERATED_DIR=${LFJC_GENERATED_DIR} has no lfjc_api.h")
endif()

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_BUILD_TYPE "" CACHE STRING "" FORCE)

set(SRC "${LFJC_HARNESS_DIR}/src")
set(STM "${LFJC_HARNESS_DIR}/stm32f4")
set(FUZZ_SAN -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all
    -fno-omit-frame-pointer)
set(FUZZ_FLAGS -O1 -g ${FUZZ_SAN} -Wall -Wextra -Werror)
# Only the code under test is instrumented for coverage: its edges are what is counted.
set(FUZZ_COV -fsanitize-coverage=trace-pc)

# The generated code is not under test: plain objects, one library per precision.
foreach(tree double single)
  if(tree STREQUAL "double")
    set(dir "${LFJC_GENERATED_DIR}")
  else()
    set(dir "${LFJC_GENERATED_DIR}/single")
  endif()
  if(EXISTS "${dir}/lfjc_api.h")
    file(GLOB gen_sources CONFIGURE_DEPENDS "${dir}/*.c")
    add_library(fuzz_gen_${tree} STATIC ${gen_sources})
    target_include_directories(fuzz_gen_${tree} PUBLIC "${dir}")
    target_compile_options(fuzz_gen_${tree} PRIVATE -O1 -w)
    target_link_libraries(fuzz_gen_${tree} PUBLIC m)
  endif()
endforeach()

add_library(fuzz_engine OBJECT fuzz_driver.c)
target_compile_options(fuzz_engine PRIVATE ${FUZZ_FLAGS})

# fuzz_target(NAME HARNESS_C TREE PARSER_C... [PLAIN plain_c...])
function(fuzz_target name harness tree)
  cmake_parse_arguments(F "" "" "PLAIN" ${ARGN})
  add_executable(${name} ${harness} ${F_UNPARSED_ARGUMENTS} ${F_PLAIN} $<TARGET_OBJECTS:fuzz_engine>)
  target_include_directories(${name} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}" "${SRC}" "${STM}")
  target_compile_options(${name} PRIVATE ${FUZZ_FLAGS})
  set_property(SOURCE ${F_UNPARSED_ARGUMENTS} TARGET_DIRECTORY ${name} APPEND PROPERTY COMPILE_OPTIONS ${FUZZ_COV})
  target_link_options(${name} PRIVATE ${FUZZ_SAN})
  if(tree)
    target_link_libraries(${name} PRIVATE fuzz_gen_${tree})
  endif()
endfunction()

fuzz_target(fuzz_scenario fuzz_scenario.c double "${SRC}/scenario.c")
fuzz_target(fuzz_gains fuzz_gains.c double "${SRC}/gains.c" PLAIN "${SRC}/controllers.c")
if(TARGET fuzz_gen_single)
  fuzz_target(fuzz_gains_single fuzz_gains.c single "${SRC}/gains.c" PLAIN "${SRC}/controllers.c")
endif()
fuzz_target(fuzz_rig_profile fuzz_rig_profile.c double "${SRC}/rig_profile.c")
fuzz_target(fuzz_link fuzz_link.c "" "${STM}/link_parse.c")
if(LFJC_FUZZ_PLANTED_GAINS_C)
  fuzz_target(fuzz_gains_planted fuzz_gains.c double "${LFJC_FUZZ_PLANTED_GAINS_C}" PLAIN "${SRC}/controllers.c")
endif()
