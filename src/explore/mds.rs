//! Classical multidimensional scaling of a generation's stored distances, the placement of
//! the archive by the same projection, and the Procrustes alignment of consecutive maps.
//!
//! For the population's `n × n` distances `D`, `B = −½ J D⁽²⁾ J` (`J = I − 11ᵀ/n`, `D⁽²⁾`
//! the element-wise squares) is decomposed by nalgebra's symmetric eigendecomposition; the
//! map is `X = V₂ Λ₂^½` (the two largest eigenvalues, each eigenvector's largest
//! component made positive so that the sign does not depend on the solver), and the share
//! of variance is `(λ₁ + λ₂) / Σ max(λᵢ, 0)` (the distances of a non-Euclidean measure
//! give negative eigenvalues, which hold no variance of a map). A point outside the
//! population with squared distances `a` to it is placed by Gower's formula,
//! `y = ½ Λ₂⁻¹ Xᵀ (diag B − a)`, which puts a population member at its own coordinates.

use nalgebra::{DMatrix, SymmetricEigen};

/// Eigenvalues at most this share of the largest (or of 1 when all are ~0) count as zero:
/// an axis of such an eigenvalue is all zeros rather than rounding noise.
const EIGEN_FLOOR: f64 = 1e-12;

/// A 2-D classical MDS map of a population, with the projection that places other points.
#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    /// The population's coordinates, `[x, y]` per member, in the order of the distances.
    pub coords: Vec<[f64; 2]>,
    /// The two largest eigenvalues of `B`.
    pub lambda: [f64; 2],
    /// The sum of the positive eigenvalues of `B` (the variance a map can hold).
    pub positive_sum: f64,
    /// The sum of the negative eigenvalues' magnitudes (how far from Euclidean).
    pub negative_sum: f64,
    /// `B`'s diagonal: the squared distance of each member from the centroid.
    diag: Vec<f64>,
}

impl Map {
    /// The share of variance the two axes hold, `(λ₁ + λ₂) / Σ max(λ, 0)`; `None` when the
    /// distances are all zero (no variance).
    pub fn variance_share(&self) -> Option<f64> {
        (self.positive_sum > 0.0)
            .then(|| (self.lambda[0].max(0.0) + self.lambda[1].max(0.0)) / self.positive_sum)
    }

    /// Places a point whose distances to the population members (in the map's order) are
    /// `dist`, by Gower's formula.
    pub fn project(&self, dist: &[f64]) -> [f64; 2] {
        let mut out = [0.0; 2];
        for (axis, o) in out.iter_mut().enumerate() {
            let l = self.lambda[axis];
            if l <= 0.0 {
                continue;
            }
            let mut s = 0.0;
            for ((c, d), b) in self.coords.iter().zip(dist).zip(&self.diag) {
                s += c[axis] * (b - d * d);
            }
            *o = 0.5 * s / l;
        }
        out
    }
}

