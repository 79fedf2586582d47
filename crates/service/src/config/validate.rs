//! Validation of a [`Config`]: every value in range, every section consistent with the
//! others. Kept apart from the schema so that each stays short.

use super::{Config, ConfigError, MIN_TOKEN_LEN};

impl Config {
    /// Check every value (also after flags changed some).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = [
            ("pipeline.history_ms", self.pipeline.history_ms),
            (
                "fusion.heading_time_constant_s",
                self.fusion.heading_time_constant_s,
            ),
            (
                "fusion.gravity_time_constant_s",
                self.fusion.gravity_time_constant_s,
            ),
            ("calibration.window_s", self.calibration.window_s),
            (
                "calibration.max_motion_deg",
                self.calibration.max_motion_deg,
            ),
            (
                "calibration.still_gyro_rad_s",
                self.calibration.still_gyro_rad_s,
            ),
        ];
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::Invalid {
                    key,
                    value: value.to_string(),
                    expected: "a finite number > 0",
                });
            }
        }
        let non_negative = [
            ("pipeline.jitter_delay_ms", self.pipeline.jitter_delay_ms),
            (
                "pipeline.sensor_timeout_ms",
                self.pipeline.sensor_timeout_ms,
            ),
            ("pipeline.hold_ms", self.pipeline.hold_ms),
            (
                "pipeline.reorder_max_hold_ms",
                self.pipeline.reorder_max_hold_ms,
            ),
            ("fusion.beta", self.fusion.beta),
        ];
        for (key, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ConfigError::Invalid {
                    key,
                    value: value.to_string(),
                    expected: "a finite number >= 0",
                });
            }
        }
        if self.pipeline.history_ms <= self.pipeline.jitter_delay_ms + self.pipeline.hold_ms {
            return Err(ConfigError::Invalid {
                key: "pipeline.history_ms",
                value: self.pipeline.history_ms.to_string(),
                expected: "longer than jitter_delay_ms + hold_ms",
            });
        }
        if self.recording.queue == 0 {
            return Err(ConfigError::Invalid {
                key: "recording.queue",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        if self.recording.dir.as_os_str().is_empty() {
            return Err(ConfigError::Invalid {
                key: "recording.dir",
                value: "\"\"".into(),
                expected: "a folder for the recordings started over HTTP",
            });
        }
        if self.network.ingest_queue == 0 {
            return Err(ConfigError::Invalid {
                key: "network.ingest_queue",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        self.validate_garments()?;
        self.validate_vrchat()?;
        self.validate_foxglove()?;
        self.validate_mqtt()?;
        self.validate_http()
    }

    /// `[output.foxglove]`: a port, and not the HTTP API's address.
    fn validate_foxglove(&self) -> Result<(), ConfigError> {
        let Some(listen) = self.output.foxglove.listen else {
            return Ok(());
        };
        if listen.port() == 0 {
            return Err(ConfigError::Invalid {
                key: "output.foxglove.listen",
                value: listen.to_string(),
                expected: "an address with a port (Foxglove's usual one is 8765)",
            });
        }
        let http = self.http.bind;
        let overlaps =
            listen.ip() == http.ip() || listen.ip().is_unspecified() || http.ip().is_unspecified();
        if self.http.enabled && listen.port() == http.port() && overlaps {
            return Err(ConfigError::Invalid {
                key: "output.foxglove.listen",
                value: listen.to_string(),
                expected: "another port than the HTTP API's (http.bind)",
            });
        }
        Ok(())
    }

    /// `[output.mqtt]`: an `mqtt://` URL, a hub name that is one topic level, a client id,
    /// and a password only with a user name.
    fn validate_mqtt(&self) -> Result<(), ConfigError> {
        let mqtt = &self.output.mqtt;
        if let Some(url) = &mqtt.url {
            crate::mqtt::parse_url(url).map_err(|expected| ConfigError::Invalid {
                key: "output.mqtt.url",
                // Credentials in the URL are refused, and not shown.
                value: match url.split_once('@') {
                    Some((_, host)) => format!("\"mqtt://<redacted>@{host}\""),
                    None => format!("{url:?}"),
                },
                expected,
            })?;
        }
        if let Some(hub) = &mqtt.hub
            && !crate::mqtt::valid_topic_level(hub)
        {
            return Err(ConfigError::Invalid {
                key: "output.mqtt.hub",
                value: format!("{hub:?}"),
                expected: "one topic level: 1 to 64 characters without `/`, `+`, `#`, spaces or control characters",
            });
        }
        if let Some(id) = &mqtt.client_id
            && (id.is_empty() || id.len() > 256 || id.chars().any(char::is_control))
        {
            return Err(ConfigError::Invalid {
                key: "output.mqtt.client_id",
                value: format!("{id:?}"),
                expected: "1 to 256 characters without control characters (or leave it out: mocapd-<hub>)",
            });
        }
        if mqtt.password.is_some() && mqtt.username.is_none() {
            return Err(ConfigError::Invalid {
                key: "output.mqtt.password",
                value: "<redacted>".into(),
                expected: "a password goes with output.mqtt.username (MQTT sends none alone)",
            });
        }
        Ok(())
    }

    /// `[output.vrchat]`: 1–8 distinct trackers and a human height.
    fn validate_vrchat(&self) -> Result<(), ConfigError> {
        let vrchat = &self.output.vrchat;
        let names = || {
            let names: Vec<&str> = vrchat.trackers.iter().map(|t| t.name()).collect();
            format!("[{}]", names.join(", "))
        };
        let distinct: std::collections::BTreeSet<_> =
            vrchat.trackers.iter().map(|t| t.name()).collect();
        if vrchat.trackers.is_empty()
            || vrchat.trackers.len() > 8
            || distinct.len() != vrchat.trackers.len()
        {
            return Err(ConfigError::Invalid {
                key: "output.vrchat.trackers",
                value: names(),
                expected: "1 to 8 distinct trackers",
            });
        }
        let height = vrchat.user_height_m;
        if !(height.is_finite() && (0.5..=2.6).contains(&height)) {
            return Err(ConfigError::Invalid {
                key: "output.vrchat.user_height_m",
                value: height.to_string(),
                expected: "a height in metres, 0.5 to 2.6",
            });
        }
        Ok(())
    }

    /// `[[garments]]`: distinct ids, keys of 64 hex digits, and `network.garment_id` (when
    /// both are given) one of them.
    fn validate_garments(&self) -> Result<(), ConfigError> {
        let mut seen = std::collections::BTreeSet::new();
        for garment in &self.garments {
            if !seen.insert(garment.id) {
                return Err(ConfigError::Garment {
                    id: garment.id,
                    message: "listed twice in [[garments]]".into(),
                });
            }
            if let Some(key) = &garment.key_hex {
                mocap_protocol::Authenticator::from_hex(key.expose()).map_err(|e| {
                    ConfigError::Garment {
                        id: garment.id,
                        message: format!("key_hex: {e}"),
                    }
                })?;
            }
        }
        if let Some(only) = self.network.garment_id
            && !self.garments.is_empty()
            && !seen.contains(&only)
        {
            return Err(ConfigError::Invalid {
                key: "network.garment_id",
                value: only.to_string(),
                expected: "one of the ids in [[garments]] (or leave it out)",
            });
        }
        Ok(())
    }

    /// `[http]`: a token long enough to guess at no better than chance, and one required
    /// wherever the API is reachable from beyond this machine.
    fn validate_http(&self) -> Result<(), ConfigError> {
        if let Some(token) = &self.http.token {
            let text = token.expose();
            if text.len() < MIN_TOKEN_LEN || !text.bytes().all(|b| b.is_ascii_graphic()) {
                return Err(ConfigError::Invalid {
                    key: "http.token",
                    value: "<redacted>".into(),
                    expected: "at least 16 characters of printable ASCII without spaces (e.g. `openssl rand -hex 32`)",
                });
            }
        }
        if self.http.enabled && !self.http.bind.ip().is_loopback() && self.http.token.is_none() {
            return Err(ConfigError::Invalid {
                key: "http.bind",
                value: self.http.bind.to_string(),
                expected: "a loopback address unless an API token is set (http.token, MOCAPD_API_TOKEN or --api-token), since the API starts recordings and recalibrates",
            });
        }
        Ok(())
    }
}
