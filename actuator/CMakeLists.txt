if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
  ncs_process(actuator SOURCES main.cpp actuator_node.cpp)
endif()
