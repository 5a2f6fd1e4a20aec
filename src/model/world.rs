//! The world's constants: the arena, the robots, the station, energy and placement
//! (DESIGN sections 2–4). Plain numbers, shared by the simulator, the setting, the tasks'
//! fitness and the audit.

use crate::model::geometry::Point;

/// Side of the square arena, m.
pub const ARENA: f64 = 3.0;
/// Control step, s.
pub const DT: f64 = 0.1;
/// Default number of control steps of a simulation (250 s).
pub const DEFAULT_STEPS: u32 = 2500;
/// Robot body radius, m.
pub const RADIUS: f64 = 0.04;
/// Distance between the wheels, m.
pub const WHEEL_SEPARATION: f64 = 0.053;
/// Maximum wheel speed, m/s.
pub const MAX_SPEED: f64 = 0.12;
/// Range of the obstacle (`wall`) array, m of surface gap.
pub const WALL_RANGE: f64 = 0.10;
/// Range of the `robot` array and of `near`, m of surface gap.
pub const ROBOT_RANGE: f64 = 0.25;
/// Range of the `station` array, m from centre to station centre.
pub const STATION_RANGE: f64 = 1.0;
/// A robot whose centre is within this distance of the station centre is on it, m.
pub const STATION_RADIUS: f64 = 0.06;
/// Station centre (the arena centre), m.
pub const STATION: Point = Point::new(ARENA / 2.0, ARENA / 2.0);
/// Initial and maximum energy, units.
pub const ENERGY_MAX: f64 = 1000.0;
/// Energy drained per second at rest, units/s.
pub const DRAIN_REST: f64 = 5.0;
/// Additional drain per second at full speed on both wheels, units/s.
pub const DRAIN_MOVE: f64 = 5.0;
/// Energy gained per second while charging, units/s.
pub const CHARGE_RATE: f64 = 100.0;
/// Initial positions are drawn from [margin, ARENA − margin]², m.
pub const START_MARGIN: f64 = 0.1;
/// Minimum distance between initial robot centres, m.
pub const START_SEPARATION: f64 = 0.13;

/// Start of the station rays from the robot centre, m (`setChargingStationSensor`:
/// a belt of radius 0.01).
pub const RAY_STATION_START: f64 = 0.01;
/// Radius of the station as the rays see it, m (Simbad's default agent bounding sphere).
pub const RAY_STATION_RADIUS: f64 = 0.04;
