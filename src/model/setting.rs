//! The simulation setting: the choices of sensor model, network input encoding, charging
//! rule and placement that the paper leaves open and the authors' code fixes (DESIGN
//! section 3, `docs/fidelity.md`).
//!
//! Each is a table of a pipeline file; every key has a default that is swarmtrace's
//! original behaviour, so a pipeline without these tables (and every trace written before
//! they existed) means exactly what it meant before:
//!
//! ```toml
//! [sensors]
//! model = "rays"              # exact (default) | rays: the authors' ray belts
//! update_hz = 5               # sensor refresh rate, Hz; divides the 10 Hz control rate
//! obstacles = "walls-and-robots"  # walls-and-robots (paper, default) | walls (their code)
//! near = "fraction"           # fraction (paper, default) | all-or-none (their code)
//! station_range = 1.0         # m, range of the station array (0.001: seen only on top)
//!
//! [network]
//! inputs = "authors"          # proximity (default) | authors: every input in [−1, 1]
//!
//! [station]
//! rule = "authors"            # halted-on-station (default) | authors
//! charge_distance = 0.10      # m, centre to station centre
//! delay = 0                   # authors rule: held steps before energy flows, beyond one
//!
//! [placement]
//! margin = 0.1                # m from the walls
//! separation = 0.2            # m between robot centres
//! station_separation = 0.0    # m from a robot's start centre to the station centre
//! ```

use serde::{Deserialize, Serialize};

/// How sensor arrays are computed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SensorModel {
    /// Exact geometry: the nearest point of a wall in a sector, the direction of a robot's
    /// centre, the exact direction and distance of the station (DESIGN section 3).
    #[default]
    Exact,
    /// The authors' Simbad belts (`IRBeltSensorBounds`): rays from the body, sampled every
    /// 1 cm out to the range, each sector the nearest hit of the rays it holds (8 obstacle,
    /// 16 robot, 24 station rays; the station a 0.04 m disc seen from 1 cm off centre).
    Rays,
}

/// What the obstacle (`wall`) array detects.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObstacleTargets {
    /// Walls and other robots (the paper).
    #[default]
    WallsAndRobots,
    /// Walls only (the authors' code).
    Walls,
}

/// What the aggregation `near` sensor reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NearSensor {
    /// The fraction of the other robots within 0.25 m surface gap (the paper).
    #[default]
    Fraction,
    /// 1 only when all other robots are within that gap, else 0 (the authors' integer
    /// division in `NearCountSensor`).
    AllOrNone,
}

/// The `[sensors]` table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSetting {
    /// Sensor geometry. Default `exact`.
    pub model: SensorModel,
    /// Sensor refresh rate in Hz: 10 (every control step, default), 5, 2 or 1. Between
    /// refreshes the controller (and the trace) see the last reading.
    pub update_hz: u32,
    /// Targets of the obstacle array. Default `walls-and-robots`.
    pub obstacles: ObstacleTargets,
    /// The `near` sensor. Default `fraction`.
    pub near: NearSensor,
    /// Range of the station array, m, in [0.001, 1.5]. Default 1.0 ([`STATION_RANGE`],
    /// the paper's). In the ray model the station rays sample every 1 cm out to it, as
    /// Simbad does (`i < range / 0.01` in float: 0.001 m is one sample at the rays' start,
    /// so the station is seen, as "touching", only by a robot on top of it); in the exact
    /// model the station is seen within it, centre to centre. Left out of the recorded
    /// setting when it is the default, so traces written before it existed keep their
    /// bytes.
    ///
    /// [`STATION_RANGE`]: crate::model::world::STATION_RANGE
    #[serde(skip_serializing_if = "is_default_station_range")]
    pub station_range: f64,
}

/// Whether a station range is the default (for `skip_serializing_if`).
fn is_default_station_range(r: &f64) -> bool {
    *r == crate::model::world::STATION_RANGE
}

