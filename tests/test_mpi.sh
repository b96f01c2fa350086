#!/usr/bin/env bash
# Distributed runs with cells (src/par.h, app/par_mpi.c, docs/performance.md
# "MPI"): `mpirun -n P morphosurf run` must give the serial result bitwise.
#  1. a coupled run (surface moving, kappa from neighbours, 20 steps with
#     two checkpoints) with P = 2, 3 and 4 (oversubscribed), and P = 2 with
#     2 threads per rank: checkpoint datasets (h5diff), series.csv,
#     cells.csv, .pvd and every .vtp frame equal to the serial run's, with
#     cells moving between the ranks at every chance (cells.migrate_gap
#     < 0; the summary counts the moves); the summary says how many ranks
#     ran, how much they sent, and each rank's solved support vertices;
#  2. a run stopped at max_steps by P = 2 and continued with --restart by
#     P = 3 ends in the serial uninterrupted state;
#  3. SIGUSR1 to mpirun: every rank stops after the same step, exit 5, a
#     checkpoint; the rows before the stop are the serial run's, and the
#     continuation under mpirun completes the series (final energy 1e-6);
#  4. refusals under mpirun, with every rank exiting (no hang): existing
#     results without --force (exit 2), a run without cells (exit 2);
#  5. a blow-up: the serial diagnosis, and last_good.h5 written from the
#     cells every rank recorded (a part from each rank) equals the serial one,
#     with P = 2 and P = 4, and so does cells_failed.vtp (the failed state);
#  6. the halo: 48 cells over 4 ranks, each holding some of them only and
#     receiving others whole during the run, owners changed a lot by
#     pseudo-random cell costs, bitwise the serial results; stopped by P = 4
#     and continued by P = 3, each rank reading only the cells it needs;
#  7. more ranks than cells (ranks without cells), owners changed by
#     pseudo-random cell costs, bitwise the serial results;
#  1b. the fine mesh's structure held once for the node (the summary says
#     by how many ranks), and so its positions, masses and normals (each
#     rank updating a share), and the serial results also when every rank
#     builds its own and follows the surface lazily (MORPHOSURF_NO_NODE_SHARING);
#  1c. every rank writes its cells into a part of its own, the checkpoint
#     maps them (virtual datasets); the earlier checkpoints' parts are
#     deleted; a missing part is refused by name (P = 1 and 2), and one
#     copied over another rank's (its "rank" attribute); a serial
#     continuation gives the serial end state and removes the parts; a
#     stale part goes with the next checkpoint, a file of the user's stays;
#  1d. work sharing within a step: ranks forced to take each other's cells
#     (MORPHOSURF_TEST_SHARE), bitwise the serial results; none taken with
#     cells.share_work = 0;
#  1e. the exchange after the solves packed into an alltoallv, and with
#     receives that could not start (MORPHOSURF_TEST_IRECV), bitwise too;
#  8. a full disk while the ranks write a checkpoint: exit 3 naming
#     the file, the previous checkpoint intact and continued under mpirun to
#     the serial end state (where a tmpfs can be mounted); and while they
#     write a frame together: exit 3 naming the frame, no temporary file
#     left, the frames before it the serial ones.
# Exit 77 (skipped) where mpirun is not installed.
#   usage: test_mpi.sh MORPHOSURF SOURCE_DIR
set -u
M="$1"
SRC="$2"
if ! command -v mpirun >/dev/null 2>&1; then
  echo "mpirun not found: skipped (apt-get install openmpi-bin libopenmpi-dev)"
  exit 77
fi
if ! "$M" --version | grep -q "^MPI: yes"; then
  echo "morphosurf built without MPI (-DMS_MPI=OFF or no libopenmpi-dev): skipped"
  exit 77
fi
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
export OMP_NUM_THREADS=1
# Open MPI refuses to start as root without these (CI containers run as root)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# no network interfaces needed: shared memory between the local ranks
export OMPI_MCA_btl=self,vader OMPI_MCA_btl_vader_single_copy_mechanism=none
MPI=(timeout 300 mpirun --oversubscribe)
. "$SRC/tests/support/compare_runs.sh" # ok, bad, same
# refused CODE PATTERN WHAT CMD...: CMD exits with CODE, saying PATTERN (grep -E)
refused() {
  local code="$1" pat="$2" what="$3" out rc
  shift 3
  out=$("$@" 2>&1)
  rc=$?
  if [ "$rc" -eq "$code" ] && grep -Eq "$pat" <<<"$out"; then
    ok "$what: exit $code, $(grep -m1 morphosurf <<<"$out" | cut -c1-150)"
  else
    bad "$what: exit $rc: $(head -n 3 <<<"$out")"
  fi
}

