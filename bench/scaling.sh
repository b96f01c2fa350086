#!/usr/bin/env bash
# Strong scaling of a running simulation on one machine: one thread against
# P threads of one process and against P MPI ranks of one thread each
# (docs/performance.md, "Session 21: the strong-scaling protocol as a
# benchmark" and "Session 22: the scaling benchmark timed by its steps").
#
#   bench/scaling.sh [--quick] [--rounds R] [--steps S] [--np P] [--bin PATH]
#                    [--base DIR] [--work DIR] [--keep]
#
# The state continued is a finished run's directory (--base DIR: its
# checkpoint.h5 and config.ini), or by default one this script makes first:
#   - the paper's active N = 92 case at its resolution
#     (examples/coupled_n92_active.ini, Thomson start, 20 steps to t = 0.1;
#     about a minute on 2 cores), R = 5 rounds of S = 20 steps;
#   - with --quick: N = 32 at resolution 4 on a moving surface
#     (examples/coupled_n32.ini, hold_time = 0, 10 steps), 1 round of 4
#     steps, a self-check in well under a minute.
# Each round runs, for each mode ("1t": 1 thread; "Pt": P threads; "Pr": P
# ranks under `mpirun --bind-to core`, skipped without mpirun or an MPI
# build), one continuation of the state with --restart for 2 + S steps,
# without periodic checkpoints (the paper's runs write one every 1000 steps),
# and with --verbose, whose line per step gives the step's wall seconds
# (without the outputs and the record of the last good state).  A mode's
# time is the sum over the last S steps: the first 2 after a restart, which
# set up every solver, and the start-up are left out.  The order of the
# modes alternates between rounds (this machine's speed drifts by several
# per cent over minutes).
#
# Printed: each round's times and efficiencies T_1t / (P T_mode), then the
# medians of the times, the median and range of the rounds' efficiencies,
# and the median over all rounds' steps of the step-by-step efficiency
# t_1t(k) / (P t_mode(k)) of the same step k (every mode computes the same
# steps: a slow minute of the machine then moves a few steps, not a round),
# and where a mode's step goes: the cells phase, the part of it outside the
# cells' thread-seconds (waiting for other ranks, the surface factorisation
# done ahead, per-cell copies), and the rest of the step (surface, coupling,
# neighbours, supports, exchange), in ms per step, medians over the rounds
# (under mpirun rank 0's lines; docs/performance.md, session 24).
# Self-check (exit 1 if it fails): every continuation ends in bitwise the
# state of the first one (series.csv, cells.csv and, where h5diff is
# installed, the checkpoint's datasets): results do not depend on the
# number of threads or ranks.  Exit 2 on a usage error.
# The whole script is one compound command, so that bash has read all of it
# before it runs: editing or updating the file during a run of several
# minutes does not break that run.
{
set -u
usage() { sed -n '7,8p' "$0" | sed 's/^# *//'; exit "${1:-2}"; }
HERE=$(cd "$(dirname "$0")/.." && pwd)
BIN="$HERE/build/morphosurf"
QUICK=0 R="" S="" P=2 BASE="" WORK="" KEEP=0
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1 ;;
    --rounds) R="${2:-}"; shift ;;
    --steps) S="${2:-}"; shift ;;
    --np) P="${2:-}"; shift ;;
    --bin) BIN="${2:-}"; shift ;;
    --base) BASE="${2:-}"; shift ;;
    --work) WORK="${2:-}"; shift ;;
    --keep) KEEP=1 ;;
    -h|--help) usage 0 ;;
    *) echo "scaling.sh: unknown option '$1'" >&2; usage ;;
  esac
  shift
done
[ -n "$R" ] || R=$([ $QUICK = 1 ] && echo 1 || echo 5)
[ -n "$S" ] || S=$([ $QUICK = 1 ] && echo 4 || echo 20)
for v in "$R" "$S" "$P"; do
  case "$v" in ''|*[!0-9]*) echo "scaling.sh: --rounds, --steps and --np take a positive integer" >&2; exit 2 ;; esac
  [ "$v" -ge 1 ] || { echo "scaling.sh: --rounds, --steps and --np take a positive integer" >&2; exit 2; }
done
[ "$P" -ge 2 ] || { echo "scaling.sh: --np must be at least 2" >&2; exit 2; }
[ -x "$BIN" ] || { echo "scaling.sh: no morphosurf binary at $BIN (build first, or --bin PATH)" >&2; exit 2; }
if [ -n "$BASE" ] && [ ! -f "$BASE/checkpoint.h5" ]; then
  echo "scaling.sh: --base $BASE holds no checkpoint.h5" >&2; exit 2
fi
if [ -n "$WORK" ]; then
  mkdir -p "$WORK" || exit 2
