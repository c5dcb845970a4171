# ncs_process(<name> [NOINSTALL] SOURCES ...): an executable ncs-<name> linked to the middleware
# layer; installed unless NOINSTALL (test fixtures and benchmark programs are not the product).
function(ncs_process name)
  cmake_parse_arguments(ARG "NOINSTALL" "" "SOURCES;LIBS" ${ARGN})
  add_executable(ncs-${name} ${ARG_SOURCES})
  target_compile_options(ncs-${name} PRIVATE ${NCS_WARNINGS})
  target_link_libraries(ncs-${name} PRIVATE ncs_dds ncs_core ${ARG_LIBS})
  if(NOT ARG_NOINSTALL)
    install(TARGETS ncs-${name} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  endif()
endfunction()

# ncs_library(NAME SOURCES a.cpp ... LIBS lib ...): a static library of the project (sources
# relative to the calling folder or absolute), the repository root on its include path, the
# project's warnings, position-independent code.
function(ncs_library name)
  cmake_parse_arguments(L "" "" "SOURCES;LIBS" ${ARGN})
  add_library(${name} STATIC ${L_SOURCES})
  target_include_directories(${name} PUBLIC ${CMAKE_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${NCS_WARNINGS})
  target_link_libraries(${name} PUBLIC ${L_LIBS})
  set_target_properties(${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()

# ncs_layer(NAME SOURCES ... BELOW lib ... LIBS lib ...): a library of one layer of the product
# (docs/ARCHITECTURE.md "Layers"): ncs_library with the layers below it linked PRIVATE, and its
# link check NAME_link_check: an empty program that links every object of the layer (the whole
# archive) with only the layers below it and the external LIBS. A reference from the layer to a
# symbol of a higher layer is an undefined reference there, and the build fails.
function(ncs_layer name)
  cmake_parse_arguments(L "" "" "SOURCES;BELOW;LIBS" ${ARGN})
  ncs_library(${name} SOURCES ${L_SOURCES} LIBS ${L_LIBS})
  if(L_BELOW)
    target_link_libraries(${name} PRIVATE ${L_BELOW})
  endif()
  set(main ${CMAKE_BINARY_DIR}/layer_check/empty_main.cpp)
  if(NOT EXISTS ${main})
    file(WRITE ${main} "int main() { return 0; }\n")
  endif()
  add_executable(${name}_link_check ${main})
  target_link_libraries(${name}_link_check PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,${name}>" ${L_BELOW} ${L_LIBS})
  set_target_properties(${name}_link_check PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/layer_check)
endfunction()