/// Classical MDS of the `n × n` matrix `dist` (row-major, symmetric up to rounding: the
/// mean of `(i, j)` and `(j, i)` is used).
pub fn classical(dist: &[f64], n: usize) -> Map {
    assert_eq!(dist.len(), n * n, "an n × n matrix");
    if n == 0 {
        return Map {
            coords: Vec::new(),
            lambda: [0.0; 2],
            positive_sum: 0.0,
            negative_sum: 0.0,
            diag: Vec::new(),
        };
    }
    let sq = |i: usize, j: usize| {
        let d = 0.5 * (dist[i * n + j] + dist[j * n + i]);
        d * d
    };
    let row_mean: Vec<f64> = (0..n)
        .map(|i| (0..n).map(|j| sq(i, j)).sum::<f64>() / n as f64)
        .collect();
    let grand = row_mean.iter().sum::<f64>() / n as f64;
    let b = DMatrix::from_fn(n, n, |i, j| {
        -0.5 * (sq(i, j) - row_mean[i] - row_mean[j] + grand)
    });
    let diag: Vec<f64> = (0..n).map(|i| b[(i, i)]).collect();
    let eig = SymmetricEigen::new(b);
    // The eigenvalues largest first; ties by index, so the order is the solver's own.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let top = eig.eigenvalues[order[0]].abs().max(1.0);
    let floor = EIGEN_FLOOR * top;
    let positive_sum: f64 = eig.eigenvalues.iter().filter(|&&l| l > floor).sum();
    let negative_sum: f64 = eig
        .eigenvalues
        .iter()
        .filter(|&&l| l < -floor)
        .map(|l| -l)
        .sum();
    let mut lambda = [0.0; 2];
    let mut coords = vec![[0.0; 2]; n];
    for axis in 0..2.min(n) {
        let k = order[axis];
        let l = eig.eigenvalues[k];
        if l <= floor {
            continue;
        }
        lambda[axis] = l;
        let v = eig.eigenvectors.column(k);
        // The sign: the component of largest magnitude positive (the first of equals).
        let big = (0..n).fold(0, |m, i| if v[i].abs() > v[m].abs() { i } else { m });
        let sign = if v[big] < 0.0 { -1.0 } else { 1.0 };
        let s = l.sqrt() * sign;
        for (i, c) in coords.iter_mut().enumerate() {
            c[axis] = v[i] * s;
        }
    }
    Map {
        coords,
        lambda,
        positive_sum,
        negative_sum,
        diag,
    }
}

/// An orthogonal transform of the plane and a shift: `p ↦ p·Q + t`, `Q` a rotation or a
/// reflection (no scaling: a map's distances keep their meaning).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// `Q`, row-major: `[q11, q12, q21, q22]`.
    pub q: [f64; 4],
    /// `t`.
    pub t: [f64; 2],
}

impl Transform {
    /// The identity.
    pub const IDENTITY: Transform = Transform {
        q: [1.0, 0.0, 0.0, 1.0],
        t: [0.0, 0.0],
    };

    /// `p·Q + t`.
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let q = &self.q;
        [
            p[0] * q[0] + p[1] * q[2] + self.t[0],
            p[0] * q[1] + p[1] * q[3] + self.t[1],
        ]
    }
}

/// The fewest shared points an alignment is made from: with fewer, a rotation is not
/// determined (two points fix it only up to a reflection about their line).
pub const MIN_SHARED: usize = 3;

