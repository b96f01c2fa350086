cmake_minimum_required(VERSION 3.18)
project(morphosurf VERSION 0.1.0 LANGUAGES C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
# POSIX + M_PI etc. under strict C11
add_compile_definitions(_DEFAULT_SOURCE _POSIX_C_SOURCE=200809L)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MS_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MS_WERROR "Treat warnings as errors" OFF)

set(MS_WARNINGS -Wall -Wextra -Wshadow -Wconversion -Wno-sign-conversion
    -Wstrict-prototypes -Wmissing-prototypes -Wpointer-arith -Wformat=2
    -Wundef -Wcast-qual -Wwrite-strings -Wvla)
if(MS_WERROR)
  list(APPEND MS_WARNINGS -Werror)
endif()
if(MS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# --- dependencies (Debian packages, see README) ---------------------------
find_package(OpenMP COMPONENTS C)
find_path(SUITESPARSE_INCLUDE_DIR umfpack.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(UMFPACK_LIB umfpack REQUIRED)
find_library(CHOLMOD_LIB cholmod REQUIRED)
find_library(AMD_LIB amd REQUIRED)
find_library(SSCONFIG_LIB suitesparseconfig REQUIRED)
find_path(INIH_INCLUDE_DIR ini.h REQUIRED)
find_library(INIH_LIB inih REQUIRED)
find_path(PNG_INCLUDE_DIR png.h REQUIRED)
find_library(PNG_LIB png REQUIRED)
find_library(M_LIB m)
# HDF5 (checkpoints, src/checkpoint.c): Debian libhdf5-dev
find_package(HDF5 REQUIRED COMPONENTS C)

configure_file(src/version.h.in ${CMAKE_BINARY_DIR}/generated/ms_version.h @ONLY)

# The library.  In the build tree it carries the src/ headers and its link
# dependencies as found above; the installed copy (`make install`, below)
# has only include/morphosurf.h, and its dependencies are found again by
# morphosurfConfig.cmake (target morphosurf::dependencies) or listed in
# morphosurf.pc.
file(GLOB MS_LIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/*.c)
add_library(morphosurf_lib STATIC ${MS_LIB_SOURCES})
set_target_properties(morphosurf_lib PROPERTIES OUTPUT_NAME morphosurf EXPORT_NAME morphosurf)
include(GNUInstallDirs)
target_include_directories(morphosurf_lib
  PUBLIC $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/include> $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/src>
         $<BUILD_INTERFACE:${CMAKE_BINARY_DIR}/generated>
         $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${SUITESPARSE_INCLUDE_DIR} ${INIH_INCLUDE_DIR} ${PNG_INCLUDE_DIR})
target_compile_options(morphosurf_lib PRIVATE ${MS_WARNINGS})
set(MS_LINK_DEPS ${UMFPACK_LIB} ${CHOLMOD_LIB} ${AMD_LIB} ${SSCONFIG_LIB} ${INIH_LIB} ${PNG_LIB}
    ${M_LIB} ${HDF5_C_LIBRARIES})
if(OpenMP_C_FOUND)
  list(APPEND MS_LINK_DEPS OpenMP::OpenMP_C)
endif()
foreach(dep ${MS_LINK_DEPS})
  target_link_libraries(morphosurf_lib PUBLIC $<BUILD_INTERFACE:${dep}>)
endforeach()
target_link_libraries(morphosurf_lib PUBLIC $<INSTALL_INTERFACE:morphosurf::dependencies>)
foreach(dir ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
  target_include_directories(morphosurf_lib PUBLIC $<BUILD_INTERFACE:${dir}>)
endforeach()
target_compile_definitions(morphosurf_lib PRIVATE ${HDF5_C_DEFINITIONS})

file(GLOB MS_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/app/*.c)
add_executable(morphosurf ${MS_APP_SOURCES})
target_compile_options(morphosurf PRIVATE ${MS_WARNINGS})
target_link_libraries(morphosurf PRIVATE morphosurf_lib)
# MPI (Debian libopenmpi-dev): only the program links it (app/par_mpi.c
# installs the library's hooks, src/par.h); the library stays serial.
option(MS_MPI "Build the program with MPI when MPI is found" ON)
if(MS_MPI)
  find_package(MPI COMPONENTS C)
  if(MPI_C_FOUND)
    target_compile_definitions(morphosurf PRIVATE MS_HAVE_MPI)
    target_link_libraries(morphosurf PRIVATE MPI::MPI_C)
    # the build without MPI compiles its half of app/par_mpi.c too (compile
    # only), so that it cannot break unnoticed
    add_library(ms_par_mpi_without_mpi OBJECT ${CMAKE_SOURCE_DIR}/app/par_mpi.c)
    target_compile_options(ms_par_mpi_without_mpi PRIVATE ${MS_WARNINGS})
    target_include_directories(ms_par_mpi_without_mpi PRIVATE
      $<TARGET_PROPERTY:morphosurf_lib,INTERFACE_INCLUDE_DIRECTORIES>
      ${CMAKE_SOURCE_DIR}/src ${CMAKE_SOURCE_DIR}/app)
  endif()
endif()

# --- installation (`make install`, `cmake --install BUILD [--prefix P]`) ------
# The static library, the public header, the program, a pkg-config file and
# a CMake package (imported target morphosurf::morphosurf).  The .pc file
# finds its prefix from its own place (${pcfiledir}), so a tree installed
# with --prefix elsewhere works as it is.
include(CMakePackageConfigHelpers)
install(TARGETS morphosurf_lib EXPORT morphosurfTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS morphosurf RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${CMAKE_SOURCE_DIR}/include/morphosurf.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
set(MS_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/morphosurf)
install(EXPORT morphosurfTargets NAMESPACE morphosurf:: DESTINATION ${MS_CMAKE_DIR})
set(MS_HAVE_OPENMP ${OpenMP_C_FOUND})
configure_package_config_file(${CMAKE_SOURCE_DIR}/cmake/morphosurfConfig.cmake.in
  ${CMAKE_BINARY_DIR}/generated/morphosurfConfig.cmake INSTALL_DESTINATION ${MS_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_BINARY_DIR}/generated/morphosurfConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/generated/morphosurfConfig.cmake
              ${CMAKE_BINARY_DIR}/generated/morphosurfConfigVersion.cmake
        DESTINATION ${MS_CMAKE_DIR})
# pkg-config: the prefix relative to lib/pkgconfig, the private link flags of
# the static library (SuiteSparse 5 has no .pc files: plain -l flags)
if(IS_ABSOLUTE "${CMAKE_INSTALL_LIBDIR}")
  set(MS_PC_PREFIX "${CMAKE_INSTALL_PREFIX}")
else()
  file(RELATIVE_PATH MS_PC_UP "/ms/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/ms")
  string(REGEX REPLACE "/$" "" MS_PC_UP "${MS_PC_UP}")
  set(MS_PC_PREFIX "\${pcfiledir}/${MS_PC_UP}")
endif()
set(MS_PC_LIBS_PRIVATE "-lumfpack -lcholmod -lamd -lsuitesparseconfig -lm")
if(OpenMP_C_FOUND)
  string(APPEND MS_PC_LIBS_PRIVATE " ${OpenMP_C_FLAGS}")
endif()
configure_file(${CMAKE_SOURCE_DIR}/cmake/morphosurf.pc.in ${CMAKE_BINARY_DIR}/generated/morphosurf.pc
               @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/generated/morphosurf.pc
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

# --- tests -------------------------------------------------------------------
enable_testing()
# per-test limit: the physics tests take minutes in Release and far longer under
# the sanitizers (`make check-sanitize` runs them all)
if(MS_SANITIZE)
  set(MS_TEST_TIMEOUT 10800)
else()
  set(MS_TEST_TIMEOUT 900)
endif()
file(GLOB MS_TEST_SUPPORT CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/support/*.c)
add_library(ms_test_support STATIC ${MS_TEST_SUPPORT} ${CMAKE_SOURCE_DIR}/tests/harness.c)
target_include_directories(ms_test_support PUBLIC ${CMAKE_SOURCE_DIR}/tests ${CMAKE_SOURCE_DIR}/tests/support)
target_link_libraries(ms_test_support PUBLIC morphosurf_lib)
target_compile_options(ms_test_support PRIVATE ${MS_WARNINGS})

file(GLOB MS_TESTS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/test_*.c)
foreach(src ${MS_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE ${MS_WARNINGS})
  target_link_libraries(${name} PRIVATE ms_test_support)
  add_test(NAME ${name} COMMAND ${name} WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(${name} PROPERTIES TIMEOUT ${MS_TEST_TIMEOUT} ENVIRONMENT "OMP_NUM_THREADS=2")
endforeach()

file(GLOB MS_SHELL_TESTS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/test_*.sh)
foreach(src ${MS_SHELL_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_test(NAME ${name} COMMAND bash ${src} $<TARGET_FILE:morphosurf> ${CMAKE_SOURCE_DIR}
           WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(${name} PROPERTIES TIMEOUT ${MS_TEST_TIMEOUT} SKIP_RETURN_CODE 77)
endforeach()
if(MS_SANITIZE)
  # the distributed runs under the sanitizers too (the halo's bugs showed only
  # there), without LeakSanitizer: Open MPI keeps allocations until exit
  set_tests_properties(test_mpi test_bench_scaling PROPERTIES ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
endif()

# --- benchmarks (built, not run by ctest) -----------------------------------
file(GLOB MS_BENCHES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/bench/bench_*.c)
foreach(src ${MS_BENCHES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE ${MS_WARNINGS})
  target_link_libraries(${name} PRIVATE ms_test_support)
endforeach()

# --- fuzz harnesses (fuzz/, docs/robustness.md "Fuzzing") --------------------
# fuzz_quick_* tests always; libFuzzer binaries with -DMS_FUZZ_LIBFUZZER=ON.
if(EXISTS ${CMAKE_SOURCE_DIR}/fuzz/CMakeLists.txt)
  add_subdirectory(fuzz)
endif()
