#!/usr/bin/env bash
# Command-line behaviour: help, version, and bad input of every kind gets a
# clear one-line message and the documented exit code, never a crash.
#   usage: test_cli.sh MORPHOSURF SOURCE_DIR
set -u
M="$1"
SRC="$2"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
pass=0
fail=0

# expect CODE PATTERN -- command...: exit code and a stderr/stdout pattern
expect() {
  local code="$1" pat="$2"
  shift 3
  local out rc
  out=$("$@" 2>&1)
  rc=$?
  if [ "$rc" -eq "$code" ] && grep -qE -- "$pat" <<<"$out"; then
    pass=$((pass + 1))
    echo "ok   [$rc] $* :: $(head -n 1 <<<"$out" | cut -c1-150)"
  else
    fail=$((fail + 1))
    echo "FAIL expected exit $code and /$pat/, got exit $rc: $*"
    echo "$out" | head -n 5 | sed 's/^/     /'
  fi
  if [ "$rc" -ge 128 ]; then
    echo "FAIL crashed with signal $((rc - 128)): $*"
    fail=$((fail + 1))
  fi
}

expect 0 "morphosurf [0-9]" -- "$M" --version
expect 0 "usage" -- "$M" --help
expect 0 "usage: morphosurf shape" -- "$M" shape --help
expect 0 "usage: morphosurf run" -- "$M" run --help
expect 2 "usage" -- "$M"
expect 2 "unknown command 'shpe'" -- "$M" shpe
expect 2 "--vr is required" -- "$M" shape
expect 2 "--vr: 'abc' is not a number" -- "$M" shape --vr abc
expect 2 "--vr: 1.5 is out of range" -- "$M" shape --vr 1.5
expect 2 "--vr: 'nan' is not a number" -- "$M" shape --vr nan
expect 2 "--level: 9 is out of range" -- "$M" shape --vr 0.8 --level 9
expect 2 "--level: '3x' is not an integer" -- "$M" shape --vr 0.8 --level 3x
expect 2 "--branch: 'round'" -- "$M" shape --vr 0.8 --branch round
expect 2 "option --out needs a value" -- "$M" shape --vr 0.8 --out
expect 2 "unknown option --colour" -- "$M" shape --vr 0.8 --colour red
expect 2 "exact sphere" -- "$M" shape --vr 0.8 --perturbation 0
expect 2 "--to 0.9 is above --from 0.8" -- "$M" diagram --from 0.8 --to 0.9

# configuration files
expect 2 "missing.ini" -- "$M" run "$T/missing.ini"
printf '[surface]\nreduce_volume = 0.8\n' >"$T/typo.ini"
expect 2 "typo.ini:2: unknown key \[surface\] reduce_volume \(did you mean reduced_volume\?\)" -- "$M" run "$T/typo.ini"
printf '[surface]\nreduced_volume = 1.7\n' >"$T/range.ini"
expect 2 "range.ini:2: .*reduced_volume = 1.7" -- "$M" run "$T/range.ini"
printf '[surface]\nlevel = four\n' >"$T/bad.ini"
expect 2 "bad.ini:2" -- "$M" run "$T/bad.ini"
expect 2 "did you mean" -- "$M" run - --set surface.levle=3
expect 2 "dt" -- "$M" run - --set time.dt=-1

# meshes
printf 'OFF\n4 3 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n' >"$T/open.off"
expect 2 "open.off: mesh too small to be closed" -- "$M" run - --set surface.mesh="$T/open.off" --out "$T/o1"
printf 'OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2\n' >"$T/short.off"
expect 2 "short.off:10: expected 3 vertex indices, got 2" -- "$M" run - --set surface.mesh="$T/short.off" --out "$T/o2"
printf 'OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 3\n3 0 3 2\n3 1 2 3\n' >"$T/flip.off"
expect 2 "orientation" -- "$M" run - --set surface.mesh="$T/flip.off" --out "$T/o3"
# a cube with one face missing (open but large enough)
printf 'OFF\n8 11 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1\n3 0 2 1\n3 0 3 2\n3 4 5 6\n3 4 6 7\n3 0 1 5\n3 0 5 4\n3 1 2 6\n3 1 6 5\n3 2 3 7\n3 2 7 6\n3 3 0 4\n' >"$T/opencube.off"
expect 2 "opencube.off: open mesh: edge" -- "$M" run - --set surface.mesh="$T/opencube.off" --out "$T/o5"
expect 2 "mesh.xyz" -- "$M" run - --set surface.mesh="$T/mesh.xyz" --out "$T/o4"

