#!/usr/bin/env bash
# morphosurf analyze end to end: a short real run with cells (12 cells on the
# unit sphere, 3 frames) and a short `shape` relaxation are analysed; the
# tables must exist with the documented headers and plausible values (the
# cells run is a sphere: q~_0 ~ 1, <H> ~ -2), several runs give runs.csv,
# and bad input gives a clear message and the documented exit code
# (2 bad input, 3 cannot write).  About 10 s.
#   usage: test_analyze.sh MORPHOSURF SOURCE_DIR
set -u
M="$1"
SRC="$2"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
pass=0
fail=0
ok() { pass=$((pass + 1)); echo "ok   $*"; }
bad() { fail=$((fail + 1)); echo "FAIL $*"; }

# expect CODE PATTERN -- command...
expect() {
  local code="$1" pat="$2"
  shift 3
  local out rc
  out=$("$@" 2>&1)
  rc=$?
  if [ "$rc" -eq "$code" ] && grep -qE -- "$pat" <<<"$out"; then
    ok "[$rc] $* :: $(grep -E -- "$pat" <<<"$out" | head -n 1 | cut -c1-150)"
  else
    bad "expected exit $code and /$pat/, got exit $rc: $*"
    echo "$out" | head -n 5 | sed 's/^/     /'
  fi
}

# header FILE EXPECTED
header() {
  if [ -s "$1" ] && [ "$(head -n 1 "$1")" = "$2" ]; then ok "header of ${1#$T/}"; else
    bad "header of $1: '$(head -n 1 "$1" 2>/dev/null)' (want '$2')"; fi
}

# check DESCRIPTION AWK-PROGRAM FILE: the awk program exits 0 when plausible
check() {
  if awk -F, "$2" "$3"; then ok "$1"; else bad "$1 ($3)"; fi
}

"$M" run "$SRC/examples/cells_n12.ini" --set cells.eps=0.02 --set cells.resolution=4 \
  --set time.t_end=0.02 --set output.frame_interval=0.01 \
  --set output.dir="$T/cells" --quiet >/dev/null 2>&1 || bad "the cells run failed"
"$M" shape --vr 0.95 --level 2 --frames 2 --out "$T/shape" --quiet >/dev/null 2>&1 ||
  bad "the shape run failed"

# ---- one run with cells --------------------------------------------------
expect 0 "done" -- "$M" analyze "$T/cells" --lag 0.01
A="$T/cells/analysis"
header "$A/shape_descriptors.csv" "time,l,q_l,q_tilde_l"
header "$A/shape_qlm.csv" "time,l,m,re,im,abs"
header "$A/shape_change.csv" "time,relative_change,absolute_change"
header "$A/curvature.csv" "time,mean_H,mean_abs_grad_H,mean_H_5,mean_H_6"
header "$A/neighbours.csv" "time,n_neigh,count"
header "$A/neighbour_stats.csv" "time,mean,std"
header "$A/velocity.csv" \
  "time,lag,weights,kernel_radius,mean_cell_speed,mean_speed,mean_abs_v_normal,mean_v_tangential,max_v_tangential,file"
# 3 frames x 13 degrees; 3 x 169 coefficients
check "shape_descriptors rows" 'END { exit !(NR == 1 + 3 * 13) }' "$A/shape_descriptors.csv"
check "shape_qlm rows" 'END { exit !(NR == 1 + 3 * 169) }' "$A/shape_qlm.csv"
# a sphere (the surface does not evolve): q~_0 = 1 to the ray-casting error
check "q~_0 of the sphere > 0.9999" 'NR > 1 && $2 == 0 && !($4 > 0.9999) { b = 1 } END { exit b }' \
  "$A/shape_descriptors.csv"
check "q~_l of the sphere < 1e-4 for l > 0" 'NR > 1 && $2 > 0 && !($4 < 1e-4) { b = 1 } END { exit b }' \
  "$A/shape_descriptors.csv"
# the level-3 icosphere: <H> = -2 to 1e-4 (the mesh error is 1.5e-5)
check "<H> of the sphere = -2" 'NR > 1 && !($2 > -2.0001 && $2 < -1.9999) { b = 1 } END { exit b || NR != 4 }' \
  "$A/curvature.csv"
header "$A/gyration.csv" "time,g1,g2,g3,axis_x,axis_y,axis_z,axis_turn_deg,centre_x,centre_y,centre_z"
# the sphere: three equal principal moments (the icosphere to 1e-3)
check "gyration of the sphere isotropic" 'NR > 1 && !($2 > 0 && ($4 - $2) / $4 < 1e-3) { b = 1 } END { exit b || NR != 4 }' \
  "$A/gyration.csv"
# every frame's histogram sums to the 12 cells
check "histograms sum to 12 cells" 'NR > 1 { s[$1] += $3 } END { for (t in s) if (s[t] != 12) exit 1; exit 0 }' \
  "$A/neighbours.csv"
check "neighbour mean in [0, 12]" 'NR > 1 && !($2 >= 0 && $2 <= 12 && $3 >= 0) { b = 1 } END { exit b }' \
  "$A/neighbour_stats.csv"
# velocity: two frames with a partner 0.01 later, finite speeds (cells move
# slowly: < 10 length units per time unit)
check "velocity rows" 'NR > 1 && !($5 >= 0 && $5 < 10 && $6 >= 0 && $6 < 10) { b = 1 } END { exit b || NR != 3 }' \
  "$A/velocity.csv"
header "$A/rotation.csv" \
  "time,angular_momentum,omega_x,omega_y,omega_z,omega,rigid_fraction,mean_cell_speed"
