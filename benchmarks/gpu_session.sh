#!/usr/bin/env bash
# One device-tool call: posts-scene throughput (MJX vs CPU MuJoCo on the same machine) and
# the SPEC §5.2 post-row sweep on the GPU. Results under $OUT (or ./gpu_out).
# Usage on the device machine, after installing the carried wheels:
#   bash benchmarks/gpu_session.sh N_IC
set -uo pipefail
OUT=${OUT:-gpu_out}; mkdir -p "$OUT"
N_IC=${1:-64}
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/card.txt"
timeout 240 python3 benchmarks/throughput.py --scenes posts --batches 4096 16384 --steps 1000 \
  --repeats 2 --cpu-batches 256 --out "$OUT/throughput_posts.json" 2>&1 | grep -v warp
start=$(date +%s.%N)
timeout 300 python3 -m mjx_sidewind.cli sweep sweeps/posts_G_spacing.toml --out "$OUT/sweep" --n-ic "$N_IC" --batch-size $((15 * N_IC)) \
  --quiet 2>&1 | grep -v warp
end=$(date +%s.%N)
python3 - "$start" "$end" "$N_IC" "$OUT" <<'PY'
import json, sys
start, end, n_ic, out = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
episodes = 15 * n_ic
json.dump({"sweep": "sweeps/posts_G_spacing.toml", "n_ic_per_cell": n_ic, "episodes": episodes,
           "wall_s_including_compile": end - start, "episodes_per_s": episodes / (end - start)},
          open(f"{out}/sweep_timing.json", "w"), indent=2)
print(f"sweep: {episodes} episodes in {end - start:.1f} s ({episodes / (end - start):.2f}/s)")
PY
