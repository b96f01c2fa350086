#!/usr/bin/env bash
# Checkpoints and restarts of runs with cells (docs/checkpoint.md):
#  1. bitwise restart: a run stopped at a scheduled checkpoint (max_steps)
#     and continued with --restart ends with the same checkpoint datasets
#     (h5diff), series.csv, cells.csv, .pvd and .vtp files as the
#     uninterrupted run, on a fixed surface and in the coupled model;
#  2. SIGINT: the run finishes its step, writes a checkpoint, exits 5 with a
#     one-line message; the continuation succeeds and its series begins with
#     the uninterrupted one's rows;
#  3. kill -9 at random times (MS_KILL_TRIALS, default 5): every restart from
#     the surviving checkpoint ends in the uninterrupted final state, bitwise;
#  4. refusals: existing results without --force, forbidden --set on
#     restart, no/garbage/truncated checkpoint, read-only and full file
#     systems (tmpfs; skipped with a message where mount is not allowed).
#   usage: test_restart.sh MORPHOSURF SOURCE_DIR
set -u
M="$1"
SRC="$2"
T=$(mktemp -d)
MNT=""
cleanup() {
  [ -n "$MNT" ] && umount "$MNT" 2>/dev/null
  rm -rf "$T"
}
trap cleanup EXIT
export OMP_NUM_THREADS=2
. "$SRC/tests/support/compare_runs.sh" # ok, bad, same

# expect CODE PATTERN -- command...
expect() {
  local code="$1" pat="$2"
  shift 3
  local out rc
  out=$("$@" 2>&1)
  rc=$?
  if [ "$rc" -eq "$code" ] && grep -qE -- "$pat" <<<"$out"; then
    ok "[$rc] $(head -n 1 <<<"$out" | cut -c1-160)"
  else
    bad "expected exit $code and /$pat/, got exit $rc: $*"
    echo "$out" | head -n 5 | sed 's/^/     /'
  fi
}


# small, fast variants of the examples: level 3 surface, eps 0.04, 4 points
# across the interface (fine mesh 10242 vertices), 20 steps
FIXED=("$SRC/examples/cells_n12.ini" --set cells.eps=0.04 --set cells.resolution=4
  --set time.t_end=0.1 --set output.frame_interval=0.03 --set output.series_interval=0
  --set output.checkpoint_interval=0.05 --quiet)
COUPLED=("$SRC/examples/coupled_n12.ini" --set cells.eps=0.04 --set cells.resolution=4
  --set surface.hold_time=0.04 --set time.t_end=0.1 --set surface.ramp_time=0.1 --set output.frame_interval=0.03
  --set output.checkpoint_interval=0.05 --quiet)

# ---- 1. bitwise restarts --------------------------------------------------
"$M" run "${FIXED[@]}" --out "$T/fa" >/dev/null || bad "fixed reference run"
"$M" run "${FIXED[@]}" --set time.max_steps=10 --out "$T/fb" >/dev/null || bad "fixed first part"
"$M" run --restart "$T/fb" --set time.max_steps=1000000000 --quiet >/dev/null || bad "fixed restart"
same "$T/fa" "$T/fb" "fixed surface, restart at step 10"

"$M" run "${COUPLED[@]}" --out "$T/ca" >/dev/null || bad "coupled reference run"
"$M" run "${COUPLED[@]}" --set time.max_steps=10 --out "$T/cb" >/dev/null || bad "coupled first part"
"$M" run --restart "$T/cb" --set time.max_steps=1000000000 --quiet >/dev/null || bad "coupled restart"
same "$T/ca" "$T/cb" "coupled, restart at step 10"

# ---- 2. SIGINT --------------------------------------------------------------
# 100 steps (about 1.5 s on 2 cores): the signal comes soon after the first
# checkpoint (step 10) and well before the end, also on a fast machine
"$M" run "${FIXED[@]}" --set time.t_end=0.5 --out "$T/sig" >"$T/sig.out" 2>&1 &
pid=$!
for _ in $(seq 1 200); do [ -s "$T/sig/checkpoint.h5" ] && break; sleep 0.05; done
sleep 0.1
kill -INT "$pid"
wait "$pid"
rc=$?
if [ "$rc" -eq 5 ] && grep -q "interrupted by signal 2 .*--restart" "$T/sig.out"; then
  ok "SIGINT: exit 5, $(grep interrupted "$T/sig.out" | cut -c1-120)"
else
  bad "SIGINT: exit $rc: $(tail -n 2 "$T/sig.out")"
fi
[ -s "$T/sig/summary.json" ] && [ -s "$T/sig/final.png" ] && ok "SIGINT: end outputs written" ||
  bad "SIGINT: end outputs missing"
if "$M" run --restart "$T/sig" --quiet >/dev/null 2>&1; then ok "SIGINT: restart finished"; else
  bad "SIGINT: restart failed"; fi
n=$(($(grep -c '' "$T/sig/series.csv")))
if [ "$n" -eq 102 ] && [ "$(tail -n 1 "$T/sig/series.csv" | cut -d, -f1-2)" = "100,0.5" ]; then
  ok "SIGINT: continued series has all $n rows"
else bad "SIGINT: continued series has $n rows"; fi
# rows up to the first checkpoint (step 10) are the uninterrupted ones
head -n 12 "$T/fa/series.csv" | cmp -s - <(head -n 12 "$T/sig/series.csv") &&
  ok "SIGINT: first rows equal the uninterrupted run" || bad "SIGINT: first rows differ"

