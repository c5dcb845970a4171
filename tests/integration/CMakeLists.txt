# Every tests/integration/test_*.py is one CTest test: real processes over loopback DDS,
# started through the launcher (tools/ncs) or directly. Run the suite with `tools/ncs test`,
# which puts it in a private network namespace when root.
file(GLOB NCS_INTEGRATION_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.py)
foreach(src ${NCS_INTEGRATION_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_test(NAME integration.${name} COMMAND /usr/bin/python3 ${src})
  set_tests_properties(integration.${name} PROPERTIES LABELS "integration;dds" TIMEOUT 600
    ENVIRONMENT "NCS_BUILD_DIR=${CMAKE_BINARY_DIR};NCS_ROOT=${CMAKE_SOURCE_DIR};NCS_NO_BUILD=1")
endforeach()
# Wall-clock tests measure latency and deadlines: they run alone, never next to another DDS run.
foreach(t test_realtime test_live test_bridge test_bench_smoke test_fault_matrix test_bridge_safety test_bad_input test_recording test_mcap
          test_security test_timing test_stress test_secure_start test_stop_backstop)
  if(TEST integration.${t})
    set_tests_properties(integration.${t} PROPERTIES RUN_SERIAL TRUE)
  endif()
endforeach()
# The fault matrix (69 runs, ~3 min): a labelled slow group, run by `tools/ncs test` and CI like
# everything else (`tools/ncs test -LE slow` leaves it out while iterating).
if(TEST integration.test_fault_matrix)
  set_tests_properties(integration.test_fault_matrix PROPERTIES LABELS "integration;dds;slow" TIMEOUT 1500)
endif()

# Real time on a busy machine (stress-ng CPU hogs beside the run): label stress, run by CI like the rest.
if(TEST integration.test_stress)
  set_tests_properties(integration.test_stress PROPERTIES LABELS "integration;dds;stress" TIMEOUT 900)
endif()

# The robot under load (label stress too): the bridge beside the hogs and a headless chromium on the
# live page (test_stress_bridge.py), and the fault matrix's 24 bridge cases beside the hogs (~80 s;
# the base must stop within its bound under load too). They ran only with an option until the
# bridge stopped waiting for the kernel's tty worker and its guard told a starved bridge from a
# hung one (docs/TOPICS.md, "The bridge under load").
if(TEST integration.test_stress_bridge)
  set_tests_properties(integration.test_stress_bridge PROPERTIES LABELS "integration;dds;stress" TIMEOUT 600 RUN_SERIAL TRUE)
endif()
if(TEST integration.test_fault_matrix)
  add_test(NAME stress.fault_matrix_bridge COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_fault_matrix.py)
  set_tests_properties(stress.fault_matrix_bridge PROPERTIES LABELS "integration;dds;slow;stress" TIMEOUT 900 RUN_SERIAL TRUE
    ENVIRONMENT "NCS_BUILD_DIR=${CMAKE_BINARY_DIR};NCS_ROOT=${CMAKE_SOURCE_DIR};NCS_NO_BUILD=1;NCS_FAULT_ONLY=bridge*:*:*;NCS_FAULT_STRESS=2")
endif()

# C++ tests that start processes (tests/unit is in-process code only): one GoogleTest binary each.
# Without its targets the test is still listed, and fails: a test that is not built is not a pass.
if(NOT (TARGET ncs_kobuki AND TARGET ncs-kobuki-sim))
  message(WARNING "ncs_kobuki or ncs-kobuki-sim is not built: integration.test_kobuki_sim_process will fail")
  add_test(NAME integration.test_kobuki_sim_process COMMAND ${CMAKE_COMMAND} -E false)
  set_tests_properties(integration.test_kobuki_sim_process PROPERTIES LABELS "integration")
else()
  add_executable(test_kobuki_sim_process ${CMAKE_CURRENT_SOURCE_DIR}/test_kobuki_sim_process.cpp)
  target_compile_options(test_kobuki_sim_process PRIVATE ${NCS_WARNINGS})
  target_link_libraries(test_kobuki_sim_process PRIVATE ncs_kobuki GTest::gtest GTest::gtest_main)
  add_dependencies(test_kobuki_sim_process ncs-kobuki-sim)
  target_compile_definitions(test_kobuki_sim_process PRIVATE NCS_KOBUKI_SIM_EXE="$<TARGET_FILE:ncs-kobuki-sim>")
  add_test(NAME integration.test_kobuki_sim_process COMMAND test_kobuki_sim_process)
  set_tests_properties(integration.test_kobuki_sim_process PROPERTIES LABELS "integration" TIMEOUT 300)
endif()

# The serial port's reads under a CPU starvation made on purpose (SCHED_FIFO hogs on every CPU for
# 0.4 s): alone, as the wall-clock tests.
if(TARGET ncs_kobuki)
  add_executable(test_serial_under_load ${CMAKE_CURRENT_SOURCE_DIR}/test_serial_under_load.cpp)
  target_compile_options(test_serial_under_load PRIVATE ${NCS_WARNINGS})
  target_link_libraries(test_serial_under_load PRIVATE ncs_kobuki GTest::gtest GTest::gtest_main)
  add_test(NAME integration.test_serial_under_load COMMAND test_serial_under_load)
  set_tests_properties(integration.test_serial_under_load PROPERTIES LABELS "integration;stress" TIMEOUT 120 RUN_SERIAL TRUE)
else()
  add_test(NAME integration.test_serial_under_load COMMAND ${CMAKE_COMMAND} -E false)
  set_tests_properties(integration.test_serial_under_load PROPERTIES LABELS "integration")
endif()
