#!/usr/bin/env bash
# The GPU path in one prepared script (issue 26 item 4), for a session that is lent a device:
# the paper-size generator's sampling eager, compiled, and compiled with CUDA graphs
# (benchmarks/generation.py), the engines side by side (issue 40: inductor, and ONNX Runtime's
# CUDA provider where onnxruntime-gpu is installed; OpenVINO is left out, its GPU plugin is for
# Intel GPUs, not CUDA), then a few hundred training steps of experiment=paper on the GPU
# (one job: CIIL session adaptation, the synthetic method with ChatEMG, LDA), and ONE JSON line
# on stdout with all of it, the machine (CPU, cores, load, GPU) included. Each part's own
# output goes to $OUT (or a temporary folder) so the line stays one line. On a machine
# without CUDA it prints {"cuda": false} and exits 0: nothing in the project depends on a GPU
# being present.
#
#   bash benchmarks/gpu_check.sh            # from the repository root, the venv's python
#   PYTHON=python3 STEPS=300 bash benchmarks/gpu_check.sh
set -euo pipefail

PYTHON=${PYTHON:-.venv/bin/python}
BENCH=${BENCH:-.venv/bin/chatemg-bench}
STEPS=${STEPS:-300}  # generator training steps of the paper job
LOGS=${OUT:-$(mktemp -d)}

if ! "$PYTHON" -c 'import sys, torch; sys.exit(0 if torch.cuda.is_available() else 1)'; then
  echo '{"cuda": false}'
  exit 0
fi

# generation.py's JSON object is its last line; each run's whole output is kept in $LOGS.
generation() {  # <name> <extra args...>
  local name=$1
  shift
  "$PYTHON" benchmarks/generation.py --device cuda --model chatemg_paper --json "$@" \
    > "$LOGS/generation_$name.txt" 2>&1
}
generation eager --compile off --engines
generation compiled --compile inductor --engines
TORCHINDUCTOR_CUDAGRAPHS=1 generation cuda_graphs --compile inductor --engines
engines=(off inductor)
if "$PYTHON" -c 'import sys, onnxruntime as o; sys.exit("CUDAExecutionProvider" not in
o.get_available_providers())' 2>/dev/null; then
  engines+=(onnxruntime)
fi
generation engines --compile off --engines "${engines[@]}"

# A few hundred steps of the paper experiment's generator on the GPU, one job, its own store
# and MLflow database under $LOGS (nothing of the user's is touched), timed end to end.
start=$(date +%s)
CHATEMG_STORE="$LOGS/store" "$BENCH" experiment=paper trainer=gpu hydra.mode=RUN \
  scenario=session +cell=synthetic_chatemg classifier=lda \
  generator.train.max_steps="$STEPS" generator.train.warmup_steps=$((STEPS / 10)) \
  generator.train.val_every_steps=100 n_synthetic=100 \
  tracking.uri="sqlite:///$LOGS/mlflow.db" hydra.run.dir="$LOGS/hydra" \
  > "$LOGS/paper.txt" 2>&1 && paper_rc=0 || paper_rc=$?
paper_seconds=$(( $(date +%s) - start ))

"$PYTHON" - "$LOGS" "$paper_rc" "$paper_seconds" "$STEPS" <<'EOF'
import json
import sys
from pathlib import Path

logs, rc, seconds, steps = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
keep = ("windows_per_s", "efficiency", "speedup", "max_abs_logit_diff", "samples_identical",
        "compile_seconds", "warm_seconds", "compile")
line = {"cuda": True}
for name in ("eager", "compiled", "cuda_graphs"):
    text = (logs / f"generation_{name}.txt").read_text().strip().splitlines()
    result = json.loads(text[-1])
    line[name] = {key: result.get(key) for key in keep if key in result}
text = (logs / "generation_engines.txt").read_text().strip().splitlines()
engines = json.loads(text[-1])
line["engines"] = engines["engines"]  # per engine, beside the eager step's above
line["machine"] = engines["machine"]  # CPU model, cores, load, python, torch
import torch  # noqa: E402

line["gpu"] = torch.cuda.get_device_name(0)
line["paper_job"] = {"rc": rc, "seconds": seconds, "generator_steps": steps}
line["logs"] = str(logs)
print(json.dumps(line))
EOF