# the coupled quick case of test_restart.sh: level 3, eps 0.04, 4 points
# across the interface, 20 steps: the surface held for 8, then moving with
# the volume ramp (the example holds it until t = 1).  Cells move between
# the ranks at every chance (migrate_gap < 0), so that the comparisons
# below also check that moves change no bit
COUPLED=("$SRC/examples/coupled_n12.ini" --set cells.eps=0.04 --set cells.resolution=4
  --set surface.hold_time=0.04 --set time.t_end=0.1 --set surface.ramp_time=0.1 --set output.frame_interval=0.03
  --set output.checkpoint_interval=0.05 --set cells.migrate_gap=-1 --quiet)

"$M" run "${COUPLED[@]}" --out "$T/serial" >/dev/null 2>&1 || bad "serial run failed"
for np in 2 3 4; do # 4: a rank without a surface solve (helfrich.c, share_solves)
  if "${MPI[@]}" -n $np "$M" run "${COUPLED[@]}" --out "$T/p$np" >"$T/p$np.log" 2>&1; then
    ok "mpirun -n $np: exit 0"
    same "$T/serial" "$T/p$np" "P = $np"
  else
    bad "mpirun -n $np failed"
    tail -n 8 "$T/p$np.log" | sed 's/^/     /'
  fi
done
n=$(grep -c '"mpi_ranks": 3' "$T/p3/summary.json" 2>/dev/null)
b=$(sed -n 's/.*"mpi_bytes_sent": \([0-9]*\).*/\1/p' "$T/p3/summary.json" 2>/dev/null)
if [ "${n:-0}" -eq 1 ] && [ "${b:-0}" -gt 0 ]; then
  ok "P = 3: summary.json has mpi_ranks 3, mpi_bytes_sent $b"
else
  bad "P = 3: summary.json lacks mpi_ranks / mpi_bytes_sent"
fi
# one copy of the fine mesh's structure per node (finemesh.h,
# ms_finemesh_build_shared): all ranks here are on one node; with sharing
# turned off every rank builds its own, and the results stay the serial ones
# (where /dev/shm cannot take it, every rank builds its own: expected then)
shm_kb=$(df -Pk /dev/shm 2>/dev/null | awk 'NR == 2 {print $4}')
for np in 2 3 4; do
  want=$np
  if [ ! -w /dev/shm ] || [ "${shm_kb:-0}" -lt 65536 ]; then want=1; fi
  sb=$(sed -n 's/.*"structure_shared_by": \([0-9]*\).*/\1/p' "$T/p$np/summary.json" 2>/dev/null)
  if [ "${sb:-0}" = "$want" ]; then ok "P = $np: the fine mesh's structure shared by $sb ranks (/dev/shm: ${shm_kb:-no} kB free)"; else bad "P = $np: structure_shared_by '${sb}', expected $want"; fi
  ss=$(sed -n 's/.*"state_shared_by": \([0-9]*\).*/\1/p' "$T/p$np/summary.json" 2>/dev/null)
  if [ "${ss:-0}" = "$want" ]; then ok "P = $np: the fine positions, masses and normals shared by $ss ranks, each updating a share"; else bad "P = $np: state_shared_by '${ss}', expected $want"; fi
done
if MORPHOSURF_NO_NODE_SHARING=1 "${MPI[@]}" -x MORPHOSURF_NO_NODE_SHARING -n 2 "$M" run "${COUPLED[@]}" \
  --out "$T/p2own" >/dev/null 2>&1; then
  same "$T/serial" "$T/p2own" "P = 2, a fine mesh of its own on every rank"
  sb=$(sed -n 's/.*"structure_shared_by": \([0-9]*\).*/\1/p' "$T/p2own/summary.json" 2>/dev/null)
  if [ "${sb:-0}" = 1 ]; then ok "P = 2 without sharing: structure_shared_by 1"; else bad "P = 2 without sharing: structure_shared_by '${sb}'"; fi
  ss=$(sed -n 's/.*"state_shared_by": \([0-9]*\).*/\1/p' "$T/p2own/summary.json" 2>/dev/null)
  if [ "${ss:-0}" = 1 ]; then ok "P = 2 without sharing: state_shared_by 1 (each rank its lazy part)"; else bad "P = 2 without sharing: state_shared_by '${ss}'"; fi
