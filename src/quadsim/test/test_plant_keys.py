"""The two keys the robustness benchmark stresses: ``plant.rotor_efficiency`` (a rotor's thrust and
drag torque scaled down from a time) and ``sensors.measured.delay`` (the controllers see the
measured state D late). Closed forms on the plant and the sensor suite, the batched loop against
the direct loop, and the defaults leaving every flight unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.params import ParameterError, from_mapping
from quad_dynamics.core import DynamicsCore, EnvelopeParams, EnvironmentParams
from quad_dynamics.plant import Exogenous, Plant, PlantParams, RotorEfficiency
from quad_sensors.sensors import SensorSuite, SensorSuiteParams
from quadsim.sim.batch import fly_batch, unsupported
from quadsim.sim.flight import fly
from quadsim.sim.scenario import ScenarioError, load_scenario
from quadsim.study.sweep import run_metrics

DT = 1e-3


def _exo(prm: PlantParams) -> Exogenous:
    return Exogenous((0.0,) * 3, (0.0,) * 3, (0.0,) * 3, prm.vehicle.mass, prm.vehicle.inertia)


def test_rotor_efficiency_scales_each_rotors_thrust_and_drag_torque() -> None:
    """With rotor 1 at 0.6 and rotor 3 at 0.9 and equal speeds w: U1 = alpha w^2 (0.6 + 1 + 0.9 + 1),
    U3 = l alpha w^2 (0.9 - 0.6), U4 = alpha_d w^2 (0.6 - 1 + 0.9 - 1), U2 = 0."""
    eff = (0.6, 1.0, 0.9, 1.0)
    prm = PlantParams(ground=False)
    plant = Plant(prm, DT)
    plant.efficiency = eff
    w = 400.0
    plant.step((w, w, w, w), _exo(prm))
    v = prm.vehicle
    s = w * w
    assert plant.thrust == pytest.approx(v.lift_coefficient * s * sum(eff), rel=1e-14)
    assert plant.torque[0] == pytest.approx(0.0, abs=1e-12)
    assert plant.torque[1] == pytest.approx(v.arm_length * v.lift_coefficient * s * (0.9 - 0.6), rel=1e-12)
    u4 = v.drag_torque_coefficient * s * (0.6 - 1.0 + 0.9 - 1.0)
    assert plant.torque[2] == pytest.approx(u4, rel=1e-12)


def test_rotor_efficiency_acts_from_its_time_and_the_default_changes_nothing() -> None:
    """The core hands the factors to the plant at the first step with k dt >= time (here 0.25 s:
    step 250), not before; the default (disabled) leaves the state equal to a plant without the key."""
    env, env_lim = EnvironmentParams(), EnvelopeParams()
    eff = {"enabled": True, "time": 0.25, "factors": [0.5, 1, 1, 1]}
    on = from_mapping(PlantParams, {"ground": False, "rotor_efficiency": eff})
    core = DynamicsCore(on, env, env_lim, np.random.default_rng(0), DT, 1.0)
    off = DynamicsCore(PlantParams(ground=False), env, env_lim, np.random.default_rng(0), DT, 1.0)
    cmd = (300.0, 300.0, 300.0, 300.0)
    for k in range(300):
        assert (core.plant.efficiency is not None) == (k >= 250)
        core.step(cmd)
        off.step(cmd)
        if k < 250:
            assert core.plant.x == off.plant.x
    assert core.plant.x != off.plant.x
    assert RotorEfficiency().first_step(DT) is None
    assert RotorEfficiency(enabled=True, time=0.25).first_step(DT) == 250


def test_rotor_efficiency_refuses_a_factor_outside_0_1() -> None:
    with pytest.raises(ScenarioError, match=r"rotor_efficiency\.factors\[2\].*\[0, 1\]"):
        load_scenario("hover", ["plant.rotor_efficiency={enabled: true, factors: [1, 1, 1.2, 1]}"])


def test_rotor_efficiency_batches_bit_for_bit() -> None:
    """The batched loop applies the factors at the same step: every metric equal to the direct loop's,
    for vehicles losing 10-60 % of rotor 2 at different times."""
    scs = [
        load_scenario(
            "hover-disturbed",
            [
                "controller.type=adaptive",
                "sensors.measured={source: truth, rate_hz: 1000.0}",
                f"plant.rotor_efficiency={{enabled: true, time: {4.0 + i}, "
                f"factors: [1, {0.9 - 0.1 * i}, 1, 1]}}",
                f"seed={i}",
            ],
            duration=8.0,
        )
        for i in range(6)
    ]
    assert unsupported(scs[0]) is None
    batched = fly_batch(scs)
    for sc, rb in zip(scs, batched, strict=True):
        rows = run_metrics(fly(sc)), run_metrics(rb)
        assert rows[0].keys() == rows[1].keys()
        for key in rows[0]:
            a, b = rows[0][key], rows[1][key]
            assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), key


def _suite(delay: float, rate: float = 1000.0) -> SensorSuite:
    prm = from_mapping(SensorSuiteParams, {"measured": {"source": "truth", "rate_hz": rate, "delay": delay}})
    return SensorSuite(prm, np.random.default_rng(0), DT)


def _truth(k: int):
    from quad_common.wire import Odom

    return Odom(k * 1_000_000, (0.001 * k, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_measured_delay_delivers_the_state_of_step_k_minus_d_stamped_k() -> None:
    """D = 20 ms at 1 kHz: the odometry of step k carries the truth of step k - 20 (that of step 0
    before 20 steps have passed) with the stamp of step k; at 100 Hz outputs the line is in outputs."""
    suite = _suite(0.02)
    for k in range(60):
        odom = suite.step(k, _truth(k), (0.0, 0.0, 0.0)).measured
        assert odom.stamp_ns == k * 1_000_000
        assert odom.position == _truth(max(k - 20, 0)).position
    slow = _suite(0.03, rate=100.0)
    for k in range(0, 100):
        odom = slow.step(k, _truth(k), (0.0, 0.0, 0.0)).measured
        if k % 10 == 0:
            assert odom.stamp_ns == k * 1_000_000
            assert odom.position == _truth(max(k - 30, 0)).position
        else:
            assert odom is None


def test_measured_delay_refuses_a_fraction_of_an_output_period() -> None:
    with pytest.raises(ParameterError, match=r"measured\.delay"):
        _suite(0.015, rate=100.0)
    with pytest.raises(ScenarioError, match=r"sensors\.measured\.delay"):
        load_scenario("hover", ["sensors.measured.delay=0.0005"])


def test_measured_delay_default_changes_no_flight_and_a_delay_slows_the_response() -> None:
    """delay 0 flies the same floats as the scenario without the key; 30 ms of delay on hover changes
    the flight (and is flown on the single loop, the batched path says why)."""
    base = fly(load_scenario("hover", duration=3.0))
    zero = fly(load_scenario("hover", ["sensors.measured.delay=0.0"], duration=3.0))
    assert base.log.position == zero.log.position
    late = fly(load_scenario("hover", ["sensors.measured.delay=0.03"], duration=3.0))
    assert late.log.position != base.log.position


@pytest.mark.parametrize("rate", [1000.0, 250.0])
@pytest.mark.parametrize("controller", ["pd", "adaptive"])
def test_measured_delay_batches_bit_for_bit(rate: float, controller: str) -> None:
    """The batched loop's delay line gives the direct loop's floats: two plants per batch (one delay
    per batch: it is part of the structure), delays 0, 20 and 60 ms."""
    for delay in (0.0, 0.02, 0.06):
        scs = [
            load_scenario(
                "hover",
                [
                    f"sensors.measured.rate_hz={rate}",
                    f"sensors.measured.delay={delay}",
                    f"plant.vehicle.mass={m}",
                ],
                controller=controller,
                duration=3.0,
            )
            for m in (5.0, 5.4)
        ]
        assert unsupported(scs[0]) is None
        for sc, rb in zip(scs, fly_batch(scs), strict=True):
            assert run_metrics(fly(sc)) == run_metrics(rb)


def test_a_bag_of_a_scenario_without_the_new_keys_holds_the_scenario_without_them() -> None:
    """The scenario a bag holds (to_mapping's compact form) leaves out rotor_efficiency and delay at
    their defaults, so existing scenarios' bags keep their bytes; set, they are there and load back."""
    from quad_common.params import to_mapping
    from quadsim.sim.scenario import scenario_from_mapping

    plain = to_mapping(load_scenario("hover"), compact=True)
    assert "rotor_efficiency" not in plain["plant"] and "delay" not in plain["sensors"]["measured"]
    assert "rotor_efficiency" in to_mapping(load_scenario("hover"))["plant"]  # the complete form keeps it
    used = load_scenario(
        "hover",
        ["sensors.measured.delay=0.01", "plant.rotor_efficiency={enabled: true, factors: [0.5, 1, 1, 1]}"],
    )
    back = scenario_from_mapping(to_mapping(used, compact=True), "bag")
    assert back.sensors.measured.delay == 0.01 and back.plant.rotor_efficiency == used.plant.rotor_efficiency
