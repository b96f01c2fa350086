# Shell helpers of the run-directory tests (sourced by test_restart.sh,
# test_mpi.sh and test_restart_surface.sh): pass/fail counters and the
# comparison of two run directories.

pass=0
fail=0
ok() { pass=$((pass + 1)); echo "ok   $*"; }
bad() { fail=$((fail + 1)); echo "FAIL $*"; }

# same_checkpoint A B WHAT: the checkpoint datasets of A and B bitwise equal
# (h5diff, the embedded configuration aside); the first differences if not.
same_checkpoint() {
  local a="$1" b="$2" what="$3"
  if h5diff -q --exclude-path /config_ini "$a/checkpoint.h5" "$b/checkpoint.h5" >/dev/null 2>&1; then
    ok "$what: checkpoint datasets bitwise equal"
  else
    bad "$what: checkpoints differ"
    h5diff --exclude-path /config_ini "$a/checkpoint.h5" "$b/checkpoint.h5" 2>&1 | head -n 6 | sed 's/^/     /'
  fi
}

# same A B WHAT: the two run directories end in the same state -- checkpoint
# datasets (h5diff, the embedded configuration aside), series.csv, cells.csv,
# the .pvd collections, every .vtp frame of A and its final.png (where it has
# one), byte for byte.  (A without frames fails: the unmatched glob names no
# file.)
same() {
  local a="$1" b="$2" what="$3" f
  same_checkpoint "$a" "$b" "$what"
  for f in series.csv cells.csv cells.pvd surface.pvd; do
    if cmp -s "$a/$f" "$b/$f"; then ok "$what: $f equal"; else bad "$what: $f differs"; fi
  done
  local nd=0 nf=0
  for f in "$a"/*.vtp; do
    nf=$((nf + 1))
    cmp -s "$f" "$b/$(basename "$f")" || nd=$((nd + 1))
  done
  if [ "$nd" -eq 0 ]; then ok "$what: all $nf .vtp frames equal"; else bad "$what: $nd of $nf .vtp frames differ"; fi
  if [ -f "$a/final.png" ]; then
    if cmp -s "$a/final.png" "$b/final.png"; then ok "$what: final.png equal"; else bad "$what: final.png differs"; fi
  fi
}
