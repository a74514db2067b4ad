#!/usr/bin/env bash
# Every benchmark of BENCHMARKS.md in one go; results as JSON lines under DIR.
#   benchmarks/run_all.sh DIR
set -uo pipefail
out=${1:?usage: benchmarks/run_all.sh DIR}
mkdir -p "$out"
here=$(cd "$(dirname "$0")" && pwd)
export PYTHONUNBUFFERED=1
python3 - <<'PY' | tee "$out/machine.json"
import json, datetime, subprocess, rawk
with rawk.Renderer(1, 1) as r:
    info = {k: r.ctx.info[k] for k in ("GL_VENDOR", "GL_RENDERER", "GL_VERSION")}
info["date"] = datetime.date.today().isoformat()
info["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
print(json.dumps(info))
PY
python3 "$here/light_pass.py" --frames 20 --lights 400 1000 | tee "$out/light_pass.jsonl"
python3 "$here/light_pass.py" --frames 10 --lights 1000 --width 1920 --height 1080 | tee -a "$out/light_pass.jsonl"
python3 "$here/shadow_paths.py" --frames 8 | tee "$out/shadow_paths.jsonl"
python3 "$here/skin_post.py" --width 1920 --height 1080 --frames 15 | tee "$out/skin_post.jsonl"
python3 "$here/glass.py" --width 1280 --height 720 --frames 10 | tee "$out/glass.jsonl"
python3 -m rawk render -o "$out/demo.png" --width 1280 --height 720 --stats | tee "$out/demo_stats.json"
python3 "$here/trade.py" --width 320 --height 180 | tee "$out/trade.jsonl"
python3 "$here/peer.py" --frames 10 | tee "$out/peer.txt"
python3 "$here/batch_throughput.py" | tee "$out/batch_throughput.jsonl"
