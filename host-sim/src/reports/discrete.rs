//! The exact discrete-time model of the loop as it runs (`docs/control.md`, "Gain check with the
//! drives' loops"): the arm linearised at rest at a configuration, the drives' local damping loops
//! tick by tick (torque held between ticks, as the simulated drive and a real one hold it; the
//! velocity estimate from the exact speed or the encoder's difference, through the first-order
//! filter; the torque lag), the master's command zero-order held over the bus period, and its
//! delay from the sample to the command taking effect: whole periods (one on a real bus, none in
//! the lockstep simulator) and a fraction of a period (what a real-time loop adds: the drive
//! samples when the SYNC reaches it, the command leaves at the next release, the threads are
//! scheduled), the period split at the tick where the new command takes over. Its spectral radius
//! is the largest eigenvalue magnitude of the map of one bus period.
//!
//! The law's own linearisation (`∂τ/∂q`, `∂τ/∂q̇` at rest) comes from central differences of the
//! f64 law on the host; the MCU never differentiates. The drive damping `d` is the one the master
//! sends: the law's diagonal (`Controller::local_damping`) times the fraction, clamped at the
//! drive's maximum and quantised downward to the code.

use armbus_firmware::dynamics;
use armbus_firmware::kinematics::{forward_kinematics, Data};
use armbus_firmware::law::{Controller, Measured, Reference, Terms};
use armbus_protocol::{Layout, NodeId};
use nalgebra::{DMatrix, SMatrix, SVector};

use crate::Error;

/// Eigenvalues this close to 1 in magnitude are the neutral drift of a direction without stiffness.
pub const NEUTRAL_TOLERANCE: f64 = 1e-6;

/// The longest command delay the model takes, periods.
pub const MAX_DELAY_PERIODS: f64 = 4.0;

/// Ticks a period of a loop without drive-local damping is split into when the delay has a
/// fraction of a period (the plant's step is exact for a held torque up to its second order).
pub const FRACTION_TICKS: usize = 64;

/// What the drives do with their local loops, for the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveLoop {
    /// The drives run `τ = τ_ff − d v̂`; off: the whole law is in the bus loop.
    pub local_damping: bool,
    /// Ticks per second of the drives' loops.
    pub local_loop_hz: f64,
    /// Fraction of the law's diagonal handed to the drives, 0..=1.
    pub damping_fraction: f64,
    /// The drives' `damping_max`, N·m·s/rad.
    pub damping_max: f64,
    /// Encoder counts per revolution (0: the drive knows its exact speed).
    pub encoder_counts_per_rev: u32,
    /// First-order velocity filter cut-off, Hz (0: none).
    pub velocity_filter_hz: f64,
    /// Torque lag time constant, s (0: none).
    pub torque_lag_s: f64,
    /// The drives' damping is set once, at bring-up, from the law's diagonal at the first
    /// configuration checked (the start pose), in µN·m·s/rad rounded down (a drive whose velocity
    /// gain is a parameter written at bring-up); off: the master sends it each cycle from the
    /// diagonal at the present state (a damping code or a gain in every command).
    pub fixed_at_start: bool,
}

impl Default for DriveLoop {
    fn default() -> Self {
        Self {
            local_damping: false,
            local_loop_hz: 20_000.0,
            damping_fraction: 1.0,
            damping_max: 1000.0,
            encoder_counts_per_rev: 0,
            velocity_filter_hz: 0.0,
            torque_lag_s: 0.0,
            fixed_at_start: false,
        }
    }
}

/// One evaluation of the model.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteCheck {
    /// Largest eigenvalue magnitude of one bus period's map (< 1: stable), the neutral ones
    /// ([`NEUTRAL_TOLERANCE`]) left out.
    pub spectral_radius: f64,
    /// The damping each drive got, N·m·s/rad.
    pub damping: Vec<f64>,
    /// The law's own diagonal `−∂u_j/∂q̇_j` (what it would hand over at fraction 1), N·m·s/rad.
    pub diagonal: Vec<f64>,
}

