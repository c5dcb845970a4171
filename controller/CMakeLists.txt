if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
  ncs_process(controller SOURCES main.cpp controller_node.cpp)
endif()