# 3 frames: one interior frame with centred differences; L and R2 in [0, 1]
check "rotation row, L and R2 in [0, 1]" 'NR > 1 && !($2 >= 0 && $2 <= 1 && $7 <= 1 && $8 >= 0) { b = 1 } END { exit b || NR != 2 }' \
  "$A/rotation.csv"
header "$A/minkowski.csv" "time,cell,n_neigh,p,mu_p"
# 12 cells x 7 orders (2..8) x 3 frames, every mu_p in [0, 1]; a cell's
# contour is a rounded polygon, so its best p (4..6 here) clearly dominates
check "minkowski rows, mu_p in [0, 1]" 'NR > 1 && !($5 >= 0 && $5 <= 1) { b = 1 } END { exit b || NR != 1 + 12 * 7 * 3 }' \
  "$A/minkowski.csv"
check "mu_5 of the final frame > 0.3" 'NR > 1 && $1 == 0.02 && $4 == 5 && !($5 > 0.3) { b = 1 } END { exit b }' \
  "$A/minkowski.csv"
for f in velocity_000000.vtp shape_ql.gp shape_q3m.gp curvature.gp neighbours.gp shape_change.gp; do
  if [ -s "$A/$f" ]; then ok "$f"; else bad "missing $A/$f"; fi
done
if command -v gnuplot >/dev/null 2>&1; then
  for f in shape_ql.png shape_q3m.png curvature.png neighbours.png; do
    if [ -s "$A/$f" ]; then ok "$f"; else bad "missing $A/$f"; fi
  done
fi

# ---- one shape run (no cells): shape tables only, a prolate ----------------
expect 0 "done" -- "$M" analyze "$T/shape" --out "$T/shape_out" --no-plots
S="$T/shape_out"
header "$S/shape_descriptors.csv" "time,l,q_l,q_tilde_l"
header "$S/curvature.csv" "time,mean_H,mean_abs_grad_H,mean_H_5,mean_H_6"
# V_r = 0.95 prolate: q~_0 close to 1 but visibly below, q~_2 the next largest
check "prolate q~_0 in (0.95, 0.9999)" 'NR > 1 && $2 == 0 { last = $4 } END { exit !(last > 0.95 && last < 0.9999) }' \
  "$S/shape_descriptors.csv"
check "prolate q~_2 > 1e-3" 'NR > 1 && $2 == 2 { last = $4 } END { exit !(last > 1e-3) }' \
  "$S/shape_descriptors.csv"
# axisymmetric prolate: the largest moment clearly above two equal small
# ones (equal to 1 %: the level-2 icosphere, 162 vertices, is not
# axisymmetric; measured 0.6 %)
check "prolate gyration g3 > 1.05 g2, g2 = g1" 'NR > 1 { a = $2; b = $3; c = $4 } END { exit !(c > 1.05 * b && (b - a) / b < 1e-2) }' \
  "$S/gyration.csv"
if [ ! -e "$S/neighbours.csv" ] && [ -z "$(ls "$S"/*.gp 2>/dev/null)" ]; then ok "no cell tables, no plots"; else
  bad "unexpected files in $S"; fi

# ---- several runs ----------------------------------------------------------
expect 0 "2 of 2 runs" -- "$M" analyze "$T/cells" "$T/shape" --out "$T/multi" --lag 0.01 --no-plots
header "$T/multi/runs.csv" \
  "run,n_cells,v0,reduced_volume_target,final_time,final_reduced_volume,final_energy_over_8pi,mean_H,mean_abs_grad_H,mean_H_5,mean_H_6,neighbours_mean,neighbours_std,q_tilde_0,q_tilde_2,q_tilde_3,relative_shape_change,absolute_shape_change,mean_speed,angular_momentum,rigid_fraction"
check "runs.csv: 2 rows, V_r in (0.9, 1]" 'NR > 1 && !($6 > 0.9 && $6 <= 1.0000001) { b = 1 } END { exit b || NR != 3 }' \
  "$T/multi/runs.csv"

# gnuplot missing: the scripts stay, a warning, exit 0
expect 0 "gnuplot not found" -- env PATH=/nonexistent "$M" analyze "$T/shape" --out "$T/nognuplot" --quiet
if [ -s "$T/nognuplot/shape_ql.gp" ] && [ ! -e "$T/nognuplot/shape_ql.png" ]; then ok "scripts kept without gnuplot"; else
  bad "scripts without gnuplot"; fi

# ---- bad input -------------------------------------------------------------
expect 2 "no such run directory" -- "$M" analyze "$T/nope"
expect 2 "no run directory given" -- "$M" analyze
expect 2 "unknown option --colour" -- "$M" analyze "$T/cells" --colour red
expect 2 "--lmax: 'x' is not an integer" -- "$M" analyze "$T/cells" --lmax x
mkdir -p "$T/empty"
expect 2 "empty: no surface.pvd" -- "$M" analyze "$T/empty"
cp -r "$T/cells" "$T/broken"
head -c 700 "$T/cells/surface_000001.vtp" >"$T/broken/surface_000001.vtp"
expect 2 "broken/surface_000001.vtp:[0-9]+: " -- "$M" analyze "$T/broken" --no-plots
printf 'time,cell,cx,cy,cz,area,n_neigh\n0,0,1,0,0,1,5\n0,2,1,0,0,1,5\n' >"$T/broken/cells.csv"
cp "$T/cells/surface_000001.vtp" "$T/broken/"
expect 2 "cells.csv:3: expected cell 1" -- "$M" analyze "$T/broken" --no-plots
touch "$T/afile"
expect 3 "afile" -- "$M" analyze "$T/shape" --out "$T/afile/sub" --no-plots

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
