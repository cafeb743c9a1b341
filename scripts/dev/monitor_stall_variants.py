"""Development look at design variants of the monitor's stall term (issue 15; split 0's folders only), on a
monitor_eval folder scored before the term existed (its library has none). Prints, on the test rollouts, S alone
and, with the phase taken from the followed successful references or from all followed references:
- V1: q_b fit on half the successful calibration rollouts, S and d thresholds at alpha / 2 on the other half
  (session 22's `monitor_dwell.py`);
- d alone, q_b from the library's successes leave-one-out (`core.monitor.dwell_scale`'s fit);
- V2: that q_b, S and d thresholds at alpha / 2 each on all calibration successes (what the monitor does);
- V3: that q_b, one score max(S / s, d), s the 95th percentile of the library successes' leave-one-out max S,
  one conformal threshold at alpha.

    HF_HUB_OFFLINE=1 python scripts/dev/monitor_stall_variants.py outputs/monitor_eval_s0_dev_early
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from monitor_dwell import dwell, fit_q  # session 22's dwell and its per-bin scale
from monitor_lag import scored_rollouts  # the folder's library and its rollouts, scored


def _bins(scores, lengths, is_success, bins, successes_only):
    phase = scores["aligned"] / np.maximum(lengths[scores["refs"]] - 1, 1)
    ok = is_success[scores["refs"]]
    if successes_only and ok.any():
        phase = phase[:, ok]
    return np.minimum((np.median(phase, axis=1) * bins).astype(int), bins - 1)


def main(argv=None) -> int:
    from lerobot_fork.core.monitor import episode_scores
    from lerobot_fork.errors import ForkError
    from lerobot_fork.evaluation.failure_prediction import calibrated_threshold, detector_metrics

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path)
    ap.add_argument("--split-seed", type=int, default=0)
    ap.add_argument("--bins", type=int, default=20)
    ap.add_argument("--alpha", type=float, default=0.05)
    a = ap.parse_args(argv)
    lib, rollouts = scored_rollouts(a.folder, a.split_seed)
    loo = {True: [], False: []}
    loo_s = []
    for k in np.flatnonzero(lib.is_success):
        rest = lib.without(k)
        sc = episode_scores(rest, *lib.raw(k))
        loo_s.append(sc["score"].max())
        for only in (True, False):
            b = _bins(sc, rest.lengths, rest.is_success, a.bins, only)
            loo[only].append((b, dwell(b)))
    s_ref = np.quantile(loo_s, 0.95)
    for only in (True, False):
        eps = []
        for r in rollouts:
            b = _bins(r["scores"], lib.lengths, lib.is_success, a.bins, only)
            eps.append({"cal": r["calibration"], "ok": r["success"], "b": b, "dw": dwell(b),
                        "S": r["scores"]["score"]})
        cal = [e for e in eps if e["cal"] and e["ok"]]
        test = [e for e in eps if not e["cal"]]
        failed = np.array([not e["ok"] for e in test])

        def show(name, traces, thr, failed=failed):
            m = detector_metrics(traces, failed, thr)
            print(f"  {name}: BA {m['balanced_accuracy']:.3f} (TPR {m['tpr']:.3f}, TNR {m['tnr']:.3f}), AUROC "
                  f"{m['auroc']:.3f}, length-matched {m['auroc_length_matched']:.3f}, detection "
                  f"{m['detection_fraction_mean']:.3f}")

        print(f"phase from {'successful' if only else 'all'} followed references; {len(cal)} calibration "
              f"successes, {len(test)} test rollouts ({failed.sum()} failed)")
        show("S alone", [e["S"] for e in test], calibrated_threshold([e["S"] for e in cal], a.alpha))
        fit, held = cal[::2], cal[1::2]
        q = fit_q([(e["b"], e["dw"]) for e in fit], a.bins)
        try:
            t_s = calibrated_threshold([e["S"] for e in held], a.alpha / 2)
            t_d = calibrated_threshold([e["dw"] / q[e["b"]] for e in held], a.alpha / 2)
            show("V1 q from half the calibration rollouts, union",
                 [np.maximum(e["S"] / t_s, e["dw"] / q[e["b"]] / t_d) for e in test], 1.0)
        except ForkError as err:
            print(f"  V1: {err}")
        q = fit_q(loo[only], a.bins)
        d = {id(e): e["dw"] / q[e["b"]] for e in eps}
        show("d alone, q leave-one-out", [d[id(e)] for e in test],
             calibrated_threshold([d[id(e)] for e in cal], a.alpha))
        t_s = calibrated_threshold([e["S"] for e in cal], a.alpha / 2)
        t_d = calibrated_threshold([d[id(e)] for e in cal], a.alpha / 2)
        show("V2 union at alpha / 2 each", [np.maximum(e["S"] / t_s, d[id(e)] / t_d) for e in test], 1.0)
        c = {id(e): np.maximum(e["S"] / s_ref, d[id(e)]) for e in eps}
        show("V3 max(S / s, d)", [c[id(e)] for e in test], calibrated_threshold([c[id(e)] for e in cal], a.alpha))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
