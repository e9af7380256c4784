"""The quadpinn plant (crates/quad-dynamics: rigid body, ZYX Euler kinematics, quadratic drag,
gyroscopic torque, second-order motors; still air, no [aero] section) re-written in Python for the
benchmark: ``PurePlant`` on plain floats (one vehicle) and ``NumpyPlant`` on NumPy arrays (B
vehicles at once), each with RK4 in fixed sub-steps. bench.py checks both against the Rust plant
before timing them. For a vehicle with an X layout, no centre-of-mass offset and unit motor
efficiencies (the paper's).
"""

import math

import numpy as np


class _Params:
    def __init__(self, v):
        self.m, self.g = v.mass_kg, v.gravity
        self.j = v.inertia
        self.b, self.c, d = v.thrust_coeff, v.drag_torque_coeff, v.motor_offset_m
        self.wmin, self.wmax = v.speed_min, v.speed_max
        # The vehicle's TOML for what the getters do not expose.
        import tomllib

        t = tomllib.loads(v.to_toml())
        self.jp = t["rotors"]["rotor_inertia_kg_m2"] if t["rotors"].get("gyroscopic", True) else 0.0
        self.tau, self.zeta = t["motor"]["time_constant_s"], t["motor"].get("damping", 1.0)
        self.kd = t["drag"]["coeff_n_per_m2_s2"] if t["drag"]["model"] == "quadratic" else [0.0] * 3
        pos = [(d, d), (d, -d), (-d, -d), (-d, d)]
        self.spin = [-1.0, 1.0, -1.0, 1.0]
        # wrench = A w^2 (quad_dynamics::Mixer)
        self.a = [
            [self.b] * 4,
            [self.b * p[1] for p in pos],
            [-self.b * p[0] for p in pos],
            [-self.c * s for s in self.spin],
        ]


class PurePlant:
    """One vehicle, plain Python floats and the math module."""

    def __init__(self, vehicle):
        self.p = _Params(vehicle)

    def deriv(self, x, u):
        p = self.p
        w = [min(max(x[12 + i], p.wmin), p.wmax) for i in range(4)]
        w2 = [wi * wi for wi in w]
        T, tx, ty, tz = (sum(row[i] * w2[i] for i in range(4)) for row in p.a)
        vx, vy, vz = x[3], x[4], x[5]
        phi, th, psi = x[6], x[7], x[8]
        om = (x[9], x[10], x[11])
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(th), math.cos(th)
        sp, cp = math.sin(psi), math.cos(psi)
        r02, r12, r22 = cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct
        kd = p.kd
        ax = r02 * T / p.m - kd[0] * abs(vx) * vx / p.m
        ay = r12 * T / p.m - kd[1] * abs(vy) * vy / p.m
        az = r22 * T / p.m - p.g - kd[2] * abs(vz) * vz / p.m
        tt = st / ct
        q, r = om[1], om[2]
        ed = (om[0] + sf * tt * q + cf * tt * r, cf * q - sf * r, sf / ct * q + cf / ct * r)
        j = p.j
        jw = (j[0] * om[0], j[1] * om[1], j[2] * om[2])
        nx = tx - (om[1] * jw[2] - om[2] * jw[1])
        ny = ty - (om[2] * jw[0] - om[0] * jw[2])
        nz = tz - (om[0] * jw[1] - om[1] * jw[0])
        hz = p.jp * sum(s * wi for s, wi in zip(p.spin, w))
        nx -= om[1] * hz
        ny -= -om[0] * hz
        dx = [vx, vy, vz, ax, ay, az, ed[0], ed[1], ed[2], nx / j[0], ny / j[1], nz / j[2]]
        cmd = [min(max(ui, p.wmin), p.wmax) for ui in u]
        tau2 = p.tau * p.tau
        dx += [x[16 + i] for i in range(4)]
        dx += [(cmd[i] - x[12 + i]) / tau2 - 2.0 * p.zeta * x[16 + i] / p.tau for i in range(4)]
        return dx

    def step(self, x, u, dt, substep):
        n = max(1, math.ceil(dt / substep - 1e-9))
        h = dt / n
        for _ in range(n):
            k1 = self.deriv(x, u)
            k2 = self.deriv([a + 0.5 * h * b for a, b in zip(x, k1)], u)
            k3 = self.deriv([a + 0.5 * h * b for a, b in zip(x, k2)], u)
            k4 = self.deriv([a + h * b for a, b in zip(x, k3)], u)
            x = [a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        return x


class NumpyPlant:
    """B vehicles at once, NumPy arrays (B, 20)."""

    def __init__(self, vehicle):
        self.p = _Params(vehicle)
        self.a = np.array(self.p.a)
        self.spin = np.array(self.p.spin)
        self.j = np.array(self.p.j)
        self.kd = np.array(self.p.kd)

    def deriv(self, x, u):
        p = self.p
        w = np.clip(x[:, 12:16], p.wmin, p.wmax)
        wr = (w * w) @ self.a.T
        T, tq = wr[:, 0], wr[:, 1:]
        v = x[:, 3:6]
        phi, th, psi = x[:, 6], x[:, 7], x[:, 8]
        om = x[:, 9:12]
        sf, cf, st, ct, sp, cp = np.sin(phi), np.cos(phi), np.sin(th), np.cos(th), np.sin(psi), np.cos(psi)
        z = np.stack([cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct], axis=1)
        acc = z * (T / p.m)[:, None] - self.kd * np.abs(v) * v / p.m
        acc[:, 2] -= p.g
        tt = st / ct
        q, r = om[:, 1], om[:, 2]
        ed = np.stack([om[:, 0] + sf * tt * q + cf * tt * r, cf * q - sf * r, sf / ct * q + cf / ct * r], axis=1)
        net = tq - np.cross(om, self.j * om)
        hz = p.jp * (w @ self.spin)
        net[:, 0] -= om[:, 1] * hz
        net[:, 1] += om[:, 0] * hz
        cmd = np.clip(u, p.wmin, p.wmax)
        wd = x[:, 16:20]
        return np.concatenate(
            [v, acc, ed, net / self.j, wd, (cmd - x[:, 12:16]) / (p.tau * p.tau) - 2.0 * p.zeta * wd / p.tau], axis=1
        )

    def step(self, x, u, dt, substep):
        n = max(1, math.ceil(dt / substep - 1e-9))
        h = dt / n
        for _ in range(n):
            k1 = self.deriv(x, u)
            k2 = self.deriv(x + 0.5 * h * k1, u)
            k3 = self.deriv(x + 0.5 * h * k2, u)
            k4 = self.deriv(x + h * k3, u)
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x
