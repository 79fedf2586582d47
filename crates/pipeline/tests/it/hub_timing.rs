//! A live hub may be polled past a datagram's stamp before the datagram reaches it (the
//! socket reader stamped it, the frame loop woke at a due time first): the datagram then
//! counts from the poll on ([`Hub::taken_at`]), and a replay of the times it was taken at
//! builds every frame the live hub built.

use mocap_kinematics::Skeleton;
use mocap_pipeline::{Baseline, FrameOutput, Hub, JointFrame, Pipeline, PipelineSettings};
use mocap_sim::{Event, Looseness, MotionKind, Simulation, Subject, TrialSpec};

fn hub() -> Hub {
    Hub::new(|_garment: u16| {
        let skeleton = Skeleton::default_13();
        Pipeline::new(
            PipelineSettings::default(),
            skeleton.clone(),
            Box::new(Baseline::new(skeleton)),
        )
        .ok()
    })
}

/// The simulator's datagrams with their receive stamps, in order.
fn datagrams() -> Vec<(u64, Vec<u8>)> {
    let subject = Subject::generate(3, 1);
    let motion = MotionKind::Arbitrary.build(&subject, 8.0, 13, 7);
    let spec = TrialSpec::new("hub-timing", subject, 7, Looseness::Loose);
    let sim = Simulation::new(spec, &Skeleton::default_13(), motion).unwrap();
    sim.filter_map(|event| match event {
        Event::Datagram(d) => Some((d.receive_time_ns, d.bytes)),
        Event::Truth(_) => None,
    })
    .collect()
}

/// Every datagram pushed at its given time, then the frames still due.
fn replay(datagrams: &[(u64, Vec<u8>)]) -> Vec<JointFrame> {
    let mut hub = hub();
    let mut out = Vec::new();
    for (time, bytes) in datagrams {
        hub.push_verified(bytes, *time, &mut out);
    }
    let last = datagrams.last().unwrap().0;
    hub.poll(last, &mut out);
    joints(out)
}

fn joints(out: Vec<(u16, FrameOutput)>) -> Vec<JointFrame> {
    out.into_iter().map(|(_, frame)| frame.joints).collect()
}

#[test]
fn a_datagram_that_reaches_the_hub_after_a_poll_past_its_stamp_replays_at_the_poll() {
    let stamped = datagrams();
    let mut live = hub();
    let (mut out, mut recorded) = (Vec::new(), Vec::new());
    let mut late = 0;
    for (index, (stamp, bytes)) in stamped.iter().enumerate() {
        if index % 5 == 2 {
            // The loop woke 40 ms on (past at least one frame's due time) first.
            let before = out.len();
            live.poll(stamp + 40_000_000, &mut out);
            late += usize::from(out.len() > before);
        }
        let taken = live.taken_at(*stamp);
        assert!(taken >= *stamp);
        recorded.push((taken, bytes.clone()));
        live.push_verified(bytes, taken, &mut out);
    }
    live.poll(stamped.last().unwrap().0, &mut out);
    let live = joints(out);
    assert!(live.len() > 200, "{} frames", live.len());
    assert!(
        late > 100,
        "{late} polls built a frame before their datagram"
    );
    assert!(
        replay(&recorded) == live,
        "the times taken replay the live frames"
    );
    // The stamps alone put each late datagram into a frame the live hub built without it.
    assert!(replay(&stamped) != live, "the race changed no frame");
}
