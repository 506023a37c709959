//! The allocation-free shim computes what the official `ruckig` crate computes: same result
//! codes, same durations and the same sampled states, on random problems for 7 and 14 DoFs.

use dgv_core::ruckig_shim::{Ruckig, RuckigInput};

/// xorshift64*: deterministic, dependency-free test randomness.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

fn random_input<const N: usize>(rng: &mut Rng) -> RuckigInput<N> {
    let mut input = RuckigInput::<N>::at_rest(&[0.0; N], &[1.0; N], &[1.0; N], &[1.0; N]);
    for i in 0..N {
        input.max_velocity[i] = rng.range(0.5, 3.0);
        input.max_acceleration[i] = rng.range(2.0, 20.0);
        input.max_jerk[i] = rng.range(100.0, 10_000.0);
        input.current_position[i] = rng.range(-2.0, 2.0);
        input.current_velocity[i] = rng.range(-0.9, 0.9) * input.max_velocity[i];
        input.current_acceleration[i] = rng.range(-0.5, 0.5) * input.max_acceleration[i];
        input.target_position[i] = rng.range(-2.0, 2.0);
        input.target_velocity[i] = if rng.next() < 0.3 {
            rng.range(-0.5, 0.5) * input.max_velocity[i]
        } else {
            0.0
        };
    }
    if rng.next() < 0.2 {
        input.minimum_duration = rng.range(0.5, 3.0);
    }
    input
}

fn crate_input<const N: usize>(input: &RuckigInput<N>) -> ruckig::InputParameter {
    let mut p = ruckig::InputParameter::new(N);
    p.current_position = input.current_position.to_vec();
    p.current_velocity = input.current_velocity.to_vec();
    p.current_acceleration = input.current_acceleration.to_vec();
    p.target_position = input.target_position.to_vec();
    p.target_velocity = input.target_velocity.to_vec();
    p.target_acceleration = input.target_acceleration.to_vec();
    p.max_velocity = input.max_velocity.to_vec();
    p.max_acceleration = input.max_acceleration.to_vec();
    p.max_jerk = input.max_jerk.to_vec();
    p
}

fn compare<const N: usize>(ours: &mut Ruckig<N>, problems: usize, seed: u64) -> (usize, usize) {
    let mut rng = Rng(seed);
    let mut theirs = ruckig::Ruckig::new_direct(N, 0.001);
    let mut trajectory = ruckig::Trajectory::new_direct(N);
    let (mut ok, mut samples) = (0, 0);
    for case in 0..problems {
        let input = random_input::<N>(&mut rng);
        if !input.minimum_duration.is_nan() {
            // The crate's Rust API does not expose minimum_duration: compare without it.
            continue;
        }
        let (result, duration) = ours.calculate(&input);
        let mut reference = crate_input(&input);
        let reference_result = theirs.calculate(&mut reference, &mut trajectory);
        assert_eq!(
            format!("{result:?}"),
            format!("{reference_result:?}"),
            "case {case}"
        );
        if !result.is_ok() {
            continue;
        }
        ok += 1;
        assert_eq!(duration, trajectory.get_duration(), "case {case}: duration");
        for k in 0..=10 {
            let t = duration * k as f64 / 10.0;
            let (p, v, a) = ours.at_time(t);
            let (rp, rv, ra) = trajectory.at_time(t);
            assert_eq!(
                (p.to_vec(), v.to_vec(), a.to_vec()),
                (rp, rv, ra),
                "case {case}, t = {t}"
            );
            samples += 1;
        }
        let (p, v, _) = ours.at_time(duration);
        for i in 0..N {
            assert!(
                (p[i] - input.target_position[i]).abs() < 1e-8,
                "case {case}: reaches the target"
            );
            assert!((v[i] - input.target_velocity[i]).abs() < 1e-8);
        }
    }
    (ok, samples)
}

#[test]
fn the_shim_matches_the_ruckig_crate_bit_for_bit_on_random_problems() {
    let (ok7, samples7) = compare(&mut Ruckig::<7>::new(0.001), 800, 7);
    let (ok14, samples14) = compare(&mut Ruckig::<14>::new(0.001), 600, 14);
    println!("7 DoF: {ok7} trajectories, {samples7} samples; 14 DoF: {ok14} trajectories, {samples14} samples identical");
    assert!(ok7 + ok14 >= 1000, "{ok7} + {ok14} solved problems compared");
}

#[test]
fn invalid_input_is_a_result_code_not_a_crash() {
    let mut otg = Ruckig::<7>::new(0.001);
    let mut input = RuckigInput::<7>::at_rest(&[0.0; 7], &[1.0; 7], &[1.0; 7], &[1.0; 7]);
    input.target_position[2] = 1.0;
    input.max_jerk[4] = f64::NAN;
    let (result, _) = otg.calculate(&input);
    assert!(!result.is_ok(), "{result:?}");
    input.max_jerk[4] = -1.0;
    assert!(!otg.calculate(&input).0.is_ok());
}

#[test]
fn a_minimum_duration_stretches_the_trajectory() {
    let mut otg = Ruckig::<14>::new(0.001);
    let mut input = RuckigInput::<14>::at_rest(&[0.0; 14], &[2.0; 14], &[10.0; 14], &[5000.0; 14]);
    input.target_position = [0.05; 14];
    let (_, fastest) = otg.calculate(&input);
    input.minimum_duration = 2.0;
    let (result, stretched) = otg.calculate(&input);
    assert!(result.is_ok());
    assert!(
        fastest < 1.0 && (stretched - 2.0).abs() < 1e-9,
        "{fastest} {stretched}"
    );
}

#[test]
fn the_online_update_step_matches_the_ruckig_crate() {
    let mut rng = Rng(99);
    let mut ours = Ruckig::<7>::new(0.001);
    let mut theirs = ruckig::Ruckig::new_direct(7, 0.001);
    let mut output = ruckig::OutputParameter::new_direct(7);
    let mut compared = 0;
    while compared < 200 {
        let mut input = random_input::<7>(&mut rng);
        input.minimum_duration = f64::NAN;
        let mut reference = crate_input(&input);
        for _ in 0..5 {
            let (result, p, v, a) = ours.update(&input);
            let reference_result = theirs.update(&mut reference, &mut output);
            assert_eq!(format!("{result:?}"), format!("{reference_result:?}"));
            if !result.is_ok() {
                break;
            }
            assert_eq!(
                (p.to_vec(), v.to_vec(), a.to_vec()),
                (
                    output.new_position.clone(),
                    output.new_velocity.clone(),
                    output.new_acceleration.clone()
                )
            );
            input.current_position = p;
            input.current_velocity = v;
            input.current_acceleration = a;
            output.pass_to_input(&mut reference);
            compared += 1;
        }
    }
}
