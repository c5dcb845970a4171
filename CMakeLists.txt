cmake_minimum_required(VERSION 3.22)
project(ncs_emulator VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

# Dependencies: Debian 12 packages only (see tools/deps.sh).
find_package(fastcdr REQUIRED)
find_package(fastrtps 2.9 REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(spdlog REQUIRED)
find_package(muparser REQUIRED)
find_package(GTest REQUIRED)
find_package(Boost 1.74 REQUIRED)          # header-only: odeint
find_package(Threads REQUIRED)
find_package(nlohmann_json 3 REQUIRED)     # Debian nlohmann-json3-dev: summary.json, progress.json, ncs-check
find_program(FASTDDSGEN fastddsgen REQUIRED)

set(NCS_WARNINGS -Wall -Wextra -Wpedantic)

# Test hooks (docs/TESTING.md, "Negative controls"): with NCS_TEST_HOOKS the build compiles in
# the few NCS_TEST_BREAK_* environment switches the negative-control tests use to break a safety
# property on purpose (a guard that does not stop, a launcher that blames the wrong process), and
# writes the marker build/ncs-test-hooks that the Python launcher requires before it honours its
# own. ON for the tree's build that the tests use; configure a build to package or install with
# -DNCS_TEST_HOOKS=OFF (nothing is compiled in, no marker; the marker is never installed).
option(NCS_TEST_HOOKS "compile in the NCS_TEST_BREAK_* switches of the negative-control tests" ON)
if(NCS_TEST_HOOKS)
  file(WRITE ${CMAKE_BINARY_DIR}/ncs-test-hooks
       "NCS_TEST_HOOKS=ON: the launcher and ncs-bridge-guard honour NCS_TEST_BREAK_* (docs/TESTING.md)\n")
else()
  file(REMOVE ${CMAKE_BINARY_DIR}/ncs-test-hooks)
endif()

include(GNUInstallDirs)
include(CTest)
include(${CMAKE_SOURCE_DIR}/cmake/NcsTargets.cmake)

add_subdirectory(idl)
add_subdirectory(common)   # ncs_core (pure maths + scenario) and ncs_dds (middleware)
add_subdirectory(plant)
add_subdirectory(sensor)
add_subdirectory(channel)
add_subdirectory(controller)
add_subdirectory(actuator)
add_subdirectory(bridge)
add_subdirectory(recorder)
add_subdirectory(sim)
add_subdirectory(tools)
add_subdirectory(tests)
# The programs of one Section V run: on a stale tree `tools/ncs main` builds this target only (one
# progress count from 0 to 100 %); tests/integration/test_launcher.py checks that the plan of
# scenarios/section5.yaml starts nothing else.
add_custom_target(ncs-main-programs)
add_dependencies(ncs-main-programs ncs-check ncs-plant ncs-sensor ncs-channel ncs-controller ncs-actuator ncs-record
                 ncs-summarize ncs-bounds)
# External units written by users (docs/EXTERNAL.md): a controller in C with Cyclone DDS (built when
# Debian's cyclonedds-dev and cyclonedds-tools are installed; the tests that run it fail without)
# and one in C++ with Fast DDS.
find_package(CycloneDDS QUIET)
if(CycloneDDS_FOUND)
  add_subdirectory(examples/cyclone_controller)
else()
  message(WARNING "CycloneDDS not found (Debian cyclonedds-dev cyclonedds-tools, tools/deps.sh): "
                  "examples/cyclone_controller is not built and its tests will fail")
endif()
add_subdirectory(examples/fastdds_controller)

install(DIRECTORY idl/ DESTINATION ${CMAKE_INSTALL_DATADIR}/ncs/idl FILES_MATCHING PATTERN "*.idl")
install(DIRECTORY scenarios/ DESTINATION ${CMAKE_INSTALL_DATADIR}/ncs/scenarios)
