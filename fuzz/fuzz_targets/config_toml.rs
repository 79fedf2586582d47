//! The service's config loader (`mocapd.toml`) on arbitrary text: it never panics; a config
//! it accepts yields pipeline settings a pipeline accepts, and one without secrets writes
//! itself out (the recording's `config` metadata) as TOML that reads back to an equal config.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use mocap_kinematics::Skeleton;
use mocap_pipeline::{Baseline, Pipeline};
use mocap_service::Config;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(config) = Config::parse(text, Path::new("fuzz.toml")) else {
        return;
    };
    let skeleton = Skeleton::default_13();
    if let Err(error) = Pipeline::new(
        config.pipeline_settings(),
        skeleton.clone(),
        Box::new(Baseline::new(skeleton)),
    ) {
        panic!("a validated config gives settings the pipeline refuses: {error}");
    }
    let has_secrets =
        config.http.token.is_some() || config.garments.iter().any(|g| g.key_hex.is_some());
    if !has_secrets {
        let written = config.to_redacted_toml();
        let again = Config::parse(&written, Path::new("written.toml")).unwrap_or_else(|error| {
            panic!("a config's own TOML does not read back: {error}\n{written}")
        });
        assert_eq!(again, config, "the TOML round trip changed the config");
    }
});
