#!/usr/bin/env bash
# Fork accuracy of the default detector (auto) beside action_cusum_can, action_onset_can and paper on the
# development and test files of issue 13: generates and converts each file when it is missing (outputs/, about
# 2-5 min per 100 pairs on 2 cores), runs evaluate-forks into docs/results/acc_auto_<file>/ (tables, plot,
# record.json with the code revision), then rebuilds docs/results/acc_auto.md.
#   bash scripts/fork_accuracy_auto.sh            # every file
#   bash scripts/fork_accuracy_auto.sh rendered   # only the rendered pairs (state, latents, hybrid), then the tables
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 MUJOCO_GL=egl PYOPENGL_PLATFORM=egl
LF=.venv/bin/lerobot-fork
SCRIPTED=toss,drop,wrong_bin,miss
OPERATOR=toss,knock,dropback,hesitate
run() {  # name family seed modes
  local name=$1 family=$2 seed=$3 modes=$4 hdf5=outputs/gen/$1.hdf5 ds=outputs/ds/$1
  if [ ! -d "$ds" ] && [ ! -f "$hdf5" ]; then  # a dataset at hand (e.g. unpacked from a committed tar) is kept
    $LF generate can-paired --family "$family" --pairs 100 --seed "$seed" --failure-modes "$modes" \
      --out "$hdf5" --workers 2 > "outputs/gen/$name.json"
  fi
  [ -d "$ds" ] || $LF convert robomimic --hdf5 "$hdf5" --repo-id "local/$name" --root "$ds" > /dev/null
  $LF evaluate-forks --repo-id "local/$name" --root "$ds" --presets auto action_cusum_can action_onset_can paper \
    --align time dtw --out "docs/results/acc_auto_$name" > /dev/null
  echo "done $name"
}
robomimic_obs() {  # name: its states replayed by robomimic's dataset_states_to_obs.py (3-4 min per 100 pairs)
  local src=outputs/gen/$1.hdf5 out=outputs/gen/$1_robomimic_obs.hdf5 ds=outputs/ds/$1_robomimic_obs
  if [ ! -d "$ds" ]; then
    if [ ! -f "$out" ]; then
      if [ ! -f "$src" ]; then
        echo "$ds is missing and so is $src, whose states it replays (unpack the committed dataset, see above)" >&2
        exit 1
      fi
      .venv/bin/python -m robomimic.scripts.dataset_states_to_obs --dataset "$src" --output_name "$(basename "$out")" \
        --done_mode 2 --copy_rewards --copy_dones > /dev/null 2>&1
      .venv/bin/python scripts/copy_fork_labels.py "$src" "$out"
    fi
    $LF convert robomimic --hdf5 "$out" --repo-id "local/$1_robomimic_obs" --root "$ds" > /dev/null
  fi
  $LF evaluate-forks --repo-id "local/$1_robomimic_obs" --root "$ds" --presets auto action_cusum_can action_onset_can \
    paper --align time dtw --out "docs/results/acc_auto_$1_robomimic_obs" > /dev/null
  echo "done $1 robomimic obs"
}
mkdir -p outputs/gen outputs/ds
only=${1:-all}
if [ "$only" = all ]; then
run scripted_mixed_s0 scripted 0 $SCRIPTED   # development
run scripted_toss_s1 scripted 1 toss         # development
# development since session 19 (seeds 0 and 1 are saturated); the file it read is committed, since another
# machine's generate gives one that differs in the last digits: tar -xJf scripts/dev/data/scripted_mixed_s7.tar.xz -C outputs/ds
run scripted_mixed_s7 scripted 7 $SCRIPTED   # development
# development since session 20: the same pairs with observations from robomimic's dataset_states_to_obs.py (below);
# s7's is committed (tar -xJf scripts/dev/data/scripted_mixed_s7_robomimic_obs.tar.xz -C outputs/ds), s0's is made
# from this machine's s0
robomimic_obs scripted_mixed_s0
robomimic_obs scripted_mixed_s7
# development since session 21 (new seeds, 100 mixed pairs each); the files it read are committed:
# for s in 8 9; do tar -xJf scripts/dev/data/scripted_mixed_s$s.tar.xz -C outputs/ds; done
run scripted_mixed_s8 scripted 8 $SCRIPTED   # development
run scripted_mixed_s9 scripted 9 $SCRIPTED   # development
run scripted_mixed_s2 scripted 2 $SCRIPTED   # test
run scripted_mixed_s3 scripted 3 $SCRIPTED   # test
run operator_mixed_s23 operator 23 $OPERATOR # test (second demonstrator family)
# operator seed 20 was made by the first operator version (its style ranges are in the file's generator
# settings); this revision cannot make it again, so it is evaluated only where that file is at hand.
if [ -d outputs/ds/operator_mixed_s20 ]; then
  $LF evaluate-forks --repo-id local/operator_mixed_s20 --root outputs/ds/operator_mixed_s20 \
    --presets auto action_cusum_can action_onset_can paper --align time dtw \
    --out docs/results/acc_auto_operator_mixed_s20 > /dev/null
