//! Closed-form distance between a segment and a box: the collision model's capsule–box query
//! wherever the two do not meet (GJK and EPA are left for the
//! pairs in contact, where the penetration depth is needed).
//!
//! In the box's frame the squared distance of the point `p0 + t·(p1 − p0)` to the box
//! `|x_i| ≤ h_i` is `Σ_i max(|x_i(t)| − h_i, 0)²`: convex and quadratic between the (at most
//! six) parameters where the segment crosses a face plane. Its minimum is at one of those
//! parameters, at an end, or at the stationary point of one piece: all are tried, nothing is
//! iterated. A capsule of radius `r` around the segment is then `√d² − r` away from the box
//! (negative: the penetration depth, as long as the segment itself stays outside).
//!
//! ```
//! use dgv_robot::segment_box::segment_box_distance_squared;
//! use parry3d_f64::math::Vector;
//! // A segment above a unit cube, 0.5 m over its top face.
//! let d2 = segment_box_distance_squared(Vector::new(-2.0, 0.0, 1.5), Vector::new(2.0, 0.0, 1.5), Vector::splat(1.0));
//! assert!((d2.sqrt() - 0.5).abs() < 1e-12);
//! // Through the cube: they meet.
//! assert_eq!(segment_box_distance_squared(Vector::new(-2.0, 0.0, 0.0), Vector::new(2.0, 0.0, 0.0), Vector::splat(1.0)), 0.0);
//! ```

use parry3d_f64::math::Vector;

/// Squared distance (m²) between the segment `p0`–`p1` and the box `|x_i| ≤ half_extents_i`,
/// both in the box's frame; 0 when they meet.
pub fn segment_box_distance_squared(p0: Vector, p1: Vector, half_extents: Vector) -> f64 {
    let p0 = p0.to_array();
    let d = (p1 - Vector::from_array(p0)).to_array();
    let h = half_extents.to_array();
    let excess_squared = |t: f64| {
        let mut sum = 0.0;
        for i in 0..3 {
            let e = (p0[i] + t * d[i]).abs() - h[i];
            if e > 0.0 {
                sum += e * e;
            }
        }
        sum
    };
    // The ends and the face-plane crossings inside, in order.
    let mut ts = [0.0f64; 8];
    let mut n = 1;
    for i in 0..3 {
        if d[i] != 0.0 {
            for plane in [-h[i], h[i]] {
                let t = (plane - p0[i]) / d[i];
                if t > 0.0 && t < 1.0 {
                    ts[n] = t;
                    n += 1;
                }
            }
        }
    }
    ts[n] = 1.0;
    n += 1;
    ts[..n].sort_unstable_by(f64::total_cmp);
    let mut best = f64::INFINITY;
    for &t in &ts[..n] {
        best = best.min(excess_squared(t));
    }
    for w in ts[..n].windows(2) {
        let (a, b) = (w[0], w[1]);
        if b <= a {
            continue;
        }
        // Between two crossings each axis is either inside its slab or beyond one face: the
        // piece is Σ (c_i + t·d_i)² over the axes beyond a face.
        let mid = 0.5 * (a + b);
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..3 {
            let x = p0[i] + mid * d[i];
            let c = if x > h[i] {
                p0[i] - h[i]
            } else if x < -h[i] {
                p0[i] + h[i]
            } else {
                continue;
            };
            num += c * d[i];
            den += d[i] * d[i];
        }
        if den > 0.0 {
            best = best.min(excess_squared((-num / den).clamp(a, b)));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d_f64::math::Pose;
    use parry3d_f64::query::distance;
    use parry3d_f64::shape::{Cuboid, Segment};

    /// A small deterministic generator (no dependency for a test).
    fn next(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    #[test]
    fn the_closed_form_equals_parrys_segment_cuboid_distance_on_random_pairs() {
        let mut state = 7;
        let mut separated = 0;
        for _ in 0..20_000 {
            let h = Vector::new(
                0.01 + next(&mut state).abs() * 0.3,
                0.01 + next(&mut state).abs() * 0.3,
                0.01 + next(&mut state).abs() * 0.3,
            );
            let p0 = Vector::new(next(&mut state), next(&mut state), next(&mut state)) * 0.6;
            let p1 = if next(&mut state) > 0.8 {
                p0 // a degenerate segment: a point
            } else {
                p0 + Vector::new(next(&mut state), next(&mut state), next(&mut state)) * 0.5
            };
            let expected = distance(
                &Pose::IDENTITY,
                &Segment::new(p0, p1),
                &Pose::IDENTITY,
                &Cuboid::new(h),
            )
            .unwrap()
            .distance;
            let got = segment_box_distance_squared(p0, p1, h).sqrt();
            assert!(
                (got - expected).abs() < 1e-9,
                "{p0:?} {p1:?} {h:?}: {got} vs parry {expected}"
            );
            separated += usize::from(expected > 0.0);
        }
        assert!(
            separated > 5_000 && separated < 19_000,
            "{separated} separated of 20000"
        );
    }

    #[test]
    fn a_segment_passing_diagonally_over_a_corner_is_as_far_as_that_corner() {
        let d2 = segment_box_distance_squared(
            Vector::new(2.0, 0.0, 2.0),
            Vector::new(0.0, 2.0, 2.0),
            Vector::splat(1.0),
        );
        // Closest segment point (1, 1, 2): 1 m above the top face's corner.
        assert!((d2 - 1.0).abs() < 1e-12, "{d2}");
    }
}
