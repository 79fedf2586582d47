//! The command line's tests, in one binary: they run the `mocapd` executable (simulate,
//! run, replay, export, bad flags and files, signals) and read what it wrote; and the live
//! service's hardening (several garments, authentication, metrics from the first
//! datagram, API access, confined recordings, write errors), driven by the simulator.

mod api_support;
#[path = "../../../recording/tests/it/bvh_support.rs"]
mod bvh_support;
mod cli_support;
mod export_bvh;
mod gate_floor;
mod live_view;
mod osc_support;
mod output_foxglove;
mod output_mqtt;
mod output_vmc;
mod output_vrchat;
mod recording_schemas;
#[path = "../../../recording/tests/it/recording_support.rs"]
mod recording_support;
mod replay_learned;
mod service_api;
mod service_auth;
mod service_disk_full;
mod service_garments;
mod service_heading;
mod service_intake;
mod service_kill;
#[path = "../../../lab/tests/it/service_support.rs"]
mod service_support;
mod sim_support;
mod simulate;
mod simulate_benchmark;
mod simulate_udp;
mod soak;
