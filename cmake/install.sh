#!/usr/bin/env bash
# Lays out flexbase's C ABI under PREFIX for find_package(flexbase CONFIG):
#   PREFIX/include/flexbase.h, flexbase.hpp
#   PREFIX/lib/libflexbase_ffi.so.<abi> (the SONAME), libflexbase_ffi.so -> it, libflexbase_ffi.a
#   PREFIX/lib/cmake/flexbase/flexbaseConfig.cmake, flexbaseConfigVersion.cmake
# Usage: cmake/install.sh PREFIX [LIBRARY_DIR]   (LIBRARY_DIR default target/release)
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
prefix="${1:?usage: cmake/install.sh PREFIX [LIBRARY_DIR]}"
libdir="${2:-$repo/target/release}"
mkdir -p "$prefix/include" "$prefix/lib/cmake/flexbase"
cp "$repo/include/flexbase.h" "$repo/include/flexbase.hpp" "$prefix/include/"
# The shared library under its SONAME (libflexbase_ffi.so.<abi>, the header's
# FLEXBASE_ABI_VERSION) with the development link libflexbase_ffi.so to it.
abi="$(sed -n 's/^#define FLEXBASE_ABI_VERSION \([0-9]*\)$/\1/p' "$repo/include/flexbase.h")"
if [[ -z "$abi" ]]; then
    echo "cmake/install.sh: no FLEXBASE_ABI_VERSION in include/flexbase.h" >&2
    exit 1
fi
if [[ -f "$libdir/libflexbase_ffi.so" ]]; then
    rm -f "$prefix/lib/libflexbase_ffi.so" "$prefix/lib/libflexbase_ffi.so.$abi"
    cp "$libdir/libflexbase_ffi.so" "$prefix/lib/libflexbase_ffi.so.$abi"
    ln -s "libflexbase_ffi.so.$abi" "$prefix/lib/libflexbase_ffi.so"
fi
[[ -f "$libdir/libflexbase_ffi.a" ]] && cp "$libdir/libflexbase_ffi.a" "$prefix/lib/"
cp "$repo/cmake/flexbaseConfig.cmake" "$repo/cmake/flexbaseConfigVersion.cmake" "$prefix/lib/cmake/flexbase/"
echo "installed flexbase into $prefix (find_package(flexbase CONFIG) with -Dflexbase_DIR=$prefix/lib/cmake/flexbase or CMAKE_PREFIX_PATH=$prefix)"
