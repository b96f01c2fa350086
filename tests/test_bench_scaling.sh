#!/usr/bin/env bash
# The strong-scaling benchmark (bench/scaling.sh) works and checks itself:
#  1. --quick (N = 32 at resolution 4, one round of 4 steps): exit 0, a time
#     and an efficiency for each mode (1 thread, 2 threads and, where mpirun
#     and an MPI build exist, 2 ranks), the step-by-step efficiency, and its
#     self-check that every mode ended in bitwise the same state, and
#     where each mode's step goes (cells phase, its part outside the
#     thread-seconds, the rest);
#  2. its self-check fails (exit 1, naming the file and the mode) when one
#     mode ends in another state (a series with a row more on 2 threads),
#     and it stops (exit 1) when a continuation does not print the wall
#     seconds of its steps;
#  3. usage errors exit 2 with a message: --np 1, --rounds 0, an unknown
#     option, a --base without a checkpoint, a missing binary.
# It measures nothing: the times it prints here come from a loaded machine.
#   usage: test_bench_scaling.sh MORPHOSURF SOURCE_DIR
set -u
M="$1"
SRC="$2"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
. "$SRC/tests/support/compare_runs.sh" # ok, bad
B="$SRC/bench/scaling.sh"

out=$(bash "$B" --quick --bin "$M" --work "$T/q" --keep 2>&1)
rc=$?
echo "$out" | sed 's/^/     /'
[ $rc -eq 0 ] && ok "--quick: exit 0" || bad "--quick: exit $rc"
grep -q "^self-check: every mode ended in bitwise the same state" <<<"$out" &&
  ok "--quick: self-check passed" || bad "--quick: no self-check line"
for m in 1t 2t; do
  grep -Eq "^  $m: median [0-9.]+ s" <<<"$out" && ok "--quick: a time for $m" || bad "--quick: no time for $m"
done
grep -Eq "^  2t: .*efficiency median [0-9.]+ %" <<<"$out" && ok "--quick: an efficiency for 2 threads" ||
  bad "--quick: no efficiency for 2 threads"
if command -v mpirun >/dev/null 2>&1 && "$M" --version | grep -q "^MPI: yes"; then
  grep -Eq "^  2r: .*efficiency median [0-9.]+ %" <<<"$out" && ok "--quick: an efficiency for 2 ranks" ||
    bad "--quick: no efficiency for 2 ranks"
fi
for m in 1t 2t; do
  grep -Eq "^  $m: cells phase [0-9.]+, of it outside the cells' thread-seconds [0-9.]+; outside the cells phase [0-9.]+$" <<<"$out" &&
    ok "--quick: where the step of $m goes" || bad "--quick: no phases for $m"
done
grep -Eq "^  2t: .*step by step: median [0-9.]+ % of 4 steps" <<<"$out" &&
  ok "--quick: a step-by-step efficiency for 2 threads over the 4 timed steps" ||
  bad "--quick: no step-by-step efficiency for 2 threads"

# 2. the self-check fails when a mode ends elsewhere: a binary (a wrapper
# around MORPHOSURF) that adds a row to the series of its 2-thread
# continuations, continuing the state kept from 1.
cat >"$T/other" <<EOF
#!/usr/bin/env bash
"$M" "\$@"
rc=\$?
if [ "\$1" = run ] && [ "\$2" = --restart ] && [ "\${OMP_NUM_THREADS:-}" = 2 ]; then echo "1,2,3" >>"\$3/series.csv"; fi
exit \$rc
EOF
chmod +x "$T/other"
out=$(bash "$B" --base "$T/q/base" --rounds 1 --steps 1 --bin "$T/other" --work "$T/o" 2>&1)
rc=$?
if [ $rc -eq 1 ] && grep -q "^FAIL: series.csv of mode 2t" <<<"$out" && grep -q "^self-check FAILED" <<<"$out"; then
  ok "a mode that ends elsewhere: exit 1, $(grep -m1 '^FAIL' <<<"$out")"
else
  bad "a mode that ends elsewhere: exit $rc"
  echo "$out" | tail -n 5 | sed 's/^/     /'
fi

# ... and fails when a continuation does not report its steps' times (a
# binary whose --verbose lines are lost)
cat >"$T/mute" <<EOF
#!/usr/bin/env bash
"$M" "\$@" 2>/dev/null
EOF
chmod +x "$T/mute"
out=$(bash "$B" --base "$T/q/base" --rounds 1 --steps 1 --bin "$T/mute" --work "$T/m" 2>&1)
rc=$?
if [ $rc -eq 1 ] && grep -q "printed 0 timed steps, not 1" <<<"$out"; then
  ok "a continuation without step times: exit 1, $(grep -m1 'printed' <<<"$out")"
else
  bad "a continuation without step times: exit $rc: $out"
fi

# 3. usage errors
usage_err() {
  local what="$1" pat="$2" o r
  shift 2
  o=$(bash "$B" "$@" 2>&1)
  r=$?
  if [ $r -eq 2 ] && grep -Eq "$pat" <<<"$o"; then ok "$what: exit 2, $(head -n1 <<<"$o")"; else bad "$what: exit $r: $o"; fi
}
usage_err "--np 1" "at least 2" --np 1 --bin "$M"
usage_err "--rounds 0" "positive integer" --rounds 0 --bin "$M"
usage_err "an unknown option" "unknown option" --fast --bin "$M"
mkdir -p "$T/empty"
usage_err "a base without a checkpoint" "no checkpoint.h5" --base "$T/empty" --bin "$M"
usage_err "a missing binary" "no morphosurf binary" --bin "$T/nothing"

echo "passed $pass, failed $fail"
[ $fail -eq 0 ]
