//! The identified vehicle as a [`quad_dynamics`] vehicle file.
//!
//! The simulator's plant commands rotor speeds `w_i` with thrust `b w_i^2` (`b` the vehicle's
//! `thrust_coeff`), while the logs give PWM and battery voltage: the rotor speed itself is never
//! measured. What the flight-relevant physics needs from the identification is therefore
//! expressed in thrust, and `b` is taken from the guess:
//!
//! ```text
//! T_max   = T_id(PWM_full, V_ref)                speed_max = sqrt(T_max / b)
//! w_hover = sqrt(m g / (4 b))                     (the plant's hover speed)
//! k_h     = d_h / (4 w_hover)                     rotor drag: 4 rotors at hover give -d_h v_perp
//! k_z     = d_z / (4 w_hover)                     only if d_z's 95 % interval excludes 0
//! ```
//!
//! `T_id` is the identified thrust map at the reference voltage `V_ref` (the median battery
//! voltage of the usable rows unless given). The plant's `[aero]` rotor drag `-k_h w_i v_perp`
//! is the physical origin of the linear body drag identified on quadrotors: at hover the four
//! rotors give exactly `-4 k_h w_hover v_perp = -d_h v_perp`, whatever `b` is, and the
//! maximum thrust `b speed_max^2 = T_max` does not depend on `b` either. The body drag of
//! `[drag]` is switched off (the identification found the drag linear; a quadratic term on top
//! would count it twice).
//!
//! Kept from the guess, with the reason recorded in [`VehicleFit::sources`]: the mass (given to
//! the fit), the geometry, `b` (rotor speed not measured), the inertia and the yaw-torque
//! coefficient (not identifiable from closed-loop logs, see [`crate::fit`]; the fitted values are
//! recorded beside), the motor time constant (not separable from the command-to-Vicon delay), the
//! rotor inertia and the speed floor.

use quad_dynamics::params::{DragModelKind, Layout, MotorModelKind, RawAero, RawDrag, RawMotor, RawVehicle};

use crate::error::SysIdError;
use crate::fit::{FitOptions, Identification};
use crate::models::AccelModel;
use crate::signals::Signals;

/// Options of [`to_vehicle`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VehicleOptions {
    /// Battery voltage at which the maximum thrust is taken, V (default: the median of the
    /// usable rows of the signals given).
    pub vbat_v: Option<f64>,
    /// Name written into the vehicle file (default: the guess's name with `-identified`).
    pub name: Option<String>,
    /// The rotor speed of the full-scale command, rad/s, when the logged command is a rotor
    /// speed (a simulator's logs, `PWM = pwm_full w / speed_full`; a real ESC's PWM is not).
    /// Then the rotor speed is known: `b` is identified at hover, the speed limit is this speed,
    /// and the motor is the identified lag (see the module docs).
    pub speed_full_rad_s: Option<f64>,
}

/// Where a field of the written vehicle came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// Computed from the identified parameters.
    Identified,
    /// Copied from the guess.
    Guess,
}

impl Source {
    /// `identified` or `guess`, as tables and file headers print it.
    pub fn label(self) -> &'static str {
        match self {
            Source::Identified => "identified",
            Source::Guess => "guess",
        }
    }
}

/// The provenance of one field of the written vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldSource {
    /// The field's path in the vehicle file, e.g. `rotors.speed_max_rad_s`.
    pub field: &'static str,
    /// Identified or guessed.
    pub source: Source,
    /// How it was computed or why it was kept (with the fitted value when one exists).
    pub note: String,
}

/// The vehicle built by [`to_vehicle`].
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleFit {
    /// The vehicle, ready to be written as TOML and validated by [`quad_dynamics::Vehicle`].
    pub vehicle: RawVehicle,
    /// Every field that the identification set or deliberately kept, in file order.
    pub sources: Vec<FieldSource>,
    /// The reference voltage used for the maximum thrust, V.
    pub vbat_ref_v: f64,
    /// Maximum thrust per rotor at the reference voltage, N.
    pub thrust_max_n: f64,
    /// Maximum thrust over weight (all four rotors at full command).
    pub thrust_to_weight: f64,
}

/// The arm length (centre to motor) of a vehicle file's geometry, m.
pub fn arm_length_m(guess: &RawVehicle) -> f64 {
    match guess.rotors.layout {
        Layout::X => guess.rotors.motor_offset_m * std::f64::consts::SQRT_2,
        Layout::Plus => guess.rotors.motor_offset_m,
    }
}

/// [`FitOptions`] for a guessed vehicle: its mass and arm length, every other option default.
pub fn fit_options_for(guess: &RawVehicle) -> FitOptions {
    FitOptions { mass_kg: guess.mass_kg, arm_length_m: arm_length_m(guess), ..FitOptions::default() }
}

