"""Options of the simulation stages (SI), below the scenario schema.

:class:`ClosingOptions` drives the closing, on either path: :func:`orchestrator.sim.closing.close_grasp`
(dynamic relaxation) and :func:`orchestrator.sim.quasistatic.close_quasistatic` (static equilibria
by Newton), whose numerics are :class:`QuasiStaticOptions`; the execution side
takes :class:`DriveModel`, :class:`SensorModel`, :class:`DesignSpec`, :class:`CarryPath` and
:class:`ExecutionOptions`. Field names are those of the scenario file (``simulation.step`` is
``ClosingOptions.step``, ``execution.sensor.lag`` is ``SensorModel.lag``); the scenario schema
(:mod:`orchestrator.run.scenario`) takes its defaults from here and
:mod:`orchestrator.run.resolve` converts the user's units (mm, deg) into these SI options once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: peak acceleration of a rest-to-rest quintic over a distance d in a time T: QUINTIC_PEAK * d / T^2
QUINTIC_PEAK = 10.0 / math.sqrt(3.0)

#: The Barrett BH8-280's fingertip closing speed, m/s: the hand closes a finger over its whole range
#: (inner joint 140 deg, outer joint coupled 1:3) in about 1 s (its top finger speed, 140 deg/s at the
#: inner joint: orchestrator.kinematics.trajectory.FINGER_VMAX). Through the finger's planar
#: kinematics (A2 = 70 mm, A3 = 50 mm, Phi3 = 42 deg, orchestrator.kinematics.hand.planar_points) the
#: tip centre then moves at 0.22-0.30 m/s over the range, 0.26 m/s on average (tests check).
BH8_FINGERTIP_SPEED = 0.26


@dataclass(frozen=True)
class ClosingOptions:
    """Numerics and tolerances of the closing and of the lift check (SI)."""

    step: float = 1e-3               # s, communication step
    approach_gap: float = 2e-3       # m, initial clearance between fingertip and surface
    approach_speed: float = 0.02     # m/s, until `slow_zone` before the expected contact
    slow_zone: float = 0.6e-3        # m
    touch_speed: float = 0.001       # m/s, the last `slow_zone` before contact
    squeeze_speed: float = 0.002     # m/s
    min_increment: float = 1e-6      # m, smallest closing increment between two settled states
    max_increment: float = 2e-5      # m, largest one
    force_cap: float = 20.0          # N, per finger: closing speed falls to zero there
    safety: float = 2.0              # holding capacity (holding_capacity) over the weight
    max_depth: float = 0.02          # m, largest advance past the touching point
    window: float = 0.05             # s, equilibrium window
    force_tol: float = 0.05          # of the weight
    energy_tol: float = 1e-4         # of weight x radius
    band_tol: float = 0.01           # largest relative change of a normal force over the window
    end_time: float = 6.0            # s, give up after this
    lift_drop: float = 0.01          # m, how far the table is lowered
    lift_time: float = 0.3           # s, lowering time
    lift_hold: float = 0.5           # s, hold after lowering
    slip_tol: float = 2e-3           # m
    creep_tol: float = 2e-5          # m/s, largest sliding speed of the object at the end of the lift hold
    # The physical closing duration of either path: the largest fingertip advance from the start of
    # the closing (approach_gap outside the contact) to the threshold state, over this speed. The
    # dynamic path's own times are pseudo-times (inertia scaled by massScale); the quasi-static path
    # has no time at all.
    finger_speed: float = BH8_FINGERTIP_SPEED  # m/s
    # Numerical relaxation: damping that only shapes the transient (the static thresholds do not
    # depend on it; tests check). The paper's gamma is not given; these make the object's rigid
    # motion between the fingers about critically damped with the scaled inertia.
    gamma: float = 1000.0            # N s / m^2, contact damping constant of eq. 8
    c_t: float = 300.0               # N s / m, tangential stick damping of eq. 10
    fCrit: float = 50.0              # Hz, fingertip motion filter
    cTable: float = 300.0            # N s / m per node, table damping


@dataclass(frozen=True)
class QuasiStaticOptions:
    """Numerics of the quasi-static closing (:func:`orchestrator.sim.quasistatic.close_quasistatic`, SI).

    The closing logic itself (increments, safety factor, lift drop, slip tolerance) is the dynamic
    path's, from :class:`ClosingOptions`; these only say how each static equilibrium is solved.
    """

    force_tol: float = 1e-6          # of the weight: largest node force imbalance of an equilibrium
    max_iterations: int = 60         # Newton (chord) iterations per load step
    max_jacobians: int = 4           # Jacobian evaluations per load step
    fd_step: float = 1e-8            # m, forward-difference step of the Jacobian
    regularisation: float = 1e-8     # Levenberg term, relative to the stiffness diagonal
    jacobian_rate: float = 0.6       # refresh a reused Jacobian when |r| falls by less than this factor per iteration
    max_step: float = 2e-4           # m, largest node displacement per Newton iteration
    max_bisections: int = 6          # halvings of a load step whose Newton fails
    max_failures: int = 8            # failed Newton solves per closing before giving up (then the fallback)
    pattern_margin: float = 2e-5     # m, the nodes of facets closer than this to contact are coupled in the Jacobian
    touch_advance: float | None = None  # m past the touching point of the first settled state; None: the
    #                                     dynamic closing's overshoot (its fingertip filter's lag), emulated
    lift_first_step: float = 1e-6    # m, first lowering of the table in the lift continuation (then x4 per step)
    fallback: bool = True            # run the dynamic closing when no static equilibrium is found


@dataclass(frozen=True)
class DriveModel:
    """Finger actuator along the closing direction (FMU clock)."""

    drive_tau: float = 0.05      # s, first-order position servo of the fingertip advance (orchestrator side)
    drive_filter: float = 50.0   # Hz, the FMU's critically damped fingertip filter (its fCrit parameter)


@dataclass(frozen=True)
class SensorModel:
    """Finger force sensor (strain gauges): measured = lag(fn) + bias + noise."""

    noise: float = 0.002       # N, standard deviation of white noise per controller sample
    bias: float = 0.003        # N, constant offset, same sign on every finger (fingers under-squeeze by it)
    lag: float = 0.01          # s, first-order lag time constant
    seed: int = 0              # RNG seed of the noise


@dataclass(frozen=True)
class DesignSpec:
    """What the force controller's design must meet."""

    rate: float = 200.0              # Hz, controller rate (FMU clock); the FMU is stepped at 1 kHz
    series: float = 0.5              # design stiffness = series * k_c (opposed finger in series)
    min_gain_margin: float = 10.0    # dB, minimum gain margin of the design
    min_phase_margin: float = 55.0   # deg, minimum phase margin of the design
    bound_gain_margin: float = 6.0   # dB, minimum gain margin at the stiffness bounds (k_c with E + 20 %)
    bound_phase_margin: float = 40.0  # deg
    max_crossover: float = 1.2       # Hz, keep the loop below the object's rigid-body mode in the FMU (~5 Hz)