# ---- 3. kill -9 at random times -------------------------------------------
trials=${MS_KILL_TRIALS:-5}
KILL=("$SRC/examples/cells_n12.ini" --set cells.eps=0.04 --set cells.resolution=4
  --set time.t_end=0.1 --set output.frame_interval=0.03 --set output.series_interval=0
  --set output.checkpoint_interval=0.025 --quiet)
t0=$(date +%s.%N)
"$M" run "${KILL[@]}" --out "$T/kref" >/dev/null || bad "kill reference run"
dur=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { print b - a }')
good=0
nockpt=0
for i in $(seq 1 "$trials"); do
  d="$T/k$i"
  delay=$(awk -v s="$RANDOM" -v d="$dur" 'BEGIN { srand(s); printf "%.2f", (0.15 + 0.8 * rand()) * d }')
  "$M" run "${KILL[@]}" --out "$d" >/dev/null 2>&1 &
  pid=$!
  sleep "$delay"
  kill -9 "$pid" 2>/dev/null
  wait "$pid" 2>/dev/null
  if [ ! -e "$d/checkpoint.h5" ]; then
    nockpt=$((nockpt + 1))
    echo "     trial $i: killed after ${delay}s before the first checkpoint"
    continue
  fi
  step=$(h5dump -a /step "$d/checkpoint.h5" 2>/dev/null | sed -n 's/^ *(0): *//p')
  if "$M" run --restart "$d" --quiet >/dev/null 2>&1 &&
    h5diff -q --exclude-path /config_ini "$T/kref/checkpoint.h5" "$d/checkpoint.h5" >/dev/null 2>&1 &&
    cmp -s "$T/kref/series.csv" "$d/series.csv" && cmp -s "$T/kref/cells.csv" "$d/cells.csv"; then
    good=$((good + 1))
    echo "     trial $i: killed after ${delay}s, restarted from step $step: bitwise equal"
  else
    echo "     trial $i: killed after ${delay}s, restart from step $step FAILED or differs"
  fi
  rm -rf "$d"
done
if [ "$good" -eq $((trials - nockpt)) ]; then
  ok "kill -9: $trials trials, $good restarts bitwise equal, $nockpt killed before the first checkpoint"
else
  bad "kill -9: $trials trials, only $good of $((trials - nockpt)) restarts equal"
fi

# ---- 4. refusals and file-system errors -------------------------------------
expect 2 "already holds the results of a run \(summary.json\).*--force" -- "$M" run "${FIXED[@]}" --out "$T/fa"
expect 2 "already holds the results" -- "$M" shape --vr 0.95 --level 1 --out "$T/fa" --quiet
expect 2 "cannot change on restart.*eps" -- "$M" run --restart "$T/fa" --set cells.eps=0.05
expect 2 "no configuration file or --out" -- "$M" run --restart "$T/fa" --out "$T/x"
# the checkpoint is the restart's input: missing is bad input (exit 2, as a missing configuration)
expect 2 "--restart $T/nothing: no such directory" -- "$M" run --restart "$T/nothing"
mkdir -p "$T/empty"
expect 2 "$T/empty/checkpoint.h5 does not exist" -- "$M" run --restart "$T/empty"
mkdir -p "$T/garbage" && echo "not a checkpoint" >"$T/garbage/checkpoint.h5"
expect 2 "garbage/checkpoint.h5: not an HDF5 file" -- "$M" run --restart "$T/garbage"
mkdir -p "$T/trunc" && cp "$T/fa/"*.csv "$T/trunc/"
head -c 300000 "$T/fa/checkpoint.h5" >"$T/trunc/checkpoint.h5"
expect 2 "trunc/checkpoint.h5: .*(truncated|corrupt|not an HDF5)" -- "$M" run --restart "$T/trunc"
# --force: overwrite, and the stale checkpoint does not survive
expect 0 "output: " -- "$M" run "${FIXED[@]}" --set time.t_end=0.01 --out "$T/fa" --force

if mkdir -p "$T/mnt" && mount -t tmpfs -o size=8m tmpfs "$T/mnt" 2>/dev/null; then
  MNT="$T/mnt"
  # read-only file system: clear error, exit 3
  mount -o remount,ro "$MNT"
  expect 3 "$MNT/ro.*(Read-only|cannot)" -- "$M" run "${FIXED[@]}" --out "$MNT/ro"
  mount -o remount,rw "$MNT"
  # full disk: the frames (1.3 MB each) fill 8 MB; the run stops naming the file, exit 3,
  # and the last checkpoint stays intact (a copy on a real disk continues)
  out=$("$M" run "${FIXED[@]}" --set output.frame_interval=0.01 --set output.checkpoint_interval=0.01 \
    --out "$MNT/full" 2>&1)
  rc=$?
  if [ "$rc" -eq 3 ] && grep -qE "$MNT/full/[a-z_0-9.]+" <<<"$out"; then
    ok "full disk: exit 3, $(head -n 1 <<<"$out" | cut -c1-150)"
  else
    bad "full disk: exit $rc: $(head -n 2 <<<"$out")"
  fi
  if [ -s "$MNT/full/checkpoint.h5" ]; then
    cp -r "$MNT/full" "$T/fullcopy"
    if "$M" run --restart "$T/fullcopy" --quiet >/dev/null 2>&1 &&
      grep -q '"steps": 20' "$T/fullcopy/summary.json"; then
      ok "full disk: the surviving checkpoint continues to the end"
    else bad "full disk: the surviving checkpoint cannot be continued"; fi
  else
    bad "full disk: no checkpoint kept"
  fi
  umount "$MNT" && MNT=""
else
  echo "skip: mount -t tmpfs not permitted here (read-only and full-disk checks skipped)"
fi

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