/// The linearised closed loop of `controller` at rest at `q` for bus period `period_s` (command
/// delay `delay_periods` periods, ≥ 0, fractions included), drives `drive` with codes of `layout`
/// (`None`: unquantised damping); the drives' damping, when [`DriveLoop::fixed_at_start`], from
/// the law's diagonal at `start` (where the master computed it; `q` itself for a damping computed
/// where the loop is checked).
///
/// # Errors
/// A law or dynamics evaluation that fails at `q` or `start` ([`Error::Run`] saying which).
pub fn check_at_fixed<const N: usize>(
    controller: &Controller<f64, N>,
    q: &SVector<f64, N>,
    period_s: f64,
    delay_periods: f64,
    drive: &DriveLoop,
    layout: Option<&Layout>,
    start: &SVector<f64, N>,
) -> Result<DiscreteCheck, Error> {
    let model = controller.model();
    let mut data = Data::default();
    let reference = Reference::hold(model, &mut data, q);
    let law = |qq: &SVector<f64, N>, qd: &SVector<f64, N>| -> Result<SVector<f64, N>, Error> {
        let c = controller.step(&mut data.clone(), &Measured::state(*qq, *qd), &reference).map_err(evaluation)?;
        Ok(c.u_nm + c.eta_nm)
    };
    // ∂τ/∂q and ∂τ/∂q̇ of the law at rest, and the plant's ∂g/∂q, by central differences.
    let h = 1e-6;
    let zero = SVector::<f64, N>::zeros();
    let mut kq = SMatrix::<f64, N, N>::zeros();
    let mut dv = SMatrix::<f64, N, N>::zeros();
    let mut gq = SMatrix::<f64, N, N>::zeros();
    let gravity_at = |qq: &SVector<f64, N>| {
        let mut d = Data::default();
        forward_kinematics(model, &mut d, qq);
        dynamics::gravity(model, &d)
    };
    for k in 0..N {
        let mut e = SVector::<f64, N>::zeros();
        e[k] = h;
        kq.set_column(k, &((law(&(q + e), &zero)? - law(&(q - e), &zero)?) / (2.0 * h)));
        dv.set_column(k, &((law(q, &e)? - law(q, &(-e))?) / (2.0 * h)));
        gq.set_column(k, &((gravity_at(&(q + e)) - gravity_at(&(q - e))) / (2.0 * h)));
    }
    forward_kinematics(model, &mut data, q);
    let m = dynamics::crba(model, &data);
    let m_inv = m.try_inverse().ok_or_else(|| Error::run("M is singular"))?;
    // The damping the master sends.
    let terms = Terms::compute(model, &mut data, q, &zero, controller.robustness.as_ref()).map_err(evaluation)?;
    let diagonal = controller.local_damping(&terms, 1.0).map_err(evaluation)?;
    let mut d = SVector::<f64, N>::zeros();
    if drive.local_damping && drive.fixed_at_start {
        let mut at_start = Data::default();
        let t0 =
            Terms::compute(model, &mut at_start, start, &zero, controller.robustness.as_ref()).map_err(evaluation)?;
        let d0 = controller.local_damping(&t0, drive.damping_fraction.clamp(0.0, 1.0)).map_err(evaluation)?;
        for j in 0..N {
            d[j] = ((d0[j].min(drive.damping_max) * 1e6).floor() * 1e-6).max(0.0);
        }
    } else if drive.local_damping {
        for j in 0..N {
            let want = (diagonal[j] * drive.damping_fraction.clamp(0.0, 1.0)).min(drive.damping_max);
            d[j] = match layout.and_then(|l| NodeId::from_index(j).and_then(|n| l.command_damping(n))) {
                Some(f) => f.encode_down(want, "damping").map(|e| f.decode::<f64>(e.raw)).unwrap_or(0.0),
                None => want,
            };
        }
    }
    let spectral_radius = period_map(&kq, &dv, &gq, &m_inv, &d, period_s, delay_periods, drive)?;
    Ok(DiscreteCheck {
        spectral_radius,
        damping: d.iter().copied().collect(),
        diagonal: diagonal.iter().copied().collect(),
    })
}

/// A law or dynamics evaluation that failed, as the run error naming it.
fn evaluation(e: impl std::fmt::Debug) -> Error {
    Error::run(format!("{e:?}"))
}

