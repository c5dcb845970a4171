# The layers below the middleware (docs/ARCHITECTURE.md "Layers"; the include rule is checked by
# tools/code_rules.py), one static library each, lowest first. Each links only the layer below it,
# PRIVATE, and ncs_layer's link check (cmake/NcsTargets.cmake) links every object of a layer with
# only the layers below it: a call from a layer into a higher one fails the build.
set(NCS_EXTERNAL_LIBS Eigen3::Eigen yaml-cpp muparser::muparser spdlog::spdlog Boost::headers Threads::Threads
    nlohmann_json::nlohmann_json)
# base: nothing of the scenario or of a unit.
ncs_layer(ncs_base
  SOURCES ${CMAKE_SOURCE_DIR}/common/clock_config.cpp ${CMAKE_SOURCE_DIR}/common/expr.cpp
          ${CMAKE_SOURCE_DIR}/common/mcap.cpp ${CMAKE_SOURCE_DIR}/common/realtime_setup.cpp
  LIBS ${NCS_EXTERNAL_LIBS})
# units: the units of Fig. 1 without DDS (their maths, configs, input checks).
ncs_layer(ncs_units
  SOURCES ${CMAKE_SOURCE_DIR}/common/sample_check.cpp
          ${CMAKE_SOURCE_DIR}/channel/medium.cpp ${CMAKE_SOURCE_DIR}/channel/medium_positions.cpp
          ${CMAKE_SOURCE_DIR}/channel/medium_unit.cpp ${CMAKE_SOURCE_DIR}/channel/wireless.cpp
          ${CMAKE_SOURCE_DIR}/channel/network.cpp ${CMAKE_SOURCE_DIR}/channel/quantizer.cpp
          ${CMAKE_SOURCE_DIR}/controller/backstepping.cpp ${CMAKE_SOURCE_DIR}/controller/controller_unit.cpp
          ${CMAKE_SOURCE_DIR}/controller/gains.cpp ${CMAKE_SOURCE_DIR}/controller/theorem1.cpp
          ${CMAKE_SOURCE_DIR}/plant/plant_model.cpp
  BELOW ncs_base LIBS ${NCS_EXTERNAL_LIBS})
# scenario: the run description composed of the units' configs.
ncs_layer(ncs_scenario SOURCES ${CMAKE_SOURCE_DIR}/common/scenario.cpp BELOW ncs_units ncs_base
  LIBS ${NCS_EXTERNAL_LIBS})
# records: what a run leaves, and the reference run that ncs-sim drives.
ncs_layer(ncs_records SOURCES ${CMAKE_SOURCE_DIR}/common/records.cpp ${CMAKE_SOURCE_DIR}/sim/reference_run.cpp
  BELOW ncs_scenario ncs_units ncs_base LIBS ${NCS_EXTERNAL_LIBS})
# ncs_core: every layer below the middleware, for the programs and tests that use them all.
add_library(ncs_core INTERFACE)
target_link_libraries(ncs_core INTERFACE ncs_records ncs_scenario ncs_units ncs_base)

# ncs_dds: participants, QoS, transports, generated IDL types.
set(NCS_DDS_SOURCES
  ${CMAKE_SOURCE_DIR}/common/dds_contract.cpp
  ${CMAKE_SOURCE_DIR}/common/dds_participant.cpp
  ${CMAKE_SOURCE_DIR}/common/dds_process.cpp
  ${CMAKE_SOURCE_DIR}/common/dds_mcap.cpp
  ${CMAKE_SOURCE_DIR}/common/dds_record_tap.cpp
  ${CMAKE_SOURCE_DIR}/common/dds_security.cpp)
add_library(ncs_dds STATIC ${NCS_DDS_SOURCES})
target_compile_options(ncs_dds PRIVATE ${NCS_WARNINGS})
target_link_libraries(ncs_dds PUBLIC ncs_core ncs_idl fastrtps fastcdr)
if(NCS_TEST_HOOKS)  # the stop's negative controls (common/dds_process.cpp)
  target_compile_definitions(ncs_dds PRIVATE NCS_TEST_HOOKS=1)
endif()
# idl/ncs.idl as a string constant: the schema of the MCAP channels (common/dds_mcap.cpp), built in, so that
# a run never reads the source tree. configure_file re-runs when the IDL changes.
file(READ ${CMAKE_SOURCE_DIR}/idl/ncs.idl NCS_IDL_TEXT)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/ncs_idl_text.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/gen/ncs_idl_text.hpp @ONLY)
target_include_directories(ncs_dds PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/gen)
install(FILES ${CMAKE_SOURCE_DIR}/common/profiles/ncs_loopback.xml DESTINATION ${CMAKE_INSTALL_DATADIR}/ncs/profiles)
