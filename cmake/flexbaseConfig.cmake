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

# The ABI version (the header's FLEXBASE_ABI_VERSION) is the number of the shared library's
# SONAME, libflexbase_ffi.so.<abi>: a binary linked against it loads only a library of the
# same ABI.
file(STRINGS "${flexbase_INCLUDE_DIR}/flexbase.h" _flexbase_abi_line
     REGEX "^#define FLEXBASE_ABI_VERSION [0-9]+$")
string(REGEX REPLACE "^#define FLEXBASE_ABI_VERSION ([0-9]+)$" "\\1" flexbase_ABI_VERSION
       "${_flexbase_abi_line}")
set(_flexbase_soname "libflexbase_ffi.so.${flexbase_ABI_VERSION}")

if(NOT TARGET flexbase::flexbase)
  if(FLEXBASE_STATIC)
    add_library(flexbase::flexbase STATIC IMPORTED)
    # What Rust's standard library needs from the system when linked statically.
    find_package(Threads REQUIRED)
    set_target_properties(flexbase::flexbase PROPERTIES
      INTERFACE_LINK_LIBRARIES "Threads::Threads;${CMAKE_DL_LIBS};m")
  else()
    add_library(flexbase::flexbase SHARED IMPORTED)
    # cargo writes libflexbase_ffi.so with the SONAME libflexbase_ffi.so.<abi> (its build
    # script); the loader looks for that name, so the build tree gets a link of that name
    # beside the library (the installed layout has it, cmake/install.sh).
    if(NOT EXISTS "${FLEXBASE_LIBRARY_DIR}/${_flexbase_soname}")
      file(CREATE_LINK "libflexbase_ffi.so" "${FLEXBASE_LIBRARY_DIR}/${_flexbase_soname}"
           SYMBOLIC RESULT _flexbase_link)
      if(NOT _flexbase_link EQUAL 0)
        message(WARNING "flexbase: cannot create ${FLEXBASE_LIBRARY_DIR}/${_flexbase_soname} "
                        "(${_flexbase_link}): binaries linked against flexbase will not find "
                        "the library at run time; install it with cmake/install.sh instead")
      endif()
    endif()
    set_target_properties(flexbase::flexbase PROPERTIES IMPORTED_SONAME "${_flexbase_soname}")
  endif()
  # The C++ wrapper is C++17.
  set_target_properties(flexbase::flexbase PROPERTIES INTERFACE_COMPILE_FEATURES cxx_std_17)
  set_target_properties(flexbase::flexbase PROPERTIES
    IMPORTED_LOCATION "${_flexbase_lib}"
    INTERFACE_INCLUDE_DIRECTORIES "${flexbase_INCLUDE_DIR}")
endif()
set(flexbase_LIBRARY "${_flexbase_lib}")
set(flexbase_FOUND TRUE)
