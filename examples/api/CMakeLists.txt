# Build examples/api/minimal.c against an installed morphosurf:
#   cmake -S examples/api -B build-example -DCMAKE_PREFIX_PATH=/usr/local
#   cmake --build build-example && build-example/minimal
# (CMAKE_PREFIX_PATH: the prefix morphosurf was installed into; not needed
# for a prefix CMake searches anyway, such as /usr/local.)
cmake_minimum_required(VERSION 3.18)
project(morphosurf_api_example LANGUAGES C)

find_package(morphosurf 0.1 REQUIRED)

add_executable(minimal minimal.c)
set_target_properties(minimal PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON)
target_link_libraries(minimal PRIVATE morphosurf::morphosurf)
