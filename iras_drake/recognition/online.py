"""Online stacked-HMM intention estimator: one frame at a time, equal to the offline model.

Every HMM's window log-likelihood is kept up to date by scaled forward recursions advanced one
frame per call, never by re-scoring the window: a ring of ``W`` recursions per HMM, started one
frame apart, so that at every frame one of them has covered exactly the last ``W`` frames (its
summed log scale factors are the window's log P(O | lambda), eq 5.3) and is then restarted. All
HMMs of a layer are advanced together by one batched matrix product; log emissions use the
precomputed inverse Cholesky factors of :class:`iras_drake.recognition.hmm.HmmBank`.

A frame with NaN/inf input, or whose model output is NaN/inf, is skipped: the estimate is held and
:attr:`OnlineEstimator.fault` is
raised until the next valid frame (the estimator's clock counts valid frames).
"""

from __future__ import annotations

import numpy as np

from iras_drake.fastcheck import all_finite
from iras_drake.recognition import features as F
from iras_drake.recognition.hmm import HmmBank


def log_emission_frame(bank: HmmBank, x: np.ndarray) -> np.ndarray:
    """Log emission densities ``(H, N)`` of one frame ``x (d,)`` (same arithmetic as the batch path)."""
    h, n, m, d = bank.n_hmm, bank.n_states, bank.n_mix, bank.dim
    y = (bank.linv_flat @ x - bank.linv_mu).reshape(h * n * m, d)
    comp = bank.logconst - 0.5 * np.einsum("ci,ci->c", y, y)
    comp = comp.reshape(h, n, m)
    if m == 1:
        return comp[..., 0]
    mx = comp.max(-1)
    return mx + np.log(np.exp(comp - mx[..., None]).sum(-1))


def _copy(v):
    return v.copy() if isinstance(v, np.ndarray) else v


class OnlineBank:
    """Staggered scaled forward recursions giving every HMM's ``width``-frame window log-likelihood."""

    def __init__(self, pi: np.ndarray, A: np.ndarray, width: int):
        self.pi = np.asarray(pi, float)
        self.A = np.asarray(A, float)
        self.width = int(width)
        h, n = self.pi.shape
        self.alpha = np.zeros((h, self.width, n))
        self.logc = np.zeros((h, self.width))
        self.reset()

    def reset(self) -> None:
        """Forget all frames (slots not yet started hold ``pi``; they are restarted before use)."""
        self.alpha[:] = self.pi[:, None, :]
        self.logc[:] = 0.0
        self.t = 0

    def get_state(self) -> tuple:
        """The recursion's state (copies): ``(alpha, logc, t)``."""
        return self.alpha.copy(), self.logc.copy(), self.t

    def set_state(self, state: tuple) -> None:
        """Restore :meth:`get_state`'s value (copied in)."""
        alpha, logc, t = state
        self.alpha, self.logc, self.t = np.array(alpha, float), np.array(logc, float), int(t)

    def step(self, log_b: np.ndarray) -> np.ndarray | None:
        """Advance by one frame of log emissions ``(H, N)``; the window log-likelihoods ``(H,)`` or None.

        Forward variable alpha_t(j) = [sum_i alpha_{t-1}(i) a_ij] b_j(o_t), scaled to sum 1 each
        step; the log of the scale factors summed over the window is log P(O | lambda).
        """
        w = self.width
        j = self.t % w  # slot restarted at this frame
        pred = np.matmul(self.alpha, self.A)  # (H, w, N)
        pred[:, j] = self.pi
        with np.errstate(divide="ignore"):
            v = np.log(pred) + log_b[:, None, :]
        shift = v.max(-1)  # (H, w)
        alpha = np.exp(v - shift[..., None])
        c = alpha.sum(-1)
        self.alpha = alpha / c[..., None]
        lc = np.log(c) + shift
        self.logc += lc
        self.logc[:, j] = lc[:, j]
        self.t += 1
        if self.t < w:
            return None
        return self.logc[:, (j + 1) % w].copy()


