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
