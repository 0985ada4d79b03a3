#!/usr/bin/env bash
# Lays out flexbase's C ABI under PREFIX for find_package(flexbase CONFIG):
#   PREFIX/include/flexbase.h, flexbase.hpp
#   PREFIX/lib/libflexbase_ffi.so, libflexbase_ffi.a
#   PREFIX/lib/cmake/flexbase/flexbaseConfig.cmake, flexbaseConfigVersion.cmake
# Usage: cmake/install.sh PREFIX [LIBRARY_DIR]   (LIBRARY_DIR default target/release)
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
prefix="${1:?usage: cmake/install.sh PREFIX [LIBRARY_DIR]}"
libdir="${2:-$repo/target/release}"
mkdir -p "$prefix/include" "$prefix/lib/cmake/flexbase"
cp "$repo/include/flexbase.h" "$repo/include/flexbase.hpp" "$prefix/include/"
for f in libflexbase_ffi.so libflexbase_ffi.a; do
    [[ -f "$libdir/$f" ]] && cp "$libdir/$f" "$prefix/lib/"
done
cp "$repo/cmake/flexbaseConfig.cmake" "$repo/cmake/flexbaseConfigVersion.cmake" "$prefix/lib/cmake/flexbase/"
echo "installed flexbase into $prefix (find_package(flexbase CONFIG) with -Dflexbase_DIR=$prefix/lib/cmake/flexbase or CMAKE_PREFIX_PATH=$prefix)"
