if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
  ncs_process(channel SOURCES main.cpp channel_node.cpp)
  ncs_process(medium SOURCES medium_main.cpp medium_node.cpp)
endif()
