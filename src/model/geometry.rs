//! Plane geometry: the point, vector and rotation types shared by the simulator, the
//! domain measures, the audit and the MCAP export (nalgebra's [`Point2`], [`Vector2`] and
//! [`UnitComplex`] in f64), a robot's [`Pose`], and the one way to build a rotation from
//! an angle, [`rotation`], through [`crate::fmath::sin_cos`].
//!
//! Base layer: imports only [`crate::fmath`] (and nalgebra). Must not build a rotation
//! with nalgebra's constructors that call the platform's trigonometry
//! (`UnitComplex::new`, `Rotation2::new`, `Isometry2::new`, …) or read one back with
//! `.angle()` (atan2): `clippy.toml` forbids them, so that the simulator gives the same
//! bits on every machine. Every operation here is the plain f64 arithmetic it replaces,
//! in the same order (nalgebra's 2-D `dot`, `perp` and rotation of a vector are written
//! out as `a.x·b.x + a.y·b.y`, `a.x·b.y − a.y·b.x` and `(c·x − s·y, s·x + c·y)`).

pub use nalgebra::{Point2, UnitComplex, Vector2};

/// A point of the arena, m.
pub type Point = Point2<f64>;
/// A displacement or a direction, m or unit.
pub type Vector = Vector2<f64>;
/// A rotation (a heading, or a direction relative to one): the unit complex cos θ + i sin θ.
pub type Rotation = UnitComplex<f64>;

/// The rotation by `angle` rad (counter-clockwise), from [`crate::fmath::sin_cos`].
#[inline]
pub fn rotation(angle: f64) -> Rotation {
    let (s, c) = crate::fmath::sin_cos(angle);
    Rotation::from_cos_sin_unchecked(c, s)
}

/// The unit vector (cos θ, sin θ) of a rotation by θ.
#[inline]
pub fn direction(r: &Rotation) -> Vector {
    Vector::new(r.re, r.im)
}

/// |v|² as `v.x·v.x + v.y·v.y` (nalgebra's `norm_squared` adds that to 0.0: the same
/// value, one more addition).
#[inline]
pub fn norm2(v: &Vector) -> f64 {
    v.dot(v)
}

/// The point of the f32 coordinates `(x, y)` of a trace row, in f64.
#[inline]
pub fn point_f32(x: f32, y: f32) -> Point {
    Point::new(x as f64, y as f64)
}

/// A robot's pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Centre, m.
    pub position: Point,
    /// Heading, rad, counter-clockwise from +x.
    pub heading: f64,
}

impl Pose {
    /// The pose at (x, y) m with `heading` rad.
    pub const fn new(x: f64, y: f64, heading: f64) -> Pose {
        Pose {
            position: Point::new(x, y),
            heading,
        }
    }

    /// The rotation of the heading.
    pub fn rotation(&self) -> Rotation {
        rotation(self.heading)
    }
}

/// The centre of mass of `points` (each coordinate summed in order, then divided by the
/// count).
pub fn centre_of_mass(points: impl ExactSizeIterator<Item = Point>) -> Point {
    let n = points.len() as f64;
    let sum = points.fold(Vector::zeros(), |s, p| s + p.coords);
    Point::from(sum / n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rotating a vector, rotating it back, the dot and perp products are the written-out
    /// f64 expressions, bit for bit.
    #[test]
    fn operations_are_the_plain_arithmetic() {
        let (s, c) = crate::fmath::sin_cos(0.7);
        let r = rotation(0.7);
        let v = Vector::new(0.3, -1.25);
        let w = Vector::new(-0.4, 0.15);
        assert_eq!(direction(&r), Vector::new(c, s));
        let rv = r * v;
        assert_eq!((rv.x, rv.y), (c * v.x - s * v.y, s * v.x + c * v.y));
        let back = r.inverse_transform_vector(&v);
        assert_eq!((back.x, back.y), (v.x * c + v.y * s, v.y * c - v.x * s));
        assert_eq!(v.dot(&w), v.x * w.x + v.y * w.y);
        assert_eq!(v.perp(&w), v.x * w.y - v.y * w.x);
        assert_eq!(norm2(&v), v.x * v.x + v.y * v.y);
        assert_eq!(v.norm(), (v.x * v.x + v.y * v.y).sqrt());
        let p = Point::new(1.0, 2.0) + v * 0.1;
        assert_eq!((p.x, p.y), (1.0 + v.x * 0.1, 2.0 + v.y * 0.1));
    }

    #[test]
    fn centre_of_mass_sums_in_order() {
        let pts = [(0.1, 0.7), (2.3, 1.9), (1.1, 0.05)];
        let c = centre_of_mass(pts.iter().map(|&(x, y)| Point::new(x, y)));
        let n = 3.0;
        assert_eq!(c.x, pts.iter().map(|p| p.0).sum::<f64>() / n);
        assert_eq!(c.y, pts.iter().map(|p| p.1).sum::<f64>() / n);
    }
}
