"""core.hold and PlantSimulation.step_held: each command acts for the simulated time it was really in force."""
from __future__ import annotations

import numpy as np
import pytest

from antenna_es.core.hold import HeldTorque
from antenna_es.core.plant import PlantParams
from antenna_es.core.power import PowerParams
from antenna_es.core.simulator import PlantSimulation

A, B, C = (0.5, -0.2), (-0.3, 0.4), (0.1, 0.1)


def _sim(rate_hz: float = 500.0, physics_rate_hz: float = 1000.0) -> PlantSimulation:
    return PlantSimulation(PlantParams(), PowerParams(), rate_hz, physics_rate_hz, [0.5, 1.0], [0.0, 0.0], 0)


def test_pieces_split_an_interval_where_commands_took_effect():
    held = HeldTorque(A)
    held.arrive(0.0013, *B)
    held.arrive(0.0017, *C)
    held.arrive(0.0031, *A)                          # after the interval: pending, not in force yet
    parts = held.pieces(0.001, 0.002)
    assert [tau for _, tau in parts] == [A, B, C]
    np.testing.assert_allclose([d for d, _ in parts], [0.0003, 0.0004, 0.0003], atol=1e-15)
    assert held.torque == C and held.pending == 1
    assert [tau for _, tau in held.pieces(0.002, 0.003)] == [C]     # quiet: the torque in force throughout
    assert [tau for _, tau in held.pieces(0.003, 0.004)] == [C, A]


def test_an_arrival_never_books_before_an_earlier_one_or_the_time_handed_out():
    held = HeldTorque(A)
    held.pieces(0.0, 0.002)
    assert held.arrive(0.001, *B) == 0.002           # already integrated past it: in force from now
    assert held.arrive(0.0015, *C) == 0.002          # out of order on the clock: not before the last one
    assert held.pieces(0.002, 0.003) == [(0.001, C)]  # both at 0.002: the later one wins, nothing in between


def test_collapse_puts_commands_of_unsimulated_wall_time_at_the_restart():
    held = HeldTorque(A)
    held.arrive(0.004, *B)
    held.arrive(0.009, *C)                           # booked far ahead: the plant paused or fell behind
    held.collapse(0.002)
    assert held.pending == 1
    assert held.pieces(0.002, 0.003) == [(pytest.approx(0.001), C)]


def test_step_held_with_commands_at_period_starts_is_step_exactly():
    """No command inside a period: the same RK4 steps as the lockstep path (core.loop), bit for bit."""
    a, b = _sim(), _sim()
    held = HeldTorque()
    for k, tau in enumerate([A, B, B, C, A]):
        a.hold(*tau)
        a.step()
        held.arrive(b.t, *tau)
        b.step_held(held)
        assert b.k == k + 1 and b.torque == tau
    np.testing.assert_array_equal(a.traj.x, b.traj.x)


@pytest.mark.parametrize('at', [0.3, 0.5, 0.93])          # share of the period when the command arrived
def test_a_command_arriving_mid_period_acts_from_its_arrival(at):
    """Against a fine integration with the switch at the arrival; the old behaviour (the latest
    command over the whole period) is far off."""
    coarse, fine, latest = _sim(), _sim(500.0, 500.0 * 400), _sim()
    period = 1.0 / 500.0
    for sim in (coarse, fine, latest):
        sim.hold(*A)
        sim.step()
    for sim in (coarse, fine):
        held = HeldTorque(A)
        held.arrive(sim.t + at * period, *B)
        for _ in range(3):
            sim.step_held(held)
    latest.hold(*B)
    for _ in range(3):
        latest.step()
    exact = fine.traj.x[:, 0]
    err = np.abs(coarse.traj.x[:, 0] - exact).max()
    off = np.abs(latest.traj.x[:, 0] - exact).max()
    assert err < 1e-9 and off > 1e3 * err, (err, off)


def test_periods_stepped_late_and_back_to_back_give_the_trajectory_of_periods_stepped_on_time():
    """A plant that integrates late (two periods at once) with arrivals booked at their times ends
    where one stepping each period on time ends: what counts is when each command was in force."""
    period = 1.0 / 500.0
    arrivals = [(0.6, A), (1.7, B), (2.1, C), (2.2, A), (3.9, B)]    # in periods
    on_time, late = _sim(), _sim()
    held_on, held_late = HeldTorque(), HeldTorque()
    for k in range(5):
        for at, tau in arrivals:                     # on time: each arrival is known by its period's end
            if k <= at < k + 1:
                held_on.arrive(at * period, *tau)
        on_time.step_held(held_on)
    for at, tau in arrivals:                         # late: every arrival booked before any stepping
        held_late.arrive(at * period, *tau)
    for _ in range(5):
        late.step_held(held_late)
    np.testing.assert_array_equal(on_time.traj.x, late.traj.x)
    assert late.torque == B
