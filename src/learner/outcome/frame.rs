//! The coordinates the outcome model holds the impact point in: the world's x and y, or along and
//! across the commanded azimuth.

use nalgebra::DMatrix;

/// The coordinates the outcome GP models the impact point in. Either way the model's prediction
/// of the impact is Gaussian with one variance per coordinate (a rotation keeps an isotropic
/// covariance isotropic), so [`super::reward_moments`] holds as it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImpactFrame {
    /// The world's x and y.
    World,
    /// Along and across the commanded azimuth: the impact point rotated by −azimuth about the
    /// cannon (the world origin). A rotation by a known function of θ assumes nothing of the
    /// ballistics — the across column is learned like the along one, and is what wind and
    /// azimuth noise make of the bearing — but it takes out of the outputs the turn they make
    /// with the azimuth, which a stationary kernel can only learn shot by shot.
    Azimuth,
}

impl ImpactFrame {
    /// sin and cos of the rotation at launch θ (elevation, azimuth, speed), if any.
    fn turn(self, theta: &[f64]) -> Option<(f64, f64)> {
        match self {
            Self::World => None,
            Self::Azimuth => Some(theta[1].sin_cos()),
        }
    }

    /// The name of the outcome model's GP in this frame, as run files record it (so a run
    /// says which frame it learned in, and a learner rebuilt in the other one is told apart).
    pub fn model_name(self) -> &'static str {
        match self {
            Self::World => "impact (world x, y)",
            Self::Azimuth => "impact (along, across the azimuth)",
        }
    }

    /// A world point (x, y) in this frame at launch θ.
    pub fn from_world(self, theta: &[f64], xy: [f64; 2]) -> [f64; 2] {
        match self.turn(theta) {
            None => xy,
            Some((s, c)) => [c * xy[0] + s * xy[1], -s * xy[0] + c * xy[1]],
        }
    }

    /// A point of this frame at launch θ in world (x, y).
    pub fn to_world(self, theta: &[f64], v: [f64; 2]) -> [f64; 2] {
        match self.turn(theta) {
            None => v,
            Some((s, c)) => [c * v[0] - s * v[1], s * v[0] + c * v[1]],
        }
    }

    /// Posterior means (2 × m, this frame) at the launches `thetas` (row-major, 3 per point) in
    /// world coordinates, in place.
    pub fn means_to_world(self, mean: &mut DMatrix<f64>, thetas: &[f64]) {
        if self == Self::World {
            return;
        }
        for (j, th) in thetas.chunks_exact(3).enumerate() {
            let w = self.to_world(th, [mean[(0, j)], mean[(1, j)]]);
            mean[(0, j)] = w[0];
            mean[(1, j)] = w[1];
        }
    }

    /// One point's means (this frame) and their Jacobian (2 × d over (s^e, θ), the azimuth at
    /// column `e + 1`) in world coordinates, in place: x = c·a − s·q, y = s·a + c·q, so
    /// ∂x = c ∂a − s ∂q − y ∂az and ∂y = s ∂a + c ∂q + x ∂az.
    pub fn point_to_world(
        self,
        mean: &mut [f64],
        grad: &mut DMatrix<f64>,
        theta: &[f64],
        e: usize,
    ) {
        let Some((s, c)) = self.turn(theta) else {
            return;
        };
        let w = self.to_world(theta, [mean[0], mean[1]]);
        for u in 0..grad.ncols() {
            let (ga, gq) = (grad[(0, u)], grad[(1, u)]);
            grad[(0, u)] = c * ga - s * gq;
            grad[(1, u)] = s * ga + c * gq;
        }
        grad[(0, e + 1)] -= w[1];
        grad[(1, e + 1)] += w[0];
        mean[0] = w[0];
        mean[1] = w[1];
    }
}

#[cfg(test)]
mod tests {
    use super::ImpactFrame;

    /// Along the azimuth a point straight down the line of fire is (range, 0), one to its left
    /// (counter-clockwise) has a positive across coordinate, and the two maps invert each other.
    #[test]
    fn the_azimuth_frame_turns_with_the_azimuth() {
        let f = ImpactFrame::Azimuth;
        for az in [0.0, 0.7, 2.5, -1.9, 6.0] {
            let theta = [0.4, az, 5.0];
            let (s, c) = f64::sin_cos(az);
            let ahead = f.from_world(&theta, [3.0 * c, 3.0 * s]);
            assert!(
                (ahead[0] - 3.0).abs() < 1e-12 && ahead[1].abs() < 1e-12,
                "{ahead:?}"
            );
            let left = f.from_world(&theta, [-s, c]);
            assert!(
                left[0].abs() < 1e-12 && (left[1] - 1.0).abs() < 1e-12,
                "{left:?}"
            );
            for xy in [[1.5, -2.0], [-7.0, 0.3]] {
                let back = f.to_world(&theta, f.from_world(&theta, xy));
                assert!((back[0] - xy[0]).abs() < 1e-12 && (back[1] - xy[1]).abs() < 1e-12);
            }
            let same = ImpactFrame::World.from_world(&theta, [1.5, -2.0]);
            assert!(
                same[0].to_bits() == 1.5_f64.to_bits() && same[1].to_bits() == (-2.0_f64).to_bits()
            );
        }
    }
}
