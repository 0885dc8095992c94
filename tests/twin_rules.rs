//! The Twin module's rules one at a time (`twin::module::rules`), and the estimate of the cabinet's
//! place that its corrections narrow (`twin::module::estimate`). Each test breaks when its rule does.

use simtwin::task::abstract_state::AbstractState::{Grasping, NotGrasping, PullingBack};
use simtwin::twin::module::estimate::{CabinetEstimate, Evidence, GRIP_REACH, MISS_RADIUS, TOUCH_OVER, TOUCH_SHORT};
use simtwin::twin::module::rules::*;

#[test]
fn one_reading_per_twin_step_and_none_at_the_replans_reset() {
    assert!(new_twin_step(None, 1));
    assert!(new_twin_step(Some(4), 5));
    assert!(!new_twin_step(Some(5), 5), "the same twin step read twice");
    assert!(!new_twin_step(Some(5), 0), "the replan's step 0 read");
}

#[test]
fn the_felt_force_is_what_the_twin_does_not_read() {
    let (f, n) = felt_beyond_twin(&[10.0, -2.0, 7.0], &[1.0, 1.0, 1.0], &[6.0, -3.0, 6.0, 9.0, 9.0, 9.0]);
    assert_eq!(f, [3.0, 0.0, 0.0]);
    assert!((n - 3.0).abs() < 1e-12);
}

#[test]
fn a_correction_on_a_touch_waits_for_the_press_to_end() {
    let mut r = Release::default();
    assert!(r.released);
    r.after_correction(true);
    assert!(!r.released, "a touch's correction leaves the arm pressed");
    for _ in 0..RELEASE_STEPS - 1 {
        r.step(false);
    }
    r.step(true);
    assert!(!r.released, "a contact within the release window released it");
    for _ in 0..RELEASE_STEPS - 1 {
        r.step(false);
        assert!(!r.released);
    }
    r.step(false);
    assert!(r.released, "{RELEASE_STEPS} contact-free readings release it");
    r.after_correction(false);
    assert!(r.released, "a grasp of air leaves nothing pressed");
}

#[test]
fn a_placement_by_touch_is_confirmed_by_a_contact_or_refuted_after_confirm_within() {
    let mut p = Pending { record: 0, kind: Kind::Touch, twin_touched_at: None };
    assert_eq!(confirmation(&mut p, 1.0, false, true, false, 1.5), Confirmation::Waiting, "the twin has not touched yet");
    assert_eq!(confirmation(&mut p, 2.0, true, false, false, 1.5), Confirmation::Waiting);
    assert_eq!(confirmation(&mut p, 3.4, true, false, false, 1.5), Confirmation::Waiting);
    assert_eq!(confirmation(&mut p, 3.5, true, false, false, 1.5), Confirmation::Refuted { twin_touched_at: 2.0 });
    let mut p = Pending { record: 0, kind: Kind::Touch, twin_touched_at: None };
    assert_eq!(confirmation(&mut p, 2.0, true, false, false, 1.5), Confirmation::Waiting);
    assert_eq!(confirmation(&mut p, 2.5, true, true, false, 1.5), Confirmation::Confirmed);
}

/// The cycle this rule ends: after a grasp of air the twin's cabinet was moved 10 cm away; the real
/// arm, meeting the real cabinet 4 cm before the twin's, felt a contact while the twin touched its
/// own, and that "confirmed" the wrong place. A search step is confirmed by a grasp alone, and never
/// refuted by time.
#[test]
fn a_search_step_is_confirmed_by_a_grasp_not_by_a_contact() {
    for kind in [Kind::Probe, Kind::Regrasp] {
        let mut p = Pending { record: 0, kind, twin_touched_at: None };
        assert_eq!(confirmation(&mut p, 2.0, true, true, false, 1.5), Confirmation::Waiting, "{kind:?}: a contact confirmed it");
        assert_eq!(confirmation(&mut p, 9.0, true, false, false, 1.5), Confirmation::Waiting, "{kind:?}: refuted by time");
        assert_eq!(confirmation(&mut p, 9.1, true, false, true, 1.5), Confirmation::Confirmed);
    }
}

#[test]
fn the_robot_holds_the_bar_by_its_grip_or_by_the_drawer_moving() {
    assert!(held(true, false, NotGrasping, PullingBack));
    assert!(!held(true, true, Grasping, Grasping), "a grip flag before the twin pulls");
    assert!(!held(true, true, Grasping, NotGrasping), "a grip flag while the twin touches nothing");
    assert!(held(false, true, PullingBack, PullingBack));
    assert!(!held(false, false, PullingBack, PullingBack), "an unsure net");
    assert!(!held(false, true, Grasping, PullingBack));
    let mut s = Streak::default();
    assert_eq!((s.step(true), s.step(true), s.step(false), s.step(true)), (1, 2, 0, 1), "a streak survived a break");
}

