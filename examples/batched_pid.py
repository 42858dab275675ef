"""The PID of examples/pid.py written on arrays, so that a sweep flies it batched.

    quadsim run hover --mode direct --controller examples/batched_pid.py:BatchedPid
    quadsim sweep hover --runs 200 --controller examples/batched_pid.py:BatchedPid \
        --vary 'plant.vehicle.mass*=uniform(0.8, 1.2)'

``batchable = True`` says that ``update`` takes the state of one vehicle (floats) or of many (each
field a numpy array with one value per vehicle, the reference shared) and answers in kind: the
batched loop builds one instance for a batch and calls it with every vehicle's measured state at
once (docs/controllers.md, "Batched"). Written with numpy operations throughout, the same code
does both; its per-vehicle state (the integral) takes the shape of the first state it sees.
"""

from __future__ import annotations

import math

import numpy as np

from quad_common.controllers import AttitudeThrust


class BatchedPid:
    """Per-axis PID on position to an acceleration command, then the thrust direction to angles."""

    level = "position"
    batchable = True

    def __init__(self, nominal, kp=4.0, kd=3.0, ki=0.5, max_tilt=0.6):
        self.m, self.g = nominal.mass, nominal.gravity
        self.kp, self.kd, self.ki = kp, kd, ki
        self.tan_tilt = math.tan(max_tilt)
        self.reset()

    def reset(self):
        self.integral = None
        self.last_ns = None

    def update(self, stamp_ns, state, reference):
        dt = 0.0 if self.last_ns is None else (stamp_ns - self.last_ns) * 1e-9
        self.last_ns = stamp_ns
        w, x, y, z = state.orientation
        bx, by, bz = state.linear_velocity
        # The rotation body -> world; odom's twist is in base_link.
        r02, r12, r22 = 2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)
        v = (
            (1 - 2 * (y * y + z * z)) * bx + 2 * (x * y - w * z) * by + r02 * bz,
            2 * (x * y + w * z) * bx + (1 - 2 * (x * x + z * z)) * by + r12 * bz,
            2 * (x * z - w * y) * bx + 2 * (y * z + w * x) * by + r22 * bz,
        )
        e = [reference.position[i] - state.position[i] for i in range(3)]
        if self.integral is None:
            self.integral = [0.0 * ei for ei in e]  # floats, or arrays of one per vehicle
        self.integral = [self.integral[i] + e[i] * dt for i in range(3)]
        acc = [
            reference.acceleration[i] + self.kp * e[i] + self.kd * (reference.velocity[i] - v[i])
            + self.ki * self.integral[i]
            for i in range(3)
        ]  # fmt: skip
        fx, fy, fz = self.m * acc[0], self.m * acc[1], self.m * (acc[2] + self.g)
        fz = np.maximum(fz, 0.1 * self.m * self.g)
        horizontal = np.sqrt(fx * fx + fy * fy)
        limit = fz * self.tan_tilt
        scale = np.where(horizontal > limit, limit / np.where(horizontal > 0.0, horizontal, 1.0), 1.0)
        fx, fy = fx * scale, fy * scale  # the tilt kept within max_tilt
        psi = 2.0 * math.atan2(reference.orientation[3], reference.orientation[0])
        # The ZYX angles whose body z axis points along F (the arcsin mapping).
        n = np.sqrt(fx * fx + fy * fy + fz * fz)
        ux, uy = fx / n, fy / n
        sp, cp = math.sin(psi), math.cos(psi)
        phi = np.arcsin(np.clip(ux * sp - uy * cp, -1.0, 1.0))
        theta = np.arcsin(np.clip((ux * cp + uy * sp) / np.cos(phi), -1.0, 1.0))
        thrust = np.maximum(fx * r02 + fy * r12 + fz * r22, 0.0)
        return AttitudeThrust((phi, theta, psi), thrust)
