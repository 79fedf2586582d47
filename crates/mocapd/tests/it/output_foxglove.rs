//! The Foxglove live output, received by an independent client: `mocapd run --foxglove`
//! serves a simulated garment while tests/python/foxglove_client.py (the `websockets`
//! package and Foxglove's generated protobuf classes) connects, subscribes to every
//! advertised channel and decodes what arrives. The channels are the recording's topics with
//! its schemas plus a `foxglove.SceneUpdate`; every `/pose/joints`, `/tf` and `/diagnostics`
//! message is byte for byte the one the MCAP recording of the same run holds; the joints
//! advance one frame at a time at 30 per second; the skeleton's spheres and bones sit where
//! the recorded `/tf` frames, composed down the tree, put the joints and bones. A second
//! client that stops reading holds up nothing: the first keeps every frame, the output
//! drops none (`/metrics`), and SIGTERM still stops the service at once.

use std::collections::{HashMap, HashSet};
use std::net::{SocketAddr, TcpListener};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::api_support::{get, metric, pace, temp_dir, trial};
use crate::bvh_support::python_with;
use crate::cli_support::{Running, free_tcp_port, free_udp_port};
use mocap_kinematics::Skeleton;
use mocap_recording::{RecordingReader, topic};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use serde_json::Value;

fn client(python: &std::path::Path, url: &str, seconds: f64, stall: bool) -> Running {
    let script = mocap_testdata::workspace_root().join("tests/python/foxglove_client.py");
    let mut command = Command::new(python);
    command.arg(&script).arg(url).arg(seconds.to_string());
    if stall {
        command.arg("--stall");
    }
    Running(Some(
        command
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start foxglove_client.py"),
    ))
}

fn finish(child: Child) -> Value {
    let output = child.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "foxglove_client.py: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap()
}

/// A JSON array of numbers.
fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Each segment's origin and bone end in the world, from `/tf` transforms composed down the
/// tree (`estimate/<segment>` under `world`, `<segment>_end` frames at bone ends), by frame id.
fn world_frames(tf: &Value) -> HashMap<String, (UnitQuaternion<f64>, Point3<f64>)> {
    let mut local = HashMap::new();
    for t in tf["transforms"].as_array().unwrap() {
        let v = |key: &str, c: &str| t[key][c].as_f64().unwrap();
        let translation = Vector3::new(
            v("translation", "x"),
            v("translation", "y"),
            v("translation", "z"),
        );
        let rotation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            v("rotation", "w"),
            v("rotation", "x"),
            v("rotation", "y"),
            v("rotation", "z"),
        ));
        local.insert(
            t["child_frame_id"].as_str().unwrap().to_owned(),
            (
                t["parent_frame_id"].as_str().unwrap().to_owned(),
                rotation,
                translation,
            ),
        );
    }
    fn resolve(
        id: &str,
        local: &HashMap<String, (String, UnitQuaternion<f64>, Vector3<f64>)>,
    ) -> (UnitQuaternion<f64>, Point3<f64>) {
        if id == "world" {
            return (UnitQuaternion::identity(), Point3::origin());
        }
        let (parent, rotation, translation) = &local[id];
        let (q, p) = resolve(parent, local);
        (q * rotation, p + q * translation)
    }
    local
        .keys()
        .map(|id| (id.clone(), resolve(id, &local)))
        .collect()
}

