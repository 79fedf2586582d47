//! The configuration's tests: the example file, errors, settings, secrets and the new
//! sections' validation.

use super::*;

#[test]
fn the_example_file_is_the_defaults_and_parses() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../mocapd.example.toml");
    let config = Config::load(&path).expect("the committed example parses");
    assert_eq!(
        config,
        Config::default(),
        "the example documents the defaults"
    );
}

#[test]
fn errors_name_the_problem() {
    let e = Config::parse("[pipeline]\njitter_delay = 5\n", Path::new("x.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.toml") && e.contains("jitter_delay"), "{e}");
    let e = Config::parse("[pipeline]\nhold_ms = -1\n", Path::new("x.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("pipeline.hold_ms"), "{e}");
    let e = Config::parse("skeleton = \"/nope.toml\"\n", Path::new("x.toml"))
        .unwrap()
        .load_skeleton()
        .unwrap_err();
    assert!(e.to_string().contains("/nope.toml"));
    assert!(!e.to_string().contains('\n'));
}

#[test]
fn settings_follow_the_config() {
    let config = Config::parse(
        "[pipeline]\njitter_delay_ms = 80\n[fusion]\nmode = \"madgwick\"\nbeta = 0.05\n",
        Path::new("x"),
    )
    .unwrap();
    let settings = config.pipeline_settings();
    assert_eq!(settings.jitter_delay_ms, 80.0);
    assert!(settings.fusion.robust.is_none());
    assert_eq!(settings.fusion.beta_rad_per_s, 0.05);
}

#[test]
fn secrets_never_print_and_the_new_sections_are_checked() {
    let key = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";
    let text = format!(
        "[http]\ntoken = \"abcdefghijklmnopqrstuvwxyz\"\n[[garments]]\nid = 2\nkey_hex = \"{key}\"\nskeleton = \"default_15\"\n[[garments]]\nid = 3\n"
    );
    let config = Config::parse(&text, Path::new("x.toml")).unwrap();
    assert_eq!(config.garments.len(), 2);
    assert_eq!(config.garments[0].key_hex.as_ref().unwrap().expose(), key);
    for shown in [format!("{config:?}"), config.to_redacted_toml()] {
        assert!(
            !shown.contains(key) && !shown.contains("abcdefghijklmnop"),
            "{shown}"
        );
        assert!(shown.contains("<redacted>"));
    }
    let refused = |text: &str| {
        Config::parse(text, Path::new("x.toml"))
            .unwrap_err()
            .to_string()
    };
    let e = refused("[[garments]]\nid = 1\n[[garments]]\nid = 1\n");
    assert!(e.contains("garment 1") && e.contains("twice"), "{e}");
    let e = refused("[[garments]]\nid = 1\nkey_hex = \"00ff\"\n");
    assert!(e.contains("garment 1") && e.contains("key_hex"), "{e}");
    let e = refused("[network]\ngarment_id = 9\n[[garments]]\nid = 1\n");
    assert!(e.contains("network.garment_id"), "{e}");
    let e = refused("[http]\nbind = \"0.0.0.0:9751\"\n");
    assert!(e.contains("http.bind") && e.contains("token"), "{e}");
    let e = refused("[http]\ntoken = \"short\"\n");
    assert!(e.contains("http.token") && !e.contains("short"), "{e}");
    let e = refused("[recording]\ndir = \"\"\n");
    assert!(e.contains("recording.dir"), "{e}");
    let e = refused("[network]\ningest_queue = 0\n");
    assert!(e.contains("network.ingest_queue"), "{e}");
    // A public address with a token, or with the API off, is fine.
    Config::parse(
        "[http]\nbind = \"0.0.0.0:9751\"\ntoken = \"abcdefghijklmnopqrstuvwxyz\"\n",
        Path::new("x"),
    )
    .unwrap();
    Config::parse(
        "[http]\nbind = \"0.0.0.0:9751\"\nenabled = false\n",
        Path::new("x"),
    )
    .unwrap();
}

#[test]
fn vrchat_trackers_are_named_distinct_and_at_most_eight() {
    let parse = |text: &str| Config::parse(text, Path::new("x.toml"));
    let config = parse(
        "[output.vrchat]\ntarget = \"127.0.0.1:9000\"\ntrackers = [\"hip\", \"left_knee\"]\nuser_height_m = 1.8\n",
    )
    .unwrap();
    assert_eq!(
        config.output.vrchat.trackers,
        [
            crate::vrchat::Tracker::Hip,
            crate::vrchat::Tracker::LeftKnee
        ]
    );
    assert_eq!(
        config.output.vrchat.target,
        Some("127.0.0.1:9000".parse().unwrap())
    );
    let e = parse("[output.vrchat]\ntrackers = [\"hip\", \"hip\"]\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("output.vrchat.trackers") && e.contains("distinct"),
        "{e}"
    );
    let e = parse("[output.vrchat]\ntrackers = []\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("output.vrchat.trackers"), "{e}");
    let e = parse("[output.vrchat]\ntrackers = [\"tail\"]\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("tail"), "{e}");
    let e = parse("[output.vrchat]\nuser_height_m = 17\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("output.vrchat.user_height_m"), "{e}");
}

#[test]
fn the_foxglove_server_listens_on_a_port_of_its_own() {
    let parse = |text: &str| Config::parse(text, Path::new("x.toml"));
    assert_eq!(Config::default().output.foxglove.listen, None);
    let config = parse("[output.foxglove]\nlisten = \"127.0.0.1:8765\"\n").unwrap();
    assert_eq!(
        config.output.foxglove.listen,
        Some("127.0.0.1:8765".parse().unwrap())
    );
    let one_line = |text: &str| {
        let e = parse(text).unwrap_err().to_string();
        assert_eq!(e.lines().count(), 1, "{e}");
        e
    };
    let e = one_line("[output.foxglove]\nlisten = \"localhost\"\n");
    assert!(e.contains("listen") && e.contains("x.toml"), "{e}");
    let e = one_line("[output.foxglove]\nlisten = \"127.0.0.1:0\"\n");
    assert!(
        e.contains("output.foxglove.listen") && e.contains("port"),
        "{e}"
    );
    let e = one_line("[output.foxglove]\nlisten = \"0.0.0.0:9751\"\n");
    assert!(
        e.contains("output.foxglove.listen") && e.contains("http.bind"),
        "{e}"
    );
    let e = one_line("[output.foxglove]\nport = 8765\n");
    assert!(e.contains("port"), "{e}");
    // With the API off, its port is free.
    parse("[output.foxglove]\nlisten = \"127.0.0.1:9751\"\n[http]\nenabled = false\n").unwrap();
}

#[test]
fn the_mqtt_output_needs_an_mqtt_url_and_a_topic_level_hub() {
    let parse = |text: &str| Config::parse(text, Path::new("x.toml"));
    assert_eq!(Config::default().output.mqtt, MqttConfig::default());
    assert_eq!(Config::default().output.mqtt.url, None);
    let config = parse(
        "[output.mqtt]\nurl = \"mqtt://broker.local\"\nhub = \"studio-a\"\nclient_id = \"a1\"\nusername = \"hub\"\npassword = \"hunter2-hunter2\"\n",
    )
    .unwrap();
    let mqtt = &config.output.mqtt;
    assert_eq!(mqtt.url.as_deref(), Some("mqtt://broker.local"));
    assert_eq!(mqtt.hub.as_deref(), Some("studio-a"));
    assert_eq!(mqtt.client_id.as_deref(), Some("a1"));
    assert_eq!(mqtt.password.as_ref().unwrap().expose(), "hunter2-hunter2");
    // The password never prints, nor is recorded.
    assert!(!format!("{config:?}").contains("hunter2"));
    assert!(!config.to_redacted_toml().contains("hunter2"));
    // No port: MQTT's own.
    assert_eq!(
        crate::mqtt::parse_url(mqtt.url.as_ref().unwrap())
            .unwrap()
            .port,
        1883
    );
    let one_line = |text: &str| {
        let e = parse(text).unwrap_err().to_string();
        assert_eq!(e.lines().count(), 1, "{e}");
        e
    };
    for url in [
        "http://x",
        "mqtt://",
        "mqtts://x:8883",
        "mqtt://x:0",
        "x:1883",
    ] {
        let e = one_line(&format!("[output.mqtt]\nurl = \"{url}\"\n"));
        assert!(
            e.contains("output.mqtt.url") && e.contains(url) && e.contains("mqtt://HOST[:PORT]"),
            "{e}"
        );
    }
    let e = one_line("[output.mqtt]\nurl = \"mqtt://u:hunter2@x\"\n");
    assert!(
        e.contains("output.mqtt.username") && !e.contains("hunter2"),
        "{e}"
    );
    for hub in ["a/b", "+", "studio #1", ""] {
        let e = one_line(&format!("[output.mqtt]\nhub = \"{hub}\"\n"));
        assert!(
            e.contains("output.mqtt.hub") && e.contains("topic level"),
            "{e}"
        );
    }
    let e = one_line("[output.mqtt]\nclient_id = \"\"\n");
    assert!(e.contains("output.mqtt.client_id"), "{e}");
    let e = one_line("[output.mqtt]\npassword = \"hunter2\"\n");
    assert!(
        e.contains("output.mqtt.password") && !e.contains("hunter2"),
        "{e}"
    );
    let e = one_line("[output.mqtt]\nbroker = \"mqtt://x\"\n");
    assert!(e.contains("broker"), "{e}");
}
