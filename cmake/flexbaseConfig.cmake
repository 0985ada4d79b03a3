# CMake package configuration of flexbase's C ABI: after
#
#   cargo build --release -p flexbase-ffi
#
# a CMake project finds it with
#
#   find_package(flexbase CONFIG REQUIRED)     # -Dflexbase_DIR=<repo>/cmake
#   target_link_libraries(my_target PRIVATE flexbase::flexbase)
#
# which gives the headers (include/flexbase.h, C; include/flexbase.hpp, C++17: set
# CMAKE_CXX_STANDARD 17 or later) and the library. Options (cache variables, set before find_package or with -D):
#   FLEXBASE_LIBRARY_DIR  where libflexbase_ffi.{so,a} are (default <repo>/target/release;
#                         e.g. <repo>/target/debug for a debug build)
#   FLEXBASE_STATIC       link libflexbase_ffi.a instead of the shared library (OFF)
#
# The same file works from an installed layout (PREFIX/lib/cmake/flexbase/ with the
# library in PREFIX/lib and the headers in PREFIX/include), as cmake/install.sh lays out.

get_filename_component(_flexbase_here "${CMAKE_CURRENT_LIST_DIR}" ABSOLUTE)
if(EXISTS "${_flexbase_here}/../../../include/flexbase.h")
  # Installed: PREFIX/lib/cmake/flexbase.
  get_filename_component(_flexbase_prefix "${_flexbase_here}/../../.." ABSOLUTE)
  set(_flexbase_default_lib "${_flexbase_prefix}/lib")
else()
  # The source tree: <repo>/cmake.
  get_filename_component(_flexbase_prefix "${_flexbase_here}/.." ABSOLUTE)
  set(_flexbase_default_lib "${_flexbase_prefix}/target/release")
endif()
set(FLEXBASE_LIBRARY_DIR "${_flexbase_default_lib}" CACHE PATH
    "Directory with libflexbase_ffi.so / libflexbase_ffi.a")
option(FLEXBASE_STATIC "Link the static libflexbase_ffi.a" OFF)

set(flexbase_INCLUDE_DIR "${_flexbase_prefix}/include")
if(FLEXBASE_STATIC)
  set(_flexbase_lib "${FLEXBASE_LIBRARY_DIR}/libflexbase_ffi.a")
else()
  set(_flexbase_lib "${FLEXBASE_LIBRARY_DIR}/libflexbase_ffi.so")
endif()

if(NOT EXISTS "${flexbase_INCLUDE_DIR}/flexbase.h" OR NOT EXISTS "${_flexbase_lib}")
  set(flexbase_FOUND FALSE)
  set(flexbase_NOT_FOUND_MESSAGE
      "flexbase: ${_flexbase_lib} or ${flexbase_INCLUDE_DIR}/flexbase.h is missing: run \
`cargo build --release -p flexbase-ffi` in the repository, or set FLEXBASE_LIBRARY_DIR")
  return()
endif()

if(NOT TARGET flexbase::flexbase)
  if(FLEXBASE_STATIC)
    add_library(flexbase::flexbase STATIC IMPORTED)
    # What Rust's standard library needs from the system when linked statically.
    find_package(Threads REQUIRED)
    set_target_properties(flexbase::flexbase PROPERTIES
      INTERFACE_LINK_LIBRARIES "Threads::Threads;${CMAKE_DL_LIBS};m")
  else()
    add_library(flexbase::flexbase SHARED IMPORTED)
    # cargo's cdylib has no SONAME: link it by name (-L dir -lflexbase_ffi) and let
    # CMake's RPATH find it at run time.
    set_target_properties(flexbase::flexbase PROPERTIES IMPORTED_NO_SONAME TRUE)
  endif()
  set_target_properties(flexbase::flexbase PROPERTIES
    IMPORTED_LOCATION "${_flexbase_lib}"
    INTERFACE_INCLUDE_DIRECTORIES "${flexbase_INCLUDE_DIR}")
endif()
set(flexbase_LIBRARY "${_flexbase_lib}")
set(flexbase_FOUND TRUE)
