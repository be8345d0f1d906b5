//! Machine description: the Mikron UCP 710 by default (thesis Table 2.2,
//! Table A.1, Table 3.1, Table 3.3, App. A), read from TOML with serde.
//!
//! Units in the file are the thesis's API units: mm, degrees, seconds,
//! m/min (linear) or rpm (rotary) for velocities, m/s^2 / m/s^3 (linear) or
//! rad/s^2 / rad/s^3 (rotary) for accelerations and jerks, A for currents.
//! The `*_internal` helpers convert to the axis units the simulator uses
//! (mm or deg, per second): one conversion boundary, here.

use crate::errors::{OgaError, Result};
use crate::friction::{FrictionLaw, FrictionVariant};
use crate::kinematics::KinematicsKind;
use serde::{Deserialize, Serialize};

/// A joint of the machine. Every (N, 5) array holds X Y Z, the tilting axis
/// (A on a `table_ac` machine, B on a `table_bc` one, [`KinematicsKind`]) and
/// C, in that order: A and B share index 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum AxisId {
    X,
    Y,
    Z,
    A,
    B,
    C,
}

impl AxisId {
    /// The joints of an A/C machine (the bundled Mikron), in array order; a
    /// machine's own are [`Machine::axis_ids`].
    pub const ALL: [AxisId; 5] = [AxisId::X, AxisId::Y, AxisId::Z, AxisId::A, AxisId::C];

