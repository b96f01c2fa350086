#!/usr/bin/env bash
# Examples that cannot rot: every examples/*.ini is a documented
# configuration of one experiment and carries its quick variant on a line
#   ; quick: --set section.key=value ...
# This test loads every example as it is (configuration errors, unknown
# keys and out-of-range values fail here), then runs its quick variant for a
# few steps (the quick variants themselves take minutes: see each file) and
# checks the run directory it leaves (summary.json, series.csv, a picture).
#   usage: test_examples.sh MORPHOSURF SOURCE_DIR
set -u
M="$1"
SRC="$2"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
pass=0
fail=0
ok() { pass=$((pass + 1)); echo "ok   $*"; }
bad() { fail=$((fail + 1)); echo "FAIL $*"; }

n=0
for ex in "$SRC"/examples/*.ini; do
  name=$(basename "$ex" .ini)
  n=$((n + 1))
  quick=$(sed -n 's/^; quick: *//p' "$ex" | head -n 1)
  if [ -z "$quick" ]; then
    bad "$name: no '; quick:' line"
    continue
  fi
  # the full configuration must load and validate (config --check prints it)
  if "$M" config --check "$ex" >"$T/$name.check" 2>&1; then
    ok "$name: the full configuration is valid"
  else
    bad "$name: $(head -n 1 "$T/$name.check")"
  fi
  # shellcheck disable=SC2086 # the quick line is a list of --set options
  t0=$(date +%s.%N)
  "$M" run "$ex" $quick --set time.max_steps=3 --out "$T/$name" --quiet >"$T/$name.out" 2>&1
  rc=$?
  dt=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
  # a surface-only run stopped by max_steps before equilibrium exits 4 (documented)
  if { [ "$rc" -eq 0 ] || [ "$rc" -eq 4 ]; } && [ -s "$T/$name/summary.json" ] &&
    [ -s "$T/$name/series.csv" ] && [ -s "$T/$name/final.png" ]; then
    ok "$name: quick variant, 3 steps: exit $rc in ${dt}s ($quick)"
  else
    bad "$name: quick variant exit $rc: $(tail -n 2 "$T/$name.out")"
  fi
done
[ "$n" -ge 6 ] && ok "$n examples" || bad "only $n examples"

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