#[test]
fn a_foxglove_client_receives_the_recordings_topics_and_the_skeleton_live() {
    let Some(_) = python_with("foxglove_schemas_protobuf") else {
        return;
    };
    let python = python_with("websockets").expect("websockets beside foxglove_schemas_protobuf");
    let _real_time = crate::api_support::real_time();
    let dir = temp_dir("foxglove");
    let record = dir.join("live.mcap");
    let (udp, http, fox) = (free_udp_port(), free_tcp_port(), free_tcp_port());
    let log = std::fs::File::create(dir.join("mocapd.log")).unwrap();
    let mut service = Running(Some(
        Command::new(env!("CARGO_BIN_EXE_mocapd"))
            .args(["run", "--quiet", "--bind", &format!("127.0.0.1:{udp}")])
            .args(["--http", &format!("127.0.0.1:{http}")])
            .args(["--foxglove", &format!("127.0.0.1:{fox}")])
            .arg("--record")
            .arg(&record)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("mocapd starts"),
    ));
    let url = format!("ws://127.0.0.1:{fox}");
    // 3 s held for the calibration, then 5 s of arm lifts, from a second from now.
    let sim = trial(1, 3, 5.0);
    let seconds = 1.0 + sim.duration_s() + 0.5;
    let mut fast = client(&python, &url, seconds, false);
    // Connected, subscribed and not reading until well after the service has stopped.
    let mut stalled = client(&python, &url, seconds + 30.0, true);
    let target: SocketAddr = format!("127.0.0.1:{udp}").parse().unwrap();
    let streamer = std::thread::spawn(move || pace(sim, target, |d| vec![d]).len());
    let sent = streamer.join().unwrap();
    assert!(sent > 1000, "{sent} datagrams sent");
    let received = finish(fast.take());

    let http_addr: SocketAddr = format!("127.0.0.1:{http}").parse().unwrap();
    let metrics = get(http_addr, "/metrics").body;
    let counter = |name: &str| {
        metric(
            &metrics,
            &format!("mocapd_output_{name}_total{{output=\"foxglove\"}}"),
        )
        .unwrap_or_else(|| panic!("no {name} counter for foxglove in {metrics}"))
    };
    let (frames_sent, dropped, errors) = (
        counter("frames_sent"),
        counter("frames_dropped"),
        counter("errors"),
    );
    assert!(frames_sent >= 200.0, "{frames_sent} frames sent");
    assert_eq!((dropped, errors), (0.0, 0.0), "{metrics}");

    // A client that stopped reading does not hold up the shutdown either.
    let asked = Instant::now();
    let status = Command::new("kill")
        .arg("-TERM")
        .arg(service.child().id().to_string())
        .status()
        .unwrap();
    assert!(status.success());
    let exit = loop {
        if let Some(exit) = service.child().try_wait().unwrap() {
            break exit;
        }
        assert!(
            asked.elapsed() < Duration::from_secs(10),
            "mocapd did not stop within 10 s of SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let stop_s = asked.elapsed().as_secs_f64();
    assert!(exit.success(), "SIGTERM exits 0: {exit:?}");
    assert!(stop_s < 5.0, "stopping took {stop_s:.1} s");
    // The stalled client was still connected: it prints what it was advertised at once,
    // then sleeps.
    let stalled = {
        let mut child = stalled.take();
        assert!(
            child.try_wait().unwrap().is_none(),
            "the stalled client is still there"
        );
        child.kill().unwrap();
        let output = child.wait_with_output().unwrap();
        serde_json::from_slice::<Value>(&output.stdout)
            .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&output.stderr)))
    };

    // What was advertised: the recording's topics with its schemas, and the skeleton.
    for answer in [&received, &stalled] {
        assert_eq!(answer["subprotocol"], "foxglove.sdk.v1");
        assert!(
            answer["server"]["name"]
                .as_str()
                .unwrap()
                .starts_with("mocapd"),
            "{}",
            answer["server"]
        );
        let mut channels: Vec<(String, String, String, String)> = answer["channels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                let s = |k: &str| c[k].as_str().unwrap_or_default().to_owned();
                (
                    s("topic"),
                    s("encoding"),
                    s("schemaName"),
                    s("schemaEncoding"),
                )
            })
            .collect();
        channels.sort();
        let expected = |t: &topic::Topic| {
            let schema = t.schema.unwrap();
            (
                t.name.to_owned(),
                t.message_encoding.to_owned(),
                schema.name.to_owned(),
                schema.encoding.to_owned(),
            )
        };
        let mut wanted = vec![
            expected(&topic::DIAGNOSTICS),
            expected(&topic::POSE_JOINTS),
            (
                "/pose/skeleton".into(),
                "protobuf".into(),
                "foxglove.SceneUpdate".into(),
                "protobuf".into(),
            ),
            expected(&topic::TF),
        ];
        wanted.sort();
        assert_eq!(channels, wanted);
    }
    let advertised: HashMap<&str, &Value> = received["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (c["topic"].as_str().unwrap(), c))
        .collect();
    for t in [&topic::POSE_JOINTS, &topic::TF, &topic::DIAGNOSTICS] {
        assert_eq!(
            advertised[t.name]["schema"].as_str().unwrap(),
            t.schema.unwrap().text,
            "{} carries the recording's schema",
            t.name
        );
    }
    let messages = advertised["/pose/skeleton"]["schemaMessages"]
        .as_array()
        .unwrap();
    assert!(
        messages.iter().any(|m| m == "foxglove.SceneUpdate"),
        "{messages:?}"
    );

    // The recording of the same run.
    let reader = RecordingReader::open(&record).unwrap();
    let recorded = |name: &str| -> Vec<(u64, Vec<u8>)> {
        reader
            .messages(Some(&[name]))
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.publish_time_ns, m.data)
            })
            .collect()
    };
    let recorded_joints: HashMap<u64, Vec<u8>> = recorded(topic::POSE_JOINTS.name)
        .into_iter()
        .map(|(_, data)| {
            let frame: Value = serde_json::from_slice(&data).unwrap();
            (frame["frame"].as_u64().unwrap(), data)
        })
        .collect();
    let recorded_tf: HashMap<u64, Vec<u8>> = recorded(topic::TF.name).into_iter().collect();
    let recorded_diagnostics: HashSet<Vec<u8>> = recorded(topic::DIAGNOSTICS.name)
        .into_iter()
        .map(|(_, data)| data)
        .collect();

    let all = received["messages"].as_array().unwrap();
    let of = |name: &str| -> Vec<&Value> { all.iter().filter(|m| m["topic"] == name).collect() };
    let skeleton = Skeleton::default_13();
    let joint_names: Vec<&str> = skeleton.joints().map(|j| j.name).collect();

    // /pose/joints: the recording's messages, every frame in turn, 30 a second.
    let joints = of("/pose/joints");
    assert!(joints.len() >= 200, "{} joint frames", joints.len());
    let mut frames = Vec::new();
    let mut by_time: HashMap<u64, Value> = HashMap::new();
    for message in &joints {
        let text = message["text"].as_str().unwrap();
        let frame: Value = serde_json::from_str(text).unwrap();
        let number = frame["frame"].as_u64().unwrap();
        let names: Vec<&str> = frame["joints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, joint_names);
        assert_eq!(
            recorded_joints.get(&number).map(Vec::as_slice),
            Some(text.as_bytes()),
            "frame {number} as recorded"
        );
        assert_eq!(message["log_time_ns"], frame["time_ns"]);
        frames.push(number);
        by_time.insert(frame["time_ns"].as_u64().unwrap(), frame);
    }
    assert!(
        frames.windows(2).all(|w| w[1] == w[0] + 1),
        "one frame after another: {frames:?}"
    );
    let wall = |m: &Value| m["wall_s"].as_f64().unwrap();
    let rate = (joints.len() - 1) as f64 / (wall(joints.last().unwrap()) - wall(joints[0]));
    eprintln!(
        "foxglove client: {} joint frames at {rate:.1}/s, {} /tf, {} skeletons, {} diagnostics; service stopped in {stop_s:.2} s",
        joints.len(),
        of("/tf").len(),
        of("/pose/skeleton").len(),
        of("/diagnostics").len()
    );
    assert!((27.0..33.0).contains(&rate), "{rate:.1} frames/s");

    // /tf: the recording's messages.
    let tf = of("/tf");
    assert!(tf.len() >= 100, "{} /tf messages", tf.len());
    let mut tf_by_time = HashMap::new();
    for message in &tf {
        let time = message["log_time_ns"].as_u64().unwrap();
        let text = message["text"].as_str().unwrap();
        assert_eq!(
            recorded_tf.get(&time).map(Vec::as_slice),
            Some(text.as_bytes()),
            "/tf at {time} as recorded"
        );
        tf_by_time.insert(time, serde_json::from_str::<Value>(text).unwrap());
    }

    // /diagnostics: once a second, the recording's messages.
    let diagnostics = of("/diagnostics");
    assert!(diagnostics.len() >= 5, "{} diagnostics", diagnostics.len());
    for message in &diagnostics {
        let text = message["text"].as_str().unwrap();
        let parsed: Value = serde_json::from_str(text).unwrap();
        assert_eq!(message["log_time_ns"], parsed["time_ns"]);
        assert!(parsed["counters"].is_object() && parsed["frame_latency_ms"]["p99"].is_number());
        assert!(
            recorded_diagnostics.contains(text.as_bytes()),
            "diagnostics as recorded: {text}"
        );
    }

    // /pose/skeleton: bones and joints where /tf puts them, coloured by validity.
    let scenes = of("/pose/skeleton");
    assert!(scenes.len() >= 100, "{} skeletons", scenes.len());
    let segment_name = |s: usize| skeleton.segments()[s].name();
    let mut elbow_positions = Vec::new();
    let mut previous_frame = 0;
    for message in &scenes {
        let time = message["log_time_ns"].as_u64().unwrap();
        let entities = message["scene"]["entities"].as_array().unwrap();
        assert_eq!(entities.len(), 1);
        let entity = &entities[0];
        assert_eq!(
            (&entity["id"], &entity["frame_id"]),
            (&"garment/1".into(), &"world".into())
        );
        assert_eq!(entity["timestamp_ns"].as_u64(), Some(time));
        let frame_number: u64 = entity["metadata"]["frame"]
            .as_str()
            .unwrap()
            .parse()
            .unwrap();
        assert!(frame_number > previous_frame, "skeletons advance");
        previous_frame = frame_number;
        let joints = &by_time[&time];
        assert_eq!(joints["frame"].as_u64(), Some(frame_number));
        let lines = entity["lines"].as_array().unwrap();
        assert_eq!(lines.len(), 1);
        assert_eq!(lines[0]["type"], "LINE_LIST");
        let points = lines[0]["points"].as_array().unwrap();
        assert!(points.len() % 2 == 0 && points.len() >= 2 * skeleton.segment_count());
        let spheres = entity["spheres"].as_array().unwrap();
        assert_eq!(spheres.len(), skeleton.joint_count());
        let at = |v: &Value| Point3::from_slice(&floats(v));
        if entity["metadata"]["held"] == "false" {
            let world = world_frames(&tf_by_time[&time]);
            let origin = |s: usize| world[&format!("estimate/{}", segment_name(s))].1;
            // /tf rounds translations to 1 µm per link.
            for joint in skeleton.joints() {
                let sphere = at(&spheres[joint.index]["position"]);
                let d = (sphere - origin(joint.child)).norm();
                assert!(d < 1e-4, "{} is {d} m from its /tf frame", joint.name);
            }
            for s in 0..skeleton.segment_count() {
                let d = (at(&points[2 * s]) - origin(s)).norm();
                assert!(
                    d < 1e-4,
                    "bone {} starts {d} m from its /tf frame",
                    segment_name(s)
                );
            }
        }
        for (sphere, joint) in spheres.iter().zip(joints["joints"].as_array().unwrap()) {
            let valid = joint["valid"] == true && joint["fallback"] != true;
            let colour = floats(&sphere["color"]);
            let expected = if valid {
                mocap_service::foxglove::VALID_COLOR
            } else {
                mocap_service::foxglove::INVALID_COLOR
            };
            assert_eq!(colour, expected, "{joint}");
        }
        let elbow = skeleton.joints().find(|j| j.name == "left_elbow").unwrap();
        elbow_positions.push(at(&spheres[elbow.index]["position"]));
    }
    // The arms lift: the elbow moves.
    let reach = elbow_positions
        .iter()
        .map(|p| (p - elbow_positions[0]).norm())
        .fold(0.0, f64::max);
    assert!(reach > 0.1, "the left elbow moved {reach:.3} m");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_demo_serves_foxglove_and_a_taken_port_is_one_line() {
    let port = free_tcp_port();
    let dir = temp_dir("foxglove-demo");
    let out = Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .args(["demo", "--seconds", "1", "--no-table", "--foxglove"])
        .arg(format!("127.0.0.1:{port}"))
        .arg("--out")
        .arg(dir.join("demo.mcap"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains(&format!("ws://127.0.0.1:{port}")),
        "the demo says where: {stdout}"
    );

    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let taken_port = taken.local_addr().unwrap().port();
    let out = Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .args([
            "run",
            "--no-http",
            "--quiet",
            "--bind",
            "127.0.0.1:0",
            "--foxglove",
        ])
        .arg(format!("127.0.0.1:{taken_port}"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("mocapd: error: "))
        .collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].contains("Foxglove") && lines[0].contains(&taken_port.to_string()),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