/// How sensor values are presented to the network.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InputEncoding {
    /// The trace's values as they are: proximities in [0, 1], 0 when nothing is sensed.
    #[default]
    Proximity,
    /// The authors' `NNAgent.normalize`: every input in [−1, 1]; range sensors +1 when
    /// nothing is in range and −1 touching (1 − 2·proximity); `near`, `on_station` and
    /// `energy` 2·v − 1. The trace keeps the proximities.
    Authors,
}

/// The `[network]` table.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkSetting {
    /// Input encoding. Default `proximity`.
    pub inputs: InputEncoding,
}

/// Which robot charges.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ChargeRule {
    /// DESIGN section 4: a halted robot within the charge distance charges at once; the
    /// charger keeps the station while it stays on it and halted; otherwise the closest
    /// halted robot on it. `s_on_station` is 1 within the charge distance.
    #[default]
    HaltedOnStation,
    /// The authors' `StaticPointOfCharge2`: while the station is free, the alive robot
    /// closest to it within the charge distance takes it (halted or not) and its charging
    /// flag is set; it loses it at the first step it is not halted; energy flows once it
    /// has held the station for more than `delay` steps (so from its second step at
    /// `delay` 0). `s_on_station` is the charging flag.
    Authors,
}

/// The `[station]` table (resource sharing).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StationSetting {
    /// Charging rule. Default `halted-on-station`.
    pub rule: ChargeRule,
    /// Distance from a robot's centre to the station centre within which it can charge,
    /// m, in (0, 1.5). Default 0.06.
    pub charge_distance: f64,
    /// Authors rule: held steps without energy, beyond the first; 0–1000. Default 0.
    pub delay: u32,
}

impl Default for StationSetting {
    fn default() -> Self {
        StationSetting {
            rule: ChargeRule::HaltedOnStation,
            charge_distance: crate::model::world::STATION_RADIUS,
            delay: 0,
        }
    }
}

/// The `[placement]` table: initial positions.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlacementSetting {
    /// Positions are uniform in [margin, arena − margin]², m, in [0.04, 1.4]. Default 0.1.
    pub margin: f64,
    /// Minimum distance between initial robot centres, m, in [0.08, 0.5]. Default 0.13.
    pub separation: f64,
    /// Minimum distance from an initial robot centre to the arena centre (the station in
    /// resource sharing), m, in [0, 1.4]. Default 0: no constraint, swarmtrace's
    /// original placement. The authors' `RandomAgentPlacer` keeps robots `separation` from
    /// every agent already placed, the station among them, so their code has it equal to
    /// `separation`. Left out of the recorded setting when 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub station_separation: f64,
}

/// Whether a value is 0 (for `skip_serializing_if`).
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for PlacementSetting {
    fn default() -> Self {
        PlacementSetting {
            margin: crate::model::world::START_MARGIN,
            separation: crate::model::world::START_SEPARATION,
            station_separation: 0.0,
        }
    }
}

/// The whole simulation setting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Setting {
    /// `[sensors]`.
    #[serde(skip_serializing_if = "is_default")]
    pub sensors: SensorSetting,
    /// `[network]`.
    #[serde(skip_serializing_if = "is_default")]
    pub network: NetworkSetting,
    /// `[station]`.
    #[serde(skip_serializing_if = "is_default")]
    pub station: StationSetting,
    /// `[placement]`.
    #[serde(skip_serializing_if = "is_default")]
    pub placement: PlacementSetting,
}

impl Default for SensorSetting {
    fn default() -> Self {
        SensorSetting {
            model: SensorModel::Exact,
            update_hz: 10,
            obstacles: ObstacleTargets::WallsAndRobots,
            near: NearSensor::Fraction,
            station_range: crate::model::world::STATION_RANGE,
        }
    }
}

/// Whether a value equals its type's default (for `skip_serializing_if`).
pub fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// An out-of-range setting: the dotted key and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("key `{key}`: {what}")]
pub struct SettingError {
    /// Dotted key at fault, e.g. `sensors.update_hz`.
    pub key: String,
    /// What is wrong.
    pub what: String,
}