else
  bad "mpirun -n 2 with MORPHOSURF_NO_NODE_SHARING failed"
fi
left=$(ls /dev/shm 2>/dev/null | grep -c '^morphosurf-')
if [ "$left" -eq 0 ]; then ok "nothing left in /dev/shm"; else bad "$left morphosurf objects left in /dev/shm"; fi
for np in 2 3 4; do
  mv=$(sed -n 's/.*"cell_moves": \([0-9]*\).*/\1/p' "$T/p$np/summary.json" 2>/dev/null)
  if [ "${mv:-0}" -gt 0 ]; then ok "P = $np: $mv cell moves, results bitwise the serial ones (above)"; else bad "P = $np: no cell moved (cell_moves '${mv}')"; fi
done
# summary.json's per-rank entries: one per rank, and every step's cells
# solved once, whichever rank owned them (the same total for P = 2, 3, 4)
solved() { sed -n 's/.*"solved_support_vertices": \([0-9.e+]*\).*/\1/p' "$1" | awk '{s += $1; n++} END {printf "%d %.0f", n, s}'; }
s2=$(solved "$T/p2/summary.json"); s3=$(solved "$T/p3/summary.json"); s4=$(solved "$T/p4/summary.json")
if [ "${s2%% *}" = 2 ] && [ "${s3%% *}" = 3 ] && [ "${s4%% *}" = 4 ] && [ "${s2#* }" -gt 0 ] &&
  [ "${s2#* }" = "${s3#* }" ] && [ "${s2#* }" = "${s4#* }" ]; then
  ok "summary.json ranks: 2, 3, 4 entries, ${s2#* } support vertices solved with every P"
else
  bad "summary.json ranks: P = 2, 3, 4 give (entries, vertices solved) $s2 / $s3 / $s4"
fi
lines=$(wc -l <"$T/p2.log")
if [ "$lines" -le 3 ]; then ok "P = 2: one rank reports ($lines lines)"; else bad "P = 2: $lines lines of output"; fi
if OMP_NUM_THREADS=2 "${MPI[@]}" -n 2 "$M" run "${COUPLED[@]}" --out "$T/p2t2" >/dev/null 2>&1; then
  same "$T/serial" "$T/p2t2" "P = 2, 2 threads each"
else
  bad "mpirun -n 2 with 2 threads failed"
fi
# 1d. work sharing within a step (cells.c, "Work sharing"): with
# MORPHOSURF_TEST_SHARE the odd ranks start each step's solves 100 ms late
# and give every cell they may, on one thread per rank only at every second
# request (the others get "none"), so that there the even ranks take cells
# of theirs only by asking again (cells_shared > 0 checks that; with two
# threads the victim's other thread would take those cells meanwhile); the
# results stay the serial ones bitwise (P = 2 and 2 with 2 threads each,
# without moves between the steps, which would take the cells that may be
# shared; P = 3 with both), and share_work = 0 takes none
for v in "2 1 1e9" "3 1 -1" "2 2 1e9"; do
  read -r np nt gap <<<"$v"
  if OMP_NUM_THREADS=$nt MORPHOSURF_TEST_SHARE=100 "${MPI[@]}" -x MORPHOSURF_TEST_SHARE -n $np \
    "$M" run "${COUPLED[@]}" --set cells.migrate_gap=$gap --out "$T/share$np.$nt" \
    >"$T/share$np.$nt.log" 2>&1; then
    same "$T/serial" "$T/share$np.$nt" "P = $np, $nt thread(s), cells taken by other ranks"
    sh=$(sed -n 's/.*"cells_shared": \([0-9]*\).*/\1/p' "$T/share$np.$nt/summary.json" 2>/dev/null)
    if [ "${sh:-0}" -gt 0 ]; then ok "P = $np, $nt thread(s): $sh cells solved by another rank than their owner"; else bad "P = $np, $nt thread(s): no cell shared (cells_shared '${sh}')"; fi
  else
    bad "mpirun -n $np with MORPHOSURF_TEST_SHARE failed"
    tail -n 8 "$T/share$np.$nt.log" | sed 's/^/     /'
  fi