@dataclass(frozen=True)
class CarryPath:
    """Pick and place: up, across (+x), down; physical lengths, emulated by their loads
    (:mod:`orchestrator.sim.execution.emulator`)."""

    up: float = 0.2                  # m, physical
    across: float = 0.3              # m, physical
    peak_acceleration: float = 2.0   # m/s^2, physical peak acceleration of every segment
    segment_time: float = 0.5        # s, FMU clock, per segment
    hold: float = 0.15               # s, FMU clock, pause after each segment
    table_drop: float = 0.01         # m, the table is lowered this much during the lift

    def physical_times(self) -> dict:
        return {"up_s": math.sqrt(QUINTIC_PEAK * self.up / self.peak_acceleration),
                "across_s": math.sqrt(QUINTIC_PEAK * self.across / self.peak_acceleration)}


@dataclass(frozen=True)
class ExecutionOptions:
    """Numerics, phases and success criteria of the emulated execution (SI, FMU clock)."""

    step: float = 1e-3               # s, FMU communication step
    approach_time: float = 0.12      # s, position-controlled move from the approach start to the contacts
    ramp_time: float = 0.25          # s, force reference ramp (smoothstep) from 0 to the thresholds
    force_time: float = 1.6          # s, give up settling after this (from the start of force control)
    settle_band: float = 0.05        # relative, true force vs threshold
    settle_window: float = 0.1       # s
    carry_band: float = 0.25         # relative, true force vs threshold during lift/carry/set-down
    slip_tol: float = 2e-3           # m, accumulated slip per finger during the carry
    drop_tol: float = 2e-3           # m, COM displacement relative to the fingertip centroid
    release_time: float = 0.1        # s, force reference to 0 and fingers back by 1 mm
    max_advance: float = 0.01        # m, anti-windup clamp of the commanded advance past the contact
    approach_gap: float = 2e-3       # m, clearance between fingertip and surface at the approach start
    # FMU numerics (relaxation damping, as the closing's; they shape transients only)
    gamma: float = 2000.0            # N s / m^2, contact damping constant of eq. 8
    c_t: float = 300.0               # N s / m, tangential stick damping of eq. 10
    cTable: float = 300.0            # N s / m per node, table damping
