"""Observability of the calibrated coefficients (SPEC §7): sigma_k grades and the stripped
observability matrix.

* Covariance channel (eq 14): ``sigma_k(j) = sqrt(P_k(j,j) / P_0(j,j))`` from
  :func:`rotopt.kalman.covariance_channel`, graded as in the review: ``>= 1`` unobservable,
  ``0.5-1`` low, ``0.1-0.5`` medium, ``< 0.1`` good; :func:`time_to_good` is when a state
  first becomes good.
* Piecewise-constant system (eqs 11-13), for laws that dwell: in dwell ``j`` the system is
  ``x' = A_j x, z = H_j x`` with constant matrices (fixed base, gimbals still), and the
  stripped observability matrix stacks ``Q_j = [H_j; H_j A_j; ...; H_j A_j^(n-1)]`` over the
  dwells. Rank ``n`` means the system can be fully observable (not that it has converged).

Rank, numerically: the matrices are those of the scaled filter (every state in units of its
prior 1-sigma, measurements whitened by their noise), so a column's size is the effect of a
typical error, not of its unit. ``Q_j`` is built as a block Krylov sequence whose blocks are
replaced by orthonormal bases of their row spaces (``V_0 = orth(H)``, ``V_k = orth(V_(k-1) A)``,
which spans the same rows as ``H A^k``); raw powers of ``A`` would span 30 orders of magnitude.
The rank is the number of singular values of the stacked matrix above ``rtol`` times the
largest; the singular values, the gap at the rank and each state's share of the unobservable
subspace are reported so the decision can be judged.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float

from rotopt.kalman import CalibrationModel, FilterResult
from rotopt.kinematics import kinematics
from rotopt.motion import Stationary

GRADES = (("good", 0.1), ("medium", 0.5), ("low", 1.0 - 1e-9), ("unobservable", math.inf))
"""Grade names and their upper bounds on sigma_k (the review's thresholds; ``sigma_k >= 1``,
up to rounding, is unobservable)."""


def grade(sigma: float) -> str:
    """The review's observability grade of one sigma_k value."""
    for name, upper in GRADES:
        if sigma < upper:
            return name
    return GRADES[-1][0]


def time_to_good(result: FilterResult) -> Float[np.ndarray, " n"]:
    """``(n_states,)`` first saved time at which each state's sigma_k is below 0.1, s (NaN if never)."""
    sigma = np.asarray(result.sigma_ratio)
    t = np.asarray(result.t_s)
    good = sigma < GRADES[0][1]
    first = np.argmax(good, axis=0)
    return np.where(good.any(axis=0), t[first], np.nan)


def summary_rows(model: CalibrationModel, result: FilterResult) -> list[dict]:
    """Per state: label, prior 1-sigma (SI), final sigma_k, grade and time to good (h)."""
    ttg = time_to_good(result)
    final = np.asarray(result.sigma_ratio[-1])
    prior = np.asarray(result.prior_std)
    return [
        {
            "state": label,
            "prior_std_si": float(prior[i]),
            "final_sigma_ratio": float(final[i]),
            "grade": grade(float(final[i])),
            "time_to_good_h": None if np.isnan(ttg[i]) else float(ttg[i] / 3600.0),
        }
        for i, label in enumerate(result.labels)
    ]


class SomResult(eqx.Module):
    """Rank analysis of the stripped observability matrix.

    Attributes:
        dwell_times_s: ``(r,)`` time of each dwell position used (middle of the dwell), s.
        singular_values: ``(n,)`` singular values, largest first, divided by the largest.
        rank: numerical rank at ``rtol``.
        n_states: filter dimension ``n``.
        rtol: relative threshold used.
        gap: ratio of the last singular value kept to the first dropped (inf if full rank).
        unobservable_share: ``(n,)`` per state, the squared norm of its row in the basis of the
            numerically unobservable subspace (0: fully observable, 1: that state alone is
            unobservable).
        labels: state labels.
    """

    dwell_times_s: Float[np.ndarray, " r"]
    singular_values: Float[np.ndarray, " n"]
    rank: int
    n_states: int
    rtol: float
    gap: float
    unobservable_share: Float[np.ndarray, " n"]
    labels: tuple[str, ...]

    @property
    def full_rank(self) -> bool:
        return self.rank == self.n_states


def _orth_rows(m, rtol):
    """Orthonormal rows spanning the row space of ``m`` (singular values above ``rtol * max``)."""
    _, s, vt = np.linalg.svd(m, full_matrices=False)
    if s.size == 0 or s[0] == 0.0:
        return np.zeros((0, m.shape[1]))
    return vt[s > rtol * s[0]]


def position_matrices(model: CalibrationModel, duration_s: float | None = None):
    """The scaled ``(A_j, H_j)`` of every dwell position of the model's law (those within the
    horizon ``duration_s``, s, if given: see
    :meth:`rotopt.laws.AbstractRotationLaw.dwell_times_s`), and their times."""
    if len(model.laws) != 1:
        raise ValueError(
            "reference: the stripped observability matrix is implemented for one SINS (fixed or gnss)"
        )
    if not isinstance(model.motion, Stationary):
        raise ValueError("motion: the piecewise-constant analysis needs a fixed base (Stationary)")
    times = model.law.dwell_times_s(duration_s)
    if times is None:
        raise ValueError(
            f"law: the stripped observability matrix needs a law that dwells (flips or none), got "
            f"{type(model.law).__name__}; for continuous rotation use the covariance channel"
        )
    pos = model.motion.initial_position

    @jax.jit
    def at(t):
        kin = kinematics(model.motion, model.law, t, pos[0], pos[2])
        a, _ = model.system((kin,))
        return a, model.measurement_matrix(pos)

    mats = [at(jnp.asarray(t)) for t in times]
    return times, [np.asarray(a) for a, _ in mats], [np.asarray(h) for _, h in mats]


def stripped_observability(
    model: CalibrationModel, rtol: float = 1e-9, duration_s: float | None = None
) -> SomResult:
    """Rank of the stripped observability matrix ``[Q_1; ...; Q_r]`` over one cycle of the law,
    or over the dwells that begin within the horizon ``duration_s`` (s) if it is given: a run
    shorter than a cycle sees only some positions, and the rank says what that run can observe."""
    if not (math.isfinite(rtol) and 0.0 < rtol < 1.0):
        raise ValueError(f"rtol: must be in (0, 1), got {rtol}")
    times, a_list, h_list = position_matrices(model, duration_s)
    n = model.n_states
    eps_rtol = n * np.finfo(float).eps
    blocks = []
    for a, h in zip(a_list, h_list):
        v = _orth_rows(h, eps_rtol)
        for _ in range(n):
            if v.shape[0] == 0:
                break
            blocks.append(v)
            v = _orth_rows(v @ a, eps_rtol)
    q = np.concatenate(blocks, axis=0)
    # Only the right singular vectors are needed: the full left ones of a tall q (thousands of
    # rows) would cost most of the analysis.
    _, s, vt = np.linalg.svd(q, full_matrices=q.shape[0] < n)
    s = np.concatenate([s, np.zeros(n - s.size)]) if s.size < n else s[:n]
    rel = s / s[0]
    rank = int(np.sum(rel > rtol))
    gap = math.inf if rank == n else float(rel[rank - 1] / max(rel[rank], np.finfo(float).tiny))
    null = vt[rank:].T
    return SomResult(
        dwell_times_s=np.asarray(times),
        singular_values=rel,
        rank=rank,
        n_states=n,
        rtol=float(rtol),
        gap=gap,
        unobservable_share=np.sum(null**2, axis=1),
        labels=model.labels,
    )
