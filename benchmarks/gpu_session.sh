#!/usr/bin/env bash
# GPU measurements of benchmarks/README.md in stages sized for one command each, on a machine where
# mujoco, mujoco-mjx and warp-lang are importable (benchmarks/pack_warp.py prints the two
# calls that carry them; then PYTHONPATH=/tmp/site:$PWD). Results under $OUT.
#   bash benchmarks/gpu_session.sh throughput   # Warp up to the largest batch that runs, CPU peer
#   bash benchmarks/gpu_session.sh sweep21 N [FILE...]  # model §5.2 + §5.3 (21 cells; or the
#                                               # sweeps/FILE.toml named) at N ICs per cell on Warp
#   bash benchmarks/gpu_session.sh gradient     # forward-mode gradient cost (MJX)
#   bash benchmarks/gpu_session.sh startup OLD  # time to a sweep's first batch, this
#                                               # package against the one under OLD
#   bash benchmarks/gpu_session.sh calibrate [ARGS]  # mjx-sidewind calibrate on Warp; the
#                                               # result also in /tmp/calibration.json
#   bash benchmarks/gpu_session.sh predict N    # model §5.2 + §5.3 at N ICs per cell on Warp,
#                                               # default (calibrated) profile, with figures
#   bash benchmarks/gpu_session.sh vertical N   # sweeps/vertical_flat + vertical_posts at N
#                                               # ICs per cell on Warp, with the report
#   bash benchmarks/gpu_session.sh protocol N [ARGS]  # model §5.2 + §5.3 at N ICs per cell on
#                                               # Warp in one process (`sweep A B`), decided
#                                               # episodes stopped, ARGS e.g. --dt 0.003
#   bash benchmarks/gpu_session.sh agreement BACKEND N [ARGS]  # model §5.2 + §5.3 at N ICs
#                                               # per cell on BACKEND (`sweep A B`, decided
#                                               # episodes stopped; ARGS e.g. --dt 0.003), then
#                                               # `crosscheck --samples 384` on CPU MuJoCo:
#                                               # $OUT/crosscheck_protocol_<card>_<backend>_*_<file>.json
#   bash benchmarks/gpu_session.sh ensemble     # the ensemble design (sweeps/ensemble/) on Warp,
#                                               # flat ground then the post row, into
#                                               # $OUT/ensemble_*; resumes from ENSEMBLE_FROM/
#   bash benchmarks/gpu_session.sh lane         # the GPU test lane (pytest -m gpu)
#   bash benchmarks/gpu_session.sh terrain N    # sweeps/terrain/field (Warp) + rough
#                                               # (MJX: no per-episode hfield on Warp) at N
#                                               # episodes per cell, and terrain throughput
# Sweep directories and Warp's kernel cache live under /tmp, which the device keeps
# between calls while the machine stays warm (the checkout's untracked folders it does
# not): a stage cut by the call's limit resumes where it stopped when run again.
set -uo pipefail
OUT=${OUT:-gpu_out}; RUNS=${RUNS:-/tmp/runs}; mkdir -p "$OUT" "$RUNS"