else
  WORK=$(mktemp -d)
fi
[ $KEEP = 1 ] || trap 'rm -rf "$WORK"' EXIT

MODES="1t ${P}t"
if command -v mpirun >/dev/null 2>&1 && "$BIN" --version | grep -q "^MPI: yes"; then
  MODES="$MODES ${P}r"
else
  echo "(no mpirun or morphosurf built without MPI: threads only)"
fi
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_btl=${OMPI_MCA_btl:-self,vader}
export OMPI_MCA_btl_vader_single_copy_mechanism=${OMPI_MCA_btl_vader_single_copy_mechanism:-none}

# the value of "key": in summary.json (the first one)
json_num() { awk -v k="\"$2\":" '$1 == k { gsub(/,/, "", $2); print $2; exit }' "$1"; }
# phases LOG DIV: a continuation's mean per timed step (after the first two),
# in ms, from its --verbose lines (rank 0's under mpirun): the cells phase,
# the part of it outside the cells' thread-seconds (DIV threads share them),
# and the step outside the cells phase
phases() {
  awk -v div="$2" '
    function val(s, k) { return match(s, k "=[0-9.eE+-]+") ? substr(s, RSTART + length(k) + 1, RLENGTH - length(k) - 1) + 0 : -1 }
    /^step=/ { w = val($0, "wall"); cb = match($0, /cells\[[^]]*\]/) ? substr($0, RSTART, RLENGTH) : ""
      c = val(cb, "solve"); th = val(cb, "assemble") + val(cb, "factor") + val(cb, "gmres")
      if (w >= 0 && c >= 0 && ++n > 2) { W += w; C += c; TH += th / div; k++ } }
    END { if (k) printf "%.1f %.1f %.1f\n", 1e3 * C / k, 1e3 * (C - TH) / k, 1e3 * (W - C) / k }' "$1"
}
# a continuation's steps after the first two: "step wall" lines, from the
# --verbose lines of its log
step_walls() {
  awk '/^step=/ { k = substr($1, 6); w = ""
         for (i = 2; i <= NF; ++i) if ($i ~ /^wall=/) w = substr($i, 6)
         if (w != "" && ++n > 2) print k, w }' "$1"
}

if [ -z "$BASE" ]; then
  BASE="$WORK/base"
  if [ $QUICK = 1 ]; then
    set -- "$HERE/examples/coupled_n32.ini" --set cells.resolution=4 --set surface.hold_time=0 \
      --set time.t_end=0.05
    what="N = 32 at resolution 4, 10 steps"
  else
    set -- "$HERE/examples/coupled_n92_active.ini" --set cells.placement=thomson \
      --set time.t_end=0.1
    what="the active N = 92 case at the paper's resolution, 20 steps"
  fi
  echo "making the state to continue: $what ..."
  if ! OMP_NUM_THREADS=$P "$BIN" run "$@" --set output.frame_interval=0 \
      --set output.checkpoint_interval=0 --out "$BASE" --force --quiet >"$WORK/base.log" 2>&1; then
    echo "scaling.sh: the first run failed:" >&2; tail -n 5 "$WORK/base.log" >&2; exit 1
  fi
fi
T0=$(json_num "$BASE/summary.json" time)
DT=$(awk -F= '/^\[time\]/ { t = 1; next } /^\[/ { t = 0 } t && $1 ~ /^dt *$/ { gsub(/ /, "", $2); print $2; exit }' "$BASE/config.ini")
[ -n "$T0" ] && [ -n "$DT" ] || { echo "scaling.sh: no time or dt in $BASE" >&2; exit 1; }

# cont MODE STEPS DIR: continue the state for STEPS steps in DIR
cont() {
  local mode="$1" n="$2" d="$3" tend
  rm -rf "$d" && mkdir -p "$d" && cp "$BASE/checkpoint.h5" "$BASE/config.ini" "$d/" || return 1
  [ -f "$BASE/series.csv" ] && cp "$BASE/series.csv" "$BASE/cells.csv" "$d/" 2>/dev/null
  tend=$(awk -v a="$T0" -v n="$n" -v h="$DT" 'BEGIN { printf "%.10g", a + n * h }')
  set -- run --restart "$d" --set time.t_end="$tend" --set output.checkpoint_interval=0 \
    --set output.frame_interval=0 --verbose
  case "$mode" in
    1t) OMP_NUM_THREADS=1 "$BIN" "$@" ;;
    *t) OMP_NUM_THREADS=$P "$BIN" "$@" ;;
    *r) OMP_NUM_THREADS=1 mpirun -x OMP_NUM_THREADS --bind-to core -n "$P" "$BIN" "$@" ;;
  esac >"$d.log" 2>&1
}

