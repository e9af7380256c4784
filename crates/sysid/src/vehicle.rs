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

use quad_dynamics::params::{DragModelKind, Layout, RawAero, RawDrag, RawVehicle};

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
    let speed_max = (thrust_max / b).sqrt();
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
            note: format!(
                "not identifiable from closed-loop logs (feedback and gyro noise bias the gains towards 0); fitted: {}",
                fitted_rot(&["Jxx", "Jyy"])
            ),
        },
        FieldSource {
            field: "rotors.thrust_coeff",
            source: Guess,
            note: "rotor speed is not logged: only b w^2 (thrust) is identified, so b sets the speed scale"
                .into(),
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
            note: format!(
                "sqrt(T_max / b), T_max = {thrust_max:.5} N per rotor at full PWM and {vbat:.3} V ({thrust_desc}); thrust / weight {thrust_to_weight:.3}"
            ),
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
        FieldSource {
            field: "motor",
            source: Guess,
            note: format!(
                "a motor lag is not separable from the command-to-Vicon delay (scan minimum at {:.0} ms, flat to 30 ms)",
                model.motor_tau_s * 1e3
            ),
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
