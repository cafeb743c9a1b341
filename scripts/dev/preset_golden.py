"""Write every preset's config hash and forks as a golden file, so a refactor of the detectors can show that no
preset's output moved: per preset and alignment, per pair tau_s, tau_f, keep_len, fallback, and a sha256 over
every signal array, on the bundled 12-pair sample and on planted pairs (core/synthetic.py, a few seeds and shapes).
tests/core/test_preset_golden.py compares today's detectors against it; the committed file was written by the
code of commit 6f8f1e5 (before the detectors were split into one module each), except the `auto` entries,
rewritten when auto learned to compare with the success between its frames (session 5) and again when its start
became the median of its first frames (session 20, `--only auto`: no fork moved, the signals did) and when it learned
that a failure can rejoin the successes (session 21: only the config hashes moved); `auto_latent`'s entries were
added when it was (session 24, `--only auto_latent`); both were rewritten when auto learned to date a fork back over
its rising flank (session 25, `--only auto` then `--only auto_latent`: on the sample 2 forks of auto's and 6 of
auto_latent's moved 1-4 frames earlier, on the planted pairs 3 of auto_latent's by 1-2), and auto_latent's once more
when its flank became 0.6 (against 0.75: on the sample 5 forks 1-19 frames earlier, on the planted pairs 9 by 1-4);
every other entry is still 6f8f1e5's:

    .venv/bin/python scripts/dev/preset_golden.py tests/core/data/preset_golden.json [--only auto]
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path

import numpy as np

from lerobot_fork.errors import ForkError

SIGNALS = ("jmap", "d_o", "d_a", "d_plus", "score_raw", "score", "candidates")
# configs off the presets that tests and curated datasets pin (preset, overrides), by a name
OVERRIDES = {
    "paper+chunk9": ("paper", {"chunk": 9}),
    "paper+chunk50_future12_min_prefix20": ("paper", {"chunk": 50, "future": 12, "min_prefix": 20}),
    "paper_dtw+slope2_radius10": ("paper_dtw", {"dtw_step": "slope2", "dtw_radius": 10}),
    "onset+time": ("onset", {"align": "time"}),
    "onset+obs_dims6": ("onset", {"obs_dims": (0, 1, 2, 3, 4, 5)}),
    "onset+run4_threshold2": ("onset", {"onset_run": 4, "onset_threshold": 2.0}),
    "onset+min_prefix20": ("onset", {"min_prefix": 20}),
    "action_onset+columns": ("action_onset", {"action_dims": (0, 1, 2), "discrete_action_dims": (3,)}),
    "action_onset+cusum": ("action_onset", {"action_dims": (0, 1, 2), "discrete_action_dims": (3,),
                                            "action_raw_scale": 2.5, "relative_dims": (4, 5),
                                            "onset_detector": "cusum", "obs_dims": (0, 1, 2)}),
    "action_onset+tolerance2": ("action_onset", {"action_tolerance": 2}),
    "action_onset_can+time": ("action_onset_can", {"align": "time"}),
    "action_cusum_can+plain": ("action_cusum_can", {"action_raw_scale": 0.0, "relative_dims": (),
                                                    "onset_detector": "run", "cusum_reference": 0.12,
                                                    "cusum_height": 1.6}),
    "auto+quantile0.9": ("auto", {"quantile": 0.9}),
}
PLANTED = [(seed, dim, adim) for seed in (0, 1, 2) for dim, adim in ((6, 3), (23, 7))]  # 23 / 7: the Can layout


def _alignments(config) -> tuple:
    """Every alignment the preset accepts: both for the miner's presets, its own for a fixed one (auto)."""
    try:
        config.replace(align="time")
    except (TypeError, ForkError):
        return (config.align,)
    return ("time", "dtw")


def _forks(batch) -> dict:
    """Per pair the fork scalars; one sha256 over every pair's signal arrays, in pair order."""
    digest = hashlib.sha256()
    for fork in batch:
        for name in SIGNALS:
            digest.update(np.ascontiguousarray(getattr(fork, name)).tobytes())
    return {"pair_ids": [int(p) for p in batch.pair_ids], "tau_s": batch.tau_s.tolist(), "tau_f": batch.tau_f.tolist(),
            "keep_len": batch.keep_len.tolist(), "fallback": batch.fallback.tolist(),
            "signals_sha256": digest.hexdigest()}


