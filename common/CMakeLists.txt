# ncs_core: everything without DDS (pure maths, units, scenario, records, the reference run).
set(NCS_CORE_SOURCES
  ${CMAKE_SOURCE_DIR}/common/clock_config.cpp
  ${CMAKE_SOURCE_DIR}/common/expr.cpp
  ${CMAKE_SOURCE_DIR}/common/mcap.cpp
  ${CMAKE_SOURCE_DIR}/common/realtime_setup.cpp
  ${CMAKE_SOURCE_DIR}/common/records.cpp
  ${CMAKE_SOURCE_DIR}/common/sample_check.cpp
  ${CMAKE_SOURCE_DIR}/common/scenario.cpp
  ${CMAKE_SOURCE_DIR}/channel/medium.cpp
  ${CMAKE_SOURCE_DIR}/channel/medium_positions.cpp
  ${CMAKE_SOURCE_DIR}/channel/medium_unit.cpp
  ${CMAKE_SOURCE_DIR}/channel/wireless.cpp
  ${CMAKE_SOURCE_DIR}/channel/network.cpp
  ${CMAKE_SOURCE_DIR}/channel/quantizer.cpp
  ${CMAKE_SOURCE_DIR}/controller/backstepping.cpp
  ${CMAKE_SOURCE_DIR}/controller/controller_unit.cpp
  ${CMAKE_SOURCE_DIR}/controller/gains.cpp
  ${CMAKE_SOURCE_DIR}/controller/theorem1.cpp
  ${CMAKE_SOURCE_DIR}/plant/plant_model.cpp
  ${CMAKE_SOURCE_DIR}/sim/reference_run.cpp)
ncs_library(ncs_core SOURCES ${NCS_CORE_SOURCES}
  LIBS Eigen3::Eigen yaml-cpp muparser::muparser spdlog::spdlog Boost::headers Threads::Threads nlohmann_json::nlohmann_json)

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
