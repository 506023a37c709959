//! The safety filter's and the re-parameterization's work per cycle is bounded by the config
//! (`Pipeline::work_bound`): replaying recorded contact-rich episodes — holds, slides, cuts and
//! refused plans — no cycle does more clearance queries or ruckig calculations than the bound.

use std::path::Path;

use dgv_core::config::Config;
use dgv_core::pipeline::{CycleWorkBound, PlanReport};
use dgv_core::startup::build_pipeline;
use dgv_ipc::PlannerStatus;
use dgv_recording::Recording;
use dgv_rt_tests::replay::Replay;

const CONTACT_FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/fixtures/lift_dgv_contact_seed100000.mcap"
);
const PROPOSAL_FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/lift_expert_seed3.mcap");
const MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../configs/models/dgv_lift.safetensors"
);

/// Plans once per recorded joint state and returns the bound and every cycle's report.
fn replay(fixture: &str, config: &str) -> (CycleWorkBound, Vec<PlanReport>) {
    let recording = Recording::open(Path::new(fixture)).unwrap();
    let config = Config::from_toml_str(config, None).unwrap();
    let mut replay = Replay::new(&config).unwrap();
    let mut reports = Vec::new();
    replay
        .plan_recorded_cycles(&recording, true, |report, _, _| reports.push(*report))
        .unwrap_or_else(|t| panic!("a {t} that does not decode"));
    (replay.pipeline.work_bound(), reports)
}

/// Checks every cycle against the bound, and that the busiest did at least `least` (queries,
/// ruckig calculations): the counters count.
fn assert_within(bound: CycleWorkBound, reports: &[PlanReport], least: (u32, u32)) {
    let most_queries = reports.iter().map(|r| r.clearance_queries).max().unwrap();
    let most_calculations = reports.iter().map(|r| r.ruckig_calculations).max().unwrap();
    for (k, r) in reports.iter().enumerate() {
        assert!(
            r.clearance_queries <= bound.clearance_queries
                && r.ruckig_calculations <= bound.ruckig_calculations,
            "cycle {k}: {} queries, {} ruckig calculations, bound {bound:?}",
            r.clearance_queries,
            r.ruckig_calculations
        );
    }
    assert!(
        most_queries >= least.0 && most_calculations >= least.1,
        "{most_queries} queries, {most_calculations} calculations"
    );
    eprintln!(
        "bound {bound:?}; most in one cycle: {most_queries} queries, {most_calculations} ruckig calculations"
    );
}

#[test]
fn no_cycle_of_the_contact_rich_model_episode_does_more_work_than_the_bound() {
    let (bound, reports) = replay(CONTACT_FIXTURE, &format!("[model]\npath = \"{MODEL}\"\n"));
    let planned = reports
        .iter()
        .filter(|r| r.status == PlannerStatus::Planning)
        .count();
    let stepped_in = reports
        .iter()
        .filter(|r| r.safety_interventions.iter().any(|&n| n > 0))
        .count();
    assert!(
        planned >= 200 && stepped_in >= 20,
        "{planned} planned, {stepped_in} with interventions"
    );
    // A plan checks its samples and its brake, a cut plan is tried again.
    assert_within(bound, &reports, (20, 5));
}

#[test]
fn no_cycle_of_the_recorded_proposal_episode_does_more_work_than_the_bound() {
    let (bound, reports) = replay(PROPOSAL_FIXTURE, "[planner]\nsource = \"proposal\"\n");
    let planned = reports
        .iter()
        .filter(|r| r.status == PlannerStatus::Planning)
        .count();
    assert!(planned >= 80, "{planned} planned");
    assert_within(bound, &reports, (20, 4));
}

#[test]
fn the_default_configs_bound_is_the_one_the_docs_state() {
    let config = Config::from_toml_str(&format!("[model]\npath = \"{MODEL}\"\n"), None).unwrap();
    let (pipeline, _) = build_pipeline(&config).unwrap();
    assert_eq!(
        pipeline.work_bound(),
        CycleWorkBound {
            clearance_queries: 222,
            ruckig_calculations: 9
        }
    );
}
