if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
  ncs_process(plant SOURCES main.cpp plant_node.cpp)
endif()