status=0
ref=""
declare -A T
PAIRS="$WORK/pairs"
: >"$PAIRS"
echo "continuing from t = $T0 (dt = $DT): $R round(s) of 2 + $S steps, timed over the last $S, modes $MODES"
for r in $(seq 1 "$R"); do
  order="$MODES"
  [ $((r % 2)) = 0 ] && order=$(tr ' ' '\n' <<<"$MODES" | tac | tr '\n' ' ')
  for m in $order; do
    d="$WORK/$m.$r"
    if ! cont "$m" $((S + 2)) "$d"; then
      echo "scaling.sh: the $m continuation of $((S + 2)) steps failed:" >&2
      tail -n 5 "$d.log" >&2
      exit 1
    fi
    step_walls "$d.log" >"$d.steps"
    if [ "$(wc -l <"$d.steps")" -ne "$S" ]; then
      echo "scaling.sh: the $m continuation printed $(wc -l <"$d.steps") timed steps, not $S" >&2
      exit 1
    fi
    T[$r,$m]=$(awk '{ s += $2 } END { printf "%.3f", s }' "$d.steps")
    if [ -z "$ref" ]; then
      ref="$WORK/ref" && rm -rf "$ref" && cp -r "$d" "$ref"
    else
      for f in series.csv cells.csv; do
        cmp -s "$ref/$f" "$d/$f" || { echo "FAIL: $f of mode $m (round $r) differs from the first run's"; status=1; }
      done
      if command -v h5diff >/dev/null 2>&1 &&
        ! h5diff -q --exclude-path /config_ini "$ref/checkpoint.h5" "$d/checkpoint.h5" >/dev/null 2>&1; then
        echo "FAIL: the checkpoint of mode $m (round $r) differs from the first run's"; status=1
      fi
    fi
  done
  line="round $r:"
  for m in $MODES; do line="$line  $m ${T[$r,$m]} s"; done
  for m in $MODES; do
    [ "$m" = 1t ] && continue
    line="$line  eff($m) $(awk -v a="${T[$r,1t]}" -v b="${T[$r,$m]}" -v p="$P" 'BEGIN { printf "%.1f %%", 100 * a / (p * b) }')"
    # the same steps, one by one (the state is the same in every mode)
    awk -v m="$m" -v p="$P" 'NR == FNR { t1[$1] = $2; next }
      ($1 in t1) && $2 > 0 { printf "%s %.6f\n", m, 100 * t1[$1] / (p * $2) }' \
      "$WORK/1t.$r.steps" "$WORK/$m.$r.steps" >>"$PAIRS"
  done
  echo "$line"
done

median() { sort -g | awk '{ v[NR] = $1 } END { if (NR % 2) print v[(NR + 1) / 2]; else printf "%.4g\n", (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }
echo "over $R round(s) of $S timed steps (wall seconds of the steps):"
for m in $MODES; do
  med=$(for r in $(seq 1 "$R"); do echo "${T[$r,$m]}"; done | median)
  line="  $m: median $med s ($(awk -v t="$med" -v s="$S" 'BEGIN { printf "%.3f", t / s }') s per step)"
  if [ "$m" != 1t ]; then
    effs=$(for r in $(seq 1 "$R"); do awk -v a="${T[$r,1t]}" -v b="${T[$r,$m]}" -v p="$P" 'BEGIN { printf "%.1f\n", 100 * a / (p * b) }'; done)
    line="$line, efficiency median $(median <<<"$effs") % (range $(sort -g <<<"$effs" | head -n1)-$(sort -g <<<"$effs" | tail -n1) %)"
    line="$line; step by step: median $(awk -v m="$m" '$1 == m { print $2 }' "$PAIRS" | median | awk '{ printf "%.1f", $1 }') % of $(awk -v m="$m" '$1 == m' "$PAIRS" | wc -l) steps"
  fi
  echo "$line"
done
echo "where a step goes (ms per timed step, medians over the rounds; under mpirun rank 0's):"
for m in $MODES; do
  div=1
  case "$m" in *t) div=${m%t} ;; esac
  for r in $(seq 1 "$R"); do phases "$WORK/$m.$r.log" "$div"; done >"$WORK/$m.phases"
  echo "  $m: cells phase $(awk '{ print $1 }' "$WORK/$m.phases" | median), of it outside the cells' thread-seconds $(awk '{ print $2 }' "$WORK/$m.phases" | median); outside the cells phase $(awk '{ print $3 }' "$WORK/$m.phases" | median)"
done
if [ $status = 0 ]; then
  echo "self-check: every mode ended in bitwise the same state"
else
  echo "self-check FAILED"
fi
[ $KEEP = 1 ] && echo "kept: $WORK"
exit $status
}