done
if MORPHOSURF_TEST_SHARE=100 "${MPI[@]}" -x MORPHOSURF_TEST_SHARE -n 2 "$M" run "${COUPLED[@]}" \
  --set cells.share_work=0 --out "$T/share0" >/dev/null 2>&1; then
  same "$T/serial" "$T/share0" "P = 2, share_work = 0"
  sh=$(sed -n 's/.*"cells_shared": \([0-9]*\).*/\1/p' "$T/share0/summary.json" 2>/dev/null)
  if [ "${sh:-x}" = 0 ]; then ok "P = 2, share_work = 0: cells_shared 0"; else bad "P = 2, share_work = 0: cells_shared '${sh}'"; fi
else
  bad "mpirun -n 2 with share_work = 0 failed"
fi
# 1e. the exchange of phi, mu after the solves (cells.c, exchange): by
# messages straight between the cells' arrays; MORPHOSURF_TEST_IRECV=0
# takes the packed alltoallv instead, =2 lets the receives from the second
# of each rank on not start (received one by one after the sends: in the
# first exchange from the first cell's mu on, later from its phi); both
# the serial results bitwise, with moves
for k in 0 2; do
  if MORPHOSURF_TEST_IRECV=$k "${MPI[@]}" -x MORPHOSURF_TEST_IRECV -n 3 "$M" run "${COUPLED[@]}" \
    --set cells.migrate_gap=-1 --out "$T/irecv$k" >"$T/irecv$k.log" 2>&1; then
    same "$T/serial" "$T/irecv$k" "P = 3, MORPHOSURF_TEST_IRECV=$k"
  else
    bad "mpirun -n 3 with MORPHOSURF_TEST_IRECV=$k failed"
    tail -n 8 "$T/irecv$k.log" | sed 's/^/     /'
  fi
done

# 1c. the parts: each rank wrote its cells into checkpoint.parts, one file
# per rank of the last checkpoint's step, the two earlier checkpoints'
# parts deleted; /cells/phi is a virtual dataset over them
parts=$(cd "$T/p3/checkpoint.parts" 2>/dev/null && ls | tr '\n' ' ')
if [ "$parts" = "step20.0.rank0.h5 step20.0.rank1.h5 step20.0.rank2.h5 " ]; then
  ok "P = 3: the parts of the last checkpoint only: $parts"
else
  bad "P = 3: checkpoint.parts holds '$parts'"
fi
if h5ls -v "$T/p3/checkpoint.h5/cells/phi" 2>/dev/null | grep -q "checkpoint.parts/step20.0.rank2.h5"; then
  ok "P = 3: /cells/phi maps to the parts"
else
  bad "P = 3: /cells/phi is not a virtual dataset over the parts"
fi

# 2. stopped by P = 2, continued by P = 3 with the default load balance
# (migrate_gap, which changes no result, may change on restart)
"${MPI[@]}" -n 2 "$M" run "${COUPLED[@]}" --set time.max_steps=10 --out "$T/part" >/dev/null 2>&1
# a part missing: the restart refuses it naming the part (exit 2), by any P
cp -r "$T/part" "$T/nopart" && rm -f "$T/nopart/checkpoint.parts/step10.0.rank1.h5"
missing="missing or unreadable \(.*nopart/checkpoint.parts/step10.0.rank1.h5\)"
refused 2 "$missing" "a part missing, P = 1" "$M" run --restart "$T/nopart"
refused 2 "$missing" "a part missing, P = 2" "${MPI[@]}" -n 2 "$M" run --restart "$T/nopart"
# a part in another rank's place (copied over it): refused by name
cp -r "$T/part" "$T/swapped" && cp "$T/swapped/checkpoint.parts/step10.0.rank0.h5" "$T/swapped/checkpoint.parts/step10.0.rank1.h5"
refused 2 "belongs to another rank \(.*swapped/checkpoint.parts/step10.0.rank1.h5\)" \
  "a part in another's place" "$M" run --restart "$T/swapped"
# continued by one process: the serial end state, and its checkpoints (one
# file) replace the parts
cp -r "$T/part" "$T/partser"
if "$M" run --restart "$T/partser" --set time.max_steps=1000000 --quiet >/dev/null 2>&1; then
  same "$T/serial" "$T/partser" "P = 2 to step 10, then one process"
  if [ ! -e "$T/partser/checkpoint.parts" ]; then ok "the serial checkpoint removed the parts"; else bad "checkpoint.parts left beside a serial checkpoint"; fi
else
  bad "serial restart of a distributed checkpoint failed"
