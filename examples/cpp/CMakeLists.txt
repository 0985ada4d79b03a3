# The C++ closed loop of flexbase on MuJoCo's C library (closed_loop.cpp), the C ABI
# step-latency benchmark (bench_step.cpp) and a plain-C smoke test (c_smoke.c), built as any C++ project using flexbase would:
# find_package(flexbase CONFIG) + target_link_libraries(... flexbase::flexbase).
#
#   cargo build --release -p flexbase-ffi
#   pip install mujoco      # ships include/mujoco/ and libmujoco.so.* in the Python package
#   cmake -S examples/cpp -B build/cpp -Dflexbase_DIR=$PWD/cmake \
#         -DMUJOCO_DIR=$(python3 -c "import mujoco, os; print(os.path.dirname(mujoco.__file__))")
#   cmake --build build/cpp
#
# .ci/cpp does exactly this and runs the programs (see docs/cpp.md).
cmake_minimum_required(VERSION 3.16)
project(flexbase_cpp_examples LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(flexbase 0.1 CONFIG REQUIRED)

get_filename_component(FLEXBASE_REPO "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
set(warnings -Wall -Wextra -Werror)

# The C ABI from plain C: the header compiles as C11 and the library links (shared, or
# static with -DFLEXBASE_STATIC=ON).
add_executable(c_smoke c_smoke.c)
set_target_properties(c_smoke PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_smoke PRIVATE ${warnings} -pedantic)
target_link_libraries(c_smoke PRIVATE flexbase::flexbase m)
# Installed beside an installed flexbase (cmake/install.sh into the same PREFIX), it finds
# libflexbase_ffi.so.<abi> through $ORIGIN/../lib, not through the build tree's RPATH.
set_target_properties(c_smoke PROPERTIES INSTALL_RPATH "$ORIGIN/../lib")
install(TARGETS c_smoke RUNTIME DESTINATION bin)

# The step benchmark needs only flexbase.
add_executable(bench_step bench_step.cpp)
target_compile_options(bench_step PRIVATE ${warnings})
target_compile_definitions(bench_step PRIVATE FLEXBASE_SOURCE_DIR="${FLEXBASE_REPO}")
target_link_libraries(bench_step PRIVATE flexbase::flexbase)

# MuJoCo from its Python package.
set(MUJOCO_DIR "" CACHE PATH "The mujoco Python package's directory (with include/mujoco/ and libmujoco.so.*)")
if(NOT MUJOCO_DIR)
  find_package(Python3 COMPONENTS Interpreter)
  if(Python3_FOUND)
    execute_process(
      COMMAND "${Python3_EXECUTABLE}" -c "import mujoco, os; print(os.path.dirname(mujoco.__file__))"
      OUTPUT_VARIABLE MUJOCO_DIR OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  endif()
endif()
file(GLOB _mujoco_libs "${MUJOCO_DIR}/libmujoco.so*")
if(NOT MUJOCO_DIR OR NOT EXISTS "${MUJOCO_DIR}/include/mujoco/mujoco.h" OR NOT _mujoco_libs)
  message(WARNING "MuJoCo not found (set MUJOCO_DIR to the mujoco Python package's directory): "
                  "closed_loop is not built")
  return()
endif()
list(GET _mujoco_libs 0 _mujoco_lib)
add_library(mujoco::mujoco SHARED IMPORTED)
set_target_properties(mujoco::mujoco PROPERTIES
  IMPORTED_LOCATION "${_mujoco_lib}"
  INTERFACE_INCLUDE_DIRECTORIES "${MUJOCO_DIR}/include")

add_executable(closed_loop closed_loop.cpp)
target_compile_options(closed_loop PRIVATE ${warnings})
target_compile_definitions(closed_loop PRIVATE FLEXBASE_SOURCE_DIR="${FLEXBASE_REPO}")
target_link_libraries(closed_loop PRIVATE flexbase::flexbase mujoco::mujoco)
