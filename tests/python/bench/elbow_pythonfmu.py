"""The bundled elbow (subject P2, free swing from 90 deg) written by hand as
a PythonFMU slave: what a user might pick instead of `msk build`. The
equations are those of docs/physics.md section 3; the integrator is
classical RK4 with 0.25 ms sub-steps inside each communication step (no
event location: the max() of slack tendons and the limit branches are
evaluated pointwise)."""
from math import cos, pi, sin, sqrt

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

P = dict(m_arm=1.28, d_arm=0.163, l_arm=0.37, r_arm=0.039, d_load=0.36, d11=0.05, d12=0.285, d21=0.05, d22=0.255,
         x1t=0.116, x2t=0.13, x10=0.15, x20=0.161, b_arm=0.285, k_m1=218.0, b_m1=0.188, k_m2=148.0, b_m2=0.192,
         k_lim=0.0436, b_lim=0.306, th_ext=150 * pi / 180, th_flx=50 * pi / 180, m_load=0.0, alpha=0.0)


class elbow_py(Fmi2Slave):
    author = "msk benchmark"
    description = "Two-muscle elbow, hand-written PythonFMU equivalent of models/elbow.msk"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.theta = pi / 2
        self.theta_dot = 0.0
        self.F_ce1 = 0.0
        self.F_ce2 = 0.0
        for name, value in P.items():
            setattr(self, name, value)
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("F_ce1", causality=Fmi2Causality.input))
        self.register_variable(Real("F_ce2", causality=Fmi2Causality.input))
        self.register_variable(Real("theta", causality=Fmi2Causality.output))
        self.register_variable(Real("theta_dot", causality=Fmi2Causality.output))

    def accel(self, th, w):
        g = 9.81
        tau_g = (self.m_arm * self.d_arm + self.m_load * self.d_load) * g * sin(th + self.alpha)
        l1 = sqrt(self.d11 ** 2 + self.d12 ** 2 - 2 * self.d11 * self.d12 * cos(th))
        r1 = self.d11 * self.d12 * sin(th) / l1
        f1 = max(0.0, self.F_ce1 + self.k_m1 * (l1 - self.x1t - self.x10) + self.b_m1 * r1 * w)
        l2 = sqrt(self.d22 ** 2 - self.d21 ** 2) + self.d21 * (pi - th)
        f2 = max(0.0, self.F_ce2 + self.k_m2 * (l2 - self.x2t - self.x20) - self.b_m2 * self.d21 * w)
        tau = tau_g - f1 * r1 + f2 * self.d21 - self.b_arm * w
        if th > self.th_ext:
            tau -= self.k_lim * (th - self.th_ext) + (self.b_lim * w if w > 0 else 0.0)
        if th < self.th_flx:
            tau -= self.k_lim * (th - self.th_flx) + (self.b_lim * w if w < 0 else 0.0)
        J = self.m_arm * self.r_arm ** 2 / 4 + self.m_arm * self.l_arm ** 2 / 3 + self.m_load * self.d_load ** 2
        return tau / J

    def do_step(self, current_time, step_size):
        n = max(1, int(round(step_size / 2.5e-4)))
        h = step_size / n
        th, w = self.theta, self.theta_dot
        for _ in range(n):
            k1 = (w, self.accel(th, w))
            k2 = (w + h / 2 * k1[1], self.accel(th + h / 2 * k1[0], w + h / 2 * k1[1]))
            k3 = (w + h / 2 * k2[1], self.accel(th + h / 2 * k2[0], w + h / 2 * k2[1]))
            k4 = (w + h * k3[1], self.accel(th + h * k3[0], w + h * k3[1]))
            th += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            w += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self.theta, self.theta_dot = th, w
        return True