# a good small run, and a readable mesh round trip through run
expect 0 "output: " -- "$M" run - --set surface.level=2 --set surface.reduced_volume=0.95 \
  --set surface.ramp_time=0.2 --set time.t_end=0.5 --set time.dt=0.01 --out "$T/good" --quiet
for f in summary.json series.csv config.ini final.vtp final.off surface.pvd; do
  if [ -s "$T/good/$f" ]; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAIL missing $T/good/$f"; fi
done
grep -q '"energy_over_8pi"' "$T/good/summary.json" && pass=$((pass + 1)) || { fail=$((fail + 1)); echo "FAIL summary keys"; }
expect 0 "output: " -- "$M" run "$T/good/config.ini" --set surface.mesh="$T/good/final.off" \
  --set surface.reduced_volume=0.95 --out "$T/again" --quiet

# numerical blow-up: stops with a diagnosis, exit 1, keeps the last good surface
expect 1 "inverted|constraint could not be met" -- "$M" run - --set surface.level=2 \
  --set surface.reduced_volume=0.6 --set surface.ramp_time=0 --set time.dt=0.5 \
  --set surface.perturbation=0.3 --out "$T/blow" --quiet
if [ -s "$T/blow/last_good.vtp" ] && [ -s "$T/blow/last_good.off" ]; then pass=$((pass + 1)); else
  fail=$((fail + 1)); echo "FAIL last good state not kept"; fi

# cells
expect 2 "kappa_mode = neighbours on a fixed surface" -- "$M" run - --set cells.n=12 --set surface.level=2 \
  --set surface.evolve=false --set surface.kappa_mode=neighbours
expect 2 "needs n >= 2" -- "$M" run - --set cells.n=1 --set surface.evolve=false
expect 2 "too many cells" -- "$M" run - --set cells.n=20000 --set surface.evolve=false --set surface.level=1 --set cells.eps=0.05
expect 2 "cannot fit|must be in" -- "$M" run - --set cells.n=12 --set cells.packing=1.2 --set surface.evolve=false
expect 2 "did you mean" -- "$M" run - --set cells.vo=0.1
expect 0 "neighbours: 5:12" -- "$M" run - --set cells.n=12 --set cells.eps=0.03 --set surface.level=2 \
  --set surface.evolve=false --set time.dt=0.005 --set time.t_end=0.1 --set output.frame_interval=0.05 \
  --out "$T/cells" --quiet
for f in summary.json series.csv cells.csv cells.pvd cells_000000.vtp config.ini; do
  if [ -s "$T/cells/$f" ]; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAIL missing $T/cells/$f"; fi
done
grep -q '"neighbour_histogram"' "$T/cells/summary.json" && grep -q '"neighbour_counts"' "$T/cells/summary.json" &&
  pass=$((pass + 1)) || { fail=$((fail + 1)); echo "FAIL cells summary keys"; }

# --threads: checked, and the results do not depend on it (bitwise), also on a
# moving surface with factorisations done ahead during the cells' step
expect 2 "--threads: 0 is out of range" -- "$M" run - --threads 0
expect 2 "--threads: 'two' is not an integer" -- "$M" run - --threads two
expect 2 "option --threads needs a value" -- "$M" run - --quiet --threads
TQ=("$SRC/examples/coupled_n12.ini" --set cells.eps=0.04 --set cells.resolution=4 --set surface.hold_time=0
  --set time.t_end=0.05 --set surface.ramp_time=0.05 --set output.frame_interval=1 --quiet)
for nt in 1 2; do
  expect 0 "" -- "$M" run "${TQ[@]}" --threads $nt --out "$T/thr$nt"
done
if cmp -s "$T/thr1/series.csv" "$T/thr2/series.csv" && cmp -s "$T/thr1/cells.csv" "$T/thr2/cells.csv" &&
  grep -q '"omp_threads": 2' "$T/thr2/summary.json" &&
  grep -qE '"surface_factorisations_ahead": [1-9]' "$T/thr2/summary.json"; then
  pass=$((pass + 1))
  echo "ok   --threads 1 and 2: series.csv and cells.csv identical; omp_threads and factorisations ahead in summary.json"
else
  fail=$((fail + 1))
  echo "FAIL --threads 1 and 2 give different results, or summary.json lacks omp_threads / surface_factorisations_ahead"
fi