def _fits(config, dim, adim) -> bool:
    """False where a preset names columns (the _can presets' fixed indices) beyond the data's."""
    obs = [*(getattr(config, "obs_dims", None) or ()), *getattr(config, "relative_dims", ())]
    act = [*(getattr(config, "action_dims", None) or ()), *getattr(config, "discrete_action_dims", ())]
    return max(obs, default=-1) < dim and max(act, default=-1) < adim


def sample_inputs() -> dict:
    """The bundled sample as the curation reads it: pairs, ids, the success episodes and the action roles."""
    from lerobot_fork.curation.observations import mining_arrays
    from lerobot_fork.curation.pairs import pair_episodes
    from lerobot_fork.curation.roles import column_roles
    from lerobot_fork.data import CAN_PAIRED_SAMPLE
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic
    from lerobot_fork.datasets.sidecar import read_sidecar
    from lerobot_fork.latent.observation_space import open_dataset

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "sample"
        convert_robomimic(CAN_PAIRED_SAMPLE, "local/can_sample", root)
        ds, sidecar = open_dataset(root, "local/can_sample"), read_sidecar(root)
        pairs = pair_episodes(sidecar["episodes"]).pairs
        obs, act = mining_arrays(ds, sidecar, progress=False)
        roles = column_roles(ds)
    successes = sorted({s for _, s, _, _ in pairs})
    return {"pairs": [(obs[s], act[s], obs[f], act[f]) for _, s, f, _ in pairs], "pair_ids": [int(p) for p, *_ in pairs],
            "successes": [(obs[s], act[s]) for s in successes],
            "roles": {"continuous_actions": roles.continuous_action_columns,
                      "discrete_actions": roles.discrete_action_columns}}


def planted_inputs(seed, dim, adim) -> dict:
    from lerobot_fork.core.synthetic import planted_task

    task = planted_task(np.random.default_rng(seed), pairs=6, dim=dim, adim=adim)
    return {"pairs": [p[:4] for p in task], "pair_ids": list(range(len(task))), "successes": None, "roles": {},
            "dim": dim, "adim": adim}


def preset_forks() -> dict:
    from lerobot_fork.core.config import PRESETS, get_preset
    from lerobot_fork.core.detectors import mine

    inputs = {"sample": sample_inputs(), **{f"planted_s{s}_d{d}_a{a}": planted_inputs(s, d, a) for s, d, a in PLANTED}}
    out = {"hashes": {name: get_preset(name).hash() for name in PRESETS},
           "override_hashes": {k: get_preset(name, **kw).hash() for k, (name, kw) in OVERRIDES.items()}, "forks": {}}
    for name in PRESETS:
        base = get_preset(name)
        for align in _alignments(base):
            config = base if align == base.align else base.replace(align=align)
            for where, x in inputs.items():
                if "dim" in x and not _fits(config, x["dim"], x["adim"]):
                    continue
                batch = mine(x["pairs"], config, x["pair_ids"], successes=x["successes"], **x["roles"])
                out["forks"][f"{name}/{align}/{where}"] = {"config_hash": config.hash(), **_forks(batch)}
    return out


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--only", help="rewrite only this preset's hashes and entries (its name and its overrides'), "
                                   "keeping the others as the file has them")
    a = ap.parse_args(argv)
    golden = preset_forks()
    if a.only:
        old = json.loads(a.out.read_text())
        for part in ("hashes", "override_hashes", "forks"):  # keys: preset, preset+override, preset/align/inputs
            def mine(k):
                return k.split("/")[0].split("+")[0] == a.only
            golden[part] = {**{k: v for k, v in old[part].items() if not mine(k)},
                            **{k: v for k, v in golden[part].items() if mine(k)}}
    a.out.write_text(json.dumps(golden, indent=1) + "\n")


if __name__ == "__main__":
    main()