#[test]
fn a_touch_the_twin_lacks_needs_the_net_sure_a_force_and_a_new_contact() {
    assert_eq!(touch_verdict(true, Grasping, NotGrasping, true, false), Verdict::Believed);
    assert_eq!(touch_verdict(false, Grasping, NotGrasping, true, false), Verdict::NotApplicable);
    assert_eq!(touch_verdict(true, Grasping, Grasping, true, false), Verdict::NotApplicable, "the twin touches too");
    assert_eq!(touch_verdict(true, NotGrasping, NotGrasping, true, false), Verdict::NotApplicable);
    assert_eq!(touch_verdict(true, PullingBack, NotGrasping, false, false), Verdict::Doubted(NO_FORCE));
    assert_eq!(touch_verdict(true, Grasping, NotGrasping, true, true), Verdict::Doubted(ANSWERED));
}

#[test]
fn a_grasp_the_robot_lacks_is_judged_while_the_twin_pulls_by_the_grippers_report() {
    let flags = |missed, gripping| MissSource::Flags { missed, gripping };
    assert_eq!(miss_verdict(true, NotGrasping, Grasping, flags(true, false)), Verdict::NotApplicable, "the twin does not pull");
    assert_eq!(
        miss_verdict(false, Grasping, PullingBack, flags(true, false)),
        Verdict::Believed,
        "the gripper's miss, whatever the net"
    );
    assert_eq!(miss_verdict(true, NotGrasping, PullingBack, flags(true, true)), Verdict::Doubted(NO_MISS_REPORTED));
    assert_eq!(miss_verdict(true, NotGrasping, PullingBack, flags(false, false)), Verdict::Doubted(NO_MISS_REPORTED));
    assert_eq!(miss_verdict(true, PullingBack, PullingBack, flags(false, false)), Verdict::NotApplicable);
    let net = |gripper_settled| MissSource::Net { gripper_settled };
    assert_eq!(miss_verdict(true, NotGrasping, PullingBack, net(true)), Verdict::Believed);
    assert_eq!(miss_verdict(true, NotGrasping, PullingBack, net(false)), Verdict::NotApplicable, "a gripper still closing");
    assert_eq!(miss_verdict(false, NotGrasping, PullingBack, net(true)), Verdict::NotApplicable);
}

#[test]
fn the_gripper_is_settled_when_its_opening_stopped_changing() {
    assert!(gripper_settled(&[0.3; 8]));
    assert!(gripper_settled(&[0.30, 0.31, 0.30, 0.29, 0.30, 0.31, 0.32, 0.30]));
    assert!(!gripper_settled(&[0.9, 0.85, 0.8, 0.75, 0.7, 0.65, 0.6, 0.55]), "a closing gripper");
    assert!(!gripper_settled(&[0.3]));
}

#[test]
fn a_run_survives_one_unbelieved_reading_not_two() {
    let mut r = Run::default();
    assert_eq!(r.step(true), 1);
    assert_eq!(r.step(false), 1, "one flicker ended the run");
    assert_eq!(r.step(true), 2);
    assert_eq!(r.step(false), 0, "a second unbelieved reading in the run kept it");
    let mut r = Run::default();
    r.step(true);
    r.step(false);
    assert_eq!(r.step(false), 0, "two unbelieved readings in a row kept the run");
    assert_eq!(r.step(false), 0);
    assert_eq!(r.step(true), 1);
    assert_eq!(persistence(true, 2, 30), 2);
    assert_eq!(persistence(false, 2, 30), 30);
}

#[test]
fn the_module_acts_when_due_and_gives_up_when_its_budget_is_spent() {
    assert_eq!(act(1, 2, false, false, false, 0, 4), Act::Wait, "a run shorter than its persistence");
    assert_eq!(act(2, 2, false, false, false, 0, 4), Act::Correct);
    assert_eq!(act(2, 2, true, false, false, 0, 4), Act::Wait, "the twin's drawer is open");
    assert_eq!(act(2, 2, false, true, false, 0, 4), Act::Wait, "after the nominal model was handed back");
    assert_eq!(act(30, 30, false, false, true, 1, 4), Act::LeaveToConfirmation);
    assert_eq!(act(2, 2, false, false, false, 4, 4), Act::GiveUp, "a fifth correction");
}

fn measure(e: &CabinetEstimate) -> f64 {
    e.intervals().iter().map(|[lo, hi]| hi - lo).sum()
}