impl Setting {
    /// Checks every value's range; the error names the first key at fault.
    pub fn validate(&self) -> Result<(), SettingError> {
        let bad = |key: &str, what: String| {
            Err(SettingError {
                key: key.into(),
                what,
            })
        };
        if ![10, 5, 2, 1].contains(&self.sensors.update_hz) {
            return bad(
                "sensors.update_hz",
                format!(
                    "{} Hz does not divide the 10 Hz control rate: expected 10, 5, 2 or 1",
                    self.sensors.update_hz
                ),
            );
        }
        let r = self.sensors.station_range;
        if !(r.is_finite() && (0.001..=1.5).contains(&r)) {
            return bad(
                "sensors.station_range",
                format!("{r} m is not in [0.001, 1.5]"),
            );
        }
        let cd = self.station.charge_distance;
        if !(cd.is_finite() && cd > 0.0 && cd < 1.5) {
            return bad(
                "station.charge_distance",
                format!("{cd} m is not in (0, 1.5)"),
            );
        }
        if self.station.delay > 1000 {
            return bad(
                "station.delay",
                format!("{} steps is over 1000", self.station.delay),
            );
        }
        if self.station.delay > 0 && self.station.rule != ChargeRule::Authors {
            return bad(
                "station.delay",
                "a delay needs rule = \"authors\" (the halted-on-station rule charges at once)"
                    .into(),
            );
        }
        let m = self.placement.margin;
        if !(m.is_finite() && (0.04..=1.4).contains(&m)) {
            return bad("placement.margin", format!("{m} m is not in [0.04, 1.4]"));
        }
        let s = self.placement.separation;
        if !(s.is_finite() && (0.08..=0.5).contains(&s)) {
            return bad(
                "placement.separation",
                format!("{s} m is not in [0.08, 0.5]"),
            );
        }
        let ss = self.placement.station_separation;
        if !(ss.is_finite() && (0.0..=1.4).contains(&ss)) {
            return bad(
                "placement.station_separation",
                format!("{ss} m is not in [0, 1.4]"),
            );
        }
        // Bounded one by one, margin, separation and station separation can still leave no
        // room for the robots, and the rejection sampling of the start poses would then
        // draw forever. It can only stall when the robots already placed (discs of radius
        // `separation` around each) and the station's disc (radius `station_separation`)
        // cover the whole start square. Without the station's disc, L. Fejes Tóth's
        // covering bound says n congruent discs of radius r cover a convex domain only if
        // its area is at most n · (3√3/2) r²; with it, the discs' areas must at least sum
        // to the square's. When neither can happen, every draw has a chance to succeed
        // and placement ends (with probability 1, in a handful of draws at the settings
        // of `pipelines/`).
        let robots = crate::model::task::Task::ALL
            .iter()
            .map(|t| t.robots())
            .max()
            .unwrap_or(1) as f64;
        let side = crate::model::world::ARENA - 2.0 * m;
        let square = side * side;
        let placed = robots - 1.0;
        let (covered, how) = if ss == 0.0 {
            (
                placed * 1.5 * 3f64.sqrt() * s * s,
                "their hexagons (Fejes Tóth's covering bound)",
            )
        } else {
            (
                placed * std::f64::consts::PI * s * s + std::f64::consts::PI * ss * ss,
                "their discs and the station's",
            )
        };
        if covered >= square {
            return bad(
                "placement.margin",
                format!(
                    "placement.margin = {m} m, placement.separation = {s} m and \
                     placement.station_separation = {ss} m leave too little room for {robots} \
                     robots: {placed} placed robots could cover the {side:.3} m wide start \
                     square ({how}: {covered:.3} m² of {square:.3} m²), and placement would \
                     never end (lower the margin or a separation)"
                ),
            );
        }
        Ok(())
    }