fi
# (a stale part, as a checkpoint interrupted before its rename leaves, goes
# with the next checkpoint; a file of the user's own in the folder stays)
printf 'garbage' >"$T/part/checkpoint.parts/step13.0.rank0.h5"
printf 'mine' >"$T/part/checkpoint.parts/notes.txt"
if "${MPI[@]}" -n 3 "$M" run --restart "$T/part" --set time.max_steps=1000000 \
  --set cells.migrate_gap=0.03 --quiet >/dev/null 2>&1; then
  same "$T/serial" "$T/part" "P = 2 to step 10, then P = 3"
  parts=$(cd "$T/part/checkpoint.parts" && ls | tr '\n' ' ')
  if [ "$parts" = "notes.txt step20.0.rank0.h5 step20.0.rank1.h5 step20.0.rank2.h5 " ]; then
    ok "P = 3 continued: the stale part deleted, the user's file kept, the 3 new parts"
  else
    bad "P = 3 continued: checkpoint.parts holds '$parts'"
  fi
else
  bad "restart under mpirun -n 3 failed"
fi

# 3. SIGUSR1 to mpirun: a longer run (100 steps), signalled after 3 s.
# The stop comes off the checkpoint schedule, so the continuation drops the
# kept factorisations and matches only to the solver tolerance (as serial
# SIGINT restarts, docs/checkpoint.md): rows before the stop are bitwise
# the serial run's, the continued series is complete, the final energy
# agrees to 1e-6.
LONG=("${COUPLED[@]}" --set time.t_end=0.5 --set surface.ramp_time=0.5 --set output.frame_interval=0.1
  --set output.checkpoint_interval=0.1 --set output.series_interval=0)
"$M" run "${LONG[@]}" --out "$T/long" >/dev/null 2>&1 || bad "serial long run failed"
mpirun --oversubscribe -n 2 "$M" run "${LONG[@]}" --out "$T/sig" >"$T/sig.log" 2>&1 &
pid=$! # mpirun itself (timeout would not pass SIGUSR1 on): a watchdog instead
(sleep 300 && kill -9 "$pid") >/dev/null 2>&1 &
dog=$!
# the signal right after the first checkpoint (step 20 of 100): the whole run
# takes under 3 s on 2 cores, so a fixed delay could come after its end
for _ in $(seq 1 600); do [ -s "$T/sig/checkpoint.h5" ] && break; sleep 0.05; done
kill -USR1 "$pid" 2>/dev/null
wait "$pid"
rc=$?
kill "$dog" 2>/dev/null
if [ "$rc" -eq 5 ] && grep -q "interrupted by signal" "$T/sig.log"; then
  ok "SIGUSR1 to mpirun: exit 5, $(grep -o 'at t = [0-9.e-]* (step [0-9]*)' "$T/sig.log")"
  k=$(grep -c '' "$T/sig/series.csv")
  if head -n "$k" "$T/long/series.csv" | cmp -s - "$T/sig/series.csv"; then
    ok "SIGUSR1: the $((k - 1)) rows before the stop equal the serial run's"
  else
    bad "SIGUSR1: rows before the stop differ from the serial run's"
  fi
  if "${MPI[@]}" -n 2 "$M" run --restart "$T/sig" --quiet >/dev/null 2>&1; then
    n1=$(grep -c '' "$T/long/series.csv")
    n2=$(grep -c '' "$T/sig/series.csv")
    if [ "$n1" -eq "$n2" ]; then ok "SIGUSR1: continued series complete ($n2 lines)"; else bad "SIGUSR1: $n2 lines, not $n1"; fi
    f1=$(tail -n 1 "$T/long/series.csv" | cut -d, -f3)
    f2=$(tail -n 1 "$T/sig/series.csv" | cut -d, -f3)
    if awk -v a="$f1" -v b="$f2" 'BEGIN { d = a - b; if (d < 0) d = -d; exit !(d <= 1e-6 * a) }'; then
      ok "SIGUSR1: final F/8pi $f2 vs uninterrupted $f1"
    else
      bad "SIGUSR1: final F/8pi $f2 vs uninterrupted $f1"
    fi
  else
    bad "restart after SIGUSR1 failed"
  fi
elif [ "$rc" -eq 0 ]; then
  ok "SIGUSR1: the run had finished before the signal (machine fast); not checked"
else
  bad "SIGUSR1 to mpirun: exit $rc"
  tail -n 5 "$T/sig.log" | sed 's/^/     /'
fi

