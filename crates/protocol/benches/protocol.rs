//! Decode cost of one full datagram (30 samples, 1472 bytes): validation including the
//! CRC-32, then every sample iterated and every field read; with validation alone, the CRC
//! alone and the encode cost beside it, to show where the time goes.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mocap_protocol::{
    BatchHeader, MAX_DATAGRAM_LEN, MAX_SAMPLES, Sample, Slot, SlotLimits, decode, encode,
};

fn full_batch() -> (BatchHeader, Vec<Sample>) {
    let header = BatchHeader {
        garment_id: 1,
        node_id: 2,
        sequence: 3,
        timestamp_us: 4_000_000,
        sample_period_us: 10_000,
    };
    let samples = (0..MAX_SAMPLES)
        .map(|k| Sample {
            slot: Slot {
                segment: (k % 13) as u8,
                imu: (k % 2) as u8,
            },
            tick: (k / 6) as u8,
            accelerometer: [0.1 * k as f32, -0.2, 9.8],
            gyroscope: [0.01, 0.02 * k as f32, -0.03],
            magnetometer: [20.0, -5.0, -40.0 + k as f32],
            temperature: 30.0,
            ir_proximity: (k % 3 != 0).then_some(4.0),
        })
        .collect();
    (header, samples)
}

fn bench(c: &mut Criterion) {
    let (header, samples) = full_batch();
    let mut buffer = [0u8; MAX_DATAGRAM_LEN];
    let len = encode(&header, &samples, &mut buffer).unwrap();
    let datagram = buffer[..len].to_vec();
    let limits = SlotLimits::default();

    let mut group = c.benchmark_group("protocol");
    group.throughput(Throughput::Elements(1));
    group.bench_function("decode_and_iterate_full_datagram", |b| {
        b.iter(|| {
            let view = decode(black_box(&datagram), &limits).unwrap();
            let mut checksum = 0.0f32;
            for sample in view.samples() {
                checksum += sample.accelerometer[0] + sample.gyroscope[1] + sample.magnetometer[2];
                checksum += sample.temperature + sample.ir_proximity.unwrap_or(0.0);
            }
            checksum
        })
    });
    group.bench_function("validate_full_datagram", |b| {
        b.iter(|| decode(black_box(&datagram), &limits).unwrap().len())
    });
    group.bench_function("crc32_of_full_datagram", |b| {
        b.iter(|| crc32fast::hash(black_box(&datagram[..datagram.len() - 4])))
    });
    group.bench_function("encode_full_datagram", |b| {
        let mut out = [0u8; MAX_DATAGRAM_LEN];
        b.iter(|| encode(black_box(&header), black_box(&samples), &mut out).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
