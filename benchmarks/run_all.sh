#!/usr/bin/env bash
# Every benchmark of BENCHMARKS.md in one go; results as JSON lines under DIR.
#   benchmarks/run_all.sh DIR [STEP ...]     (steps: light shadow skin glass trade batch target floor outputs
#                                             write cpu profile cross peer peerplot demo
#                                             compute post types tree)
# RAWK_COMMIT names the commit measured where .git is not the tree's own.
# RAWK_STEP_TIMEOUT (seconds, default 900) bounds each step, so one slow step cannot
# cost the others their results.
# RAWK_BASE_TREE (a checkout's rawk/ and glsl/, for `tree`) is the tree whose per-stage times
# the working tree's are held to.
set -uo pipefail
out=${1:?usage: benchmarks/run_all.sh DIR [STEP ...]}
shift
steps=${*:-light shadow skin glass trade batch target floor outputs write cpu profile cross peer peerplot demo compute post types}
mkdir -p "$out"
here=$(cd "$(dirname "$0")" && pwd)
export PYTHONUNBUFFERED=1
t=${RAWK_STEP_TIMEOUT:-900}
want() { [[ " $steps " == *" $1 "* ]]; }
python3 - <<'PY' | tee "$out/machine.json"
import json, datetime, subprocess, rawk
with rawk.Renderer(1, 1) as r:
    info = {k: r.ctx.info[k] for k in ("GL_VENDOR", "GL_RENDERER", "GL_VERSION")}
info["date"] = datetime.date.today().isoformat()
info["commit"] = __import__("os").environ.get("RAWK_COMMIT") or subprocess.run(
    ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
smi = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version", "--format=csv,noheader"],
                     capture_output=True, text=True) if __import__("shutil").which("nvidia-smi") else None
if smi is not None and smi.returncode == 0:
    info["nvidia_smi"] = smi.stdout.strip()
print(json.dumps(info))
PY
if want light; then
  timeout "$t" python3 "$here/light_pass.py" --frames 20 --lights 400 1000 | tee "$out/light_pass.jsonl"
  timeout "$t" python3 "$here/light_pass.py" --frames 10 --lights 1000 --width 1920 --height 1080 | tee -a "$out/light_pass.jsonl"
fi
want shadow && timeout "$t" python3 "$here/shadow_paths.py" --frames 8 | tee "$out/shadow_paths.jsonl"
want skin && timeout "$t" python3 "$here/skin_post.py" --width 1920 --height 1080 --frames 15 | tee "$out/skin_post.jsonl"
want glass && timeout "$t" python3 "$here/glass.py" --width 1280 --height 720 --frames 10 | tee "$out/glass.jsonl"
want trade && timeout "$t" python3 "$here/trade.py" --width 320 --height 180 | tee "$out/trade.jsonl"
# Ray's actors only where Ray is installed (it is optional).
modes=render,submit,batch1,batch2; python3 -c "import ray" 2>/dev/null && modes=$modes,ray
want batch && timeout "$t" python3 "$here/batch_throughput.py" --modes "$modes" | tee "$out/batch_throughput.jsonl"
if want target; then
  timeout "$t" python3 "$here/demo_target.py" --set shadow.cache_mb=256 | tee "$out/demo_target.jsonl"
  timeout "$t" python3 "$here/demo_target.py" --set shadow.cache_mb=256 --sun --spots 8 | tee -a "$out/demo_target.jsonl"
fi
want floor && timeout "$t" python3 "$here/fill_floor.py" --width 1920 --height 1080 --lights 1024 | tee "$out/fill_floor.jsonl"
want write && timeout "$t" python3 "$here/write_rate.py" | tee "$out/write_rate.jsonl"
want cpu && timeout "$t" python3 "$here/cpu_cost.py" | tee "$out/cpu_cost.jsonl"
want outputs && timeout "$t" python3 "$here/output_cost.py" | tee "$out/output_cost.jsonl"
want profile && timeout "$t" python3 "$here/frame_profile.py" --frames 30 | tee "$out/frame_profile.txt"
want cross && timeout "$t" python3 "$here/crossover.py" --plot "$out/crossover.png" | tee "$out/crossover.jsonl"
want peer && timeout "$t" python3 "$here/peer.py" --frames 10 --shadows | tee "$out/peer.txt"
want peerplot && timeout "$t" python3 "$here/peer.py" --frames 10 --forward --no-throughput \
  --plot "$out/peer.png" | tee "$out/peer_forward.txt"
want compute && timeout "$t" python3 "$here/compute_lights.py" --json "$out/compute_lights.jsonl" | tee "$out/compute_lights.txt"
want post && timeout "$t" python3 "$here/compute_post.py" | tee "$out/compute_post.txt"
want types && timeout "$t" python3 "$here/light_types.py" --width 1920 --height 1080 --frames 10 | tee "$out/light_types.jsonl"
want tree && timeout "$t" python3 "$here/tree_times.py" "${RAWK_BASE_TREE:?tree needs RAWK_BASE_TREE}" \
  "$here/.." --size 1920x1080 | tee "$out/tree_times.txt"
want demo && timeout "$t" python3 -m rawk render -o "$out/demo.png" --width 1280 --height 720 --stats | tee "$out/demo_stats.json"
exit 0
