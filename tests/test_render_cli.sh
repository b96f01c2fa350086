#!/usr/bin/env bash
# morphosurf render: pictures of a run directory's last frame, of one frame
# file, a movie of every frame; bad input gets a one-line error and exit 2.
#   usage: test_render_cli.sh MORPHOSURF SOURCE_DIR
set -u
M="$1"
SRC="$2"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
pass=0
fail=0
ok() { pass=$((pass + 1)); echo "ok   $*"; }
bad() { fail=$((fail + 1)); echo "FAIL $*"; }
png() { [ -s "$1" ] && [ "$(head -c 8 "$1" | od -An -tx1 | tr -d ' \n')" = "89504e470d0a1a0a" ]; }

"$M" run "$SRC/examples/cells_n12.ini" --set cells.eps=0.04 --set cells.resolution=4 \
  --set time.t_end=0.02 --set output.frame_interval=0.01 --out "$T/run" --quiet >/dev/null 2>&1 ||
  bad "the cells run failed"

"$M" render "$T/run" -o "$T/cells.png" >/dev/null 2>&1 && png "$T/cells.png" &&
  ok "run directory, default field (cells with their contours)" || bad "render of the run directory"
"$M" render "$T/run" --field H --view 0,0,1 --size 400x300 -o "$T/H.png" >/dev/null 2>&1 &&
  png "$T/H.png" && ok "surface field H, view and size" || bad "render --field H"
"$M" render "$T/run/cells_000000.vtp" -o "$T/one.png" >/dev/null 2>&1 && png "$T/one.png" &&
  ok "one frame file" || bad "render of a frame file"
"$M" render "$T/run" --field n_neigh --movie "$T/movie" >/dev/null 2>&1
n=$(ls "$T/movie"/frame_*.png 2>/dev/null | wc -l)
nf=$(grep -c '<DataSet' "$T/run/cells.pvd")
[ "$n" -eq "$nf" ] && [ "$n" -ge 2 ] && ok "movie: $n frames of $nf" || bad "movie: $n frames of $nf"

expect2() {
  local what="$1"
  shift
  out=$("$@" 2>&1)
  rc=$?
  if [ "$rc" -eq 2 ] && [ "$(wc -l <<<"$out")" -eq 1 ]; then ok "$what: exit 2: $out"; else
    bad "$what: exit $rc: $out"; fi
}
expect2 "missing field" "$M" render "$T/run" --field nope -o "$T/x.png"
expect2 "missing input" "$M" render "$T/nonexistent" -o "$T/x.png"
expect2 "bad size" "$M" render "$T/run" --size 10x99999 -o "$T/x.png"
expect2 "bad view" "$M" render "$T/run" --view 0,0,0 -o "$T/x.png"
expect2 "no output" "$M" render "$T/run"
echo "garbage" >"$T/bad.vtp"
expect2 "not a VTP file" "$M" render "$T/bad.vtp" -o "$T/x.png"

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