# 5. a blow-up under mpirun (the later failure of test_watchdogs_cli.sh:
# V_r 0.6 within t = 1 at dt = 0.1), in the step right after a checkpoint
# (t = 1.7), where the owners are to be balanced again: every rank stops at
# the same step with the serial diagnosis, and rank 0 writes the last good
# state from the cells each rank recorded (docs/robustness.md): the
# datasets and attributes of the serial last_good.h5
FAIL=(--set cells.n=4 --set cells.eps=0.1 --set surface.level=1 --set surface.evolve=true
  --set surface.perturbation=0.05 --set surface.reduced_volume=0.6 --set surface.ramp_time=1
  --set time.dt=0.1 --set time.t_end=3 --set output.checkpoint_interval=1.7 --quiet)
s1=$("$M" run - "${FAIL[@]}" --out "$T/fail1" </dev/null 2>&1 | head -n 1)
s2=$("${MPI[@]}" -n 2 "$M" run - "${FAIL[@]}" --out "$T/fail2" </dev/null 2>&1 | grep -m1 '^morphosurf:')
if [ -n "$s1" ] && [ "$s1" = "$s2" ]; then ok "blow-up: the serial diagnosis ($(cut -c1-60 <<<"$s1")...)"; else bad "blow-up: '$s2' against '$s1'"; fi
if [ -s "$T/fail2/last_good.h5" ] && h5diff --exclude-path /config_ini "$T/fail1/last_good.h5" "$T/fail2/last_good.h5" >/dev/null 2>&1; then
  ok "blow-up: last_good.h5 equal to the serial one (h5diff)"
else
  bad "blow-up: last_good.h5 differs from the serial one or is missing"
fi
# the failed state's frame, from the owners' cells (ms_cells_gather_root)
if [ -s "$T/fail2/cells_failed.vtp" ] && cmp -s "$T/fail1/cells_failed.vtp" "$T/fail2/cells_failed.vtp"; then
  ok "blow-up: cells_failed.vtp equal to the serial one"
else
  bad "blow-up: cells_failed.vtp missing or not the serial one"
fi
# the same on 4 ranks, one of them without surface factors (helfrich.c,
# solves_none), through the halved surface steps before the blow-up
s4=$("${MPI[@]}" -n 4 "$M" run - "${FAIL[@]}" --out "$T/fail4" </dev/null 2>&1 | grep -m1 '^morphosurf:')
if [ -n "$s1" ] && [ "$s1" = "$s4" ] && h5diff --exclude-path /config_ini "$T/fail1/last_good.h5" "$T/fail4/last_good.h5" >/dev/null 2>&1 &&
  cmp -s "$T/fail1/cells_failed.vtp" "$T/fail4/cells_failed.vtp"; then
  ok "blow-up, P = 4: the serial diagnosis, last_good.h5 and cells_failed.vtp"
else
  bad "blow-up, P = 4: '$s4' against '$s1', or last_good.h5 or cells_failed.vtp differs"
fi

# 6. the halo (cells.c): 48 cells over 4 ranks, where a rank holds only
# some of them and receives the others whole when their supports come near
# its own.  The measured seconds of the cells are replaced by pseudo-random
# ones (MORPHOSURF_TEST_COSTS), so that the balance after each checkpoint
# and the moves change the owners a lot; a series row every step (the cell
# energies from the owners' parts): the serial results bitwise, every
# rank received cells, and some rank held fewer than all.  (Seed 3 catches
# interaction sums taken before the owners change: 4 comparisons fail.)
HALO=("$SRC/examples/coupled_n12.ini" --set cells.n=48 --set cells.eps=0.03 --set cells.resolution=4
  --set cells.placement=random --set surface.hold_time=0.02 --set time.t_end=0.06
  --set surface.ramp_time=0.06 --set output.frame_interval=0.02 --set output.checkpoint_interval=0.03
  --set output.series_interval=0 --set cells.migrate_gap=-1 --quiet)
"$M" run "${HALO[@]}" --out "$T/halo1" >/dev/null 2>&1 || bad "serial halo run failed"
if MORPHOSURF_TEST_COSTS=3 "${MPI[@]}" -x MORPHOSURF_TEST_COSTS -n 4 "$M" run "${HALO[@]}" --out "$T/halo3" >/dev/null 2>&1; then
  same "$T/halo1" "$T/halo3" "halo, P = 4"
  rec=$(sed -n 's/.*"cells_received": \([0-9]*\).*/\1/p' "$T/halo3/summary.json" | tr '\n' ' ')
  hmin=$(sed -n 's/.*"cells_held_min": \([0-9]*\).*/\1/p' "$T/halo3/summary.json" | sort -n | head -n 1)
  if [ -n "$rec" ] && ! grep -qw 0 <<<"$rec"; then ok "halo: cells received by each rank: $rec"; else bad "halo: cells received '$rec'"; fi
  if [ "${hmin:-48}" -lt 48 ]; then ok "halo: a rank held $hmin of 48 cells"; else bad "halo: every rank held every cell ('$hmin')"; fi
