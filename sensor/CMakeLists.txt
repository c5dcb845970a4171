if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
  ncs_process(sensor SOURCES main.cpp sensor_node.cpp)
endif()