    pub fn name(self) -> &'static str {
        match self {
            AxisId::X => "X",
            AxisId::Y => "Y",
            AxisId::Z => "Z",
            AxisId::A => "A",
            AxisId::B => "B",
            AxisId::C => "C",
        }
    }

    /// Any of the six names, whatever the machine; [`Machine::axis_id`]
    /// checks the name against a machine's kinematics.
    pub fn parse(name: &str) -> Result<AxisId> {
        match name {
            "X" => Ok(AxisId::X),
            "Y" => Ok(AxisId::Y),
            "Z" => Ok(AxisId::Z),
            "A" => Ok(AxisId::A),
            "B" => Ok(AxisId::B),
            "C" => Ok(AxisId::C),
            other => Err(OgaError::input(
                "axes",
                format!("unknown axis name {other:?} (expected one of X, Y, Z, A, C or X, Y, Z, B, C)"),
            )),
        }
    }

    /// Column of the axis in every (N, 5) joint array.
    pub fn index(self) -> usize {
        match self {
            AxisId::X => 0,
            AxisId::Y => 1,
            AxisId::Z => 2,
            AxisId::A | AxisId::B => 3,
            AxisId::C => 4,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AxisKind {
    Linear,
    Rotary,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MachineHeader {
    pub name: String,
    /// Position-loop (and interpolation) period T_e, s.
    pub te: f64,
    /// Velocity-loop period, s. Must divide `te`.
    pub velocity_loop_period: f64,
    /// Current-loop period T'_e, s. Must divide `velocity_loop_period`.
    pub current_loop_period: f64,
    /// Duration over which the drive ramps the velocity command from its old
    /// to its new value after each position-loop update (fine interpolation), s.
    /// `te` is classic linear fine interpolation; smaller values are closer to a
    /// zero-order hold. Must lie in (0, te].
    pub fine_interpolation_time: f64,
}

fn is_table_ac(k: &KinematicsKind) -> bool {
    *k == KinematicsKind::TableAc
}

fn default_retract_clearance() -> f64 {
    10.0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Kinematics {
    /// Which axis tilts the table (`"table_ac"`, the default, or `"table_bc"`).
    #[serde(default, skip_serializing_if = "is_table_ac")]
    pub kind: KinematicsKind,
    /// Tool gauge length: distance from the spindle gauge point (the point the
    /// X, Y, Z axes position) to the tool tip C_L, mm.
    pub tool_length: f64,
    /// Machine coordinates of the intersection of the tilting axis (A or B) and
    /// the C-table axis when the spindle gauge point is at X = Y = Z = 0, mm.
    pub pivot: [f64; 3],
    /// Workpiece origin expressed in the C-table frame (relative to the pivot), mm.
    pub workpiece_origin: [f64; 3],
    /// Admissible range of the tilting axis, degrees: the file's `a_range` on
    /// a `table_ac` machine, `b_range` on a `table_bc` one (renamed where the
    /// file is read and written, [`Machine::from_toml_str`]).
    pub a_range: [f64; 2],
    /// Distance the tool backs off along its axis before the table turns to
    /// the other tilt sign branch in the middle of a cut (`flips = "retract"`),
    /// and comes back after, mm.
    #[serde(default = "default_retract_clearance")]
    pub retract_clearance: f64,
    /// Admissible C range, degrees; absent means an endless rotary table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c_range: Option<[f64; 2]>,
    /// Travel of the linear axes X, Y, Z in machine coordinates (the spindle
    /// gauge point), mm; absent means not checked. Setpoints outside are refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_range: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_range: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_range: Option<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KinematicLimits {
    /// m/min (linear) or rpm (rotary).
    pub v_max: f64,
    /// m/s^2 (linear) or rad/s^2 (rotary).
    pub a_max: f64,
    /// m/s^3 (linear) or rad/s^3 (rotary).
    pub j_max: f64,
    /// Rapid traverse rate (G0 / APT RAPID), m/min (linear) or rpm (rotary);
    /// absent: V^max. At most V^max.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rapid: Option<f64>,
}

/// Friction law (A.9): i_fr = a e^{bV} + c e^{dV} for V > 0 (odd extension for
/// V < 0), stiction |i| <= i0 at V = 0. V in m/min (linear) or rev/min (rotary).
/// See [`crate::friction`] for the two laws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Friction {
    pub a: f64,
    pub b: f64,
    pub c: f64,
    pub d: f64,
    pub i0: f64,
    /// (A.9) with a stick state (default) or regularised through a band.
    #[serde(default)]
    pub law: FrictionLaw,
    /// Half-width V_b of the regularised law's zero-velocity band, m/min
    /// (rev/min rotary); used by `law = "regularised"` only, must be > 0.
    #[serde(default = "default_friction_band")]
    pub band: f64,
}

fn default_friction_band() -> f64 {
    0.01
}

/// The CNC's friction (quadrant-error) compensation of one axis: a current
/// feed-forward pulse a_fc·e^{−t/t_fc} in the new direction at each sign
/// change of the setpoint velocity ([`crate::friction`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionCompensation {
    /// Off: the drive is the uncompensated one, bit for bit.
    pub enabled: bool,
    /// Pulse amplitude a_fc, A.
    pub amplitude: f64,
    /// Decay time constant t_fc of the pulse, s.
    pub decay: f64,
    /// Setpoint acceleration from which the full amplitude applies, m/s^2
    /// (rad/s^2 rotary); below it the amplitude scales down proportionally.
    /// 0 means a constant amplitude.
    #[serde(default)]
    pub accel_ref: f64,
}

impl Default for FrictionCompensation {
    fn default() -> Self {
        FrictionCompensation { enabled: false, amplitude: 0.0, decay: 0.01, accel_ref: 0.0 }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motor {
    /// Armature resistance, ohm.
    pub r: f64,
    /// Armature inductance, H.
    pub l: f64,
    /// Back-EMF constant, V/(rad/s).
    pub ke: f64,
    /// Torque constant, N.m/A.
    pub kt: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mechanics {
    /// Linear axes: ball-screw lead in mm of travel per motor revolution.
    /// Rotary axes: reduction ratio, motor revolutions per axis revolution.
    pub transmission: f64,
    /// Total inertia seen by the motor (A.5), kg.m^2.
    pub inertia: f64,
    /// Constant current needed to hold the axis against gravity, A (Z only).
    pub gravity_current: f64,
}

/// A PI controller kp·(e + (1/ti)∫e).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pi {
    /// Proportional gain: A per rad/s (velocity loop) or V per A (current loop).
    pub kp: f64,
    /// Integral (reset) time, s.
    pub ti: f64,
}

/// The velocity-loop PI controller and the speed actual value it acts on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityPi {
    /// Proportional gain, A per rad/s of motor speed.
    pub kp: f64,
    /// Integral (reset) time, s.
    pub ti: f64,
    /// Dead time of the speed actual value the controller compares with its
    /// setpoint, s: a digital drive computes the speed from encoder position
    /// differences over its speed-control cycle and smooths it before use, so
    /// the controller acts on the speed of a moment ago. A multiple of
    /// `machine.velocity_loop_period`, at most [`MAX_FEEDBACK_DELAY_STEPS`]
    /// periods; absent means 0 (the controller sees the instantaneous speed).
    #[serde(default)]
    pub feedback_delay: f64,
}

/// Longest speed-feedback dead time, in velocity-loop periods: it bounds the
/// history a drive state carries (a small `Copy` value, snapshotted by searches).
pub const MAX_FEEDBACK_DELAY_STEPS: usize = 32;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurrentLimit {
    /// Nominal current I^n of (2.37), A.
    pub nominal: f64,
    /// k_I of (2.38): admissible current increment per current-loop sample as
    /// a fraction of `nominal`.
    pub k_i: f64,
    /// Motor torque-speed limit C_m^max = f(V_m) of (2.35) as a piecewise-linear
    /// table of [motor speed rpm, torque N.m] rows, speeds increasing from 0.
    pub torque_speed: Vec<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// Nominal K^P, m/min/mm (linear) or rad/min/mrad (rotary), Table 3.3.
    pub kp_nominal: f64,
    /// Nominal K^F, unitless, Table 3.3.
    pub kf_nominal: f64,
    /// Admissible K^P range, Table 3.1.
    pub kp_range: [f64; 2],
    /// Admissible K^F range, Table 3.1.
    pub kf_range: [f64; 2],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    pub kind: AxisKind,
    pub limits: KinematicLimits,
    pub friction: Friction,
    /// Absent: no compensation.
    #[serde(default)]
    pub friction_compensation: FrictionCompensation,
    pub motor: Motor,
    pub mechanics: Mechanics,
    pub velocity_pi: VelocityPi,
    pub current_pi: Pi,
    pub current_limit: CurrentLimit,
    pub gains: Gains,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    #[serde(rename = "X")]
    pub x: Axis,
    #[serde(rename = "Y")]
    pub y: Axis,
    #[serde(rename = "Z")]
    pub z: Axis,
    /// The tilting axis: `[axes.A]` on a `table_ac` machine, `[axes.B]` on a
    /// `table_bc` one (renamed where the file is read and written).
    #[serde(rename = "A")]
    pub tilt: Axis,
    #[serde(rename = "C")]
    pub c: Axis,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Machine {
    pub machine: MachineHeader,
    pub kinematics: Kinematics,
    pub axes: Axes,
}

/// Factor that converts K^P from m/min/mm (or rad/min/mrad) to 1/s.
pub const KP_TO_PER_SECOND: f64 = 1000.0 / 60.0;

impl Machine {
    /// Parse and validate a machine TOML text.
    ///
    /// The file names the tilting axis by the kinematics kind: `a_range` and
    /// `[axes.A]` on `table_ac`, `b_range` and `[axes.B]` on `table_bc`; the
    /// other kind's names are refused, naming the field.
    pub fn from_toml_str(text: &str) -> Result<Machine> {
        let doc: toml::Value = toml::from_str(text).map_err(|e| OgaError::MachineToml(e.to_string()))?;
        let kind = match doc.get("kinematics").and_then(|k| k.get("kind")) {
            None => KinematicsKind::TableAc,
            Some(toml::Value::String(s)) => s.parse::<KinematicsKind>()?,
            Some(other) => {
                return Err(OgaError::field(
                    "kinematics.kind",
                    format!("must be a string (\"table_ac\" or \"table_bc\"), got {other}"),
                ))
            }
        };
        let m: Machine = match kind {
            KinematicsKind::TableAc => {
                refuse_tilt_names(&doc, kind, "B")?;
                toml::from_str(text).map_err(|e| OgaError::MachineToml(e.to_string()))?
            }
            KinematicsKind::TableBc => {
                refuse_tilt_names(&doc, kind, "A")?;
                let mut doc = doc;
                rename_tilt(&mut doc, "B", "A");
                doc.try_into().map_err(|e: toml::de::Error| OgaError::MachineToml(e.to_string()))?
            }
        };
        m.validate()?;
        Ok(m)
    }

    /// Serialise all values (round-trips exactly: f64 values are printed in
    /// their shortest round-trip form), the tilting axis under its kind's name.
    pub fn to_toml_string(&self) -> Result<String> {
        let tilt = self.kinematics.kind.tilt_name();
        if tilt == "A" {
            return toml::to_string_pretty(self).map_err(|e| OgaError::MachineToml(e.to_string()));
        }
        let mut doc = toml::Value::try_from(self).map_err(|e| OgaError::MachineToml(e.to_string()))?;
        rename_tilt(&mut doc, "A", tilt);
        toml::to_string_pretty(&doc).map_err(|e| OgaError::MachineToml(e.to_string()))
    }

    /// The machine's joints in array order: X, Y, Z, its tilting axis, C.
    pub fn axis_ids(&self) -> [AxisId; 5] {
        self.kinematics.kind.axis_ids()
    }

    /// The joint of this machine named `name`; an axis the machine does not
    /// have (B on an A/C table) is an error naming the machine's axes.
    pub fn axis_id(&self, name: &str) -> Result<AxisId> {
        let ids = self.axis_ids();
        ids.into_iter().find(|id| id.name() == name).ok_or_else(|| {
            let names = self.kinematics.kind.axis_names().join(", ");
            OgaError::input(
                "axes",
                format!("unknown axis name {name:?}: this {} machine has the axes {names}", self.kinematics.kind),
            )
        })
    }

    /// A copy with some numeric values replaced, each named by its dotted TOML
    /// path (`axes.Y.velocity_pi.kp`, `name[i]` for an array element),
    /// validated like a file; an unknown path is an error naming it.
    pub fn with_values(&self, values: &[(String, f64)]) -> Result<Machine> {
        let text = self.to_toml_string()?;
        let mut doc: toml::Value = toml::from_str(&text).map_err(|e| OgaError::MachineToml(e.to_string()))?;
        for (path, v) in values {
            set_path(&mut doc, path, *v)?;
        }
        let text = toml::to_string(&doc).map_err(|e| OgaError::MachineToml(e.to_string()))?;
        Machine::from_toml_str(&text)
    }

    /// A copy with some text or switch values replaced, each named by its
    /// dotted TOML path (`axes.Y.friction.law` = "regularised",
    /// `axes.Y.friction_compensation.enabled` = true), validated like a file;
    /// an unknown path or a value of the wrong kind is an error naming it.
    pub fn with_settings(&self, values: &[(String, MachineSetting)]) -> Result<Machine> {
        let text = self.to_toml_string()?;
        let mut doc: toml::Value = toml::from_str(&text).map_err(|e| OgaError::MachineToml(e.to_string()))?;
        for (path, v) in values {
            let slot = table_leaf(&mut doc, path)?;
            *slot = match (v, &*slot) {
                (MachineSetting::Switch(b), toml::Value::Boolean(_)) => toml::Value::Boolean(*b),
                (MachineSetting::Text(t), toml::Value::String(_)) => toml::Value::String(t.clone()),
                _ => return Err(OgaError::field(path, "value of the wrong kind for this field")),
            };
        }
        let text = toml::to_string(&doc).map_err(|e| OgaError::MachineToml(e.to_string()))?;
        Machine::from_toml_str(&text)
    }

    pub fn axis(&self, id: AxisId) -> &Axis {
        match id {
            AxisId::X => &self.axes.x,
            AxisId::Y => &self.axes.y,
            AxisId::Z => &self.axes.z,
            AxisId::A | AxisId::B => &self.axes.tilt,
            AxisId::C => &self.axes.c,
        }
    }

    pub fn axis_mut(&mut self, id: AxisId) -> &mut Axis {
        match id {
            AxisId::X => &mut self.axes.x,
            AxisId::Y => &mut self.axes.y,
            AxisId::Z => &mut self.axes.z,
            AxisId::A | AxisId::B => &mut self.axes.tilt,
            AxisId::C => &mut self.axes.c,
        }
    }

    /// This machine with every axis switched to a friction set-up: the law
    /// (stiction or regularised) and the friction compensation on or off; the
    /// parameters (band, pulse amplitude and decay) stay the file's.
    pub fn with_friction_variant(&self, variant: FrictionVariant) -> Machine {
        let mut m = self.clone();
        for id in AxisId::ALL {
            let a = m.axis_mut(id);
            a.friction.law =
                if variant == FrictionVariant::Regularised { FrictionLaw::Regularised } else { FrictionLaw::Stiction };
            a.friction_compensation.enabled = variant == FrictionVariant::Compensated;
        }
        m
    }

    /// Number of velocity-loop periods per position-loop period.
    pub fn velocity_steps_per_te(&self) -> usize {
        (self.machine.te / self.machine.velocity_loop_period).round() as usize
    }

    /// Speed-feedback dead time of `axis` in velocity-loop periods.
    pub fn feedback_delay_steps(&self, axis: AxisId) -> usize {
        (self.axis(axis).velocity_pi.feedback_delay / self.machine.velocity_loop_period).round() as usize
    }

    /// Number of current-loop periods per velocity-loop period.
    pub fn current_steps_per_velocity_step(&self) -> usize {
        (self.machine.velocity_loop_period / self.machine.current_loop_period).round() as usize
    }

    /// Full validation; the error names the dotted field path.
    pub fn validate(&self) -> Result<()> {
        let h = &self.machine;
        positive("machine.te", h.te)?;
        positive("machine.velocity_loop_period", h.velocity_loop_period)?;
        positive("machine.current_loop_period", h.current_loop_period)?;
        positive("machine.fine_interpolation_time", h.fine_interpolation_time)?;
        divides("machine.velocity_loop_period", h.velocity_loop_period, "machine.te", h.te)?;
        divides(
            "machine.current_loop_period",
            h.current_loop_period,
            "machine.velocity_loop_period",
            h.velocity_loop_period,
        )?;
        if h.fine_interpolation_time > h.te * (1.0 + 1e-12) {
            return Err(OgaError::field(
                "machine.fine_interpolation_time",
                format!("{} s is longer than machine.te = {} s", h.fine_interpolation_time, h.te),
            ));
        }
        let k = &self.kinematics;
        finite("kinematics.tool_length", k.tool_length)?;
        if k.tool_length < 0.0 {
            return Err(OgaError::field("kinematics.tool_length", "must be >= 0 mm"));
        }
        for (i, v) in k.pivot.iter().enumerate() {
            finite(&format!("kinematics.pivot[{i}]"), *v)?;
        }
        for (i, v) in k.workpiece_origin.iter().enumerate() {
            finite(&format!("kinematics.workpiece_origin[{i}]"), *v)?;
        }
        range(&format!("kinematics.{}_range", k.kind.tilt_name().to_lowercase()), k.a_range)?;
        if !(k.retract_clearance.is_finite() && k.retract_clearance > 0.0) {
            return Err(OgaError::field("kinematics.retract_clearance", "must be a finite distance > 0 mm"));
        }
        if let Some(c) = k.c_range {
            range("kinematics.c_range", c)?;
        }
        for (name, r) in
            [("kinematics.x_range", k.x_range), ("kinematics.y_range", k.y_range), ("kinematics.z_range", k.z_range)]
        {
            if let Some(r) = r {
                range(name, r)?;
            }
        }
        for id in self.axis_ids() {
            self.validate_axis(id)?;
        }
        Ok(())
    }

    fn validate_axis(&self, id: AxisId) -> Result<()> {
        let a = self.axis(id);
        let p = |f: &str| format!("axes.{}.{}", id.name(), f);
        let expected_kind = if id.index() < 3 { AxisKind::Linear } else { AxisKind::Rotary };
        if a.kind != expected_kind {
            return Err(OgaError::field(
                p("kind"),
                format!("axis {} must be {:?}", id.name(), expected_kind).to_lowercase(),
            ));
        }
        positive(&p("limits.v_max"), a.limits.v_max)?;
        positive(&p("limits.a_max"), a.limits.a_max)?;
        positive(&p("limits.j_max"), a.limits.j_max)?;
        if let Some(r) = a.limits.rapid {
            positive(&p("limits.rapid"), r)?;
            if r > a.limits.v_max {
                return Err(OgaError::field(
                    p("limits.rapid"),
                    format!("rapid rate {r} exceeds v_max {} (the axis cannot move faster than V^max)", a.limits.v_max),
                ));
            }
        }
        finite(&p("friction.a"), a.friction.a)?;
        finite(&p("friction.b"), a.friction.b)?;
        finite(&p("friction.c"), a.friction.c)?;
        finite(&p("friction.d"), a.friction.d)?;
        non_negative(&p("friction.i0"), a.friction.i0)?;
        positive(&p("friction.band"), a.friction.band)?;
        let fc = &a.friction_compensation;
        non_negative(&p("friction_compensation.amplitude"), fc.amplitude)?;
        finite(&p("friction_compensation.decay"), fc.decay)?;
        if fc.decay <= 0.0 {
            return Err(OgaError::field(
                p("friction_compensation.decay"),
                format!("the pulse's decay time constant must be > 0 s, got {}", fc.decay),
            ));
        }
        non_negative(&p("friction_compensation.accel_ref"), fc.accel_ref)?;
        positive(&p("motor.r"), a.motor.r)?;
        positive(&p("motor.l"), a.motor.l)?;
        non_negative(&p("motor.ke"), a.motor.ke)?;
        positive(&p("motor.kt"), a.motor.kt)?;
        positive(&p("mechanics.transmission"), a.mechanics.transmission)?;
        positive(&p("mechanics.inertia"), a.mechanics.inertia)?;
        finite(&p("mechanics.gravity_current"), a.mechanics.gravity_current)?;
        positive(&p("velocity_pi.kp"), a.velocity_pi.kp)?;
        positive(&p("velocity_pi.ti"), a.velocity_pi.ti)?;
        non_negative(&p("velocity_pi.feedback_delay"), a.velocity_pi.feedback_delay)?;
        let tv = self.machine.velocity_loop_period;
        let steps = a.velocity_pi.feedback_delay / tv;
        if (steps - steps.round()).abs() > 1e-6 {
            return Err(OgaError::field(
                p("velocity_pi.feedback_delay"),
                format!(
                    "{} s is not a multiple of machine.velocity_loop_period = {tv} s",
                    a.velocity_pi.feedback_delay
                ),
            ));
        }
        if steps.round() as usize > MAX_FEEDBACK_DELAY_STEPS {
            return Err(OgaError::field(
                p("velocity_pi.feedback_delay"),
                format!(
                    "{} s is longer than {MAX_FEEDBACK_DELAY_STEPS} velocity-loop periods ({} s)",
                    a.velocity_pi.feedback_delay,
                    MAX_FEEDBACK_DELAY_STEPS as f64 * tv
                ),
            ));
        }
        positive(&p("current_pi.kp"), a.current_pi.kp)?;
        positive(&p("current_pi.ti"), a.current_pi.ti)?;
        positive(&p("current_limit.nominal"), a.current_limit.nominal)?;
        positive(&p("current_limit.k_i"), a.current_limit.k_i)?;
        let ts = &a.current_limit.torque_speed;
        if ts.len() < 2 {
            return Err(OgaError::field(p("current_limit.torque_speed"), "needs at least two [rpm, N.m] rows"));
        }
        for (i, row) in ts.iter().enumerate() {
            finite(&p(&format!("current_limit.torque_speed[{i}][0]")), row[0])?;
            positive(&p(&format!("current_limit.torque_speed[{i}][1]")), row[1])?;
            if i == 0 && row[0] != 0.0 {
                return Err(OgaError::field(p("current_limit.torque_speed[0][0]"), "the first row must be at 0 rpm"));
            }
            if i > 0 && row[0] <= ts[i - 1][0] {
                return Err(OgaError::field(
                    p(&format!("current_limit.torque_speed[{i}][0]")),
                    "speeds must increase strictly",
                ));
            }
        }
        finite(&p("gains.kp_nominal"), a.gains.kp_nominal)?;
        finite(&p("gains.kf_nominal"), a.gains.kf_nominal)?;
        range(&p("gains.kp_range"), a.gains.kp_range)?;
        range(&p("gains.kf_range"), a.gains.kf_range)?;
        if a.gains.kp_range[0] <= 0.0 {
            return Err(OgaError::field(
                p("gains.kp_range"),
                "the lower K^P bound must be > 0 (stability of the position loop, (2.40))",
            ));
        }
        if a.gains.kf_range[0] < 0.0 {
            return Err(OgaError::field(p("gains.kf_range"), "the lower K^F bound must be >= 0"));
        }
        Ok(())
    }
}

impl Axis {
    pub fn is_rotary(&self) -> bool {
        self.kind == AxisKind::Rotary
    }

    /// Motor angle (rad) per axis unit (mm for linear, degree for rotary).
    pub fn motor_rad_per_unit(&self) -> f64 {
        match self.kind {
            AxisKind::Linear => 2.0 * std::f64::consts::PI / self.mechanics.transmission,
            AxisKind::Rotary => self.mechanics.transmission * std::f64::consts::PI / 180.0,
        }
    }

    /// Converts an axis velocity in units/s (mm/s or deg/s) to the friction law's
    /// velocity unit (m/min or rev/min).
    pub fn friction_velocity_factor(&self) -> f64 {
        match self.kind {
            AxisKind::Linear => 60.0 / 1000.0,
            AxisKind::Rotary => 60.0 / 360.0,
        }
    }

    /// V^max in axis units per second (mm/s or deg/s).
    pub fn v_max_internal(&self) -> f64 {
        match self.kind {
            AxisKind::Linear => self.limits.v_max * 1000.0 / 60.0,
            AxisKind::Rotary => self.limits.v_max * 360.0 / 60.0,
        }
    }

    /// Rapid traverse rate in axis units per second (mm/s or deg/s): the
    /// machine file's `rapid`, V^max when absent.
    pub fn rapid_internal(&self) -> f64 {
        let r = self.limits.rapid.unwrap_or(self.limits.v_max);
        match self.kind {
            AxisKind::Linear => r * 1000.0 / 60.0,
            AxisKind::Rotary => r * 360.0 / 60.0,
        }
    }

    /// A^max in axis units per second^2 (mm/s^2 or deg/s^2).
    pub fn a_max_internal(&self) -> f64 {
        match self.kind {
            AxisKind::Linear => self.limits.a_max * 1000.0,
            AxisKind::Rotary => self.limits.a_max.to_degrees(),
        }
    }

    /// J^max in axis units per second^3 (mm/s^3 or deg/s^3).
    pub fn j_max_internal(&self) -> f64 {
        match self.kind {
            AxisKind::Linear => self.limits.j_max * 1000.0,
            AxisKind::Rotary => self.limits.j_max.to_degrees(),
        }
    }

    /// Motor torque limit C_m^max = f(V_m) of (2.35), linear interpolation in the
    /// table, held constant beyond its last row. `rpm` is taken in absolute value.
    pub fn torque_limit(&self, rpm: f64) -> f64 {
        let ts = &self.current_limit.torque_speed;
        let w = rpm.abs();
        if w <= ts[0][0] {
            return ts[0][1];
        }
        for pair in ts.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            if w <= b[0] {
                let t = (w - a[0]) / (b[0] - a[0]);
                return a[1] + t * (b[1] - a[1]);
            }
        }
        ts[ts.len() - 1][1]
    }

    /// Motor current limit I^max = f(V_m)/K_t of (2.36), A.
    pub fn current_limit_at(&self, rpm: f64) -> f64 {
        self.torque_limit(rpm) / self.motor.kt
    }

    /// Admissible current increment per current-loop sample ΔI^max = k_I·I^n, (2.38).
    pub fn current_increment_limit(&self) -> f64 {
        self.current_limit.k_i * self.current_limit.nominal
    }
}

/// Refuses the tilting axis's names of the other kind (`other`: "A" or "B").
fn refuse_tilt_names(doc: &toml::Value, kind: KinematicsKind, other: &str) -> Result<()> {
    let own = kind.tilt_name();
    let range = format!("{}_range", other.to_lowercase());
    if doc.get("kinematics").and_then(|k| k.get(&range)).is_some() {
        return Err(OgaError::field(
            format!("kinematics.{range}"),
            format!(
                "a {kind} machine has no {other} axis: its tilting axis is {own}, give its range as kinematics.{}_range",
                own.to_lowercase()
            ),
        ));
    }
    if doc.get("axes").and_then(|a| a.get(other)).is_some() {
        return Err(OgaError::field(
            format!("axes.{other}"),
            format!("a {kind} machine has no {other} axis: its tilting axis is {own}, described in [axes.{own}]"),
        ));
    }
    Ok(())
}

/// Renames the tilting axis's range and axis table from `from` to `to` ("A"/"B").
fn rename_tilt(doc: &mut toml::Value, from: &str, to: &str) {
    let (rf, rt) = (format!("{}_range", from.to_lowercase()), format!("{}_range", to.to_lowercase()));
    if let Some(k) = doc.get_mut("kinematics").and_then(|k| k.as_table_mut()) {
        if let Some(v) = k.remove(&rf) {
            k.insert(rt, v);
        }
    }
    if let Some(a) = doc.get_mut("axes").and_then(|a| a.as_table_mut()) {
        if let Some(v) = a.remove(from) {
            a.insert(to.to_owned(), v);
        }
    }
}

fn finite(field: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(OgaError::field(field, format!("must be finite, got {v}")))
    }
}

fn positive(field: &str, v: f64) -> Result<()> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(OgaError::field(field, format!("must be > 0, got {v}")))
    }
}