impl FitOptions {
    /// [`fit_options_for`] a simulator's logs (with [`crate::SignalOptions::simulated`]): one
    /// clock, so the motor lag is the motors' own and is worth resolving, 0 to 100 ms by 1 ms, of
    /// the first and the second order.
    pub fn simulated(guess: &RawVehicle) -> FitOptions {
        FitOptions {
            motor_tau_grid_s: (0..=100).map(|i| i as f64 * 1e-3).collect(),
            motor_orders: vec![1, 2],
            ..fit_options_for(guess)
        }
    }
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

fn named<'a>(params: &'a [crate::lstsq::Param], name: &str) -> Option<&'a crate::lstsq::Param> {
    params.iter().find(|p| p.name == name)
}

/// Builds the identified vehicle from an identification, the signals it was fitted on (for the
/// reference voltage) and a guessed vehicle (see the module docs for what comes from where).
///
/// # Errors
/// [`SysIdError::InvalidOption`] when the guess's mass or arm differ from the fit's, the
/// reference voltage is not a finite positive number, the identified thrust at full command is
/// not above hover (the vehicle could not fly), or the resulting speed limit is not above the
/// guess's speed floor.
pub fn to_vehicle(
    id: &Identification,
    signals: &[Signals],
    guess: &RawVehicle,
    opts: &VehicleOptions,
) -> Result<VehicleFit, SysIdError> {
    let bad = |field: &'static str, value: String, expected: &'static str| {
        Err(SysIdError::InvalidOption { field, value, expected })
    };
    let model = &id.model;
    if (model.mass_kg - guess.mass_kg).abs() > 1e-12 * guess.mass_kg.abs() {
        return bad("mass_kg", guess.mass_kg.to_string(), "the mass the identification was fitted with");
    }
    if (model.arm_length_m - arm_length_m(guess)).abs() > 1e-9 {
        return bad(
            "rotors.motor_offset_m",
            guess.rotors.motor_offset_m.to_string(),
            "the arm length the identification was fitted with",
        );
    }
    let vbat = match opts.vbat_v {
        Some(v) => v,
        None => {
            let rows = signals
                .iter()
                .flat_map(|s| s.vbat_v.iter().zip(&s.usable).filter(|(_, u)| **u).map(|(v, _)| *v))
                .collect();
            match median(rows) {
                Some(v) => v,
                None => return bad("vbat_v", "none".into(), "signals with usable rows, or a given voltage"),
            }
        }
    };
    if !(vbat.is_finite() && vbat > 0.0) {
        return bad("vbat_v", vbat.to_string(), "a finite voltage > 0");
    }
    let b = guess.rotors.thrust_coeff;
    let g = guess.gravity_m_s2;
    let hover_n = guess.mass_kg * g / 4.0;
    let thrust_max = model.rotor_thrusts_n(&[model.pwm_full; 4], vbat)[0];
    if !(thrust_max.is_finite() && thrust_max > hover_n) {
        return bad(
            "thrust map",
            format!("{thrust_max:.5} N per rotor at full command and {vbat:.3} V"),
            "more than the hover thrust m g / 4",
        );
    }
    let thrust_to_weight = 4.0 * thrust_max / (guess.mass_kg * g);
    // With the command a known rotor speed: the speed of the hover command (by bisection on the
    // monotone map) gives b.
    let known = match opts.speed_full_rad_s {
        None => None,
        Some(w) if w.is_finite() && w > guess.rotors.speed_min_rad_s => {
            let thrust = |pwm: f64| model.rotor_thrusts_n(&[pwm; 4], vbat)[0];
            let (mut lo, mut hi) = (0.0, model.pwm_full);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if thrust(mid) < hover_n { lo = mid } else { hi = mid }
            }
            let w_hover = w * 0.5 * (lo + hi) / model.pwm_full;
            Some((w, hover_n / (w_hover * w_hover)))
        }
        Some(w) => {
            return bad("speed_full_rad_s", w.to_string(), "a finite speed above the guess's speed floor");
        }
    };
    let b = known.map_or(b, |(_, b)| b);
    let speed_max = known.map_or((thrust_max / b).sqrt(), |(w, _)| w);
    if speed_max <= guess.rotors.speed_min_rad_s {
        return bad(
            "rotors.speed_min_rad_s",
            guess.rotors.speed_min_rad_s.to_string(),
            "below the identified speed limit sqrt(T_max / thrust_coeff)",
        );
    }
    let w_hover = (hover_n / b).sqrt();
    let d_h = model.drag_h_kg_s;
    let k_h = d_h.max(0.0) / (4.0 * w_hover);
    let d_z = named(&id.thrust_params, "d_z");
    let d_z_significant = d_z.is_some_and(|p| p.ci95.0 > 0.0 || p.ci95.1 < 0.0);
    let k_z = if d_z_significant { model.drag_z_kg_s.max(0.0) / (4.0 * w_hover) } else { 0.0 };

    let mut v = guess.clone();
    v.name = opts.name.clone().unwrap_or_else(|| format!("{}-identified", guess.name));
    v.rotors.speed_max_rad_s = speed_max;
    v.rotors.thrust_coeff = b;
    if known.is_some() {
        let tau = model.motor_tau_s;
        v.motor = match (tau > 0.0, model.motor_order) {
            (false, _) => RawMotor { model: MotorModelKind::None, time_constant_s: 0.0, damping: 1.0 },
            (true, 2) => RawMotor { model: MotorModelKind::SecondOrder, time_constant_s: tau, damping: 1.0 },
            (true, _) => RawMotor { model: MotorModelKind::FirstOrder, time_constant_s: tau, damping: 1.0 },
        };
    }
    v.drag = RawDrag { model: DragModelKind::None, coeff_n_per_m2_s2: [0.0; 3] };
    v.aero = RawAero { rotor_drag_coeff: k_h, induced_drag_coeff: k_z };

    let ci = |p: Option<&crate::lstsq::Param>| {
        p.map_or(String::new(), |p| {
            format!(" (fitted {:.4e} {}, 95 % CI [{:.4e}, {:.4e}])", p.value, p.unit, p.ci95.0, p.ci95.1)
        })
    };
    let fitted_rot = |names: &[&str]| {
        names
            .iter()
            .filter_map(|n| named(&id.rotational_params, n).or_else(|| named(&id.derived, n)))
            .map(|p| format!("{} = {:.4e} {} [{:.4e}, {:.4e}]", p.name, p.value, p.unit, p.ci95.0, p.ci95.1))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let thrust_desc = id
        .thrust_params
        .iter()
        .filter(|p| p.name != "d_z")
        .map(|p| format!("{} = {:.4e} {}", p.name, p.value, p.unit))
        .collect::<Vec<_>>()
        .join(", ");
    use Source::{Guess, Identified};
    let sources = vec![
        FieldSource {
            field: "mass_kg",
            source: Guess,
            note: "given to the fit (not identifiable with the thrust map)".into(),
        },
        FieldSource {
            field: "inertia_kg_m2",
            source: Guess,
            note: match known {
                None => format!(
                    "not identifiable from closed-loop logs (feedback and gyro noise bias the gains towards 0); fitted: {}",
                    fitted_rot(&["Jxx", "Jyy"])
                ),
                Some(_) => format!(
                    "kept: the gains are relative to the thrust of the given mass (a heavier vehicle's map is lower, its gains higher); fitted: {}",
                    fitted_rot(&["Jxx", "Jyy"])
                ),
            },
        },
        match known {
            None => FieldSource {
                field: "rotors.thrust_coeff",
                source: Guess,
                note:
                    "rotor speed is not logged: only b w^2 (thrust) is identified, so b sets the speed scale"
                        .into(),
            },
            Some((w, _)) => FieldSource {
                field: "rotors.thrust_coeff",
                source: Identified,
                note: format!(
                    "(m g / 4) / w_hover^2 at the identified hover command (the logged command is the rotor speed, full scale {w} rad/s)"
                ),
            },
        },
        FieldSource {
            field: "rotors.drag_torque_coeff",
            source: Guess,
            note: format!(
                "yaw torque not identifiable (as the inertia); fitted: {}",
                fitted_rot(&["kappa/Jzz"])
            ),
        },
        FieldSource {
            field: "rotors.speed_max_rad_s",
            source: Identified,
            note: match known {
                None => format!(
                    "sqrt(T_max / b), T_max = {thrust_max:.5} N per rotor at full PWM and {vbat:.3} V ({thrust_desc}); thrust / weight {thrust_to_weight:.3}"
                ),
                Some(_) => format!(
                    "the full-scale command's speed; T_max = {thrust_max:.5} N per rotor there at {vbat:.3} V ({thrust_desc}); thrust / weight {thrust_to_weight:.3}"
                ),
            },
        },
        FieldSource {
            field: "rotors.speed_min_rad_s",
            source: Guess,
            note: "the logs never command idle in flight".into(),
        },
        FieldSource {
            field: "rotors.rotor_inertia_kg_m2",
            source: Guess,
            note: "not observable in these signals".into(),
        },
        match known {
            None => FieldSource {
                field: "motor",
                source: Guess,
                note: format!(
                    "a motor lag is not separable from the command-to-Vicon delay (the scan's minimum at {:.0} ms)",
                    model.motor_tau_s * 1e3
                ),
            },
            Some(_) => FieldSource {
                field: "motor",
                source: Identified,
                note: format!(
                    "the identified lag, order {} with {:.0} ms (one clock: no command-to-Vicon delay to confuse it with)",
                    model.motor_order,
                    model.motor_tau_s * 1e3
                ),
            },
        },
        FieldSource {
            field: "drag",
            source: Identified,
            note: "off: the identified drag is linear, carried by [aero] rotor drag".into(),
        },
        FieldSource {
            field: "aero.rotor_drag_coeff",
            source: Identified,
            note: format!(
                "d_h / (4 w_hover), w_hover = {w_hover:.2} rad/s{}",
                ci(named(&id.drag_params, "d_h"))
            ),
        },
        FieldSource {
            field: "aero.induced_drag_coeff",
            source: Identified,
            note: if d_z_significant {
                format!("d_z / (4 w_hover){}", ci(d_z))
            } else {
                format!("0: d_z not distinguishable from 0{}", ci(d_z))
            },
        },
    ];
    Ok(VehicleFit { vehicle: v, sources, vbat_ref_v: vbat, thrust_max_n: thrust_max, thrust_to_weight })
}
