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

# The bridge under two CPU hogs: the fault matrix's bridge cases (24 runs, ~80 s; the base must stop
# within its bound under load too) and the bridge keeping the base moving (stress_bridge.py). Known to
# fail now and then on the 2-core CI VM (the bridge's serial thread silent for 150 ms under the hogs,
# its guard then takes it for hung: docs/TESTING.md, "Known failures"), so registered only with
# -DNCS_STRESS_BRIDGE=ON (`tools/ncs test -L stress-bridge` then runs them), not in CI's default run.
option(NCS_STRESS_BRIDGE "register the bridge-under-load tests that still fail now and then" OFF)
if(NCS_STRESS_BRIDGE)
  add_test(NAME stress.bridge_keeps_moving COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/stress_bridge.py)
  set_tests_properties(stress.bridge_keeps_moving PROPERTIES LABELS "stress-bridge;dds" TIMEOUT 300 RUN_SERIAL TRUE
    ENVIRONMENT "NCS_BUILD_DIR=${CMAKE_BINARY_DIR};NCS_ROOT=${CMAKE_SOURCE_DIR};NCS_NO_BUILD=1")
endif()
if(NCS_STRESS_BRIDGE AND TEST integration.test_fault_matrix)
  add_test(NAME stress.fault_matrix_bridge COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_fault_matrix.py)
  set_tests_properties(stress.fault_matrix_bridge PROPERTIES LABELS "stress-bridge;dds;slow" TIMEOUT 900 RUN_SERIAL TRUE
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
