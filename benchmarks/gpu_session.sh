#!/usr/bin/env bash
# GPU measurements of benchmarks/README.md in device-tool-sized stages, on a machine where
# mujoco, mujoco-mjx and warp-lang are importable (benchmarks/pack_warp.py prints the two
# calls that carry them; then PYTHONPATH=/tmp/site:$PWD). Results under $OUT.
#   bash benchmarks/gpu_session.sh throughput   # Warp up to the largest batch that runs, MJX, CPU peer
#   bash benchmarks/gpu_session.sh sweep21 N    # SPEC 5.2 + 5.3 (21 cells) at N ICs per cell on Warp
#   bash benchmarks/gpu_session.sh gradient     # forward-mode gradient cost (MJX)
# A stage cut by the call's limit resumes where it stopped (sweeps) when run again on the
# same warm machine.
set -uo pipefail
OUT=${OUT:-gpu_out}; mkdir -p "$OUT" runs
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/card.txt"
case "${1:-}" in
  throughput)
    python3 benchmarks/throughput.py --scenes posts --device-backends warp --steps 500 \
      --repeats 2 --batches 16384 65536 262144 --cpu-batches 1024 \
      --out "$OUT/throughput_posts_warp_large.json"
    python3 benchmarks/throughput.py --scenes posts --device-backends mjx --steps 500 \
      --repeats 2 --batches 16384 --cpu-batches --out "$OUT/throughput_posts_mjx.json" ;;
  sweep21)
    n_ic=${2:-1024}
    for file in posts_G_spacing posts_G_wavelength; do
      start=$(date +%s.%N)
      python3 -m mjx_sidewind.cli sweep "sweeps/$file.toml" --backend warp --n-ic "$n_ic" \
        --out "runs/e2e_$file" 2>&1 | tr '\r' '\n' | tail -3
      echo "$file $n_ic $start $(date +%s.%N)" >> "$OUT/sweep21_wall.txt"
      tar czf "$OUT/e2e_$file.tgz" "runs/e2e_$file"
    done ;;
  gradient)
    python3 benchmarks/gradient_cost.py --horizons 100 250 --n-ic 64 --repeats 3 \
      --out "$OUT/gradient_cost_gpu.json" ;;
  *) echo "usage: $0 throughput | sweep21 [N_IC] | gradient" >&2; exit 2 ;;
esac
