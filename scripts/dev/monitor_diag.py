"""Development diagnostics of the runtime fork monitor (issue 15) on recorded rollouts of one split seed's
policies (development split only: the test split's rollouts are not read here).

    HF_HUB_OFFLINE=1 python scripts/dev/monitor_diag.py cache --eval outputs/monitor_eval_s0 --split-seed 0
    python scripts/dev/monitor_diag.py variants --eval outputs/monitor_eval_s0 --split-seed 0

`cache` scores every recorded rollout with the monitor as built (`core.monitor.episode_scores`) and keeps, per
step and followed reference, the four divergence components at the aligned frame and the aligned frame itself
(outputs/.../diag_s<seed>.npz). `variants` rescores the cache with candidate per-step scores and prints the
issue's metrics for each on the test rollouts, thresholds from the calibration rollouts' successes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from lerobot_fork.core.auto import frame_components
from lerobot_fork.core.monitor import Monitor, episode_scores
from lerobot_fork.evaluation.failure_prediction import calibrated_threshold, detector_metrics


def _cfg(folder: Path):
    from lerobot_fork.experiments.monitor_eval import MonitorEvalConfig

    c = json.loads((folder / "config.json").read_text())
    c["split_seeds"], c["methods"] = tuple(c["split_seeds"]), tuple(c["methods"])
    c["test_seeds"], c["calibration_seeds"] = tuple(c["test_seeds"]), tuple(c["calibration_seeds"])
    from lerobot_fork.monitor.rnd import RNDConfig

    c["rnd"] = RNDConfig(**c["rnd"])
    return MonitorEvalConfig(**c)


def _raw_episodes(folder: Path, seed: int):
    """(the split's library, one dict per recorded episode with its inputs x, a and labels)."""
    from lerobot_fork.envs.configs import RobosuiteCanEnvConfig
    from lerobot_fork.experiments.monitor_eval import (
        _episodes,
        build_split_library,
        episode_inputs,
        failure_event,
        policy_name,
    )
    from lerobot_fork.monitor.library_io import observation_keys

    cfg = _cfg(folder)
    lib, lib_dir, _ = build_split_library(cfg, seed)
    keys = observation_keys(lib_dir, RobosuiteCanEnvConfig().features_map)
    meta = []
    for m in cfg.methods:
        for ep_seed, ep in sorted(_episodes(folder / "rollouts" / f"{policy_name(cfg, seed, m)}.npz").items()):
            x, a = episode_inputs(ep, keys)
            meta.append({"episode": f"{m}/{ep_seed}", "method": m, "seed": ep_seed, "success": bool(ep["success"]),
                         "set": "calibration" if ep_seed in cfg.seeds("calibration") else "test",
                         "steps": len(x), "event_step": failure_event(ep), "x": x, "a": a})
    return lib, meta


def _step_components(lib, x, a):
    """(episode_scores, comp [T, K, 4] the components against each followed reference at its aligned frame,
    the start offsets [K, D], the scaled inputs)."""
    r = episode_scores(lib, x, a)
    mon = Monitor(lib)
    mon.reset(x[0])
    xs, as_ = lib.scale(x, a)
    det = lib.config.detector
    comp = np.zeros((len(xs), len(r["refs"]), 4))
    for q, k in enumerate(r["refs"]):
        n = lib.lengths[k]
        for t in range(len(xs)):
            j = int(r["aligned"][t, q])
            comp[t, q] = frame_components(lib.obs[k, :n], lib.act[k, :n], xs[t], as_[t], mon.offs[q], j, j,
                                          lib.dir_cols, lib.disc_cols, lib.span, det.action_eps, det.tolerance,
                                          det.discrete_tolerance)
    return r, comp, mon.offs, xs


def cache(folder: Path, seed: int) -> Path:
    lib, meta = _raw_episodes(folder, seed)
    out = {}
    for m in meta:
        r, comp, _, _ = _step_components(lib, m.pop("x"), m.pop("a"))
        eid = m["episode"]
        out[f"{eid}/comp"] = comp.astype(np.float32)
        out[f"{eid}/aligned"] = r["aligned"].astype(np.int32)
        out[f"{eid}/reflen"] = lib.lengths[r["refs"]].astype(np.int32)
        out[f"{eid}/e"] = r["e"].astype(np.float32)
    dest = folder / f"diag_s{seed}.npz"
    np.savez_compressed(dest, **out)
    (folder / f"diag_s{seed}.json").write_text(json.dumps({"unit": lib.calibration.unit.tolist(),
                                                            "episodes": meta}, indent=0))
    return dest


def cusum(e, drift=1.0):
    s, out = 0.0, np.empty(len(e))
    for t, v in enumerate(e):
        s = max(0.0, s + v - drift)
        out[t] = s
    return out


def evaluate(name, meta, score_fn, alpha=0.05):
    cal = [score_fn(m) for m in meta if m["set"] == "calibration" and m["success"]]
    test = [m for m in meta if m["set"] == "test"]
    thr = calibrated_threshold(cal, alpha)
    r = detector_metrics([score_fn(m) for m in test], [not m["success"] for m in test], thr,
                         [m["event_step"] for m in test])
    print(f"{name:40s} thr {thr:9.3f} tpr {r['tpr']:.3f} tnr {r['tnr']:.3f} ba {r['balanced_accuracy']:.3f} "
          f"auroc {r['auroc']:.3f} lm {r['auroc_length_matched']:.3f} det {r['detection_fraction_mean']:.3f}")
    return r


def variants(folder: Path, seed: int) -> None:
    d = np.load(folder / f"diag_s{seed}.npz")
    info = json.loads((folder / f"diag_s{seed}.json").read_text())
    unit = np.asarray(info["unit"])
    meta = info["episodes"]
    for m in meta:
        e = m["episode"]
        m["comp"], m["aligned"], m["reflen"], m["e"] = d[f"{e}/comp"], d[f"{e}/aligned"], d[f"{e}/reflen"], d[f"{e}/e"]
    print(f"{sum(m['set'] == 'test' for m in meta)} test episodes, "
          f"{sum(m['set'] == 'calibration' and m['success'] for m in meta)} calibration successes")

    def e_of(m, cols=(0, 1, 2, 3), u=unit):
        c = m["comp"][:, :, list(cols)] / np.asarray(u)[list(cols)]
        return c.max(2).min(1)

    evaluate("as built: cusum(e)", meta, lambda m: cusum(m["e"]))
    for name, cols in [("state only", (3,)), ("actions only", (0, 1, 2)), ("direction+size", (0, 1)),
                       ("command only", (2,))]:
        evaluate(f"cusum {name}", meta, lambda m, c=cols: cusum(e_of(m, c)))
    for floor in (-1.0, -2.0):
        evaluate(f"cusum log e (>= {floor})", meta,
                 lambda m, f=floor: cusum(np.maximum(np.log(np.maximum(m["e"], 1e-9)), f), 0.0))
    for cap in (1.5, 2.0, 3.0, 5.0):
        evaluate(f"cusum min(e, {cap})", meta, lambda m, c=cap: cusum(np.minimum(m["e"], c)))


def rollout_units(lib, episodes, q=0.925):
    """The library with each observation column's unit raised to the q-quantile of the successful rollouts'
    aligned difference in it (at the step's nearest reference), where that exceeds the demo null's; the weights."""
    from dataclasses import replace

    diffs = []
    for ep in episodes:
        r, comp, offs, xs = _step_components(lib, ep["x"], ep["a"])
        nearest = (comp / lib.calibration.unit).max(2).argmin(1)  # [T]: the reference that sets e(t)
        for t, qi in enumerate(nearest):
            u = xs[t] - lib.obs[r["refs"][qi], int(r["aligned"][t, qi])]
            diffs.append(np.minimum(np.abs(u), np.abs(u - offs[qi])))
    w = np.maximum(1.0, np.quantile(np.array(diffs), q, axis=0))
    cal = replace(lib.calibration, obs_scale=lib.calibration.obs_scale * w)
    return replace(lib, obs=lib.obs / w, calibration=cal), w


def units_variant(folder: Path, seed: int) -> None:
    lib, meta = _raw_episodes(folder, seed)
    cal = [m for m in meta if m["set"] == "calibration" and m["success"]]
    a_half, b_half = cal[0::2], cal[1::2]
    test = [m for m in meta if m["set"] == "test"]
    print(f"calibration successes {len(cal)}: {len(a_half)} fit units, {len(b_half)} set the threshold")

    def report(name, lib_, fn=lambda e: cusum(e)):
        tr = {m["episode"]: fn(episode_scores(lib_, m["x"], m["a"])["e"]) for m in b_half + test}
        thr = calibrated_threshold([tr[m["episode"]] for m in b_half], 0.05)
        r = detector_metrics([tr[m["episode"]] for m in test], [not m["success"] for m in test], thr,
                             [m["event_step"] for m in test])
        print(f"{name:40s} thr {thr:9.3f} tpr {r['tpr']:.3f} tnr {r['tnr']:.3f} ba {r['balanced_accuracy']:.3f} "
              f"auroc {r['auroc']:.3f} lm {r['auroc_length_matched']:.3f} det {r['detection_fraction_mean']:.3f}")

    report("as built (threshold on half B)", lib)
    lib2, w = rollout_units(lib, a_half)
    print("column weights", np.round(w, 1))
    report("rollout column units", lib2)
    lib3, _ = rollout_units(lib2, a_half)
    report("rollout column units, 2 passes", lib3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["cache", "variants", "units"])
    ap.add_argument("--eval", required=True, type=Path)
    ap.add_argument("--split-seed", type=int, default=0)
    a = ap.parse_args(argv)
    if a.what == "cache":
        print(cache(a.eval, a.split_seed))
    elif a.what == "units":
        units_variant(a.eval, a.split_seed)
    else:
        variants(a.eval, a.split_seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
