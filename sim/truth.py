"""Ground truth as bus messages: :class:`~activevital.common.messages.SimTruth` at a fixed rate.

One place builds them, for the simulated radar driver (which publishes them on ``sim/truth``) and for
the offline benchmarks (which score against them without a bus). Each message carries the
instantaneous values at its stamp and every breath peak and heartbeat since the previous message, so
that the exact event times survive any rate.
"""

from __future__ import annotations

from activevital.common.messages import Header, SimTruth, vec3

from .geometry import Pose
from .scenario import Scenario
from .world import World


class TruthStream:
    """Builds consecutive :class:`SimTruth` messages for one scenario."""

    def __init__(self, scenario: Scenario, world: World, rate_hz: float = 10.0) -> None:
        if rate_hz <= 0:
            raise ValueError(f"truth rate must be positive, got {rate_hz}")
        self.scenario = scenario
        self.world = world
        self.period_s = 1.0 / rate_hz
        self._next_s = 0.0
        self._last_s = -1e-9
        self._seq = 0

    def due(self, t_s: float, radar_pose: Pose) -> list[SimTruth]:
        """The messages due at or before sensor time ``t_s``, seen from ``radar_pose``."""
        out = []
        while self._next_s <= t_s + 1e-12:
            t = self._next_s
            truth = self.world.truth(t, radar_pose)
            peaks, beats = self.world.events_between(self._last_s, t)
            out.append(
                SimTruth(
                    header=Header(stamp_ns=round(t * 1e9), frame_id="base", seq=self._seq),
                    scenario=self.scenario.name,
                    seed=self.scenario.seed,
                    br_bpm=truth.br_bpm,
                    hr_bpm=truth.hr_bpm,
                    breath_peak_times_ns=[round(p * 1e9) for p in peaks],
                    beat_times_ns=[round(b * 1e9) for b in beats],
                    chest_point_m=vec3(truth.chest_point_m),
                    chest_normal=vec3(truth.chest_normal),
                    radar_position_m=vec3(radar_pose.position_m),
                    range_m=truth.range_m,
                    incidence_deg=truth.incidence_deg,
                    off_axis_deg=truth.off_axis_deg,
                    body_moving=truth.body_moving,
                )
            )
            self._seq += 1
            self._last_s = t
            self._next_s = self._seq * self.period_s
        return out
