# Fuzz harnesses of the readers (docs/robustness.md, "Fuzzing").
#
# Always: fuzz_driver_<name>, each harness linked with the deterministic
# driver (driver.c), and the ctest tests fuzz_quick_<name> (corpus replay
# plus MS_FUZZ_QUICK_ITERS mutants; a few seconds in all).
# With -DMS_FUZZ_LIBFUZZER=ON (clang only; `make fuzz` sets it up together
# with MS_SANITIZE): also fuzz_<name>, the harness linked with libFuzzer,
# and the library instrumented for coverage (-fsanitize=fuzzer-no-link).

option(MS_FUZZ_LIBFUZZER "Also build the libFuzzer binaries fuzz_<name> (needs clang)" OFF)
set(MS_FUZZ_QUICK_ITERS 10000 CACHE STRING "Mutants per harness in the fuzz_quick_* tests")

set(MS_FUZZ_NAMES off ply config args vtp pvd checkpoint)
set(MS_FUZZ_DIR ${CMAKE_CURRENT_SOURCE_DIR})
# fuzz_args compiles the CLI parsers unchanged and stops them before any
# simulation by wrapping these calls (see fuzz_args.c).
set(MS_FUZZ_APP_SOURCES ${CMAKE_SOURCE_DIR}/app/cli.c ${CMAKE_SOURCE_DIR}/app/cmd_run.c
    ${CMAKE_SOURCE_DIR}/app/cmd_shape.c)
set(MS_FUZZ_ARGS_WRAP
    "LINKER:--wrap=ms_start_shape,--wrap=ms_model_init,--wrap=ms_mesh_read,--wrap=ms_config_load")

if(MS_FUZZ_LIBFUZZER)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "MS_FUZZ_LIBFUZZER needs clang (cmake -DCMAKE_C_COMPILER=clang); "
                        "the gcc build has the fuzz_quick_* tests instead")
  endif()
  if(NOT MS_SANITIZE)
    message(WARNING "MS_FUZZ_LIBFUZZER without MS_SANITIZE: memory errors may go unnoticed")
  endif()
  target_compile_options(morphosurf_lib PRIVATE -fsanitize=fuzzer-no-link)
  # The numerical kernels behind the readers' results (supports, matrices,
  # geometry, model set-up; fuzz_checkpoint rebuilds the cells on every
  # load): edge coverage only, no comparison tracing, which took half the
  # time of fuzz_checkpoint and guides none of the parsers.
  set(MS_FUZZ_NOCMP cells.c cellinit.c fem.c finemesh.c geometry.c helfrich.c mesh.c model.c
      sparse.c thomson.c watchdog.c)
  list(TRANSFORM MS_FUZZ_NOCMP PREPEND ${CMAKE_SOURCE_DIR}/src/)
  set_source_files_properties(${MS_FUZZ_NOCMP} DIRECTORY ${CMAKE_SOURCE_DIR}
                              PROPERTIES COMPILE_OPTIONS -fno-sanitize-coverage=trace-cmp)
endif()

add_library(ms_fuzz_common STATIC ${MS_FUZZ_DIR}/fuzz_common.c)
target_include_directories(ms_fuzz_common PUBLIC ${MS_FUZZ_DIR})
target_link_libraries(ms_fuzz_common PUBLIC morphosurf_lib)
target_compile_options(ms_fuzz_common PRIVATE ${MS_WARNINGS})
if(MS_FUZZ_LIBFUZZER)
  target_compile_options(ms_fuzz_common PRIVATE -fsanitize=fuzzer-no-link)
endif()

# ms_fuzz_executable(TARGET NAME EXTRA_SOURCES...): harness NAME as TARGET.
function(ms_fuzz_executable target name)
  set(srcs ${MS_FUZZ_DIR}/fuzz_${name}.c ${ARGN})
  if(name STREQUAL "args")
    list(APPEND srcs ${MS_FUZZ_APP_SOURCES})
  endif()
  add_executable(${target} ${srcs})
  target_include_directories(${target} PRIVATE ${CMAKE_SOURCE_DIR}/app)
  target_compile_options(${target} PRIVATE ${MS_WARNINGS})
  target_link_libraries(${target} PRIVATE ms_fuzz_common)
  if(name STREQUAL "args")
    target_link_options(${target} PRIVATE ${MS_FUZZ_ARGS_WRAP})
  endif()
  if(name STREQUAL "checkpoint")
    # mutates checkpoints through the HDF5 API (include dirs: morphosurf_lib)
    target_compile_definitions(${target} PRIVATE ${HDF5_C_DEFINITIONS})
  endif()
endfunction()

foreach(name ${MS_FUZZ_NAMES})
  ms_fuzz_executable(fuzz_driver_${name} ${name} ${MS_FUZZ_DIR}/driver.c)
  set(iters ${MS_FUZZ_QUICK_ITERS})
  if(name STREQUAL "checkpoint")
    # each input loads a checkpoint (cells rebuilt: ~6 ms): a twentieth
    math(EXPR iters "${MS_FUZZ_QUICK_ITERS} / 20 + 1")
  endif()
  add_test(NAME fuzz_quick_${name}
           COMMAND fuzz_driver_${name} -q -n ${iters} -s 1
                   -d ${MS_FUZZ_DIR}/dict/${name}.dict -o fuzz-crash-${name}
                   ${MS_FUZZ_DIR}/corpus/${name}
           WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(fuzz_quick_${name} PROPERTIES TIMEOUT 120 LABELS fuzz)
  if(MS_FUZZ_LIBFUZZER)
    ms_fuzz_executable(fuzz_${name} ${name})
    target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer-no-link)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  endif()
endforeach()