/// The orthogonal Procrustes fit of `from` onto `to` (the same points in two maps): the
/// rotation or reflection `Q` and shift `t` minimising `Σ |from_i·Q + t − to_i|²`, in
/// closed form for the plane. `None` with fewer than [`MIN_SHARED`] points or when the
/// points of `from` do not spread in the plane.
pub fn procrustes(from: &[[f64; 2]], to: &[[f64; 2]]) -> Option<Transform> {
    assert_eq!(from.len(), to.len(), "the same points");
    let n = from.len();
    if n < MIN_SHARED {
        return None;
    }
    let mean = |ps: &[[f64; 2]]| {
        let s = ps.iter().fold([0.0; 2], |a, p| [a[0] + p[0], a[1] + p[1]]);
        [s[0] / n as f64, s[1] / n as f64]
    };
    let (mf, mt) = (mean(from), mean(to));
    // M = Fᵀ T of the centred points.
    let mut m = [0.0; 4];
    let mut spread = 0.0;
    for (f, t) in from.iter().zip(to) {
        let f = [f[0] - mf[0], f[1] - mf[1]];
        let t = [t[0] - mt[0], t[1] - mt[1]];
        m[0] += f[0] * t[0];
        m[1] += f[0] * t[1];
        m[2] += f[1] * t[0];
        m[3] += f[1] * t[1];
        spread += f[0] * f[0] + f[1] * f[1];
    }
    if spread <= 0.0 || !spread.is_finite() {
        return None;
    }
    // tr(Qᵀ M) for a rotation [[a, −b], [b, a]] is a(M11 + M22) + b(M21 − M12); for a
    // reflection [[a, b], [b, −a]] it is a(M11 − M22) + b(M12 + M21). Each is largest at
    // (a, b) along its vector; the larger of the two wins (the rotation on a tie).
    let (p, q) = (m[0] + m[3], m[2] - m[1]);
    let (r, s) = (m[0] - m[3], m[1] + m[2]);
    let (rot, refl) = ((p * p + q * q).sqrt(), (r * r + s * s).sqrt());
    let qm = if rot >= refl {
        if rot == 0.0 {
            return None;
        }
        let (a, b) = (p / rot, q / rot);
        [a, -b, b, a]
    } else {
        let (a, b) = (r / refl, s / refl);
        [a, b, b, -a]
    };
    let rotated = Transform { q: qm, t: [0.0; 2] }.apply(mf);
    Some(Transform {
        q: qm,
        t: [mt[0] - rotated[0], mt[1] - rotated[1]],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn euclid(ps: &[[f64; 2]]) -> Vec<f64> {
        let n = ps.len();
        let mut d = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let (dx, dy) = (ps[i][0] - ps[j][0], ps[i][1] - ps[j][1]);
                d[i * n + j] = (dx * dx + dy * dy).sqrt();
            }
        }
        d
    }

    fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    }

    const PTS: [[f64; 2]; 6] = [
        [0.0, 0.0],
        [3.0, 0.5],
        [1.0, 2.0],
        [-1.5, 1.0],
        [0.5, -2.5],
        [2.0, 3.0],
    ];

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn planar_distances_are_reproduced_with_all_the_variance() {
        let m = classical(&euclid(&PTS), PTS.len());
        for i in 0..PTS.len() {
            for j in 0..PTS.len() {
                let want = dist(PTS[i], PTS[j]);
                assert!((dist(m.coords[i], m.coords[j]) - want).abs() < 1e-9);
            }
        }
        assert!((m.variance_share().unwrap() - 1.0).abs() < 1e-12);
        assert!(m.lambda[0] >= m.lambda[1] && m.lambda[1] > 0.0);
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn gower_projection_puts_a_member_at_its_own_place_and_a_new_point_right() {
        let d = euclid(&PTS[..5]);
        let m = classical(&d, 5);
        for i in 0..5 {
            let p = m.project(&d[i * 5..i * 5 + 5]);
            assert!(dist(p, m.coords[i]) < 1e-9, "member {i}: {p:?}");
        }
        // The sixth point, known only by its distances to the five.
        let a: Vec<f64> = PTS[..5].iter().map(|&q| dist(q, PTS[5])).collect();
        let p = m.project(&a);
        for i in 0..5 {
            assert!((dist(p, m.coords[i]) - a[i]).abs() < 1e-9);
        }
    }

    #[test]
    fn the_sign_does_not_depend_on_the_order_of_equal_inputs() {
        // The largest component of each axis is positive.
        let m = classical(&euclid(&PTS), PTS.len());
        for axis in 0..2 {
            let big = m
                .coords
                .iter()
                .map(|c| c[axis])
                .max_by(|a, b| a.abs().total_cmp(&b.abs()))
                .unwrap();
            assert!(big > 0.0);
        }
    }

    #[test]
    fn all_zero_distances_give_a_point_and_no_share() {
        let m = classical(&[0.0; 9], 3);
        assert_eq!(m.coords, vec![[0.0; 2]; 3]);
        assert_eq!(m.variance_share(), None);
        assert_eq!(m.project(&[0.0; 3]), [0.0; 2]);
    }

    #[test]
    fn procrustes_recovers_a_rotation_a_reflection_and_a_shift() {
        let (c, s) = (0.6, 0.8);
        for q in [[c, -s, s, c], [c, s, s, -c]] {
            let t = Transform { q, t: [2.0, -1.0] };
            let moved: Vec<[f64; 2]> = PTS.iter().map(|&p| t.apply(p)).collect();
            let fit = procrustes(&PTS, &moved).unwrap();
            for (a, b) in fit.q.iter().zip(&q) {
                assert!((a - b).abs() < 1e-12, "{:?} vs {q:?}", fit.q);
            }
            assert!((fit.t[0] - 2.0).abs() < 1e-12 && (fit.t[1] + 1.0).abs() < 1e-12);
        }
        assert_eq!(procrustes(&PTS[..2], &PTS[..2]), None);
        assert_eq!(procrustes(&[[1.0, 1.0]; 4], &PTS[..4]), None);
    }
}