fi
fi
# rendered pairs (40, seed 4, agentview + eye-in-hand 84x84; ~10-20 min to render here): auto on state and on
# frozen-encoder latents (random_conv, 2 x 512-d), there also auto_latent (the default with --space latent)
img=scripted_img_s4
if [ ! -f outputs/gen/$img.hdf5 ]; then
  $LF generate can-paired --pairs 40 --seed 4 --failure-modes $SCRIPTED --images --out outputs/gen/$img.hdf5 \
    --workers 2 > outputs/gen/$img.json
fi
[ -d outputs/ds/$img ] || $LF convert robomimic --hdf5 outputs/gen/$img.hdf5 --repo-id local/$img --root outputs/ds/$img > /dev/null
$LF evaluate-forks --repo-id local/$img --root outputs/ds/$img --presets auto paper --align time dtw \
  --out docs/results/acc_auto_${img}_state > /dev/null
$LF evaluate-forks --repo-id local/$img --root outputs/ds/$img --presets auto_latent auto paper --align time dtw \
  --space latent --encoder random_conv --out docs/results/acc_auto_${img}_latent > /dev/null
# hybrid: the state block and the latent block (auto_latent is the default there too since session 24)
$LF evaluate-forks --repo-id local/$img --root outputs/ds/$img --presets auto_latent auto paper --align time dtw \
  --space hybrid --encoder random_conv --out docs/results/acc_auto_${img}_hybrid > /dev/null
echo "done $img"
if [ "$only" = all ]; then
# a file whose observations come out of robomimic's own dataset_states_to_obs.py (states replayed in robomimic's
# env wrapper; 100 new scripted pairs, seed 6), the labels copied over, then converted like any RoboMimic file
[ -f outputs/gen/scripted_mixed_s6.hdf5 ] || $LF generate can-paired --pairs 100 --seed 6 --failure-modes $SCRIPTED \
  --out outputs/gen/scripted_mixed_s6.hdf5 --workers 2 > outputs/gen/scripted_mixed_s6.json
robomimic_obs scripted_mixed_s6
# the same pairs with the generator's own observations (the control for the file above)
[ -d outputs/ds/scripted_mixed_s6 ] || $LF convert robomimic --hdf5 outputs/gen/scripted_mixed_s6.hdf5 --repo-id local/scripted_mixed_s6 \
  --root outputs/ds/scripted_mixed_s6 > /dev/null
$LF evaluate-forks --repo-id local/scripted_mixed_s6 --root outputs/ds/scripted_mixed_s6 --presets auto \
  action_cusum_can action_onset_can paper --align time dtw --out docs/results/acc_auto_scripted_mixed_s6 > /dev/null
echo "done s6"
fi
.venv/bin/python scripts/fork_accuracy_tables.py > /dev/null
echo "docs/results/acc_auto.md rebuilt"
