# Every tools/bench/<name>_main.cpp becomes the executable ncs-bench-<name> (underscores -> dashes),
# linked with ncs_dds + ncs_core. The driver is tools/bench/run_bench.py (docs/BENCHMARKS.md).
file(GLOB NCS_BENCH_MAINS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_main.cpp)
foreach(src ${NCS_BENCH_MAINS})
  get_filename_component(name ${src} NAME_WE)
  string(REGEX REPLACE "_main$" "" name ${name})
  string(REPLACE "_" "-" name ${name})
  ncs_process(bench-${name} NOINSTALL SOURCES ${src})  # benchmark programs are not installed
endforeach()
