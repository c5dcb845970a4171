# Kobuki / QBot 2e serial side (included from bridge/CMakeLists.txt).
# ncs_kobuki: protocol, parser, odometry, serial port, KobukiBase and the base simulator model.
ncs_library(ncs_kobuki
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/kobuki/kobuki_protocol.cpp ${CMAKE_CURRENT_SOURCE_DIR}/kobuki/serial_port.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/kobuki/kobuki_base.cpp ${CMAKE_CURRENT_SOURCE_DIR}/kobuki_sim/base_simulator.cpp
  LIBS Threads::Threads spdlog::spdlog)

# ncs_bridge_unit: the base side of ncs-bridge without DDS (the serial thread, its safety, the odometry).
ncs_layer(ncs_bridge_unit SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/bridge_unit.cpp BELOW ncs_kobuki ncs_base
  LIBS Eigen3::Eigen spdlog::spdlog Threads::Threads)

# The simulated base on a pseudo-terminal.
add_executable(ncs-kobuki-sim ${CMAKE_CURRENT_SOURCE_DIR}/kobuki_sim/sim_main.cpp)
target_compile_options(ncs-kobuki-sim PRIVATE ${NCS_WARNINGS})
target_link_libraries(ncs-kobuki-sim PRIVATE ncs_kobuki)
install(TARGETS ncs-kobuki-sim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The safety holder of the device: stops the base whatever happens to ncs-bridge.
add_executable(ncs-bridge-guard ${CMAKE_CURRENT_SOURCE_DIR}/guard_main.cpp)
target_compile_options(ncs-bridge-guard PRIVATE ${NCS_WARNINGS})
target_link_libraries(ncs-bridge-guard PRIVATE ncs_kobuki)
if(NCS_TEST_HOOKS)
  target_compile_definitions(ncs-bridge-guard PRIVATE NCS_TEST_HOOKS=1)
endif()
install(TARGETS ncs-bridge-guard RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The DDS bridge process ncs-bridge: the loop's plant when it drives a Kobuki base (bridge/README.md).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
  ncs_process(bridge SOURCES main.cpp bridge_node.cpp LIBS ncs_bridge_unit ncs_kobuki)
endif()
