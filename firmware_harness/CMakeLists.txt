cmake_minimum_required(VERSION 3.20)
project(lfjc_firmware_harness C)

# --- generated controller code (never edited here) -------------------------------------
set(LFJC_GENERATED_DIR "${CMAKE_SOURCE_DIR}/../generated_c" CACHE PATH
    "Directory with the generated lfjc_*.h/.c (double precision tree)")
get_filename_component(LFJC_GENERATED_DIR "${LFJC_GENERATED_DIR}" ABSOLUTE)
if(NOT EXISTS "${LFJC_GENERATED_DIR}/lfjc_api.h")
  message(FATAL_ERROR "LFJC_GENERATED_DIR=${LFJC_GENERATED_DIR} has no lfjc_api.h; "
                      "run the code generator first or point -DLFJC_GENERATED_DIR at a generated tree")
endif()
# Top level only: single/ holds the float variant with the same symbol names.
file(GLOB LFJC_GENERATED_SOURCES CONFIGURE_DEPENDS "${LFJC_GENERATED_DIR}/*.c")

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

# Generated sources get warnings but not -Werror: their style is the generator's.
# CasADi gives every entry point the same (arg, res, iw, w, mem) signature whether it
# uses them or not, so unused parameters are expected there and silenced.
add_library(lfjc_generated STATIC ${LFJC_GENERATED_SOURCES})
target_include_directories(lfjc_generated PUBLIC "${LFJC_GENERATED_DIR}")
target_compile_options(lfjc_generated PRIVATE -Wall -Wextra -Wno-unused-parameter)
target_link_libraries(lfjc_generated PUBLIC m)

# The manifest's hash goes into the run summary; reconfigure when it changes.
set(LFJC_MANIFEST "${LFJC_GENERATED_DIR}/manifest.json")
if(EXISTS "${LFJC_MANIFEST}")
  file(SHA256 "${LFJC_MANIFEST}" LFJC_MANIFEST_SHA256)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${LFJC_MANIFEST}")
endif()

set(LFJC_STRICT_FLAGS -Wall -Wextra -Werror -pedantic)

# --- hand-written core ------------------------------------------------------------------
add_library(lfjc_fw_core STATIC
  src/cli.c src/controllers.c src/daq_sim.c src/gains.c src/gains_reload.c src/loop.c src/refsig.c src/sample.c src/scenario.c
  src/rt.c src/runlog.c src/supervisor.c src/rig_profile.c src/rig_check.c src/fatal.c)
target_include_directories(lfjc_fw_core PUBLIC src)
target_compile_options(lfjc_fw_core PRIVATE ${LFJC_STRICT_FLAGS})
# The run log's writer thread (src/runlog.c).
find_package(Threads REQUIRED)
target_link_libraries(lfjc_fw_core PUBLIC lfjc_generated m Threads::Threads)

# --- Quanser HIL SDK ---------------------------------------------------------------------
set(LFJC_WITH_QUANSER AUTO CACHE STRING "Build the Quanser HIL backend: AUTO, ON or OFF")
set_property(CACHE LFJC_WITH_QUANSER PROPERTY STRINGS AUTO ON OFF)
set(LFJC_HAVE_QUANSER 0)
if(NOT LFJC_WITH_QUANSER STREQUAL "OFF")
  find_path(QUANSER_HIL_INCLUDE_DIR hil.h
    HINTS "${QUANSER_SDK_ROOT}/include"
    PATHS /opt/quanser/hil_sdk/include /usr/include/quanser
    NO_DEFAULT_PATH)
  find_library(QUANSER_HIL_LIBRARY hil
    HINTS "${QUANSER_SDK_ROOT}/lib"
    PATHS /opt/quanser/hil_sdk/lib /opt/quanser/hil_sdk/lib/linux_x86_64 /usr/lib/quanser
          /usr/lib/x86_64-linux-gnu /usr/lib/aarch64-linux-gnu)
  find_library(QUANSER_RUNTIME_LIBRARY quanser_runtime
    HINTS "${QUANSER_SDK_ROOT}/lib"
    PATHS /opt/quanser/hil_sdk/lib /opt/quanser/hil_sdk/lib/linux_x86_64 /usr/lib/quanser)
  find_library(QUANSER_COMMON_LIBRARY quanser_common
    HINTS "${QUANSER_SDK_ROOT}/lib"
    PATHS /opt/quanser/hil_sdk/lib /opt/quanser/hil_sdk/lib/linux_x86_64 /usr/lib/quanser)
  if(QUANSER_HIL_INCLUDE_DIR AND QUANSER_HIL_LIBRARY AND QUANSER_RUNTIME_LIBRARY
     AND QUANSER_COMMON_LIBRARY)
    set(LFJC_HAVE_QUANSER 1)
  elseif(LFJC_WITH_QUANSER STREQUAL "ON")
    message(FATAL_ERROR "LFJC_WITH_QUANSER=ON but the HIL SDK was not found "
                        "(hil.h: ${QUANSER_HIL_INCLUDE_DIR}, libhil: ${QUANSER_HIL_LIBRARY}); "
                        "set QUANSER_SDK_ROOT")
  endif()
endif()
message(STATUS "Quanser HIL backend: ${LFJC_HAVE_QUANSER} (LFJC_WITH_QUANSER=${LFJC_WITH_QUANSER})")

# --- lfjc_fw ------------------------------------------------------------------------------
add_executable(lfjc_fw src/main.c src/daq_registry.c)
target_compile_options(lfjc_fw PRIVATE ${LFJC_STRICT_FLAGS})
target_compile_definitions(lfjc_fw PRIVATE LFJC_HAVE_QUANSER=${LFJC_HAVE_QUANSER})
if(DEFINED LFJC_MANIFEST_SHA256)
  target_compile_definitions(lfjc_fw PRIVATE LFJC_MANIFEST_SHA256="${LFJC_MANIFEST_SHA256}")
endif()
target_link_libraries(lfjc_fw PRIVATE lfjc_fw_core)
if(LFJC_HAVE_QUANSER)
  target_sources(lfjc_fw PRIVATE src/daq_quanser.c)
  # SYSTEM: the vendor's headers are not held to this project's -Werror -pedantic.
  target_include_directories(lfjc_fw SYSTEM PRIVATE "${QUANSER_HIL_INCLUDE_DIR}")
  target_link_libraries(lfjc_fw PRIVATE ${QUANSER_HIL_LIBRARY} ${QUANSER_RUNTIME_LIBRARY}
                        ${QUANSER_COMMON_LIBRARY} rt pthread dl m)
endif()

# --- benchmark (not a test) ---------------------------------------------------------------
add_executable(lfjc_fw_bench bench/bench_main.c)
target_compile_options(lfjc_fw_bench PRIVATE ${LFJC_STRICT_FLAGS})
target_link_libraries(lfjc_fw_bench PRIVATE lfjc_fw_core)

# --- tests --------------------------------------------------------------------------------
include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()