    /// The setting recorded in a trace's file metadata (`params.setting`; absent means the
    /// default, as in traces written before settings existed).
    pub fn from_metadata(md: &serde_json::Value) -> Result<Setting, String> {
        match md.get("params").and_then(|p| p.get("setting")) {
            None => Ok(Setting::default()),
            Some(v) => {
                let s: Setting = serde_json::from_value(v.clone())
                    .map_err(|e| format!("metadata `params.setting`: {e}"))?;
                s.validate()
                    .map_err(|e| format!("metadata `params.setting`: {e}"))?;
                Ok(s)
            }
        }
    }

    /// Control steps per sensor refresh.
    pub fn sensor_period(&self) -> u32 {
        10 / self.sensors.update_hz
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_setting_serialises_to_nothing() {
        assert_eq!(serde_json::to_string(&Setting::default()).unwrap(), "{}");
        assert!(Setting::default().validate().is_ok());
    }

    #[test]
    fn out_of_range_values_name_their_key() {
        let mut s = Setting::default();
        s.sensors.update_hz = 3;
        assert_eq!(s.validate().unwrap_err().key, "sensors.update_hz");
        let mut s = Setting::default();
        s.station.charge_distance = f64::NAN;
        assert_eq!(s.validate().unwrap_err().key, "station.charge_distance");
        let mut s = Setting::default();
        s.station.delay = 3;
        assert_eq!(s.validate().unwrap_err().key, "station.delay");
        s.station.rule = ChargeRule::Authors;
        assert!(s.validate().is_ok());
        let mut s = Setting::default();
        s.placement.separation = 0.01;
        assert_eq!(s.validate().unwrap_err().key, "placement.separation");
        let mut s = Setting::default();
        s.sensors.station_range = 0.0;
        assert_eq!(s.validate().unwrap_err().key, "sensors.station_range");
        s.sensors.station_range = 0.001;
        assert!(s.validate().is_ok());
        let mut s = Setting::default();
        s.placement.station_separation = -0.1;
        assert_eq!(
            s.validate().unwrap_err().key,
            "placement.station_separation"
        );
        s.placement.station_separation = f64::NAN;
        assert_eq!(
            s.validate().unwrap_err().key,
            "placement.station_separation"
        );
    }

    #[test]
    fn new_keys_at_their_defaults_leave_the_recorded_setting_as_it_was() {
        // The paper pipelines' setting, as recorded before station_range and
        // station_separation existed: its bytes must not change.
        let s: Setting = toml::from_str(
            "[sensors]\nmodel = \"rays\"\nupdate_hz = 5\n[placement]\nseparation = 0.2\n",
        )
        .unwrap();
        assert_eq!(
            serde_json::to_string(&s).unwrap(),
            "{\"sensors\":{\"model\":\"rays\",\"update_hz\":5,\"obstacles\":\"walls-and-robots\",\
             \"near\":\"fraction\"},\"placement\":{\"margin\":0.1,\"separation\":0.2}}"
        );
        let t: Setting = toml::from_str(
            "[sensors]\nstation_range = 0.001\n[placement]\nstation_separation = 0.5\n",
        )
        .unwrap();
        let json = serde_json::to_string(&t).unwrap();
        assert!(json.contains("\"station_range\":0.001"), "{json}");
        assert!(json.contains("\"station_separation\":0.5"), "{json}");
        let back: Setting = serde_json::from_str(&json).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn tables_parse_with_their_keys_and_refuse_unknown_ones() {
        let s: Setting = toml::from_str(
            "[sensors]\nmodel = \"rays\"\nupdate_hz = 5\n[network]\ninputs = \"authors\"\n\
             [station]\nrule = \"authors\"\ncharge_distance = 0.1\ndelay = 2\n",
        )
        .unwrap();
        assert_eq!(s.sensors.model, SensorModel::Rays);
        assert_eq!(s.sensors.update_hz, 5);
        assert_eq!(s.sensors.obstacles, ObstacleTargets::WallsAndRobots);
        assert_eq!(s.network.inputs, InputEncoding::Authors);
        assert_eq!(s.station.delay, 2);
        assert_eq!(s.sensor_period(), 2);
        assert!(toml::from_str::<Setting>("[sensors]\nrange = 1\n").is_err());
    }
}
