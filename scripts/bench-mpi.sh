#!/usr/bin/env bash
# `ndfi bake` under MPI against one process, in one run on this machine
# (BENCHMARKS.md, "Baking across processes"): the slab of each size N, at the
# bake defaults (W 256, V 8, B 8, S 4, sparse), as
#   1 process × 1 thread, 1 process × 2 threads,
#   2 ranks × 1 thread --split views, 2 ranks × 1 thread --split data,
# interleaved REPS times. Prints wall time (median, min–max), peak RSS (one
# process: GNU time; ranks: what rank 0 reports, rank by rank), bytes sent a
# view, and checks that every file equals the one-process file.
#
# Usage: scripts/bench-mpi.sh [N ...]      (default: 1000000 48000000)
# Needs: cargo build --release -p ndfi-cli --features mpi; mpirun; /usr/bin/time.
set -euo pipefail
cd "$(dirname "$0")/.."
ndfi=${NDFI:-target/release/ndfi}
dir=${NDFI_BENCH_DIR:-target/bench-mpi}
reps=${REPS:-3}
mpirun=(mpirun --oversubscribe --allow-run-as-root -n 2 -x RAYON_NUM_THREADS=1)
mkdir -p "$dir"
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(1000000 48000000)

median() { sort -g | awk '{a[NR]=$1} END {m=(NR%2)?a[(NR+1)/2]:(a[NR/2]+a[NR/2+1])/2; printf "%.2f (%.2f–%.2f)", m, a[1], a[NR]}'; }

echo "# $(date -u '+%F %H:%M UTC'), git $(git rev-parse --short HEAD), $(nproc) cores, load $(cut -d' ' -f1 /proc/loadavg)"
echo "# $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'); $(mpirun --version | head -1)"
for n in "${sizes[@]}"; do
  data="$dir/slab_$n.mmpld"
  [ -f "$data" ] || "$ndfi" gen slab --n "$n" -o "$data" >/dev/null 2>&1
  declare -A times=() rss=() note=()
  for rep in $(seq "$reps"); do
    for mode in t1 t2 views data; do
      out="$dir/$mode.ndf"
      log="$dir/$mode.log"
      rm -f "$out"
      case $mode in
        t1) RAYON_NUM_THREADS=1 /usr/bin/time -o "$dir/time" -f "%e %M" "$ndfi" bake "$data" -o "$out" >"$log" 2>&1 ;;
        t2) RAYON_NUM_THREADS=2 /usr/bin/time -o "$dir/time" -f "%e %M" "$ndfi" bake "$data" -o "$out" >"$log" 2>&1 ;;
        *) /usr/bin/time -o "$dir/time" -f "%e %M" "${mpirun[@]}" "$ndfi" bake "$data" -o "$out" --split "$mode" >"$log" 2>&1 ;;
      esac
      read -r secs kib < "$dir/time"
      times[$mode]+="$secs"$'\n'
      case $mode in
        t1|t2) rss[$mode]="$((kib / 1024)) MiB" ;;
        *) rss[$mode]="$(grep -o 'peak RSS per rank [0-9 /]* MiB' "$log" | sed 's/peak RSS per rank //')"
           note[$mode]="$(grep -o '[0-9.]* MiB a view' "$log")" ;;
      esac
      [ "$mode" = t1 ] || cmp -s "$dir/t1.ndf" "$out" || { echo "$mode: NOT the one-process file"; exit 1; }
    done
  done
  echo
  echo "slab, $n particles ($(du -m "$data" | cut -f1) MiB), W 256 V 8 B 8 S 4, $reps runs each, every file cmp-equal to the one-process file"
  echo "| run | wall s, median (min–max) | peak RSS | sent a view |"
  echo "| --- | --: | --: | --: |"
  for mode in t1 t2 views data; do
    label=$(case $mode in t1) echo "1 process × 1 thread";; t2) echo "1 process × 2 threads";; views) echo "2 ranks × 1 thread, --split views";; data) echo "2 ranks × 1 thread, --split data";; esac)
    echo "| $label | $(printf '%s' "${times[$mode]}" | median) | ${rss[$mode]} | ${note[$mode]:-—} |"
  done
  unset times rss note
done