#[test]
fn evidence_narrows_the_estimate_and_contradicting_evidence_is_refused() {
    let mut e = CabinetEstimate::new(0.15, 0.001);
    assert_eq!(e.intervals(), vec![[-0.15, 0.15]]);
    let mut last = measure(&e);
    assert!(e.add(Evidence::Gripped { t: 1.0, at: 0.0 }));
    assert!(measure(&e) < last && e.allows(GRIP_REACH) && !e.allows(GRIP_REACH + 0.002));
    last = measure(&e);
    assert!(e.add(Evidence::Touch { t: 2.0, at: -0.05, withdrawn: false }));
    assert!(e.allows(-0.05) && !e.allows(0.01));
    assert!(measure(&e) < last);
    // The placement falls short of how near the cabinet is, never past it.
    assert!(e.allows(-0.05 - TOUCH_OVER) && !e.allows(-0.05 - TOUCH_OVER - 0.002));
    assert!(e.allows(-0.05 + TOUCH_SHORT) && !e.allows(-0.05 + TOUCH_SHORT + 0.002));
    last = measure(&e);
    // A touch 10 cm from the first contradicts it: refused, and the estimate does not change.
    assert!(!e.admits_touch(0.05));
    assert!(!e.add(Evidence::Touch { t: 3.0, at: 0.05, withdrawn: false }));
    assert_eq!(measure(&e), last);
    assert!(e.add(Evidence::Missed { t: 4.0, at: -0.06 }));
    // A later touch placed on that grasp of air's place is refused by the correction
    // (`CabinetPosition` asks `allows` first), though its window would still leave offsets allowed.
    assert!(!e.allows(-0.055) && e.admits_touch(-0.055));
    assert!(measure(&e) < last && !e.allows(-0.06) && e.allows(-0.06 + MISS_RADIUS));
    // A refuted touch is withdrawn, and its place is ruled out.
    e.refute_touch(-0.05);
    assert!(!e.allows(-0.05) && e.allows(0.0));
    let r = e.report(0.0, None);
    let [lo, hi] = r.interval_m.unwrap();
    assert!((lo + GRIP_REACH).abs() < 1e-9 && (hi - GRIP_REACH).abs() < 1e-9, "{r:?}");
    assert!(r.allows(0.03) && !r.allows(-0.05));
}

/// A gripper that holds the bar only within 1.5 cm of it, where the approach meets nothing (the bar
/// passes between the open fingers): the search from the nominal place finds a handle 4 to 14 cm
/// farther within the module's budget of corrections; every grasp of air leaves less allowed than
/// before and never rules out the truth; where there is no handle within reach the search ends.
#[test]
fn the_search_after_grasps_of_air_converges_within_the_budget() {
    let budget = simtwin::twin::config::ModuleConfig::default().max_corrections;
    let probe = simtwin::twin::config::ModuleConfig::default().probe;
    for k in 4..=14 {
        let truth = -0.01 * k as f64;
        let mut e = CabinetEstimate::new(0.15, 0.001);
        let (mut at, mut corrections) = (0.0, 0);
        let mut tried = vec![at];
        while (at - truth).abs() > 0.015 {
            let before = measure(&e);
            assert!(e.add(Evidence::Missed { t: 0.0, at }), "truth {truth}: a miss at {at} contradicted the evidence");
            assert!(measure(&e) < before, "a grasp of air at {at} narrowed nothing");
            assert!(e.allows(truth), "truth {truth} ruled out by a miss at {at}");
            let next = e.next_probe(at, probe).expect("the truth is allowed, so something farther is");
            assert!(next < 0.0, "the search went nearer than the nominal place: {next}");
            assert!(tried.iter().all(|t| (t - next).abs() >= MISS_RADIUS), "a place tried again: {next} after {tried:?}");
            at = next;
            tried.push(at);
            corrections += 1;
            assert!(corrections <= budget, "truth {truth}: not found in {budget} corrections (at {at}, {:?})", e.intervals());
        }
    }
    // No handle within reach: the search runs out instead of cycling.
    let mut e = CabinetEstimate::new(0.15, 0.001);
    let mut at = 0.0;
    let mut tries = 0;
    loop {
        e.add(Evidence::Missed { t: 0.0, at });
        match e.next_probe(at, probe) {
            Some(next) => at = next,
            None => break,
        }
        tries += 1;
        assert!(tries < 50, "the search cycles: {:?}", e.intervals());
    }
}

#[test]
fn the_first_probe_looks_farther_by_probe_and_stays_within_reach() {
    let mut e = CabinetEstimate::new(0.15, 0.001);
    e.add(Evidence::Missed { t: 0.0, at: 0.0 });
    assert!((e.next_probe(0.0, 0.10).unwrap() + 0.10).abs() < 1e-9);
    let mut e = CabinetEstimate::new(0.15, 0.001);
    e.add(Evidence::Missed { t: 0.0, at: -0.12 });
    assert!((e.next_probe(-0.12, 0.10).unwrap() + 0.15).abs() < 1e-9, "beyond the reach");
}
