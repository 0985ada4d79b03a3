# The version of flexbase's C ABI package (the workspace version in Cargo.toml; a test in
# crates/flexbase-ffi checks they agree). Compatible: the same major version (for 0.x the
# same minor version) and at least the requested one.
set(PACKAGE_VERSION "0.1.0")
string(REGEX MATCH "^([0-9]+)\\.([0-9]+)" _flexbase_v "${PACKAGE_VERSION}")
set(_flexbase_major "${CMAKE_MATCH_1}")
set(_flexbase_minor "${CMAKE_MATCH_2}")
if(PACKAGE_FIND_VERSION VERSION_GREATER PACKAGE_VERSION
   OR NOT PACKAGE_FIND_VERSION_MAJOR STREQUAL _flexbase_major
   OR (_flexbase_major STREQUAL "0" AND NOT PACKAGE_FIND_VERSION_MINOR STREQUAL _flexbase_minor))
  set(PACKAGE_VERSION_COMPATIBLE FALSE)
else()
  set(PACKAGE_VERSION_COMPATIBLE TRUE)
  if(PACKAGE_FIND_VERSION STREQUAL PACKAGE_VERSION)
    set(PACKAGE_VERSION_EXACT TRUE)
  endif()
endif()
