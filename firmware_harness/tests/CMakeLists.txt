# Test executables. The HIL test double is linked into these only.
add_library(lfjc_test_util STATIC test_util.c)
target_include_directories(lfjc_test_util PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(lfjc_test_util PRIVATE ${LFJC_STRICT_FLAGS})

add_library(hil_test_double STATIC hil_test_double/hil_test_double.c)
target_include_directories(hil_test_double PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/hil_test_double)
target_compile_options(hil_test_double PRIVATE ${LFJC_STRICT_FLAGS})
target_link_libraries(hil_test_double PUBLIC lfjc_generated)

# The whole program with the Quanser backend over the test double.
add_executable(lfjc_fw_hil_double ${PROJECT_SOURCE_DIR}/src/main.c
               ${PROJECT_SOURCE_DIR}/src/daq_registry.c ${PROJECT_SOURCE_DIR}/src/daq_quanser.c)
target_compile_options(lfjc_fw_hil_double PRIVATE ${LFJC_STRICT_FLAGS})
target_compile_definitions(lfjc_fw_hil_double PRIVATE LFJC_HAVE_QUANSER=1)
target_link_libraries(lfjc_fw_hil_double PRIVATE lfjc_fw_core hil_test_double)

function(lfjc_unit_test name)
  add_executable(${name} ${name}.c)
  target_compile_options(${name} PRIVATE ${LFJC_STRICT_FLAGS})
  target_link_libraries(${name} PRIVATE lfjc_fw_core lfjc_test_util ${ARGN})
  add_test(NAME ${name} COMMAND ${name})
endfunction()

set(LFJC_TEST_TMP "${CMAKE_CURRENT_BINARY_DIR}/tmp")
file(MAKE_DIRECTORY "${LFJC_TEST_TMP}")

# Unit tests of single modules.
lfjc_unit_test(test_reference)
lfjc_unit_test(test_supervisor)
lfjc_unit_test(test_daq_sim)
add_executable(test_quanser_backend test_quanser_backend.c ${PROJECT_SOURCE_DIR}/src/daq_quanser.c)
target_compile_options(test_quanser_backend PRIVATE ${LFJC_STRICT_FLAGS})
target_link_libraries(test_quanser_backend PRIVATE lfjc_fw_core lfjc_test_util hil_test_double)
add_test(NAME test_quanser_backend COMMAND test_quanser_backend)
add_executable(test_runlog test_runlog.c)
target_compile_options(test_runlog PRIVATE ${LFJC_STRICT_FLAGS})
target_link_libraries(test_runlog PRIVATE lfjc_fw_core lfjc_test_util)
add_test(NAME test_runlog COMMAND test_runlog ${LFJC_TEST_TMP})

# The gains file check alone, for tests/test_gain_rules.py (not a ctest).
add_executable(gains_check gains_check.c)
target_compile_options(gains_check PRIVATE ${LFJC_STRICT_FLAGS})
target_link_libraries(gains_check PRIVATE lfjc_fw_core)

# Whole-program tests: run the binaries as subprocesses.
function(lfjc_program_test name)
  add_executable(${name} ${name}.c)
  target_compile_options(${name} PRIVATE ${LFJC_STRICT_FLAGS})
  target_link_libraries(${name} PRIVATE lfjc_test_util)
  add_test(NAME ${name} COMMAND ${name} ${ARGN})
  set_tests_properties(${name} PROPERTIES TIMEOUT 120)
endfunction()

lfjc_program_test(test_cli_usage $<TARGET_FILE:lfjc_fw> ${LFJC_TEST_TMP})
lfjc_program_test(test_runs $<TARGET_FILE:lfjc_fw> ${LFJC_TEST_TMP})
target_link_libraries(test_runs PRIVATE lfjc_fw_core) # replays rows through the generated code
lfjc_program_test(test_faults $<TARGET_FILE:lfjc_fw> ${LFJC_TEST_TMP})
lfjc_program_test(test_controller_fault $<TARGET_FILE:lfjc_fw> ${LFJC_TEST_TMP})
target_link_libraries(test_controller_fault PRIVATE lfjc_fw_core) # lfjc_api.h: the voltage limit
lfjc_program_test(test_sigterm $<TARGET_FILE:lfjc_fw> ${LFJC_TEST_TMP} $<TARGET_FILE:lfjc_fw_hil_double>)
lfjc_program_test(test_paced $<TARGET_FILE:lfjc_fw> ${LFJC_TEST_TMP})
lfjc_program_test(test_quanser_run $<TARGET_FILE:lfjc_fw_hil_double> ${LFJC_TEST_TMP})
lfjc_program_test(test_board_clocked $<TARGET_FILE:lfjc_fw_hil_double> ${LFJC_TEST_TMP})
target_link_libraries(test_board_clocked PRIVATE lfjc_fw_core) # lfjc_api.h: T_s
if(NOT LFJC_HAVE_QUANSER)
  lfjc_program_test(test_no_quanser $<TARGET_FILE:lfjc_fw> ${LFJC_TEST_TMP})
endif()
# Paced tests measure timing: keep them off each other's cores.
set_tests_properties(test_sigterm test_paced test_quanser_run test_board_clocked PROPERTIES RUN_SERIAL TRUE)
lfjc_program_test(test_rig_check $<TARGET_FILE:lfjc_fw_hil_double> ${LFJC_TEST_TMP})
target_link_libraries(test_rig_check PRIVATE lfjc_fw_core) # lfjc_api.h
set_tests_properties(test_rig_check PROPERTIES RUN_SERIAL TRUE)
lfjc_program_test(test_log_stream $<TARGET_FILE:lfjc_fw> ${LFJC_TEST_TMP})
set_tests_properties(test_log_stream PROPERTIES RUN_SERIAL TRUE)