class OnlineEstimator:
    """The stacked HMM of a fitted :class:`iras_drake.recognition.stacked.StackedHMM`, frame by frame.

    Feed ``step_pose(p)`` with the position features of both arms ``(2, 10)`` (or ``step_joints``
    with the 10 joint positions); read :attr:`primitive` ``(2,)``, :attr:`subtask_posterior`
    ``(S,)``, :attr:`subtask` and :attr:`fault` after each call.
    """

    def __init__(self, model, rate_hz: float):
        model._check_fitted()
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz = {rate_hz!r}: must be a finite number > 0")
        self.model = model
        cfg = model.config
        self.rate = float(rate_hz)
        self.domain = cfg.domain
        pl = model.primitive_layer
        self.banks = pl.banks
        self.k0 = len(pl.labels[0])
        self.labels = pl.labels
        self.mean, self.std = pl.norm_mean, pl.norm_std
        pi = np.concatenate([b.pi for b in pl.banks])
        A = np.concatenate([b.A for b in pl.banks])
        self.prim = OnlineBank(pi, A, cfg.primitive_window)
        self.W = cfg.primitive_window
        self.stride = cfg.subtask_stride
        self.sub_bank = model.subtask_bank
        self.n_sub = 0 if self.sub_bank is None else self.sub_bank.n_hmm
        if self.sub_bank is not None:
            self.sub = OnlineBank(self.sub_bank.pi, self.sub_bank.A, cfg.subtask_samples)
        self.organ_point = model._organ_point()
        self.reset()

    def reset(self) -> None:
        """Start a new trial."""
        self.prim.reset()
        if self.sub_bank is not None:
            self.sub.reset()
        self.t = 0
        self._p_prev = None
        self._v_prev = None
        self._hist = None
        self.primitive = np.array([-1, -1])
        self.primitive_loglik = None
        self.subtask = -1
        self.subtask_posterior = np.full(self.n_sub, 1.0 / max(self.n_sub, 1))
        self.fault = False

    #: What changes from frame to frame (besides the banks' recursions).
    _STATE = ("t", "_p_prev", "_v_prev", "_hist", "primitive", "primitive_loglik", "subtask",
              "subtask_posterior", "fault")

    def get_state(self) -> dict:
        """Everything a new trial resets, as copies (for a Drake abstract state): the estimator
        is then a pure function of (state, sample)."""
        out = {k: _copy(getattr(self, k)) for k in self._STATE}
        out["prim"] = self.prim.get_state()
        if self.sub_bank is not None:
            out["sub"] = self.sub.get_state()
        return out

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`'s value (copied in)."""
        for k in self._STATE:
            setattr(self, k, _copy(state[k]))
        self.prim.set_state(state["prim"])
        if self.sub_bank is not None:
            self.sub.set_state(state["sub"])

    def _features(self, p: np.ndarray) -> np.ndarray:
        if self.domain == "spatial":
            if self._p_prev is None:
                v = np.zeros_like(p)
                a = np.zeros_like(p)
            else:
                v = (p - self._p_prev) * self.rate
                a = np.zeros_like(p) if self._v_prev is None else (v - self._v_prev) * self.rate
            self._v_prev = None if self._p_prev is None else v
            self._p_prev = p
            x = np.concatenate([p, v, a], axis=-1)
        else:
            if self._hist is None:
                self._hist = np.repeat(p[:, None, :], F.FFT_LEN, axis=1)  # (2, 16, 10)
            else:
                self._hist = np.concatenate([self._hist[:, 1:], p[:, None, :]], axis=1)
            x = F.psd_bins(np.swapaxes(self._hist, 1, 2)).reshape(2, -1)
        return (x - self.mean) / self.std

    def step_joints(self, q10: np.ndarray) -> None:
        """One frame from the 10 joint positions (project order)."""
        q10 = np.asarray(q10, dtype=float)
        if not all_finite(q10):
            self.fault = True
            return
        self.step_pose(F.position_features_one(q10, self.organ_point))  # the batch form's numbers, one frame

    def step_pose(self, p: np.ndarray) -> None:
        """One frame from the position features ``(2, 10)`` of both arms (eq 5.4's p)."""
        p = np.asarray(p, dtype=float)
        if not all_finite(p):
            self.fault = True
            return
        self.fault = False
        x = self._features(p)
        lb = np.concatenate([log_emission_frame(self.banks[0], x[0]),
                             log_emission_frame(self.banks[1], x[1])], axis=0)
        s = self.prim.step(lb)
        t = self.t
        self.t += 1
        if s is None:
            return
        if not all_finite(s):  # a model that yields NaN: hold the estimate, report the fault
            self.fault = True
            return
        self.primitive_loglik = s
        k0 = self.k0
        self.primitive = np.array([self.labels[0][int(np.argmax(s[:k0]))],
                                   self.labels[1][int(np.argmax(s[k0:]))]])
        if self.sub_bank is None or (t - (self.W - 1)) % self.stride:
            return
        o = (self.model.subtask_observation_raw(s) - self.model.sub_mean) / self.model.sub_std
        ll = self.sub.step(log_emission_frame(self.sub_bank, o))
        if ll is None:
            return
        if not all_finite(ll):
            self.fault = True
            return
        p = np.exp(ll - ll.max())
        self.subtask_posterior = p / p.sum()
        self.subtask = int(self.model.subtask_labels[int(np.argmax(ll))])


class CausalRecognizer:
    """The causal variant of :class:`iras_drake.recognition.segmental.SegmentalRecognizer`, one
    frame at a time: set-up-invariant features, running normalisation, past-only context means,
    window posteriors, and the grammar/duration decoder's scaled forward filter. A model fitted
    with ``causal=True`` gives the same labels here as its batch ``predict`` (which runs this
    class: the law the Diagram's segmental estimator wraps).

    ``step(pos (2, 3), rot (2, 3, 3), vel (2, 3), angvel (2, 3), grip (2,))`` (SI, the recording's
    frame) returns the label index decided at this frame; ``step_joints(q10)`` does the same from
    the trainer's 10 joint positions (tool-tip poses by the forward kinematics, eq 3.1, velocities
    by backward differences at the data rate, as
    :func:`~iras_drake.recognition.kinematic.instrument_kinematics` computes them for a trainer
    trial). After each call: :attr:`label`, :attr:`posterior` (over the decoder's classes, in the
    order of ``model.decoder.classes``) and :attr:`fault` (the last frame was NaN/inf: it was
    skipped and the estimate held). :meth:`get_state` / :meth:`set_state`
    move the whole run state in and out (a Drake abstract state).
    """

    def __init__(self, model, rate_hz: float):
        from iras_drake.recognition import kinematic as K

        if not model.config.causal:
            raise ValueError("CausalRecognizer needs a model fitted with causal=True")
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz = {rate_hz!r}: must be a finite number > 0")
        self.model = model
        self.rate_hz = float(rate_hz)
        self._K = K
        self.spans = model.config.spans(rate_hz)
        self.depth = max(-a for a, _ in self.spans) + 2
        dec = model.decoder
        clf = model.clf
        col = {int(c): i for i, c in enumerate(clf["classes"])}
        self._cols = np.array([col[int(c)] for c in dec.classes])
        self.weight = float(model.notes.emission_weight)
        self.classes = np.asarray(dec.classes, int)
        self.reset()

    def reset(self) -> None:
        """Start a new trial."""
        K = self._K
        self.norm = K.RunningNormaliser(K.N_FEATURES, prior_var=self.model._prior_var)
        self.t = 0
        self.first = None
        self.prev_grip = None
        self.csum = np.zeros((self.depth, self._K.N_FEATURES))  # ring of cumulative sums
        self.total = np.zeros(self._K.N_FEATURES)
        self.alpha = None
        self.label = -1
        self.posterior = np.full(len(self.classes), 1.0 / len(self.classes))
        self.fault = False
        self.prev_pose = None

    #: What changes from frame to frame (the normaliser's ``n``, ``mean``, ``m2`` besides).
    _STATE = ("t", "first", "prev_grip", "csum", "total", "alpha", "label", "posterior", "fault",
              "prev_pose")

    def get_state(self) -> dict:
        """Everything :meth:`reset` sets, as copies: the recogniser is then a pure function of
        (state, frame)."""
        out = {k: _deep_copy(getattr(self, k)) for k in self._STATE}
        out["norm"] = (self.norm.n, self.norm.mean.copy(), self.norm.m2.copy())
        return out

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`'s value (copied in)."""
        for k in self._STATE:
            setattr(self, k, _deep_copy(state[k]))
        n, mean, m2 = state["norm"]
        self.norm.n, self.norm.mean, self.norm.m2 = float(n), np.array(mean, float), np.array(m2, float)

    def _features(self, pos, rot, vel, angvel, grip) -> np.ndarray:
        K = self._K
        if self.first is None:
            self.first = (pos.copy(), rot.copy())
            self.prev_grip = grip.copy()
        k = {"pos": np.stack([self.first[0], pos]), "rot": np.stack([self.first[1], rot]),
             "vel": np.stack([vel, vel]), "angvel": np.stack([angvel, angvel]),
             "grip": np.stack([self.prev_grip, grip])}
        x = K.features_from_kinematics(k, self.rate_hz)[1]
        if self.t == 0:  # the batch form's first grip rate is 0
            x[[K.FEATURE_NAMES.index("left_grip_rate"), K.FEATURE_NAMES.index("right_grip_rate")]] = 0.0
        self.prev_grip = grip.copy()
        return x

    def step_joints(self, q10: np.ndarray) -> int:
        """Advance one frame from the trainer's 10 joint positions (project order); a NaN/inf
        frame is skipped (estimate held, :attr:`fault` raised)."""
        from iras_drake.trainer.kinematics import tip_pose_world

        q10 = np.asarray(q10, float)
        if q10.shape != (10,) or not np.all(np.isfinite(q10)):
            self.fault = True
            return self.label
        pose = tip_pose_world(q10)  # (2, 4, 4)
        pos, rot = pose[:, :3, 3], pose[:, :3, :3]
        if self.prev_pose is None:
            vel = angvel = np.zeros((2, 3))
        else:
            vel = (pos - self.prev_pose[0]) * self.rate_hz
            w = np.einsum("aij,akj->aik", (rot - self.prev_pose[1]) * self.rate_hz, rot)
            angvel = 0.5 * np.stack([w[:, 2, 1] - w[:, 1, 2], w[:, 0, 2] - w[:, 2, 0],
                                     w[:, 1, 0] - w[:, 0, 1]], axis=-1)
        self.prev_pose = (pos, rot)
        return self.step(pos, rot, vel, angvel, q10[[4, 9]])

    def step(self, pos, rot, vel, angvel, grip) -> int:
        """Advance one frame; the label index decided now (past frames only)."""
        args = [np.asarray(a, float) for a in (pos, rot, vel, angvel, grip)]
        if not all(np.all(np.isfinite(a)) for a in args):
            self.fault = True
            return self.label
        return self.step_features(self._features(*args))

    def step_features(self, x: np.ndarray) -> int:
        """Advance one frame given its raw features ``(39,)``; the label index decided now."""
        x = np.asarray(x, float)
        if not np.all(np.isfinite(x)):
            self.fault = True
            return self.label
        z = self.norm.step(x)
        t = self.t
        self.total = self.total + z
        self.csum[t % self.depth] = self.total  # cumulative sum through frame t
        parts = []
        for a, b in self.spans:
            lo, hi = max(t + a, 0), max(t + b, 0)
            c_hi = self.csum[hi % self.depth]
            c_lo = self.csum[(lo - 1) % self.depth] if lo > 0 else 0.0
            parts.append((c_hi - c_lo) / (hi - lo + 1))
        ctx = np.concatenate(parts)[None]
        m = self.model
        e = self.weight * (m._log_posterior(m.clf, ctx)[0] - m.clf["log_prior"])[self._cols]
        dec = m.decoder
        le = e[dec.owner]
        prior = dec.pi if self.alpha is None else self.alpha @ dec.A
        v = le + np.log(np.maximum(prior, 1e-300))
        v = np.exp(v - v.max())
        self.alpha = v / v.sum()
        self.posterior = np.bincount(dec.owner, weights=self.alpha, minlength=len(dec.classes))
        self.label = int(dec.classes[int(np.argmax(self.posterior))])
        self.fault = False
        self.t += 1
        return self.label

    def run_features(self, x: np.ndarray) -> np.ndarray:
        """Labels ``(N,)`` of a whole trial's raw features ``(N, 39)``, frame by frame from a fresh
        start (what the Diagram's estimator decides on that stream)."""
        self.reset()
        return np.array([self.step_features(f) for f in np.asarray(x, float)], int)


