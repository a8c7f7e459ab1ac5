//! Hand-written Rust models of the reference equations (docs/physics.md
//! sections 2 and 3), shared by the tests, which check the compiled IR
//! against them term by term, and the `rhs` benchmark, which times them
//! as the speed reference of the compiled tapes (after checking that both
//! agree). Parameters are read from a struct at run time (as in a
//! hand-written model whose parameters are fitted), not folded in as
//! compile-time constants.
#![allow(dead_code)]

use std::f64::consts::PI;

/// The elbow of docs/physics.md section 3 (SI units, angles in radians).
#[derive(Clone, Debug)]
pub struct Elbow {
    pub m_arm: f64,
    pub d_arm: f64,
    pub l_arm: f64,
    pub r_arm: f64,
    pub d11: f64,
    pub d12: f64,
    pub d21: f64,
    pub d22: f64,
    pub x1t: f64,
    pub x2t: f64,
    pub x10: f64,
    pub x20: f64,
    pub d_load: f64,
    pub b_arm: f64,
    pub k_m1: f64,
    pub b_m1: f64,
    pub k_m2: f64,
    pub b_m2: f64,
    pub k_lim: f64,
    pub b_lim: f64,
    pub th_ext: f64,
    pub th_flx: f64,
    /// Experiment settings: upper-arm tilt and hand load.
    pub alpha: f64,
    pub m_load: f64,
    pub g: f64,
}

impl Default for Elbow {
    /// Subject P2 in experiment exp1 (no tilt, no load).
    fn default() -> Elbow {
        subjects().swap_remove(1).1
    }
}

/// Subjects P1..P4: thesis Tables 5.2 and 5.3 (SI), typed in again from
/// docs/physics.md, in experiment exp1 (no tilt, no load).
pub fn subjects() -> Vec<(&'static str, Elbow)> {
    let mm = 1e-3;
    vec![
        (
            "P1",
            Elbow {
                m_arm: 0.92,
                d11: 45.0 * mm,
                d12: 269.0 * mm,
                d21: 45.0 * mm,
                d22: 240.0 * mm,
                x1t: 100.0 * mm,
                x2t: 123.0 * mm,
                x10: 146.0 * mm,
                x20: 155.0 * mm,
                l_arm: 340.0 * mm,
                d_arm: 150.0 * mm,
                d_load: 330.0 * mm,
                r_arm: 35.0 * mm,
                b_arm: 0.221,
                k_m1: 207.0,
                b_m1: 0.0395,
                k_m2: 126.0,
                b_m2: 1.99,
                k_lim: 0.0361,
                th_ext: 150f64.to_radians(),
                th_flx: 50f64.to_radians(),
                alpha: 0.0,
                m_load: 0.0,
                g: 9.81,
                b_lim: 6.00e-3,
            },
        ),
        (
            "P2",
            Elbow {
                m_arm: 1.28,
                d11: 50.0 * mm,
                d12: 285.0 * mm,
                d21: 50.0 * mm,
                d22: 255.0 * mm,
                x1t: 116.0 * mm,
                x2t: 130.0 * mm,
                x10: 150.0 * mm,
                x20: 161.0 * mm,
                l_arm: 370.0 * mm,
                d_arm: 163.0 * mm,
                d_load: 360.0 * mm,
                r_arm: 39.0 * mm,
                b_arm: 0.285,
                k_m1: 218.0,
                b_m1: 0.188,
                k_m2: 148.0,
                b_m2: 0.192,
                k_lim: 0.0436,
                th_ext: 150f64.to_radians(),
                th_flx: 50f64.to_radians(),
                alpha: 0.0,
                m_load: 0.0,
                g: 9.81,
                b_lim: 0.306,
            },
        ),
        (
            "P3",
            Elbow {
                m_arm: 1.88,
                d11: 37.5 * mm,
                d12: 250.0 * mm,
                d21: 55.0 * mm,
                d22: 248.0 * mm,
                x1t: 120.0 * mm,
                x2t: 135.0 * mm,
                x10: 155.0 * mm,
                x20: 140.0 * mm,
                l_arm: 380.0 * mm,
                d_arm: 168.0 * mm,
                d_load: 330.0 * mm,
                r_arm: 40.0 * mm,
                b_arm: 0.114,
                k_m1: 21.4,
                b_m1: 0.920,
                k_m2: 389.0,
                b_m2: 5.88,
                k_lim: 2.33,
                th_ext: 150f64.to_radians(),
                th_flx: 50f64.to_radians(),
                alpha: 0.0,
                m_load: 0.0,
                g: 9.81,
                b_lim: 0.0733,
            },
        ),
        (
            "P4",
            Elbow {
                m_arm: 0.96,
                d11: 45.0 * mm,
                d12: 275.0 * mm,
                d21: 50.0 * mm,
                d22: 248.0 * mm,
                x1t: 112.0 * mm,
                x2t: 126.0 * mm,
                x10: 145.0 * mm,
                x20: 156.0 * mm,
                l_arm: 340.0 * mm,
                d_arm: 152.0 * mm,
                d_load: 292.0 * mm,
                r_arm: 35.0 * mm,
                b_arm: 0.126,
                k_m1: 41.4,
                b_m1: 0.110,
                k_m2: 0.419,
                b_m2: 4.57,
                k_lim: 1.13e-6,
                th_ext: 150f64.to_radians(),
                th_flx: 50f64.to_radians(),
                alpha: 0.0,
                m_load: 0.0,
                g: 9.81,
                b_lim: 0.0106,
            },
        ),
    ]
}

