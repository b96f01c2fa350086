#!/usr/bin/env bash
# The installed library works for a program outside the source tree:
#   - `cmake --install` of this build into a temporary prefix puts there the
#     static library, include/morphosurf.h as the only header, the program,
#     morphosurf.pc and the CMake package (config + version + targets);
#   - the public header compiles on its own under strict C11;
#   - examples/api/minimal.c builds against the installed copy twice, with
#     pkg-config (--static) and with CMake find_package(morphosurf), and
#     each binary runs: 12 cells, finite positive area and volume, V_r in
#     (0, 1], every cell with 5 neighbours, the frame files written;
#   - the pkg-config file follows the tree when the prefix is moved.
# A few seconds; everything lives in a mktemp directory, removed at the end.
#   usage: test_install.sh MORPHOSURF SOURCE_DIR   (the build is MORPHOSURF's directory)
set -u
M="$1"
SRC="$2"
B=$(cd "$(dirname "$M")" && pwd)
CC=${CC:-cc}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
pass=0
fail=0
ok() { pass=$((pass + 1)); echo "ok   $*"; }
bad() { fail=$((fail + 1)); echo "FAIL $*"; }
export OMP_NUM_THREADS=2
# a sanitizer build (MS_SANITIZE, make check-sanitize) installs an instrumented
# library: the example then needs the same flags
SAN=""
if grep -q '^MS_SANITIZE:BOOL=ON' "$B/CMakeCache.txt" 2>/dev/null; then
  SAN="-fsanitize=address,undefined"
fi

if cmake --install "$B" --prefix "$T/prefix" >"$T/install.log" 2>&1; then ok "cmake --install"; else
  bad "cmake --install failed:"; sed 's/^/     /' "$T/install.log"; echo "$pass passed, $fail failed"; exit 1; fi

P="$T/prefix"
lib=$(find "$P" -name libmorphosurf.a | head -n 1)
pc=$(find "$P" -name morphosurf.pc | head -n 1)
cfg=$(find "$P" -name morphosurfConfig.cmake | head -n 1)
[ -n "$lib" ] && ok "static library ${lib#$P/}" || bad "no libmorphosurf.a"
[ -n "$pc" ] && ok "pkg-config file ${pc#$P/}" || bad "no morphosurf.pc"
[ -n "$cfg" ] && [ -f "$(dirname "$cfg")/morphosurfConfigVersion.cmake" ] &&
  [ -f "$(dirname "$cfg")/morphosurfTargets.cmake" ] && ok "CMake package ${cfg#$P/}" ||
  bad "CMake package files missing"
headers=$(cd "$P" && find . -name '*.h' | sort | tr '\n' ' ')
[ "$headers" = "./include/morphosurf.h " ] && ok "the only header: $headers" || bad "headers: $headers"
"$P/bin/morphosurf" --version | grep -q "morphosurf [0-9]" && ok "installed program runs" ||
  bad "installed morphosurf --version"

# the public header alone, strict C11
printf '#include <morphosurf.h>\nint main(void) { ms_sim *s = 0; ms_sim_free(&s); return 0; }\n' >"$T/hdr.c"
if "$CC" -std=c11 -pedantic -Wall -Wextra -Werror -I"$P/include" -c "$T/hdr.c" -o "$T/hdr.o" 2>"$T/hdr.log"; then
  ok "morphosurf.h compiles alone (-std=c11 -pedantic -Werror)"; else bad "header alone:"; sed 's/^/     /' "$T/hdr.log"; fi

# check_run NAME BINARY: run it in $T/NAME-out and check what it prints and writes
check_run() {
  local name="$1" bin="$2" out="$T/$1-out" log="$T/$1.log"
  if ! "$bin" "$out" >"$log" 2>&1; then
    bad "$name: the example failed:"; sed 's/^/     /' "$log"; return; fi
  grep -q "^morphosurf [0-9.]*: 12 cells, t = 0.025 after 5 steps" "$log" && ok "$name: 12 cells, 5 steps" ||
    bad "$name: first line: $(head -n 1 "$log")"
  if awk '/^F\/8pi = / { a = $6; v = $9; r = $12; f = $3
          ok = (f + 0 == f && a + 0 == a && v + 0 == v && r + 0 == r && a > 0 && v > 0 && r > 0 && r <= 1 &&
                f < 1e300 && a < 1e300 && v < 1e300); found = 1 }
          END { exit !(found && ok) }' "$log"; then
    ok "$name: $(grep '^F/8pi' "$log")"; else bad "$name: observables: $(grep '^F/8pi' "$log")"; fi
  local n5
  n5=$(grep -c "neighbours 5$" "$log")
  [ "$n5" -eq 12 ] && ok "$name: every cell has 5 neighbours" || bad "$name: $n5 cells with 5 neighbours"
  local f
  for f in surface.vtp cells.vtp cells.png checkpoint.h5; do
    [ -s "$out/$f" ] && ok "$name: wrote $f" || bad "$name: no $out/$f"
  done
  grep -q "<VTKFile" "$out/cells.vtp" && ok "$name: cells.vtp is VTK" || bad "$name: cells.vtp not VTK"
}

# 1. pkg-config
export PKG_CONFIG_PATH="$(dirname "$pc")"
flags=$(pkg-config --cflags --libs --static morphosurf 2>"$T/pc.log")
if [ -n "$flags" ] && "$CC" -std=c11 -Wall -Wextra -Werror $SAN "$SRC/examples/api/minimal.c" -o "$T/minimal-pc" $flags \
  2>"$T/cc.log"; then
  ok "pkg-config build: $CC minimal.c \$(pkg-config --cflags --libs --static morphosurf)"
  check_run pc "$T/minimal-pc"
else
  bad "pkg-config build failed (flags: $flags)"; sed 's/^/     /' "$T/pc.log" "$T/cc.log"
fi

# 2. CMake find_package
if cmake -S "$SRC/examples/api" -B "$T/build-cmake" -DCMAKE_PREFIX_PATH="$P" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_C_COMPILER="$CC" -DCMAKE_C_FLAGS="$SAN" -DCMAKE_EXE_LINKER_FLAGS="$SAN" >"$T/cmake.log" 2>&1 && cmake --build "$T/build-cmake" >>"$T/cmake.log" 2>&1; then
  ok "CMake build: find_package(morphosurf), morphosurf::morphosurf"
  check_run cmake "$T/build-cmake/minimal"
else
  bad "CMake build failed:"; tail -n 20 "$T/cmake.log" | sed 's/^/     /'
fi

# 3. the .pc file follows a moved tree
mv "$P" "$T/moved"
export PKG_CONFIG_PATH="$T/moved/$(dirname "${pc#$P/}")"
pkg-config --cflags morphosurf | grep -q -- "-I$T/moved/" && ok "pkg-config: relocatable prefix" ||
  bad "pkg-config after a move: $(pkg-config --cflags morphosurf)"

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
