#!/usr/bin/env bash
# Build the environment if needed, then run the main job on the bundled paired Can sample:
# RoboMimic HDF5 -> LeRobotDataset (outputs/can_sample) -> forks, curated dataset and report
# (outputs/can_sample_curated, report in outputs/can_sample_curated/report). Offline.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1
sample=$(.venv/bin/python -c "import lerobot_fork.data as d; print(d.CAN_PAIRED_SAMPLE)")
.venv/bin/lerobot-fork convert robomimic --hdf5 "$sample" --repo-id local/can_sample --root outputs/can_sample --overwrite
.venv/bin/lerobot-fork curate --repo-id local/can_sample --root outputs/can_sample \
  --output-repo-id local/can_sample_curated --output-root outputs/can_sample_curated --overwrite "$@"
echo "report: outputs/can_sample_curated/report (summary.md, fork_time_hist.png, score_curves.png)"
