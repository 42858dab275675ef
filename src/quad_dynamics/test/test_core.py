"""Tests of quad_dynamics.core.DynamicsCore: the exogenous inputs it samples per step are those of
the parameter methods and schedules (float for float), and the envelope status."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quad_common.frames import quat_rotate_inverse
from quad_dynamics.core import DynamicsCore, EnvelopeParams, EnvironmentParams, Status
from quad_dynamics.plant import InertiaDrift, InitialState, PayloadStep, PlantParams
from quad_dynamics.schedules import ConstantTerm, ScheduleParams, SineTerm, StepTerm
from quad_dynamics.wind import WindParams, make_wind

DT = 1e-3
HOVER = (600.0, 600.0, 600.0, 600.0)


def sines(scale: float) -> ScheduleParams:
    return ScheduleParams(
        terms=tuple(
            SineTerm(axis=i, offset=0.5 * scale, amplitude=3.5 * scale, frequency_hz=f)
            for i, f in enumerate((0.5, 0.3, 0.7))
        )
    )


PLANTS = {
    "constant": PlantParams(ground=False),
    "drift": PlantParams(
        inertia_drift=InertiaDrift(enabled=True, t_start=0.1, t_end=0.4, inertia_end=(3.0, 4.0, 4.0))
    ),
    "drift and payload": PlantParams(
        inertia_drift=InertiaDrift(enabled=True, t_start=0.0, t_end=0.3, inertia_end=(1.0, 4.0, 4.5)),
        payload=PayloadStep(enabled=True, time=0.2505, mass=-0.5, inertia=(0.1, 0.2, 0.3)),
    ),
    "payload": PlantParams(payload=PayloadStep(enabled=True, time=0.25, mass=0.5, inertia=(0.1, 0.0, 0.3))),
}
ENVIRONMENTS = {
    "calm": EnvironmentParams(),
    "constant": EnvironmentParams(
        wind=WindParams(mean=(2.0, 2.0, 2.0)),
        force=ScheduleParams(terms=(ConstantTerm(axis="z", value=-1.5),)),
    ),
    "paper": EnvironmentParams(wind=WindParams(mean=(2.0, 2.0, 2.0)), force=sines(1.0), torque=sines(0.1)),
    "gusts": EnvironmentParams(
        wind=WindParams(gusts=ScheduleParams(terms=(StepTerm(axis="y", t0=0.2, value=1.0),))),
        torque=ScheduleParams(terms=(StepTerm(axis="x", t0=0.3, value=0.2), SineTerm(amplitude=0.1))),
    ),
}


@pytest.mark.parametrize("plant", list(PLANTS))
@pytest.mark.parametrize("env", list(ENVIRONMENTS))
def test_exogenous_inputs_are_the_parameter_functions(plant: str, env: str) -> None:
    prm, environment = PLANTS[plant], ENVIRONMENTS[env]
    duration = 0.5
    core = DynamicsCore(prm, environment, EnvelopeParams(), np.random.default_rng(5), DT, duration)
    # the same draws as the core makes: wind, then force, then torque
    wind = make_wind(environment.wind, np.random.default_rng(5), DT, duration)
    for k in range(int(duration / DT)):
        t = k * DT
        e = core.exogenous
        assert e.wind == wind.step()
        assert e.force == core.force.value(t)
        assert e.torque == core.torque.value(t)
        assert e.mass == prm.mass_at(t)
        assert e.inertia == prm.inertia_at(t)
        core.step(HOVER)
    assert core.k == int(duration / DT) and core.wind.k == core.k + 1
    if plant != "constant":  # the drift and the payload took effect
        assert core.exogenous.inertia != prm.vehicle.inertia


def test_step_status_is_check() -> None:
    # A vehicle spun up and pushed away: every status in turn, each the one check() gives.
    prm = PlantParams(ground=False, initial=InitialState(position=(0.0, 0.0, 10.0)))
    env = EnvironmentParams(
        force=ScheduleParams(terms=(ConstantTerm(axis="x", value=400.0),)),
        torque=ScheduleParams(terms=(ConstantTerm(axis="z", value=200.0),)),
    )
    envelope = EnvelopeParams(max_distance=30.0, max_speed=20.0, max_body_rate=5.0)
    seen = []
    for lim in ({}, {"max_body_rate": 100.0}, {"max_body_rate": 100.0, "max_speed": 1e3}):
        core = DynamicsCore(prm, env, dataclasses.replace(envelope, **lim), np.random.default_rng(0), DT, 5.0)
        status = Status.RUNNING
        while status is Status.RUNNING and core.k < 5000:
            status = core.step(HOVER)
            assert status is core.check()
        seen.append(status)
        x = core.plant.x
        if status is Status.OVERSPIN:
            assert math.hypot(*x[10:13]) > 5.0
        elif status is Status.OVERSPEED:
            assert math.hypot(*x[3:6]) > 20.0
        elif status is Status.FLYAWAY:
            assert math.hypot(*x[0:3]) > 30.0
    assert seen == [Status.OVERSPIN, Status.OVERSPEED, Status.FLYAWAY]
    core = DynamicsCore(prm, EnvironmentParams(), EnvelopeParams(), np.random.default_rng(0), DT, 1.0)
    assert core.step((math.inf, 0.0, 0.0, 0.0)) is Status.NONFINITE is core.check()


def test_truth_is_the_state_with_the_velocity_in_the_body_frame() -> None:
    rng = np.random.default_rng(17)
    core = DynamicsCore(PlantParams(ground=False), EnvironmentParams(), EnvelopeParams(), rng, DT, 1.0)
    for k in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        x = [*rng.normal(size=6), *q, *rng.normal(size=3), *rng.uniform(0.0, 900.0, 4)]
        core.plant.x = [float(v) for v in x]
        core.k = k
        t = core.truth()
        assert t.stamp_ns == k * 1_000_000
        assert t.position == tuple(core.plant.x[0:3])
        assert t.orientation == tuple(core.plant.x[6:10])
        assert t.angular_velocity == tuple(core.plant.x[10:13])
        # float for float the rotation of quad_common.frames (R(q)^T v)
        assert t.linear_velocity == quat_rotate_inverse(t.orientation, tuple(core.plant.x[3:6]))
