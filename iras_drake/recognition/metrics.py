"""Recognition figures over every labelled frame: frame-wise accuracy, edit score, F1@k, confusion.

Conventions (docs/architecture.md, "Real recordings and recognition"):

* a label < 0 in the truth is an unlabelled frame (before the first or after the last gesture):
  it is left out of every figure; a prediction < 0 ("unrecognised") counts as wrong;
* frame-wise accuracy counts every labelled frame, frames whose window straddles a boundary
  included; pooled over trials it is total correct / total labelled (:func:`pooled_accuracy`);
* the segmental edit score (Lea et al. 2016) is ``100 x (1 - Levenshtein(P, T) / max(|P|, |T|))``
  over the segment label sequences of the labelled frames;
* F1@k (Lea et al. 2017): a predicted segment is a true positive when its intersection over union
  with a not yet matched true segment of the same label is >= k/100 (the best-overlapping true
  segment is the candidate); F1 = 2 P R / (P + R), in %;
* edit and F1 are the mean over test trials;
* :func:`window_purity_rate` is the old figure (frames whose whole window lies inside one
  gesture), printed only beside the headline and named as such.
"""

from __future__ import annotations

import numpy as np


def _labelled(pred: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred, truth = np.asarray(pred), np.asarray(truth)
    if pred.shape != truth.shape:
        raise ValueError(f"prediction shape {pred.shape} differs from the truth's {truth.shape}")
    m = truth >= 0
    return pred[m], truth[m]


def frame_counts(pred: np.ndarray, truth: np.ndarray) -> tuple[int, int]:
    """``(correct, labelled)`` frames of one trial."""
    p, t = _labelled(pred, truth)
    return int(np.sum(p == t)), int(t.size)


def frame_accuracy(pred: np.ndarray, truth: np.ndarray) -> float:
    """Fraction of labelled frames predicted correctly (nan when nothing is labelled)."""
    c, n = frame_counts(pred, truth)
    return c / n if n else float("nan")


def pooled_accuracy(pairs) -> float:
    """Total correct / total labelled frames over ``[(pred, truth), ...]``."""
    c = n = 0
    for p, t in pairs:
        ci, ni = frame_counts(p, t)
        c, n = c + ci, n + ni
    return c / n if n else float("nan")


def segments(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs ``(label, start, end_exclusive)`` of a label sequence."""
    labels = np.asarray(labels)
    if labels.size == 0:
        return []
    cut = np.flatnonzero(np.diff(labels) != 0) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [labels.size]])
    return [(int(labels[s]), int(s), int(e)) for s, e in zip(starts, ends, strict=True)]


def _levenshtein(a: list[int], b: list[int]) -> int:
    d = np.arange(len(b) + 1)
    for i, x in enumerate(a, start=1):
        prev, d[0] = d[0], i
        for j, y in enumerate(b, start=1):
            cur = min(d[j] + 1, d[j - 1] + 1, prev + (x != y))
            prev, d[j] = d[j], cur
    return int(d[len(b)])


def edit_score(pred: np.ndarray, truth: np.ndarray) -> float:
    """Segmental edit score (Lea et al. 2016) on the labelled frames, %."""
    p, t = _labelled(pred, truth)
    sp = [s[0] for s in segments(p)]
    st = [s[0] for s in segments(t)]
    if not sp and not st:
        return 100.0
    return 100.0 * (1.0 - _levenshtein(sp, st) / max(len(sp), len(st)))


def f1_at(pred: np.ndarray, truth: np.ndarray, k: float) -> float:
    """Segmental F1@k (Lea et al. 2017) on the labelled frames, %; ``k`` in percent (10, 25, 50)."""
    p, t = _labelled(pred, truth)
    sp, st = segments(p), segments(t)
    if not sp or not st:
        return 0.0
    tau = k / 100.0
    hit = np.zeros(len(st), bool)
    tp = fp = 0
    t_lab = np.array([s[0] for s in st])
    t_s = np.array([s[1] for s in st])
    t_e = np.array([s[2] for s in st])
    for lab, s, e in sp:
        inter = np.maximum(0, np.minimum(e, t_e) - np.maximum(s, t_s))
        union = np.maximum(e, t_e) - np.minimum(s, t_s)
        iou = np.where(t_lab == lab, inter / union, 0.0)
        j = int(np.argmax(iou))
        if iou[j] >= tau and not hit[j]:
            tp += 1
            hit[j] = True
        else:
            fp += 1
    fn = len(st) - int(hit.sum())
    prec = tp / (tp + fp)
    rec = tp / (tp + fn)
    return 0.0 if prec + rec == 0 else 100.0 * 2 * prec * rec / (prec + rec)


def window_purity_rate(pred: np.ndarray, truth: np.ndarray, width: int) -> float:
    """The window-purity rate: accuracy over frames whose ``width``-frame window (ending there) lies
    inside one labelled gesture. Not the headline; printed beside it, named as such."""
    truth = np.asarray(truth)
    n = truth.size
    if n < width:
        return float("nan")
    change = np.concatenate([[0], (np.diff(truth) != 0).astype(int)])
    c = np.cumsum(change)
    ok = np.zeros(n, bool)
    ends = np.arange(width - 1, n)
    ok[ends] = (c[ends] - c[ends - width + 1] == 0) & (truth[ends] >= 0)
    return float(np.mean(np.asarray(pred)[ok] == truth[ok])) if ok.any() else float("nan")


def confusion(pred: np.ndarray, truth: np.ndarray, n_labels: int) -> np.ndarray:
    """Confusion counts ``(n_labels, n_labels + 1)`` over labelled frames: rows truth, columns the
    prediction, the last column "unrecognised" (prediction < 0 or outside the labels)."""
    p, t = _labelled(pred, truth)
    p = np.where((p >= 0) & (p < n_labels), p, n_labels)
    out = np.zeros((n_labels, n_labels + 1), np.int64)
    np.add.at(out, (t, p), 1)
    return out


def trial_figures(pred: np.ndarray, truth: np.ndarray, window: int = 30) -> dict:
    """All figures of one test trial (accuracy as a fraction; edit and F1 in %)."""
    c, n = frame_counts(pred, truth)
    return {"correct": c, "labelled": n, "frame_accuracy": c / n if n else float("nan"),
            "edit": edit_score(pred, truth), "f1_10": f1_at(pred, truth, 10),
            "f1_25": f1_at(pred, truth, 25), "f1_50": f1_at(pred, truth, 50),
            "window_purity_rate": window_purity_rate(pred, truth, window)}


def summarise(rows: list[dict]) -> dict:
    """Pooled accuracy (total correct / labelled) and means over trials of edit / F1 / purity."""
    if not rows:
        return {"frame_accuracy": float("nan"), "edit": float("nan"), "f1_10": float("nan"),
                "f1_25": float("nan"), "f1_50": float("nan"), "window_purity_rate": float("nan"),
                "n_trials": 0, "labelled_frames": 0}
    c = sum(r["correct"] for r in rows)
    n = sum(r["labelled"] for r in rows)
    out = {"frame_accuracy": c / n if n else float("nan")}
    for k in ("edit", "f1_10", "f1_25", "f1_50", "window_purity_rate"):
        v = np.array([r[k] for r in rows], float)
        v = v[np.isfinite(v)]
        out[k] = float(v.mean()) if v.size else float("nan")
    out["n_trials"] = len(rows)
    out["labelled_frames"] = int(n)
    return out
