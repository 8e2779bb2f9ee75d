#!/usr/bin/env bash
# Installs the C library as cargo-c lays it out, for an install prefix:
#   PREFIX/include/attt2m.h
#   PREFIX/lib/libattt2m.so.0.V.P, libattt2m.so.0 -> it, libattt2m.so -> it; PREFIX/lib/libattt2m.a
#   PREFIX/lib/pkgconfig/attt2m.pc
#   PREFIX/lib/cmake/attt2m/attt2mConfig.cmake, attt2mConfigVersion.cmake
# Usage: cargo build --release && capi/install.sh PREFIX [TARGET_DIR]
set -euo pipefail
prefix=${1:?usage: capi/install.sh PREFIX [TARGET_DIR]}
root=$(cd "$(dirname "$0")/.." && pwd)
target=${2:-$root/target/release}
header=$root/include/attt2m.h
def() { sed -n "s/^#define $1 \([0-9]*\).*/\1/p" "$header"; }
major=$(def ATTT2M_VERSION_MAJOR) minor=$(def ATTT2M_VERSION_MINOR) patch=$(def ATTT2M_VERSION_PATCH) abi=$(def ATTT2M_ABI_VERSION)
version=$major.$minor.$patch
for f in libattt2m.so libattt2m.a; do
  [ -f "$target/$f" ] || { echo "capi/install.sh: $target/$f is missing: run cargo build --release first" >&2; exit 1; }
done
# What a static link needs besides the archive (rustc --print native-static-libs on Linux).
static_libs="-lgcc_s -lutil -lrt -lpthread -lm -ldl -lc"
mkdir -p "$prefix/include" "$prefix/lib/pkgconfig" "$prefix/lib/cmake/attt2m"
install -m 644 "$header" "$prefix/include/attt2m.h"
install -m 755 "$target/libattt2m.so" "$prefix/lib/libattt2m.so.$abi.$minor.$patch"
ln -sf "libattt2m.so.$abi.$minor.$patch" "$prefix/lib/libattt2m.so.$abi"
ln -sf "libattt2m.so.$abi" "$prefix/lib/libattt2m.so"
install -m 644 "$target/libattt2m.a" "$prefix/lib/libattt2m.a"
cat > "$prefix/lib/pkgconfig/attt2m.pc" <<PC
prefix=$prefix
exec_prefix=\${prefix}
libdir=\${exec_prefix}/lib
includedir=\${prefix}/include

Name: attt2m
Description: AttT2M text-to-motion on the GPU (WGSL kernels through wgpu)
Version: $version
Libs: -L\${libdir} -lattt2m
Libs.private: $static_libs
Cflags: -I\${includedir}
PC
cat > "$prefix/lib/cmake/attt2m/attt2mConfig.cmake" <<CMAKE
# find_package(attt2m) gives the imported targets attt2m::attt2m (shared) and attt2m::static.
get_filename_component(_attt2m_prefix "\${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)
if(NOT TARGET attt2m::attt2m)
  add_library(attt2m::attt2m SHARED IMPORTED)
  set_target_properties(attt2m::attt2m PROPERTIES
    IMPORTED_LOCATION "\${_attt2m_prefix}/lib/libattt2m.so.$abi"
    IMPORTED_SONAME "libattt2m.so.$abi"
    INTERFACE_INCLUDE_DIRECTORIES "\${_attt2m_prefix}/include")
  add_library(attt2m::static STATIC IMPORTED)
  set_target_properties(attt2m::static PROPERTIES
    IMPORTED_LOCATION "\${_attt2m_prefix}/lib/libattt2m.a"
    INTERFACE_INCLUDE_DIRECTORIES "\${_attt2m_prefix}/include"
    INTERFACE_LINK_LIBRARIES "$(echo "$static_libs" | sed 's/-l//g')")
endif()
set(attt2m_VERSION $version)
CMAKE
cat > "$prefix/lib/cmake/attt2m/attt2mConfigVersion.cmake" <<CMAKE
set(PACKAGE_VERSION $version)
# Compatible within one ABI (the major version of the SONAME) from this minor version up.
if(PACKAGE_FIND_VERSION VERSION_GREATER PACKAGE_VERSION OR NOT PACKAGE_FIND_VERSION_MAJOR EQUAL $major)
  set(PACKAGE_VERSION_COMPATIBLE FALSE)
else()
  set(PACKAGE_VERSION_COMPATIBLE TRUE)
endif()
CMAKE
echo "installed attt2m $version (ABI $abi) in $prefix"