else
  bad "halo: mpirun -n 4 failed"
fi
# the same with the lists of touched fine vertices forced (cells.c,
# use_lists: the neighbours' vertex table and the lazy fine mesh, which at
# this size would sweep the whole mesh)
if MORPHOSURF_TEST_COSTS=3 MORPHOSURF_TEST_SPARSE=1 "${MPI[@]}" -x MORPHOSURF_TEST_COSTS -x MORPHOSURF_TEST_SPARSE \
  -n 4 "$M" run "${HALO[@]}" --out "$T/halo3s" >/dev/null 2>&1; then
  same "$T/halo1" "$T/halo3s" "halo, P = 4, vertex lists forced"
else
  bad "halo: mpirun -n 4 with MORPHOSURF_TEST_SPARSE failed"
fi
# the same with cells taken within the steps (MORPHOSURF_TEST_SHARE, as in
# 1d), where the taker's own interaction sums are incomplete at the cells it
# takes: solving with them instead of the owner's fails it (series.csv)
for np in 2 4; do
  if MORPHOSURF_TEST_SHARE=100 "${MPI[@]}" -x MORPHOSURF_TEST_SHARE -n $np "$M" run "${HALO[@]}" \
    --set cells.migrate_gap=1e9 --out "$T/halosh$np" >/dev/null 2>&1; then
    same "$T/halo1" "$T/halosh$np" "halo, P = $np, cells taken by other ranks"
    sh=$(sed -n 's/.*"cells_shared": \([0-9]*\).*/\1/p' "$T/halosh$np/summary.json" 2>/dev/null)
    if [ "${sh:-0}" -gt 0 ]; then ok "halo, P = $np: $sh cells solved by another rank than their owner"; else bad "halo, P = $np: no cell shared ('${sh}')"; fi
  else
    bad "halo: mpirun -n $np with MORPHOSURF_TEST_SHARE failed"
  fi
done
# stopped at the checkpoint of step 6 by P = 4 and continued by P = 3: each
# rank reads only its cells and their halo from the checkpoint (checkpoint.c,
# load_cells_dist), and the run ends in the serial state
MORPHOSURF_TEST_COSTS=3 "${MPI[@]}" -x MORPHOSURF_TEST_COSTS -n 4 "$M" run "${HALO[@]}" --set time.max_steps=6 --out "$T/halo4r" >/dev/null 2>&1
# (the continuation with the vertex lists forced, as above)
if MORPHOSURF_TEST_COSTS=4 MORPHOSURF_TEST_SPARSE=1 "${MPI[@]}" -x MORPHOSURF_TEST_COSTS \
  -x MORPHOSURF_TEST_SPARSE -n 3 "$M" run --restart "$T/halo4r" \
  --set time.max_steps=1000000 --quiet >/dev/null 2>&1; then
  same "$T/halo1" "$T/halo4r" "halo, P = 4 to step 6, then P = 3"
else
  bad "halo: the restart under mpirun -n 3 failed"
fi

# 7. more ranks than cells: 4 cells over 6 ranks, two of which own none
# (and hold none): the serial results bitwise
FEW=(--set cells.n=4 --set cells.eps=0.1 --set surface.level=1 --set surface.evolve=true
  --set surface.perturbation=0.05 --set surface.reduced_volume=0.9 --set surface.ramp_time=1
  --set time.dt=0.05 --set time.t_end=0.3 --set output.checkpoint_interval=0.1
  --set output.frame_interval=0.1 --set cells.migrate_gap=-1 --quiet)
"$M" run - "${FEW[@]}" --out "$T/few1" </dev/null >/dev/null 2>&1 || bad "serial run with 4 cells failed"
# (MORPHOSURF_TEST_COSTS=3 moves cells to ranks that never built them: a
# cell's initial area travels with it, or the area watchdog fails at step 3)
if MORPHOSURF_TEST_COSTS=3 "${MPI[@]}" -x MORPHOSURF_TEST_COSTS -n 6 "$M" run - "${FEW[@]}" --out "$T/few6" </dev/null >/dev/null 2>&1; then
  same "$T/few1" "$T/few6" "4 cells, P = 6"