/// Spectral radius of one bus period of the linear loop.
#[allow(clippy::too_many_arguments)]
fn period_map<const N: usize>(
    kq: &SMatrix<f64, N, N>,
    dv: &SMatrix<f64, N, N>,
    gq: &SMatrix<f64, N, N>,
    m_inv: &SMatrix<f64, N, N>,
    d: &SVector<f64, N>,
    period_s: f64,
    delay_periods: f64,
    drive: &DriveLoop,
) -> Result<f64, Error> {
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(Error::run("the period must be positive"));
    }
    if !(delay_periods.is_finite() && (0.0..=MAX_DELAY_PERIODS).contains(&delay_periods)) {
        return Err(Error::run(format!("the command delay must be 0..={MAX_DELAY_PERIODS} periods")));
    }
    let local = drive.local_damping;
    // Whole periods of delay, and the fraction of one: the ticks of a period before the new
    // command takes over (a bus loop alone is split into FRACTION_TICKS ticks for it).
    let whole = delay_periods.floor();
    let fraction = delay_periods - whole;
    let ticks = if local {
        ((period_s * drive.local_loop_hz).round() as usize).max(1)
    } else if fraction > 0.0 {
        FRACTION_TICKS
    } else {
        1
    };
    let split = (fraction * ticks as f64).round() as usize;
    let (whole, split) = if split >= ticks { (whole as usize + 1, 0) } else { (whole as usize, split) };
    let dt = period_s / ticks as f64;
    let est = local && (drive.encoder_counts_per_rev > 0 || drive.velocity_filter_hz > 0.0);
    let enc = local && drive.encoder_counts_per_rev > 0;
    let lag = drive.torque_lag_s > 0.0;
    // State blocks, N each: δq, v, then v̂, q_prev, the lagged torque (the delayed commands are
    // the period map's, below).
    let mut next = 2;
    let mut block = |on: bool| {
        if on {
            next += 1;
            Some(next - 1)
        } else {
            None
        }
    };
    let (b_vh, b_qp, b_lag) = (block(est), block(enc), block(lag));
    let dim = next * N;
    let idx = |b: usize, j: usize| b * N + j;
    // One tick with the bus command u held: X' = A X + B u.
    let mut a = DMatrix::<f64>::zeros(dim, dim);
    let mut b = DMatrix::<f64>::zeros(dim, N);
    // The torque applied over the tick, as rows over (X, u): y = u − D v̂ (drive target).
    let mut ty = DMatrix::<f64>::zeros(N, dim);
    let tu = DMatrix::<f64>::identity(N, N);
    for j in 0..N {
        if local {
            let vcol = b_vh.map_or(idx(1, j), |bv| idx(bv, j));
            ty[(j, vcol)] -= d[j];
        }
    }
    // Applied torque τ: the target, or the lag's state.
    let (tx, tuu) = match b_lag {
        Some(bl) => {
            let mut tx = DMatrix::<f64>::zeros(N, dim);
            for j in 0..N {
                tx[(j, idx(bl, j))] = 1.0;
            }
            (tx, DMatrix::<f64>::zeros(N, N))
        }
        None => (ty.clone(), tu.clone()),
    };
    // Plant: a = M⁻¹ (τ − G δq); δq += dt v + dt²/2 a; v += dt a.
    let minv = DMatrix::<f64>::from_fn(N, N, |r, c| m_inv[(r, c)]);
    let g = DMatrix::<f64>::from_fn(N, N, |r, c| gq[(r, c)]);
    let mut acc_x = &minv * &tx;
    let minv_g = &minv * &g;
    for r in 0..N {
        for c in 0..N {
            acc_x[(r, idx(0, c))] -= minv_g[(r, c)];
        }
    }
    let acc_u = &minv * &tuu;
    for j in 0..N {
        a[(idx(0, j), idx(0, j))] += 1.0;
        a[(idx(0, j), idx(1, j))] += dt;
        a[(idx(1, j), idx(1, j))] += 1.0;
    }
    for r in 0..N {
        for c in 0..dim {
            a[(idx(0, r), c)] += 0.5 * dt * dt * acc_x[(r, c)];
            a[(idx(1, r), c)] += dt * acc_x[(r, c)];
        }
        for c in 0..N {
            b[(idx(0, r), c)] += 0.5 * dt * dt * acc_u[(r, c)];
            b[(idx(1, r), c)] += dt * acc_u[(r, c)];
        }
    }
    // Lag: a' = e a + (1 − e) y.
    if let Some(bl) = b_lag {
        let e = (-dt / drive.torque_lag_s).exp();
        for j in 0..N {
            a[(idx(bl, j), idx(bl, j))] += e;
        }
        for r in 0..N {
            for c in 0..dim {
                a[(idx(bl, r), c)] += (1.0 - e) * ty[(r, c)];
            }
            for c in 0..N {
                b[(idx(bl, r), c)] += (1.0 - e) * tu[(r, c)];
            }
        }
    }
    // The estimator at the tick's end, from the new state (rows over X_new).
    if let Some(bv) = b_vh {
        let alpha = if drive.velocity_filter_hz > 0.0 {
            1.0 - (-core::f64::consts::TAU * drive.velocity_filter_hz * dt).exp()
        } else {
            1.0
        };
        // raw = v_new (exact) or (δq_new − q_prev)/dt; v̂' = v̂ + α (raw − v̂).
        let mut raw_a = DMatrix::<f64>::zeros(N, dim);
        let mut raw_b = DMatrix::<f64>::zeros(N, N);
        for j in 0..N {
            let src = if enc { idx(0, j) } else { idx(1, j) };
            let s = if enc { 1.0 / dt } else { 1.0 };
            for c in 0..dim {
                raw_a[(j, c)] = s * a[(src, c)];
            }
            for c in 0..N {
                raw_b[(j, c)] = s * b[(src, c)];
            }
            if let Some(bq) = b_qp {
                raw_a[(j, idx(bq, j))] -= 1.0 / dt;
            }
        }
        for j in 0..N {
            for c in 0..dim {
                a[(idx(bv, j), c)] = alpha * raw_a[(j, c)];
            }
            a[(idx(bv, j), idx(bv, j))] += 1.0 - alpha;
            for c in 0..N {
                b[(idx(bv, j), c)] = alpha * raw_b[(j, c)];
            }
        }
        if let Some(bq) = b_qp {
            // q_prev' = δq_new.
            for j in 0..N {
                for c in 0..dim {
                    a[(idx(bq, j), c)] = a[(idx(0, j), c)];
                }
                for c in 0..N {
                    b[(idx(bq, j), c)] = b[(idx(0, j), c)];
                }
            }
        }
    }
    // `ticks` of a period with u held: X' = A^ticks X + B_ticks u (B_j = Σ_{i<j} A^i B).
    let held = |n: usize| {
        let mut ap = DMatrix::<f64>::identity(dim, dim);
        let mut bp = DMatrix::<f64>::zeros(dim, N);
        for _ in 0..n {
            bp = &a * &bp + &b;
            ap = &a * &ap;
        }
        (ap, bp)
    };
    // The master's command from the sample: τ_ff = −Kq δq + (law's ∂τ/∂q̇ + D) q̇_meas, q̇_meas the
    // drive's estimate when it has one.
    let mut l = DMatrix::<f64>::zeros(N, dim);
    for r in 0..N {
        for c in 0..N {
            l[(r, idx(0, c))] = kq[(r, c)];
            let vcol = b_vh.map_or(idx(1, c), |bv| idx(bv, c));
            l[(r, vcol)] += dv[(r, c)] + if r == c { d[r] } else { 0.0 };
        }
    }
    // The full state: X, then the commands of the last `history` samples (h_1 the last one).
    // Over a period the command of `whole + 1` samples ago acts for `split` ticks, then the one of
    // `whole` samples ago (this sample's when `whole` is 0).
    let history = whole + usize::from(split > 0);
    let full = dim + history * N;
    let h = |i: usize| dim + (i - 1) * N;
    let select = |samples_ago: usize| -> DMatrix<f64> {
        let mut sel = DMatrix::<f64>::zeros(N, full);
        if samples_ago == 0 {
            sel.view_mut((0, 0), (N, dim)).copy_from(&l);
        } else {
            for j in 0..N {
                sel[(j, h(samples_ago) + j)] = 1.0;
            }
        }
        sel
    };
    let mut px = DMatrix::<f64>::zeros(dim, full);
    px.view_mut((0, 0), (dim, dim)).copy_from(&DMatrix::<f64>::identity(dim, dim));
    let (a_first, b_first) = held(split);
    let (a_rest, b_rest) = held(ticks - split);
    let mut x_next = &a_rest * &a_first * &px + &b_rest * select(whole);
    if split > 0 {
        x_next += &a_rest * &b_first * select(whole + 1);
    }
    let mut closed = DMatrix::<f64>::zeros(full, full);
    closed.view_mut((0, 0), (dim, full)).copy_from(&x_next);
    for i in 1..=history {
        // h_1' = L X, h_i' = h_{i−1}.
        let row = if i == 1 { select(0) } else { select(i - 1) };
        closed.view_mut((h(i), 0), (N, full)).copy_from(&row);
    }
    let eig = closed.complex_eigenvalues();
    // A free direction (no stiffness: the null space of Sim 1) has the neutral eigenvalue 1 of a
    // position that integrates a damped speed: stable in speed, as the modal check counts it.
    let rho = eig
        .iter()
        .map(|z| (z.re * z.re + z.im * z.im).sqrt())
        .filter(|r| (r - 1.0).abs() > NEUTRAL_TOLERANCE)
        .fold(0.0f64, f64::max);
    if rho.is_finite() {
        Ok(rho)
    } else {
        Err(Error::run("the period map has no finite eigenvalues"))
    }
}
