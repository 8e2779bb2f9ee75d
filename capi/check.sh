#!/usr/bin/env bash
# The C library as a C program meets it (run by .ci/run after `cargo build --release`): the
# SONAME, an install into a prefix, the examples built through pkg-config (C11, -Werror) against
# the shared library and once against the static one, a C++17 build of the header, and a caller
# built against an older header (its structs without their last field) on this library.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
work=$root/target/capi-check
rm -rf "$work" && mkdir -p "$work"
so=target/release/libattt2m.so
soname=$(readelf -d "$so" | sed -n 's/.*SONAME.*\[\(.*\)\]/\1/p')
abi=$(sed -n 's/^#define ATTT2M_ABI_VERSION \([0-9]*\).*/\1/p' include/attt2m.h)
[ "$soname" = "libattt2m.so.$abi" ] || { echo "SONAME is '$soname', expected libattt2m.so.$abi" >&2; exit 1; }
echo "SONAME $soname"
capi/install.sh "$work/prefix"
export PKG_CONFIG_PATH=$work/prefix/lib/pkgconfig
target/release/attt2m synth --small --seed 1 --out "$work/bundle.safetensors" >/dev/null
flags=(-std=c11 -Wall -Wextra -Werror -pedantic)
cc "${flags[@]}" examples/c/generate.c $(pkg-config --cflags --libs attt2m) -lm -o "$work/generate"
cc "${flags[@]}" -pthread examples/c/threads.c $(pkg-config --cflags --libs attt2m) -o "$work/threads"
# The full-size measurement (run by hand: minutes on lavapipe) is kept building.
cc "${flags[@]}" -O2 -pthread examples/c/measure.c $(pkg-config --cflags --libs attt2m) -o "$work/measure"
LD_LIBRARY_PATH=$work/prefix/lib "$work/generate" "$work/bundle.safetensors" "a person walks forward"
LD_LIBRARY_PATH=$work/prefix/lib "$work/threads" "$work/bundle.safetensors"
# The static library: no libattt2m.so needed at run time.
cc "${flags[@]}" -pthread examples/c/threads.c -I"$work/prefix/include" "$work/prefix/lib/libattt2m.a" $(pkg-config --libs-only-other --static attt2m) $(pkg-config --static --libs attt2m | tr ' ' '\n' | grep -v -- '-lattt2m' | tr '\n' ' ') -o "$work/threads-static"
if readelf -d "$work/threads-static" | grep -q libattt2m; then echo "the static build links libattt2m.so" >&2; exit 1; fi
"$work/threads-static" "$work/bundle.safetensors"
# C++17 sees the same header.
printf '#include <attt2m.h>\nint main() { attt2m_generate_options o; attt2m_generate_options_default(&o); return o.struct_size == sizeof o ? 0 : 1; }\n' > "$work/header.cpp"
c++ -std=c++17 -Wall -Wextra -Werror -pedantic "$work/header.cpp" -I"$work/prefix/include" -L"$work/prefix/lib" -lattt2m -o "$work/header-cpp"
LD_LIBRARY_PATH=$work/prefix/lib "$work/header-cpp"
# An older header: every struct's field marked "since 0.2" removed.
mkdir -p "$work/old/include"
awk '/\/\* since 0.2/ { skip = 1; next } skip && /^} attt2m_/ { skip = 0 } skip { next } { print }' include/attt2m.h > "$work/old/include/attt2m.h"
if cmp -s include/attt2m.h "$work/old/include/attt2m.h"; then echo "no field removed from the older header" >&2; exit 1; fi
cc "${flags[@]}" examples/c/old_header.c -I"$work/old/include" -L"$work/prefix/lib" -lattt2m -o "$work/old-header"
LD_LIBRARY_PATH=$work/prefix/lib "$work/old-header" "$work/bundle.safetensors"
echo "C library checks passed"