else
  bad "4 cells under mpirun -n 6 failed"
fi

# 8. a full disk under the distributed checkpoint (checkpoint.c,
# write_parts): 4.5 MB hold the first frame and one checkpoint (2.2 MB),
# not a second beside it.  The run stops naming the file (exit 3, no rank
# left waiting), the checkpoint of t = 0.02 stays intact, and continued
# under mpirun on a real disk it ends as the serial run does, bitwise.
DISK=("$SRC/examples/cells_n12.ini" --set cells.eps=0.04 --set cells.resolution=4
  --set time.t_end=0.06 --set output.frame_interval=0 --set output.series_interval=0
  --set output.checkpoint_interval=0.02 --quiet)
if mkdir -p "$T/mnt" && mount -t tmpfs -o size=4500k tmpfs "$T/mnt" 2>/dev/null; then
  "$M" run "${DISK[@]}" --out "$T/disk1" >/dev/null 2>&1 || bad "serial run for the full disk failed"
  refused 3 "$T/mnt/full/checkpoint\.(h5\.tmp|parts/step[0-9.]*rank[0-9]\.h5)" "full disk, P = 2" \
    "${MPI[@]}" -n 2 "$M" run "${DISK[@]}" --out "$T/mnt/full"
  cp -r "$T/mnt/full" "$T/fullcopy"
  umount "$T/mnt"
  if "${MPI[@]}" -n 2 "$M" run --restart "$T/fullcopy" --quiet >/dev/null 2>&1; then
    same "$T/disk1" "$T/fullcopy" "full disk, continued under mpirun -n 2"
  else
    bad "full disk: the surviving checkpoint cannot be continued"
  fi
else
  echo "skip full disk: cannot mount a tmpfs here"
fi

# 8b. a full disk under a distributed frame (model.c, write_cells_shared):
# 3 MB hold two frames (1.3 MB each with the surface's) but not a third.
# The run stops naming the frame (exit 3, no rank left waiting), leaves no
# temporary file, and the frames before it are the serial run's.
FR=("$SRC/examples/cells_n12.ini" --set cells.eps=0.04 --set cells.resolution=4
  --set time.t_end=0.06 --set output.frame_interval=0.02 --set output.series_interval=0
  --set output.checkpoint_interval=0 --quiet)
if mkdir -p "$T/mnt2" && mount -t tmpfs -o size=3000k tmpfs "$T/mnt2" 2>/dev/null; then
  "$M" run "${FR[@]}" --out "$T/fr1" >/dev/null 2>&1 || bad "serial run for the full disk under a frame failed"
  refused 3 "$T/mnt2/fr/cells_000002\.vtp: write failed \(rank [0-9]\): .*(No space left|0\.[0-9] MB free)" \
    "full disk under a frame, P = 2" "${MPI[@]}" -n 2 "$M" run "${FR[@]}" --out "$T/mnt2/fr"
  left=$(ls "$T/mnt2/fr" | grep -c '\.tmp$')
  if [ "$left" -eq 0 ]; then ok "full disk under a frame: no temporary file left"; else bad "full disk under a frame: $left temporary files left"; fi
  if cmp -s "$T/fr1/cells_000000.vtp" "$T/mnt2/fr/cells_000000.vtp" &&
    cmp -s "$T/fr1/cells_000001.vtp" "$T/mnt2/fr/cells_000001.vtp"; then
    ok "full disk under a frame: the frames before it are the serial run's"
  else
    bad "full disk under a frame: the frames before it differ from the serial run's"
  fi
  umount "$T/mnt2"
else
  echo "skip full disk under a frame: cannot mount a tmpfs here"
fi

# 4. refusals: every rank exits with the same code, no hang
out=$("${MPI[@]}" -n 2 "$M" run "${COUPLED[@]}" --out "$T/serial" 2>&1)
rc=$?
if [ "$rc" -eq 2 ] && grep -q -- "--force" <<<"$out"; then
  ok "[2] existing results without --force: $(grep -m1 morphosurf <<<"$out" | cut -c1-120)"
else
  bad "existing results under mpirun: exit $rc"
fi
out=$("${MPI[@]}" -n 2 "$M" run "$SRC/examples/prolate.ini" --out "$T/surf" 2>&1)
rc=$?
if [ "$rc" -eq 2 ] && grep -q "serial" <<<"$out"; then
  ok "[2] surface-only run under mpirun refused"
else
  bad "surface-only run under mpirun: exit $rc"
fi

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
