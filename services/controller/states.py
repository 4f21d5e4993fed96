"""The alignment state machine: idle, acquire, approach, align, hold, realign, lost.

- ``idle``: the controller cannot act yet (no camera intrinsics or no arm state).
- ``acquire``: waiting for the first valid chest anchor.
- ``approach``: far from the aligned pose (more than the approach band); moving.
- ``align``: near the aligned pose; moving in steps until inside the dead band.
- ``hold``: inside the dead band and the arm has settled: the measurement runs, nothing moves.
- ``realign``: in hold, the anchor left the dead band for longer than ``realign_after_s``; moving.
- ``lost``: a valid anchor was seen, but none within the anchor's maximum age; motion stopped.

Oscillation is prevented by a settle hysteresis [A]: hold is entered only after ``settle_anchors``
consecutive aligned anchors *and* an arm that reports no motion, and left only after the anchor has
been outside the dead band continuously for ``realign_after_s``. While it holds (:attr:`holding`), the
controller judges "aligned" against dead bands ``hold_band_factor`` (2) times wider [A]: postural sway
(1-3 mm, 1-2 degrees) and keypoint noise then leave the arm still, and every move the arm spares is a
window the vitals chain need not flag ``arm_motion`` (SIMULATED, development seeds 1000 and 1100, 8
active subjects each: windows flagged ``arm_motion`` among the 16 scored after hold 43 -> 0 and
55 -> 0 of 128, coverage of our gate 45 -> 47 % and 20 -> 39 %; docs/results.md). A realign still aims into the narrow band.

Staleness (``anchor_fresh``) is judged by the caller against the expected anchor stream (its rate and
latency, :attr:`~activevital.services.controller.core.Controller.stale_after_ns`), not a fixed age, so a
slow keypoint model (3 Hz, 0.3 s old) does not read as a loss between two anchors. A real loss still
stops the arm; when anchors come back, a controller that was holding returns to hold on the first
aligned anchor if the arm has not moved since (it was stopped the whole time): the short loss does not
cost a re-alignment [A]. While holding, the controller allows the newest anchor to be
``hold_lost_after_s`` (3 s) old before lost, where a moving arm allows latency + 3 periods (1.4 s at
ViTPose-B's rate): an occluded torso keypoint (0.5-2 s) flapped hold to lost about four times a minute
(SIMULATED, development seeds 1000 and 1100, 8 active subjects each: state changes after the first hold
30 -> 0 and 48 -> 2).
"""

from __future__ import annotations

from collections import deque

from activevital.common.messages import ControllerState

MOVING_STATES = frozenset({ControllerState.APPROACH, ControllerState.ALIGN, ControllerState.REALIGN})


class AlignmentStateMachine:
    """Decides the controller state from what one control step knows.

    Parameters
    ----------
    settle_anchors
        [-] consecutive aligned anchors needed before hold.
    realign_after_s
        [s] how long the anchor must stay outside the dead band before hold gives way to realign.
    """

    def __init__(self, settle_anchors: int, realign_after_s: float) -> None:
        if settle_anchors < 1:
            raise ValueError(f"settle_anchors must be at least 1, got {settle_anchors}")
        if realign_after_s < 0:
            raise ValueError(f"realign_after_s must be non-negative, got {realign_after_s}")
        self.settle_anchors = settle_anchors
        self.realign_after_ns = round(realign_after_s * 1e9)
        self.state = ControllerState.IDLE
        self.transitions: deque[tuple[int, ControllerState, ControllerState]] = deque(maxlen=256)
        self._aligned_count = 0
        self._drift_since_ns: int | None = None
        self._held_before_lost = False

    def update(
        self,
        now_ns: int,
        *,
        ready: bool,
        anchor_fresh: bool,
        anchor_ever_valid: bool,
        new_anchor: bool,
        aligned: bool,
        far: bool,
        arm_settled: bool,
        moves: bool = True,
    ) -> ControllerState:
        """Advance one control step and return the new state.

        Parameters
        ----------
        now_ns
            [ns] sensor time of the step.
        ready
            [-] camera intrinsics and an arm state are known.
        anchor_fresh
            [-] a valid anchor is younger than the maximum age.
        anchor_ever_valid
            [-] a valid anchor has been seen since start.
        new_anchor
            [-] a valid anchor arrived since the previous step (``aligned`` and ``far`` describe it).
        aligned
            [-] the latest anchor is inside the dead band on every axis.
        far
            [-] the latest anchor asks for a move longer than the approach band.
        arm_settled
            [-] the arm reports no motion.
        moves
            [-] False for the static paradigm: a fresh anchor means hold, nothing else.
        """
        self._set(
            now_ns,
            self._next(
                now_ns, ready, anchor_fresh, anchor_ever_valid, new_anchor, aligned, far, arm_settled, moves
            ),
        )
        return self.state

    def _next(
        self,
        now_ns: int,
        ready: bool,
        anchor_fresh: bool,
        anchor_ever_valid: bool,
        new_anchor: bool,
        aligned: bool,
        far: bool,
        arm_settled: bool,
        moves: bool,
    ) -> ControllerState:
        if not ready:
            return ControllerState.IDLE
        if not anchor_fresh:
            if not anchor_ever_valid:
                return ControllerState.ACQUIRE
            if self.state is not ControllerState.LOST:
                self._held_before_lost = self.state is ControllerState.HOLD
            return ControllerState.LOST
        if not moves:
            return ControllerState.HOLD
        if self.state is ControllerState.LOST and self._held_before_lost and aligned and arm_settled:
            return ControllerState.HOLD
        if self.state is ControllerState.HOLD:
            if aligned:
                self._drift_since_ns = None
                return ControllerState.HOLD
            if self._drift_since_ns is None:
                self._drift_since_ns = now_ns
            if now_ns - self._drift_since_ns >= self.realign_after_ns:
                return ControllerState.APPROACH if far else ControllerState.REALIGN
            return ControllerState.HOLD
        if aligned:
            if new_anchor:
                self._aligned_count += 1
            if self._aligned_count >= self.settle_anchors and arm_settled:
                return ControllerState.HOLD
            return self.state if self.state in MOVING_STATES else ControllerState.ALIGN
        self._aligned_count = 0
        if far:
            return ControllerState.APPROACH
        return ControllerState.REALIGN if self.state is ControllerState.REALIGN else ControllerState.ALIGN

    def _set(self, now_ns: int, state: ControllerState) -> None:
        if state is self.state:
            return
        self.transitions.append((now_ns, self.state, state))
        if state is ControllerState.HOLD or self.state is ControllerState.HOLD:
            self._drift_since_ns = None
        if state not in MOVING_STATES:
            self._aligned_count = 0
        if state is not ControllerState.LOST:
            self._held_before_lost = False
        self.state = state

    @property
    def holding(self) -> bool:
        """True in hold, and in a loss of the anchor that interrupted a hold (hold resumes from it)."""
        return self.state is ControllerState.HOLD or (
            self.state is ControllerState.LOST and self._held_before_lost
        )

    @property
    def moving(self) -> bool:
        """True in the states that command motion."""
        return self.state in MOVING_STATES