/// The terms of the elbow's equation of motion, each as the reference
/// equations write it.
pub struct Torques {
    pub g: f64,
    pub r1: f64,
    pub tau1: f64,
    pub tau2: f64,
    pub f1: f64,
    pub f2: f64,
    pub damp: f64,
    pub lim: f64,
    pub acc: f64,
}

impl Elbow {
    /// docs/physics.md section 3, term by term, at angle `th`, velocity `thd`
    /// and contractile forces `fce1`, `fce2`.
    pub fn torques(&self, th: f64, thd: f64, fce1: f64, fce2: f64) -> Torques {
        let s = self;
        let (g, alpha, m_load) = (s.g, s.alpha, s.m_load);
        let (th_ext, th_flx) = (s.th_ext, s.th_flx);
        let tau_g = (s.m_arm * s.d_arm + m_load * s.d_load) * g * (th + alpha).sin();
        let l1 = (s.d11 * s.d11 + s.d12 * s.d12 - 2.0 * s.d11 * s.d12 * th.cos()).sqrt();
        let x1 = l1 - s.x1t;
        let r1 = s.d11 * s.d12 * th.sin() / l1;
        let x1d = r1 * thd;
        let f1 = (fce1 + s.k_m1 * (x1 - s.x10) + s.b_m1 * x1d).max(0.0);
        let tau1 = -f1 * r1;
        let l2 = (s.d22 * s.d22 - s.d21 * s.d21).sqrt() + s.d21 * (PI - th);
        let x2 = l2 - s.x2t;
        let x2d = -s.d21 * thd;
        let f2 = (fce2 + s.k_m2 * (x2 - s.x20) + s.b_m2 * x2d).max(0.0);
        let tau2 = f2 * s.d21;
        let tau_b = -s.b_arm * thd;
        let ext = if th > th_ext {
            -s.k_lim * (th - th_ext) - if thd > 0.0 { s.b_lim * thd } else { 0.0 }
        } else {
            0.0
        };
        let flx = if th < th_flx {
            -s.k_lim * (th - th_flx) - if thd < 0.0 { s.b_lim * thd } else { 0.0 }
        } else {
            0.0
        };
        let j = s.m_arm * s.r_arm * s.r_arm / 4.0
            + s.m_arm * s.l_arm * s.l_arm / 3.0
            + m_load * s.d_load * s.d_load;
        Torques {
            g: tau_g,
            r1,
            tau1,
            tau2,
            f1,
            f2,
            damp: tau_b,
            lim: ext + flx,
            acc: (tau_g + tau1 + tau2 + tau_b + ext + flx) / j,
        }
    }

