# ncs_core: everything without DDS. Every .cpp in common/, channel/, controller/, plant/
# except process code (main.cpp, *_main.cpp, *_node.cpp) and the middleware (common/dds_*.cpp).
file(GLOB NCS_CORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_SOURCE_DIR}/common/*.cpp
  ${CMAKE_SOURCE_DIR}/channel/*.cpp
  ${CMAKE_SOURCE_DIR}/controller/*.cpp
  ${CMAKE_SOURCE_DIR}/plant/*.cpp
  ${CMAKE_SOURCE_DIR}/sensor/*.cpp
  ${CMAKE_SOURCE_DIR}/actuator/*.cpp
  ${CMAKE_SOURCE_DIR}/tools/*.cpp)
list(FILTER NCS_CORE_SOURCES EXCLUDE REGEX "(/main\\.cpp|_main\\.cpp|_node\\.cpp|/dds_[^/]*\\.cpp)$")
add_library(ncs_core STATIC ${NCS_CORE_SOURCES})
target_include_directories(ncs_core PUBLIC ${CMAKE_SOURCE_DIR})
target_compile_options(ncs_core PRIVATE ${NCS_WARNINGS})
target_link_libraries(ncs_core PUBLIC Eigen3::Eigen yaml-cpp muparser::muparser spdlog::spdlog Boost::headers Threads::Threads nlohmann_json::nlohmann_json)
set_target_properties(ncs_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

# ncs_dds: participants, QoS, transports, generated IDL types.
file(GLOB NCS_DDS_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/common/dds_*.cpp)
add_library(ncs_dds STATIC ${NCS_DDS_SOURCES})
target_compile_options(ncs_dds PRIVATE ${NCS_WARNINGS})
target_link_libraries(ncs_dds PUBLIC ncs_core ncs_idl fastrtps fastcdr)
install(FILES ${CMAKE_SOURCE_DIR}/common/profiles/ncs_loopback.xml DESTINATION ${CMAKE_INSTALL_DATADIR}/ncs/profiles)