fn non_negative(field: &str, v: f64) -> Result<()> {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(OgaError::field(field, format!("must be >= 0, got {v}")))
    }
}

fn range(field: &str, r: [f64; 2]) -> Result<()> {
    finite(&format!("{field}[0]"), r[0])?;
    finite(&format!("{field}[1]"), r[1])?;
    if r[0] > r[1] {
        Err(OgaError::field(field, format!("inverted range [{}, {}]", r[0], r[1])))
    } else {
        Ok(())
    }
}

fn divides(field: &str, small: f64, of_field: &str, big: f64) -> Result<()> {
    let ratio = big / small;
    if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 {
        Err(OgaError::field(field, format!("{small} s does not divide {of_field} = {big} s")))
    } else {
        Ok(())
    }
}

/// The bundled machine file (compiled in so that `Machine::mikron_ucp710()`
/// works without locating data files).
pub const MIKRON_UCP710_TOML: &str = include_str!("../../fixtures/machines/mikron_ucp710.toml");

/// The bundled generic B/C trunnion (`fixtures/machines/generic_bc_trunnion.toml`).
pub const GENERIC_BC_TRUNNION_TOML: &str = include_str!("../../fixtures/machines/generic_bc_trunnion.toml");

impl Machine {
    pub fn mikron_ucp710() -> Machine {
        Machine::from_toml_str(MIKRON_UCP710_TOML).expect("the bundled machine file is valid (tested)")
    }