# sweep_on_warp FILE N_IC NAME WALL: sweeps/FILE.toml at N_IC ICs per cell on Warp into
# $RUNS/NAME (resuming it), its start and end times appended to $OUT/WALL.
sweep_on_warp() {
  local start; start=$(date +%s.%N)
  python3 -m mjx_sidewind.cli sweep "sweeps/$1.toml" --backend warp --n-ic "$2" \
    --out "$RUNS/$3" 2>&1 | tr '\r' '\n' | grep -v '^$' | tail -4
  echo "$1 $2 $start $(date +%s.%N)" >> "$OUT/$4"
}
# terrain_sweep_on BACKEND FILE N_IC NAME WALL: sweep_on_warp's pattern on BACKEND, for a
# terrain family's sweep file, and its figures.
terrain_sweep_on() {
  local start; start=$(date +%s.%N)
  python3 -m mjx_sidewind.cli sweep "sweeps/$2.toml" --backend "$1" --n-ic "$3" \
    --out "$RUNS/$4" --quiet 2>&1 | tail -8
  echo "$2 $3 $start $(date +%s.%N)" >> "$OUT/$5"
  python3 -m mjx_sidewind.cli plot "$RUNS/$4" > /dev/null
}
export PYTHONUNBUFFERED=1 WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warp_cache}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/card.txt"
case "${1:-}" in
  ensemble)
    for part in flat posts; do
      [ -d "${ENSEMBLE_FROM:-none}/ensemble_$part" ] && cp -r "$ENSEMBLE_FROM/ensemble_$part" "$OUT/"
      start=$(date +%s.%N)
      python3 -m mjx_sidewind.cli sweep "sweeps/ensemble/design_$part.toml" --backend warp \
        --batch-size 4096 --out "$OUT/ensemble_$part" 2>&1 | tr '\r' '\n' | grep -v '^$' | tail -6
      echo "design_$part $start $(date +%s.%N)" >> "$OUT/ensemble_wall.txt"
    done ;;
  throughput)
    python3 benchmarks/throughput.py --scenes posts --device-backends warp --steps 500 \
      --repeats 1 --batches 16384 65536 262144 524288 --cpu-batches 1024 \
      --out "$OUT/throughput_posts_warp_large.json" ;;
  sweep21)
    n_ic=${2:-1024}; shift $(( $# < 2 ? $# : 2 ))
    for file in ${@:-posts_G_spacing posts_G_wavelength}; do
      sweep_on_warp "$file" "$n_ic" "e2e_$file" sweep21_wall.txt
      tar czf "$OUT/e2e_$file.tgz" -C "$RUNS" "e2e_$file"
    done ;;
  gradient)
    python3 benchmarks/gradient_cost.py --horizons 100 250 --n-ic 64 --repeats 3 \
      --out "$OUT/gradient_cost_gpu.json" ;;
  startup)
    for file in posts_G_spacing posts_G_wavelength; do
      python3 benchmarks/startup.py "sweeps/$file.toml" --n-ic 1024 --backend mjx \
        --label current --out "$OUT/startup.json"
      PYTHONPATH="${2:?usage: startup OLD_PACKAGE_PARENT}:${PYTHONPATH:-}" \
        python3 benchmarks/startup.py "sweeps/$file.toml" --n-ic 1024 --backend mjx \
        --label "$2" --out "$OUT/startup.json"
    done ;;
  calibrate)
    shift
    python3 -m mjx_sidewind.cli calibrate --backend warp --out "$OUT/calibration.json" \
      --checkpoint /tmp/calibration_design.json \
      --figure "$OUT/calibration.png" "$@" 2>&1 | tee "$OUT/calibration.log"
    cp "$OUT/calibration.json" /tmp/calibration.json ;;
  predict)
    n_ic=${2:-256}
    for file in posts_G_spacing posts_G_wavelength; do
      sweep_on_warp "$file" "$n_ic" "predict_$file" predict_wall.txt
      python3 -m mjx_sidewind.cli plot "$RUNS/predict_$file" > /dev/null
      tar czf "$OUT/predict_$file.tgz" -C "$RUNS" "predict_$file"
    done ;;
  vertical)
    n_ic=${2:-256}
    for file in vertical_flat vertical_posts; do
      sweep_on_warp "$file" "$n_ic" "$file" vertical_wall.txt
      tar czf "$OUT/$file.tgz" -C "$RUNS" "$file"
    done
    python3 benchmarks/vertical_report.py "$RUNS/vertical_flat" "$RUNS/vertical_posts" \
      --out "$OUT/vertical.json" --figure "$OUT/vertical_pareto.png" | tee "$OUT/vertical.md" ;;
  protocol)
    n_ic=${2:-1024}; shift $(( $# < 2 ? $# : 2 ))
    start=$(date +%s.%N)
    python3 -m mjx_sidewind.cli sweep sweeps/posts_G_spacing.toml sweeps/posts_G_wavelength.toml \
      --backend warp --n-ic "$n_ic" --out "$RUNS/protocol" "$@" 2>&1 | tr '\r' '\n' \
      | grep -v '^$' | tail -6
    echo "protocol $n_ic $* $start $(date +%s.%N)" | tee -a "$OUT/protocol_wall.txt"
    tar czf "$OUT/protocol.tgz" -C "$RUNS" protocol ;;
  agreement)
    backend=${2:?usage: agreement BACKEND N [ARGS]}; n_ic=${3:-1024}
    shift $(( $# < 3 ? $# : 3 ))
    card=$(nvidia-smi --query-gpu=name --format=csv,noheader | head -1 | awk '{print $2}')
    tag="${card}_${backend}_default$(echo "$*" | tr -d ' -' | sed 's/^./_&/')"
    start=$(date +%s.%N)
    python3 -m mjx_sidewind.cli sweep sweeps/posts_G_spacing.toml sweeps/posts_G_wavelength.toml \
      --backend "$backend" --n-ic "$n_ic" --out "$RUNS/agreement_$tag" --quiet "$@" 2>&1 | tail -4
    echo "sweep $backend $n_ic $* $start $(date +%s.%N)" | tee -a "$OUT/agreement_wall.txt"
    for name in posts_G_spacing posts_G_wavelength; do  # `sweep A B` writes DIR/<name> each
      dir="$RUNS/agreement_$tag/$name"
      python3 - "$dir" <<'PY' | tee "$OUT/unstable_${tag}_$name.txt"
import sys, xarray as xr
ds = xr.open_dataset(sys.argv[1] + "/results.nc")
print("episodes", int(ds["success"].size), "unstable", int(ds["unstable"].sum()),
      "success", int(ds["success"].sum()), "device", ds.attrs.get("device"))
PY
      python3 -m mjx_sidewind.cli crosscheck "$dir" --samples 384 --quiet | head -30
      cp "$dir/crosscheck.json" "$OUT/crosscheck_protocol_${tag}_$name.json"
      cp "$dir/results.nc" "$OUT/results_protocol_${tag}_$name.nc"
    done
    echo "crosscheck $start $(date +%s.%N)" >> "$OUT/agreement_wall.txt" ;;
  lane)
    python3 -m pytest -m gpu tests/test_gpu.py -v -rA -p no:cacheprovider 2>&1 \
      | tee "$OUT/gpu_lane.txt" | tail -60 ;;
  terrain)
    n_ic=${2:-256}
    terrain_sweep_on warp terrain/field "$n_ic" terrain_field terrain_wall.txt
    terrain_sweep_on mjx terrain/rough "$n_ic" terrain_rough terrain_wall.txt
    for name in terrain_field terrain_rough; do
      tar czf "$OUT/$name.tgz" --exclude batches -C "$RUNS" "$name"
    done
    python3 benchmarks/terrain_throughput.py --backends mjx warp --batch 4096 --repeats 1 \
      --out "$OUT/terrain_throughput_gpu.json" ;;
  *) echo "usage: $0 throughput | sweep21 [N_IC] | gradient | startup OLD | calibrate | predict N" \
          "| vertical N | terrain N | protocol N [ARGS] | agreement BACKEND N [ARGS] | lane" >&2
     exit 2 ;;
esac