# results are not overwritten without --force; --restart needs a checkpoint
expect 0 "--restart DIR" -- "$M" run --help
expect 0 "5 interrupted" -- "$M" --help
expect 2 "already holds the results of a run \(summary.json\)" -- "$M" run - --set cells.n=12 \
  --set cells.eps=0.03 --set surface.level=2 --set surface.evolve=false --out "$T/cells" --quiet
expect 2 "already holds the results" -- "$M" diagram --out "$T/cells" --quiet
[ -s "$T/cells/checkpoint.h5" ] && pass=$((pass + 1)) || { fail=$((fail + 1)); echo "FAIL no checkpoint.h5"; }
expect 0 "neighbours: 5:12" -- "$M" run --restart "$T/cells" --set time.t_end=0.11 --quiet
expect 2 "\[time\] dt cannot change on restart" -- "$M" run --restart "$T/cells" --set time.dt=0.001
# a restart's checkpoint is its input: missing is bad input (exit 2), like a missing configuration
mkdir -p "$T/nockpt"
expect 2 "nockpt/checkpoint.h5 does not exist" -- "$M" run --restart "$T/nockpt"
expect 2 "--restart .*/nodir: no such directory" -- "$M" run --restart "$T/nodir"
expect 2 "--restart .*/afile0: not a directory" -- bash -c "touch '$T/afile0' && '$M' run --restart '$T/afile0'"
printf 'not hdf5\n' >"$T/good/checkpoint.h5"
expect 2 "--restart: .*good/checkpoint.h5" -- "$M" run --restart "$T/good"
rm -f "$T/good/checkpoint.h5"
expect 0 "output: " -- "$M" run - --set surface.level=2 --set surface.reduced_volume=0.95 \
  --set surface.ramp_time=0.2 --set time.t_end=0.1 --set time.dt=0.01 --out "$T/good" --quiet --force

# --verbose: one line per step with the diagnostics
expect 0 "--verbose +one line per step" -- "$M" run --help
expect 0 "^step=2 t=0.01 dt=0.005 F/8pi=[0-9.]+ V_r=[0-9.]+ lambda_A=.* convex=[0-9]+ solves=[0-9]+ .*wall=[0-9.]+ cells\[solve=" -- \
  "$M" run - --set cells.n=4 --set cells.eps=0.08 --set surface.level=2 --set surface.evolve=false \
  --set time.dt=0.005 --set time.t_end=0.015 --set "output.frame_times=0.004, 0.01" --out "$T/verbose" --verbose
# frame_times: frames at the first steps reaching 0.004 and 0.01, besides the start and the end
got=$(sed -n 's/.*timestep="\([^"]*\)".*/\1/p' "$T/verbose/cells.pvd" | tr '\n' ' ')
if [ "$got" = "0 0.005 0.01 0.015 " ]; then pass=$((pass + 1)); else
  fail=$((fail + 1)); echo "FAIL frame_times: cells.pvd times '$got', expected '0 0.005 0.01 0.015 '"; fi
expect 0 "surface\[assemble=.* gmres=[0-9]+\]" -- \
  "$M" run - --set cells.n=4 --set cells.eps=0.08 --set surface.level=2 \
  --set time.dt=0.005 --set time.t_end=0.01 --out "$T/verbose2" --verbose
expect 2 "--quiet and --verbose exclude each other" -- "$M" run - --quiet --verbose
# surface-only runs: --verbose lines and frames at chosen times too
expect 0 "^step=3 t=0.03 dt=0.01 F/8pi=[0-9.]+ V_r=[0-9.]+ lambda_A=.* vmax=.* gmres=[0-9]+ factorisations=[0-9]+ wall=" -- \
  "$M" run - --set surface.level=2 --set surface.reduced_volume=0.95 --set surface.ramp_time=0.2 \
  --set time.t_end=0.05 --set time.dt=0.01 --set output.frame_interval=0 \
  --set "output.frame_times=0.015, 0.03" --out "$T/o6" --verbose
got=$(sed -n 's/.*timestep="\([^"]*\)".*/\1/p' "$T/o6/surface.pvd" | tr '\n' ' ')
if [ "$got" = "0.02 0.03 0.05 " ]; then pass=$((pass + 1)); else
  fail=$((fail + 1)); echo "FAIL surface frame_times: surface.pvd times '$got', expected '0.02 0.03 0.05 '"; fi
expect 2 "frame_times = 2, 1: value 2 \(1\) is not larger" -- "$M" run - --set "output.frame_times=2, 1"

# file system: output below a regular file
touch "$T/afile"
expect 3 "afile" -- "$M" shape --vr 0.95 --level 1 --out "$T/afile/sub" --quiet

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
