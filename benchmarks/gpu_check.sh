#!/usr/bin/env bash
# The GPU path, checked once on a machine with a CUDA GPU (CI has none; issue 30):
#   1. the tests of tests/test_gpu.py (fit, predictions, online, ONNX export and model files
#      on cuda against the same weights on the CPU), none of them skipped for want of CUDA;
#   2. the fit benchmark on the GPU, which prints its table (fit seconds, seconds per epoch,
#      peak memory per size). Without ../shared/data/hapt/ it says so and measures nothing.
# Run from anywhere:  bash benchmarks/gpu_check.sh   (extra arguments go to bench_fit.py,
# e.g. --max-epochs 5 for a quick pass). Exits non-zero if a test failed.
set -uo pipefail
cd "$(dirname "$0")/.."

python - <<'EOF' || { echo "gpu_check: torch sees no CUDA GPU here: nothing to check."; exit 1; }
import sys
import torch

if not torch.cuda.is_available():
    sys.exit(1)
print(f"torch {torch.__version__}, CUDA {torch.version.cuda}, {torch.cuda.get_device_name(0)}")
EOF

python -m pytest -q -rs -p no:cacheprovider tests/test_gpu.py
tests=$?

python benchmarks/bench_fit.py --device cuda --sizes 10000,30000,100000,370000 --threads 4 "$@"
bench=$?

echo "gpu_check: tests exit ${tests}, benchmark exit ${bench}"
exit $(( tests != 0 || bench != 0 ))