def _deep_copy(v):
    if isinstance(v, tuple):
        return tuple(_copy(a) for a in v)
    return _copy(v)


def subtask_columns(model, subtask_names: tuple[str, ...], where: str = "mode.recognizer",
                    file=None) -> np.ndarray:
    """Which of a segmental model's decoder classes is each of the cue's subtasks: positions
    ``(S,)`` into ``model.decoder.classes`` (matched by name).

    The model must recognise the subtask layer (its saved ``info["labels"]``, when recorded, is
    ``"subtask"``) and decode every one of ``subtask_names``; otherwise a :class:`ModelError`
    naming what is missing. Labels of the model that are no subtask of the cue keep their share
    of the posterior (no cue while they win).
    """
    from iras_drake.errors import ModelError

    layer = (getattr(model, "info", None) or {}).get("labels")
    if layer is not None and layer != "subtask":
        raise ModelError(f"the segmental model recognises {layer!r} labels; the cue selects subtasks, so "
                         "the model must be fitted on the 'subtask' layer", file=file, field=where,
                         value=layer)
    names = [model._name(int(c)) for c in model.decoder.classes]
    missing = [s for s in subtask_names if s not in names]
    if missing:
        backed = sorted(set(missing) & set(model.notes.backed_off))
        raise ModelError(f"the segmental model's labels {names} cannot drive the scenario's subtasks "
                         f"{list(subtask_names)}: missing {missing}"
                         + (f" (backed off in training: {backed})" if backed else ""),
                         file=file, field=where, value=list(subtask_names))
    return np.array([names.index(s) for s in subtask_names], int)
