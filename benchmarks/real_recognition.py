"""Recognition on real-layout recordings: the segmental recogniser against plain HMMs, LOUO.

Usage: ``python benchmarks/real_recognition.py [--root DIR] [--task NAME] [--n-jobs N]``

On the ``jigsaws_like`` cohort (written to a temporary folder; its frozen version is printed) or
on any JIGSAWS-layout folder given by ``--root``: leave-one-user-out over the task's gesture labels
(one label per frame). Ours: :class:`iras_drake.recognition.segmental.SegmentalRecognizer` (window
posteriors + grammar + durations, configuration chosen by inner CV on the training users only),
offline and causal; the causal figure steps ``CausalRecognizer`` frame by frame (its ``predict``
does), the law the training Diagram's segmental estimator wraps. Baseline, same features, folds
and run: one hmmlearn GaussianHMM per gesture (3 states, full covariance) on the gesture segments
at 6 Hz, each frame labelled by the highest log-likelihood over the 10 samples ending there
(:mod:`iras_drake.recognition.baseline`).

Figures count every labelled frame (pooled over the test trials); edit and F1@k are means over
test trials. ``fit_s`` is the wall time of the recogniser's whole LOUO (offline: inner CV, fits and
predictions of every fold), with ``--n-jobs`` worker processes (default 2, each pinned to one BLAS
thread). The last line is one JSON object with the issue's keys.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from iras_drake.data.cohorts import jigsaws_like  # noqa: E402
from iras_drake.recognition.protocol import label_streams, load_source, run_stream  # noqa: E402
from iras_drake.recognition.segmental import SegmentalConfig  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark; print progress lines and the JSON object last."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", default=None, help="JIGSAWS-layout folder (default: write jigsaws_like)")
    ap.add_argument("--task", default=None, help="task folder name (default Suturing if present)")
    ap.add_argument("--n-jobs", type=int, default=2, help="worker processes for the folds (default 2)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    tmp = None
    if args.root is None:
        tmp = tempfile.TemporaryDirectory()
        info = jigsaws_like.write(tmp.name)
        root = Path(info["folder"])
        print(f"cohort {jigsaws_like.VERSION}: {info['trials']} trials, {info['frames']} frames", flush=True)
    else:
        root = Path(args.root)
        print(f"recordings from {root}", flush=True)
    trials, notes = load_source(root)
    tasks = sorted({t.meta.task for t in trials})
    want = args.task.lower() if args.task else None
    task = next((x for x in tasks if want and want in x.lower()), None) or next(
        (x for x in tasks if "suturing" in x.lower()), tasks[0])
    trials = [t for t in trials if t.meta.task == task]
    streams, names, n2 = label_streams(trials, "primitive")
    rt = streams.get("frame") or streams["right"]
    for n in notes + n2:
        print(f"note: {n}", flush=True)
    n_lab = sum(int((t.labels >= 0).sum()) for t in rt)
    print(f"task {task}: {len(rt)} labelled trials, {len({t.subject for t in rt})} users, "
          f"{n_lab} labelled frames; load {os.getloadavg()}", flush=True)

    cfg = SegmentalConfig(seed=args.seed)
    t0 = time.perf_counter()
    ours = run_stream(rt, names, "louo", cfg, args.seed, n_jobs=args.n_jobs, catch=True)
    fit_s = time.perf_counter() - t0
    pur = ours["pooled"]["window_purity_rate"]
    print(f"ours (offline): {ours['pooled']['frame_accuracy']:.4f} in {fit_s:.0f} s; "
          f"window-purity rate {pur:.4f}; load {os.getloadavg()}", flush=True)
    t0 = time.perf_counter()
    base = run_stream(rt, names, "louo", cfg, args.seed, method="baseline", n_jobs=args.n_jobs, catch=True)
    print(f"baseline: {base['pooled']['frame_accuracy']:.4f} in {time.perf_counter() - t0:.0f} s", flush=True)
    t0 = time.perf_counter()
    onl = run_stream(rt, names, "louo", SegmentalConfig(causal=True, seed=args.seed), args.seed,
                     n_jobs=args.n_jobs, catch=True)
    print(f"ours (causal): {onl['pooled']['frame_accuracy']:.4f} in {time.perf_counter() - t0:.0f} s; "
          f"load {os.getloadavg()}", flush=True)
    for f, b, o in zip(ours["folds"], base["folds"], onl["folds"], strict=True):
        print(f"  {f['fold']}: ours {f.get('frame_accuracy', float('nan')):.3f} "
              f"(lambda {f.get('emission_weight')}), baseline {b.get('frame_accuracy', float('nan')):.3f}, "
              f"causal {o.get('frame_accuracy', float('nan')):.3f}; backed off {f.get('backed_off')} "
              f"{f.get('crashed', '')}{b.get('crashed', '')}{o.get('crashed', '')}", flush=True)
    for name, r in (("ours", ours), ("baseline", base), ("causal", onl)):
        print(f"  fits ({name}, first fold): {r['folds'][0].get('fit_summary', '')}", flush=True)
    p = ours["pooled"]
    out = {
        "frame_accuracy": round(p["frame_accuracy"], 4),
        "edit": round(p["edit"], 2),
        "f1_10": round(p["f1_10"], 2),
        "f1_25": round(p["f1_25"], 2),
        "f1_50": round(p["f1_50"], 2),
        "per_fold": {f["fold"].split(" ", 1)[1]: round(f.get("frame_accuracy", float("nan")), 4)
                     for f in ours["folds"]},
        "baseline_frame_accuracy": round(base["pooled"]["frame_accuracy"], 4),
        "margin_points": round(100 * (p["frame_accuracy"] - base["pooled"]["frame_accuracy"]), 2),
        "online_frame_accuracy": round(onl["pooled"]["frame_accuracy"], 4),
        "fit_s": round(fit_s, 1),
        "crashed_folds": ours["crashed_folds"] + base["crashed_folds"] + onl["crashed_folds"],
    }
    print(json.dumps(out))
    if tmp is not None:
        tmp.cleanup()
    return out


if __name__ == "__main__":
    main()
