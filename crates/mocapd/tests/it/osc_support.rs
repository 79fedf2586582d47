//! An independent OSC receiver for the OSC output tests: tests/python/vmc_receiver.py
//! (python-osc) on a loopback port, collecting a number of packets.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Stdio};

/// A running receiver.
pub struct OscReceiver {
    child: Child,
    stdout: BufReader<ChildStdout>,
    /// The loopback port it listens on.
    pub port: u16,
}

impl OscReceiver {
    /// Start one that waits for `count` packets (10 s at most between two).
    pub fn start(python: &Path, count: usize) -> Self {
        let script = mocap_testdata::workspace_root().join("tests/python/vmc_receiver.py");
        let mut child = Command::new(python)
            .arg(&script)
            .arg(count.to_string())
            .arg("10")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start vmc_receiver.py");
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let mut port = String::new();
        stdout.read_line(&mut port).unwrap();
        let port = port.trim().parse().expect("the receiver prints its port");
        Self {
            child,
            stdout,
            port,
        }
    }

    /// What it received: per packet, its messages as `[address, [arguments…]]`.
    pub fn finish<T: serde::de::DeserializeOwned>(mut self) -> T {
        let mut json = String::new();
        self.stdout.read_to_string(&mut json).unwrap();
        let status = self.child.wait().unwrap();
        let mut stderr = String::new();
        self.child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut stderr)
            .unwrap();
        assert!(status.success(), "vmc_receiver.py: {stderr}");
        serde_json::from_str(&json).unwrap()
    }
}