    /// The bundled generic B/C trunnion machine.
    pub fn generic_bc_trunnion() -> Machine {
        Machine::from_toml_str(GENERIC_BC_TRUNNION_TOML).expect("the bundled machine file is valid (tested)")
    }
}

/// A non-numeric machine value: an on/off switch or a name (see [`Machine::with_settings`]).
#[derive(Clone, Debug, PartialEq)]
pub enum MachineSetting {
    Switch(bool),
    Text(String),
}

/// The value at a dotted path (no array indices: text and switch fields are table keys).
fn table_leaf<'a>(doc: &'a mut toml::Value, path: &str) -> crate::Result<&'a mut toml::Value> {
    let mut cur = doc;
    for key in path.split('.') {
        let table = cur.as_table_mut().ok_or_else(|| OgaError::field(path, "not a table"))?;
        cur = table.get_mut(key).ok_or_else(|| OgaError::field(path, format!("unknown field `{key}`")))?;
    }
    Ok(cur)
}

/// Sets the numeric value at dotted `path` of a TOML document (see
/// [`Machine::with_values`]).
fn set_path(doc: &mut toml::Value, path: &str, v: f64) -> crate::Result<()> {
    let mut cur = doc;
    let parts: Vec<&str> = path.split('.').collect();
    for (i, key) in parts.iter().enumerate() {
        let (name, index) = match key.find('[') {
            Some(p) => {
                let idx: usize =
                    key[p + 1..].trim_end_matches(']').parse().map_err(|_| OgaError::field(path, "bad index"))?;
                (&key[..p], Some(idx))
            }
            None => (*key, None),
        };
        let table = cur.as_table_mut().ok_or_else(|| OgaError::field(path, "not a table"))?;
        let next = table.get_mut(name).ok_or_else(|| OgaError::field(path, format!("unknown field `{name}`")))?;
        cur = match index {
            Some(idx) => next
                .as_array_mut()
                .and_then(|a| a.get_mut(idx))
                .ok_or_else(|| OgaError::field(path, "index out of range"))?,
            None => next,
        };
        if i == parts.len() - 1 {
            if !cur.is_float() && !cur.is_integer() {
                return Err(OgaError::field(path, "not a numeric field"));
            }
            *cur = toml::Value::Float(v);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bc_trunnion_reads_b_and_writes_it_back() {
        let m = Machine::generic_bc_trunnion();
        assert_eq!(m.kinematics.kind, KinematicsKind::TableBc);
        assert_eq!(m.kinematics.a_range, [-110.0, 110.0]);
        assert_eq!(m.axis_ids(), [AxisId::X, AxisId::Y, AxisId::Z, AxisId::B, AxisId::C]);
        assert_eq!(m.axis_id("B").unwrap(), AxisId::B);
        let e = m.axis_id("A").unwrap_err().to_string();
        assert!(e.contains("\"A\"") && e.contains("X, Y, Z, B, C"), "{e}");
        // The B axis is the Mikron's A drive.
        assert_eq!(m.axis(AxisId::B), Machine::mikron_ucp710().axis(AxisId::A));
        let text = m.to_toml_string().unwrap();
        assert!(text.contains("b_range") && text.contains("[axes.B") && !text.contains("[axes.A"), "{text}");
        assert!(text.contains("kind = \"table_bc\""));
        assert_eq!(Machine::from_toml_str(&text).unwrap(), m);
        let m2 = m
            .with_values(&[("axes.B.velocity_pi.kp".to_owned(), 0.6), ("kinematics.b_range[0]".to_owned(), -30.0)])
            .unwrap();
        assert_eq!(m2.axis(AxisId::B).velocity_pi.kp, 0.6);
        assert_eq!(m2.kinematics.a_range, [-30.0, 110.0]);
        // The Mikron's text does not gain a kind line (table_ac is the default).
        assert!(!Machine::mikron_ucp710().to_toml_string().unwrap().contains("kind = \"table_ac\""));
    }

    #[test]
    fn the_other_kinds_axis_names_are_refused_naming_the_field() {
        let bc_with_a = GENERIC_BC_TRUNNION_TOML.replace("b_range", "a_range");
        let e = Machine::from_toml_str(&bc_with_a).unwrap_err().to_string();
        assert!(e.contains("kinematics.a_range") && e.contains("table_bc") && e.contains("b_range"), "{e}");
        let bc_with_axes_a = GENERIC_BC_TRUNNION_TOML.replace("[axes.B", "[axes.A");
        let e = Machine::from_toml_str(&bc_with_axes_a).unwrap_err().to_string();
        assert!(e.contains("axes.A") && e.contains("[axes.B]"), "{e}");
        let ac_with_b = MIKRON_UCP710_TOML.replace("a_range", "b_range");
        let e = Machine::from_toml_str(&ac_with_b).unwrap_err().to_string();
        assert!(e.contains("kinematics.b_range") && e.contains("table_ac"), "{e}");
        let bad_kind = GENERIC_BC_TRUNNION_TOML.replace("\"table_bc\"", "\"table_ab\"");
        let e = Machine::from_toml_str(&bad_kind).unwrap_err().to_string();
        assert!(e.contains("kinematics.kind") && e.contains("table_ab"), "{e}");
        let inverted = GENERIC_BC_TRUNNION_TOML.replace("b_range = [-110.0, 110.0]", "b_range = [110.0, -110.0]");
        let e = Machine::from_toml_str(&inverted).unwrap_err().to_string();
        assert!(e.contains("kinematics.b_range"), "{e}");
        let bad_b = GENERIC_BC_TRUNNION_TOML.replacen("kind = \"rotary\"", "kind = \"linear\"", 1);
        let e = Machine::from_toml_str(&bad_b).unwrap_err().to_string();
        assert!(e.contains("axes.B.kind"), "{e}");
    }

    #[test]
    fn with_values_sets_dotted_paths_and_names_unknown_ones() {
        let m = Machine::from_toml_str(MIKRON_UCP710_TOML).unwrap();
        let m2 = m.with_values(&[("axes.Y.velocity_pi.kp".to_owned(), 0.8)]).unwrap();
        assert_eq!(m2.axis(AxisId::Y).velocity_pi.kp, 0.8);
        let e = m.with_values(&[("axes.Y.nope".to_owned(), 1.0)]).unwrap_err().to_string();
        assert_eq!(e, "machine field `axes.Y.nope`: unknown field `nope`");
    }

    #[test]
    fn with_settings_sets_switches_and_names_and_refuses_the_wrong_kind() {
        let m = Machine::from_toml_str(MIKRON_UCP710_TOML).unwrap();
        let m2 = m
            .with_settings(&[
                ("axes.Y.friction.law".to_owned(), MachineSetting::Text("regularised".to_owned())),
                ("axes.Y.friction_compensation.enabled".to_owned(), MachineSetting::Switch(true)),
            ])
            .unwrap();
        assert_eq!(m2.axis(AxisId::Y).friction.law, crate::friction::FrictionLaw::Regularised);
        assert!(m2.axis(AxisId::Y).friction_compensation.enabled);
        assert_eq!(m2.axis(AxisId::Z).friction.law, m.axis(AxisId::Z).friction.law);
        let e = m
            .with_settings(&[("axes.Y.friction.law".to_owned(), MachineSetting::Switch(true))])
            .unwrap_err()
            .to_string();
        assert_eq!(e, "machine field `axes.Y.friction.law`: value of the wrong kind for this field");
    }

    #[test]
    fn bundled_machine_loads_and_round_trips() {
        let m = Machine::mikron_ucp710();
        let text = m.to_toml_string().unwrap();
        let back = Machine::from_toml_str(&text).unwrap();
        assert_eq!(m, back);
    }

    #[test]
    fn table_2_2_limits_are_in_the_machine_file() {
        // Table 2.2: V^max 30/30/30 m/min, 15/20 rpm; A^max 2.5/3/2.1 m/s^2, 0.83·2π rad/s^2;
        // J^max 5/5/50 m/s^3, 5·2π and 100·2π rad/s^3.
        let m = Machine::mikron_ucp710();
        let v: Vec<f64> = AxisId::ALL.iter().map(|&a| m.axis(a).limits.v_max).collect();
        assert_eq!(v, vec![30.0, 30.0, 30.0, 15.0, 20.0]);
        let acc: Vec<f64> = AxisId::ALL.iter().map(|&a| m.axis(a).limits.a_max).collect();
        let tau = 2.0 * std::f64::consts::PI;
        assert_eq!(&acc[..3], &[2.5, 3.0, 2.1]);
        assert!((acc[3] - 0.83 * tau).abs() < 1e-12 && (acc[4] - 0.83 * tau).abs() < 1e-12);
        let j: Vec<f64> = AxisId::ALL.iter().map(|&a| m.axis(a).limits.j_max).collect();
        assert_eq!(&j[..3], &[5.0, 5.0, 50.0]);
        assert!((j[3] - 5.0 * tau).abs() < 1e-12 && (j[4] - 100.0 * tau).abs() < 1e-12);
    }

    #[test]
    fn rapid_rate_defaults_to_v_max_and_is_validated() {
        let m = Machine::mikron_ucp710();
        for id in AxisId::ALL {
            let a = m.axis(id);
            assert_eq!(a.rapid_internal(), a.v_max_internal(), "{}", id.name());
        }
        let mut m = Machine::mikron_ucp710();
        m.axes.x.limits.rapid = Some(20.0);
        assert!((m.axis(AxisId::X).rapid_internal() - 20.0 * 1000.0 / 60.0).abs() < 1e-12);
        m.axes.x.limits.rapid = Some(40.0);
        let err = m.validate().unwrap_err().to_string();
        assert!(err.contains("axes.X.limits.rapid") && err.contains("exceeds v_max"), "{err}");
        m.axes.x.limits.rapid = Some(0.0);
        assert!(m.validate().unwrap_err().to_string().contains("axes.X.limits.rapid"));
    }

    #[test]
    fn unknown_keys_are_rejected() {
        let text = MIKRON_UCP710_TOML.replace("[kinematics]", "[kinematics]\nbogus = 1.0");
        let err = Machine::from_toml_str(&text).unwrap_err().to_string();
        assert!(err.contains("bogus"), "{err}");
    }

    #[test]
    fn loop_periods_must_divide_te() {
        let mut m = Machine::mikron_ucp710();
        m.machine.velocity_loop_period = 0.0007;
        let err = m.validate().unwrap_err().to_string();
        assert!(err.contains("machine.velocity_loop_period"), "{err}");
    }

    #[test]
    fn inverted_ranges_name_the_field() {
        let mut m = Machine::mikron_ucp710();
        m.axes.y.gains.kp_range = [3.4, 0.9];
        let err = m.validate().unwrap_err().to_string();
        assert!(err.contains("axes.Y.gains.kp_range"), "{err}");
    }

    #[test]
    fn feedback_delay_defaults_to_zero_and_is_validated() {
        // Absent key: the controller sees the instantaneous speed (the model before the field existed).
        let text = MIKRON_UCP710_TOML.replace("feedback_delay", "# feedback_delay");
        let m = Machine::from_toml_str(&text).unwrap();
        assert!(AxisId::ALL.iter().all(|&a| m.axis(a).velocity_pi.feedback_delay == 0.0));
        let mut m = Machine::mikron_ucp710();
        for (bad, why) in [(-1e-3, ">= 0"), (3e-4, "not a multiple"), (33.0 * 1.25e-4, "longer than")] {
            m.axes.z.velocity_pi.feedback_delay = bad;
            let err = m.validate().unwrap_err().to_string();
            assert!(err.contains("axes.Z.velocity_pi.feedback_delay") && err.contains(why), "{err}");
        }
        m.axes.z.velocity_pi.feedback_delay = 32.0 * 1.25e-4;
        assert!(m.validate().is_ok());
        assert_eq!(m.feedback_delay_steps(AxisId::Z), 32);
    }

    #[test]
    fn friction_parameters_are_validated_by_name() {
        // A regularised band must be > 0 and the compensation pulse's decay
        // time constant > 0; the error names the field.
        for (bad, field) in [(0.0, "friction.band"), (-0.01, "friction.band")] {
            let mut m = Machine::mikron_ucp710();
            m.axes.tilt.friction.band = bad;
            let err = m.validate().unwrap_err().to_string();
            assert!(err.contains(&format!("axes.A.{field}")) && err.contains("> 0"), "{err}");
        }
        for bad in [-0.005, 0.0, f64::NAN] {
            let mut m = Machine::mikron_ucp710();
            m.axes.z.friction_compensation.decay = bad;
            let err = m.validate().unwrap_err().to_string();
            assert!(err.contains("axes.Z.friction_compensation.decay"), "{err}");
        }
        let mut m = Machine::mikron_ucp710();
        m.axes.y.friction_compensation.amplitude = -1.0;
        assert!(m.validate().unwrap_err().to_string().contains("axes.Y.friction_compensation.amplitude"));
        let text = MIKRON_UCP710_TOML.replace("law = \"stiction\"", "law = \"coulomb\"");
        assert!(text != MIKRON_UCP710_TOML);
        let err = Machine::from_toml_str(&text).unwrap_err().to_string();
        assert!(err.contains("coulomb"), "{err}");
    }

    #[test]
    fn friction_variants_switch_law_and_compensation_only() {
        let m = Machine::mikron_ucp710();
        assert!(AxisId::ALL.iter().all(|&a| m.axis(a).friction.law == FrictionLaw::Stiction));
        assert!(AxisId::ALL.iter().all(|&a| !m.axis(a).friction_compensation.enabled));
        assert_eq!(m.with_friction_variant(FrictionVariant::Stiction), m);
        let c = m.with_friction_variant(FrictionVariant::Compensated);
        let r = m.with_friction_variant(FrictionVariant::Regularised);
        for id in AxisId::ALL {
            assert!(c.axis(id).friction_compensation.enabled);
            assert_eq!(c.axis(id).friction.law, FrictionLaw::Stiction);
            assert_eq!(r.axis(id).friction.law, FrictionLaw::Regularised);
            assert!(!r.axis(id).friction_compensation.enabled);
        }
        let back = Machine::from_toml_str(&c.to_toml_string().unwrap()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn torque_speed_interpolates() {
        let m = Machine::mikron_ucp710();
        let y = m.axis(AxisId::Y);
        let ts = &y.current_limit.torque_speed;
        let mid = 0.5 * (ts[1][0] + ts[2][0]);
        let expect = 0.5 * (ts[1][1] + ts[2][1]);
        assert!((y.torque_limit(mid) - expect).abs() < 1e-12);
        assert_eq!(y.torque_limit(-mid), y.torque_limit(mid));
    }
}
