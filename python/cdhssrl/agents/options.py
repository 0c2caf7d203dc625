"""Options of the hierarchical agent and their termination (paper Eq. 14 + threshold).

The options are the robot's physical modes: ``WATER`` (0), ``TRANSITION`` (1) and ``LAND``
(2). The environment runs with ``mode_control="agent"`` and executes, every control step,
``{"mode": o, "command": a_safe}`` with ``o`` the option in force.

Termination ``beta(s) in {0, 1}``, evaluated on the state ``s`` reached after every
environment step (and forced at episode start). The option in force ``o`` ends
(``beta = 1``) when any of these holds, checked in this order (the first gives the reason):

(a) ``"enter_transition"``: the robot ENTERED the transition region: the domain under the
    robot (``info["domain"]``, the environment's domain of the robot's cell) is ``transition`` now and
    was ``water`` or ``land`` before the step. Staying inside the transition region does
    not fire again; leaving it does not fire (a waypoint or the threshold does then).
(b) ``"waypoint"``: the robot reached a waypoint: the guidance's next-waypoint index
    (``info["waypoint_index"]``) increased during the step while the plan stayed the same
    (``info["plan_version"]`` unchanged). A replan resets the index to 0: that is not a
    waypoint reached.
(c) ``"threshold"``: with ``p = pi_H(.|s)``, ``p[o] < termination_threshold * max(p)``:
    the high-level policy now prefers another option by more than the factor
    ``1 / termination_threshold``. ``termination_threshold`` is in ``(0, 1]`` (default
    0.5; the paper studies 0.3 .. 0.9). A higher threshold terminates more readily: at 1
    any option that is not (one of) the most probable ends at once.

(d) ``"deadlock"`` (an extension, not in the paper): the robot made no progress along the
    plan for ``deadlock_steps`` consecutive steps while in the mode the option asks for
    (the safety projection cancels the command, or the mode cannot climb the ground
    there: land mode on a steep bank). The next option excludes the stalled one
    (:func:`exclude_option`) and is held for ``hold_steps`` steps, during which only a new
    deadlock ends it (see :class:`OptionTracker`).
(e) ``"timeout"`` (an extension, OFF by default, not in the paper): the option has run
    ``max_option_steps`` steps. ``None`` (default) keeps the paper's rule (a)-(c).

Plus ``"start"`` at the first step of an episode. At a termination ``pi_H`` picks the
next option at ``s`` (sampled during training, argmax in evaluation); it may pick the
same option again (a new option execution begins either way; a *switch* is counted only
when the option changes).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["LAND", "N_OPTIONS", "OPTION_NAMES", "REASONS", "TRANSITION", "WATER", "OptionTracker",
           "check_threshold", "exclude_option", "termination_reason"]

WATER, TRANSITION, LAND = 0, 1, 2
N_OPTIONS = 3
OPTION_NAMES = ("water", "transition", "land")
#: Termination reasons (``None``: the option continues).
REASONS = ("start", "enter_transition", "waypoint", "threshold", "timeout", "deadlock")


def check_threshold(threshold: Any) -> float:
    """Validates ``termination_threshold`` (a number in ``(0, 1]``)."""
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float, np.floating)):
        raise ValueError(f"termination_threshold: expected a number in (0, 1], got {threshold!r}")
    t = float(threshold)
    if not 0.0 < t <= 1.0:
        raise ValueError(f"termination_threshold: expected a number in (0, 1], got {threshold!r}")
    return t


def exclude_option(probs: np.ndarray, option: int) -> np.ndarray:
    """``probs`` (``pi_H(.|s)``) with ``option`` removed and the rest renormalised (uniform
    over the others when they carry no mass): the choice after a deadlock."""
    p = np.array(probs, dtype=np.float64).reshape(-1)
    if not 0 <= int(option) < p.size:
        raise ValueError(f"option: expected an index in 0..{p.size - 1}, got {option!r}")
    p[int(option)] = 0.0
    total = p.sum()
    if not total > 0.0:
        p = np.ones_like(p)
        p[int(option)] = 0.0
        total = p.sum()
    return p / total


def termination_reason(prev_domain: int, domain: int, prev_waypoint: int, waypoint: int, same_plan: bool,
                       probs: np.ndarray | None, option: int, threshold: float) -> str | None:
    """The termination rule of the module docstring for one step (``None``: continue).

    Args:
        prev_domain, domain: domain under the robot before and after the step (0, 1, 2).
        prev_waypoint, waypoint: next-waypoint index before and after the step.
        same_plan: whether the plan did not change during the step.
        probs: ``pi_H(.|s)`` at the new state (``None`` skips the threshold test).
        option: the option in force.
        threshold: ``termination_threshold`` in ``(0, 1]``.
    """
    if domain == TRANSITION and prev_domain in (WATER, LAND):
        return "enter_transition"
    if same_plan and waypoint > prev_waypoint:
        return "waypoint"
    if probs is not None and probs[option] < threshold * probs.max():
        return "threshold"
    return None


class OptionTracker:
    """The termination rule for ``n`` environments at once, from what the environments
    report in ``info`` (``domain``, ``waypoint_index``, ``plan_version``): no private
    environment state, so it works under wrappers and vector environments alike.

    The training loop (all ``n`` members of a vector environment) and the evaluation
    policy (``n = 1``) both use it, so the rule is the same code in both::

        tracker.reset(i, info_i)                    # after a reset of member i: "start"
        ... step ...
        reasons = tracker.step(domain, waypoint, plan, probs, options, stuck)

    ``stuck`` (bool per member: the step made no progress, as the caller judges it) feeds
    the deadlock rule (an extension, see ``deadlock_steps``): after ``deadlock_steps``
    stuck steps in a row the option ends with reason ``"deadlock"``, so ``pi_H`` chooses
    again (excluding the stalled option: :func:`exclude_option`) instead of the low level
    pushing into a constraint or a bank for ever. ``None`` disables it. ``hold_steps``:
    after a deadlock the next option runs at least this many steps unless it deadlocks
    too (rules (a)-(c) and the timeout are suspended meanwhile, so the threshold rule
    cannot hand the robot straight back to the stalled option); 0 (default): no hold.
    """

    def __init__(self, threshold: float = 0.5, max_option_steps: int | None = None, n: int = 1,
                 deadlock_steps: int | None = None, hold_steps: int = 0) -> None:
        self.threshold = check_threshold(threshold)
        if isinstance(hold_steps, bool) or not isinstance(hold_steps, (int, np.integer)) or hold_steps < 0:
            raise ValueError(f"hold_steps: expected an integer >= 0, got {hold_steps!r}")
        self.hold_steps = int(hold_steps)
        for name, v in (("max_option_steps", max_option_steps), ("deadlock_steps", deadlock_steps)):
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1):
                raise ValueError(f"{name}: expected None or an integer >= 1, got {v!r}")
        self.max_option_steps = None if max_option_steps is None else int(max_option_steps)
        self.deadlock_steps = None if deadlock_steps is None else int(deadlock_steps)
        self.n = int(n)
        self.k = np.zeros(self.n, dtype=np.int64)
        self.stuck = np.zeros(self.n, dtype=np.int64)
        self.domain = np.zeros(self.n, dtype=np.int64)
        self.waypoint = np.zeros(self.n, dtype=np.int64)
        self.plan = np.zeros(self.n, dtype=np.int64)
        self.hold = np.zeros(self.n, dtype=np.int64)

    def reset(self, i: int, info: Any) -> str:
        """Member ``i`` started an episode (``info``: its reset info)."""
        self.domain[i] = int(info["domain"])
        self.waypoint[i] = int(info.get("waypoint_index", 0))
        self.plan[i] = int(info.get("plan_version", 0))
        self.k[i] = 0
        self.stuck[i] = 0
        self.hold[i] = 0
        return "start"

    def step(self, domain: np.ndarray, waypoint: np.ndarray, plan: np.ndarray, probs: np.ndarray | None,
             options: np.ndarray, stuck: np.ndarray | None = None) -> list[str | None]:
        """Reasons the options in force end after this step (``None``: continues), per member;
        a returned reason starts the count of the member's next option."""
        domain = np.asarray(domain, dtype=np.int64).reshape(self.n)
        waypoint = np.asarray(waypoint, dtype=np.int64).reshape(self.n)
        plan = np.asarray(plan, dtype=np.int64).reshape(self.n)
        self.k += 1
        if stuck is not None:
            st = np.asarray(stuck, dtype=bool).reshape(self.n)
            self.stuck = np.where(st, self.stuck + 1, 0)
        out: list[str | None] = []
        for i in range(self.n):
            held = self.hold[i] > 0
            reason = None if held else termination_reason(
                int(self.domain[i]), int(domain[i]), int(self.waypoint[i]), int(waypoint[i]),
                bool(plan[i] == self.plan[i]), None if probs is None else probs[i], int(options[i]), self.threshold)
            if reason is None and self.deadlock_steps is not None and self.stuck[i] >= self.deadlock_steps:
                reason = "deadlock"
            if reason is None and not held and self.max_option_steps is not None and self.k[i] >= self.max_option_steps:
                reason = "timeout"
            self.hold[i] = max(int(self.hold[i]) - 1, 0)
            if reason is not None:
                self.k[i] = 0
                self.stuck[i] = 0
                self.hold[i] = self.hold_steps if reason == "deadlock" else 0
            out.append(reason)
        self.domain[:], self.waypoint[:], self.plan[:] = domain, waypoint, plan
        return out