    /// x' = f(x, u) written for speed (the benchmark's reference): the
    /// same equation as `torques`, without the terms kept apart.
    #[inline(never)]
    pub fn rhs(&self, x: &[f64; 2], u: &[f64; 2], dx: &mut [f64; 2]) {
        let p = self;
        let (th, thd) = (x[0], x[1]);
        let tau_g = (p.m_arm * p.d_arm + p.m_load * p.d_load) * p.g * (th + p.alpha).sin();
        let (s, c) = th.sin_cos();
        let l1 = (p.d11 * p.d11 + p.d12 * p.d12 - 2.0 * p.d11 * p.d12 * c).sqrt();
        let r1 = p.d11 * p.d12 * s / l1;
        let f1 = (u[0] + p.k_m1 * (l1 - p.x1t - p.x10) + p.b_m1 * r1 * thd).max(0.0);
        let l2 = (p.d22 * p.d22 - p.d21 * p.d21).sqrt() + p.d21 * (PI - th);
        let f2 = (u[1] + p.k_m2 * (l2 - p.x2t - p.x20) - p.b_m2 * p.d21 * thd).max(0.0);
        let ext = if th > p.th_ext {
            -p.k_lim * (th - p.th_ext) - if thd > 0.0 { p.b_lim * thd } else { 0.0 }
        } else {
            0.0
        };
        let flx = if th < p.th_flx {
            -p.k_lim * (th - p.th_flx) - if thd < 0.0 { p.b_lim * thd } else { 0.0 }
        } else {
            0.0
        };
        let j = p.m_arm * p.r_arm * p.r_arm / 4.0
            + p.m_arm * p.l_arm * p.l_arm / 3.0
            + p.m_load * p.d_load * p.d_load;
        dx[0] = thd;
        dx[1] = (tau_g - f1 * r1 + f2 * p.d21 - p.b_arm * thd + ext + flx) / j;
    }
}

/// The double pendulum of docs/physics.md section 2.
pub struct DoublePendulum {
    pub ma: f64,
    pub mb: f64,
    pub a: f64,
    pub la: f64,
    pub b: f64,
    pub ia: f64,
    pub ib: f64,
    pub g: f64,
}

impl Default for DoublePendulum {
    fn default() -> DoublePendulum {
        let i = 0.139 * (0.27 * 0.27 + 0.019 * 0.019) / 12.0;
        DoublePendulum {
            ma: 0.139,
            mb: 0.139,
            a: 0.125,
            la: 0.25,
            b: 0.125,
            ia: i,
            ib: i,
            g: 9.81,
        }
    }
}

impl DoublePendulum {
    #[inline(never)]
    pub fn rhs(&self, x: &[f64; 4], dx: &mut [f64; 4]) {
        let p = self;
        let (ta, tb, wa, wb) = (x[0], x[1], x[2], x[3]);
        let (sd, cd) = (ta - tb).sin_cos();
        let m11 = p.ia + p.ma * p.a * p.a + p.mb * p.la * p.la;
        let m12 = p.mb * p.la * p.b * cd;
        let m22 = p.ib + p.mb * p.b * p.b;
        let f1 = -p.mb * p.la * p.b * sd * wb * wb - (p.ma * p.a + p.mb * p.la) * p.g * ta.sin();
        let f2 = p.mb * p.la * p.b * sd * wa * wa - p.mb * p.b * p.g * tb.sin();
        let det = m11 * m22 - m12 * m12;
        dx[0] = wa;
        dx[1] = wb;
        dx[2] = (m22 * f1 - m12 * f2) / det;
        dx[3] = (m11 * f2 - m12 * f1) / det;
    }
}
