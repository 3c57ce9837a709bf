// hfv-record: subscribes to hfv topics and writes them into an MCAP file (common/mcap) as they arrive.
//
// Reads:  every topic of common/dds/topics.hpp (or --topics), each with its QoS class in the run's clock mode,
//         history widened to `kDepth` samples so a burst waits for the listener instead of being overwritten.
//         ECM/image_raw only with --images on, or the first frame at or after each --snapshot-ticks tick, or
//         (--snapshot-events) the first frame after the task state (hfv/task_state) shows an event: touchdown
//         (the phase turns CONTACT_DWELL: the tool is on its spot) or done (a spot turns SPOT_DONE).
// Writes: the MCAP file (never over an existing one: if --out exists, a restarted recorder writes
//         "<stem>.1.mcap", "<stem>.2.mcap", ... beside it and says so); hfv/heartbeat ("record", once a second; ticks = messages written).
// File:   one omgidl schema per wire type (idl/hfv.idl cut to what the type needs), one channel per topic
//         (message encoding "cdr": the exact CDR payload with its encapsulation header), log_time =
//         CLOCK_MONOTONIC at reception, publish_time = header.stamp_ns (sim time in lockstep, CLOCK_MONOTONIC in
//         realtime), sequence = header.seq (low 32 bits). Metadata "hfv.recording" at the start (clock mode,
//         domain, config, topics), "hfv.recording.end" at close (per-topic counts and sequence gaps).
//         A chunk is written when it reaches --chunk-kb or is --chunk-ms old, so a crash loses at most that.
//         Chunks are zstd-compressed unless --compression none (a chunk zstd cannot shrink is stored as it is).
//         --image-schema foxglove (or hfv,foxglove) puts the kept camera frames on channel foxglove/image as
//         foxglove.RawImage (JSON, jsonschema; common/foxglove/foxglove_json.hpp), which Foxglove's Image
//         panel shows, instead of (or beside) ECM/image_raw in hfv's own CDR.
// Lockstep: readers are reliable, but the sim waits for its consumers, not for the recorder: if the recorder
//         fell more than a writer's history behind (8 samples for sensor streams, 64 for status), the writer
//         would overwrite samples it had not delivered. Such losses show as sequence gaps (printed and stored),
//         never as a stalled sim. The listener only copies.
// Stops on SIGINT/SIGTERM or after --duration seconds, then writes the summary and prints what it recorded.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "service/service.hpp"

namespace hfv::record {

struct RecordOptions {
  std::string out_path;
  std::vector<std::string> topics;      ///< empty: every hfv topic
  bool images = false;                  ///< the full image stream
  std::vector<uint64_t> snapshot_ticks; ///< images: keep the first frame at or after each of these ticks
  bool snapshot_touchdown = false;      ///< images: keep the first frame after the phase turns CONTACT_DWELL
  bool snapshot_done = false;           ///< images: keep the first frame after a spot is marked done
  double duration_s = -1.0;             ///< < 0: until SIGINT/SIGTERM
  size_t chunk_bytes = 1 << 20;
  int chunk_ms = 500;
  std::string compression = "zstd";     ///< "zstd" or "" (none)
  bool image_hfv = true;                ///< kept frames on ECM/image_raw (hfv::msg::CameraImage, CDR)
  bool image_foxglove = false;          ///< kept frames on foxglove/image (foxglove.RawImage, JSON)
};

/// Parses the record-specific flags (service::CommonOptions::extra). Throws std::invalid_argument.
RecordOptions ParseRecordOptions(const std::vector<std::string>& extra);

/// A name for the recording that did not exist, created empty (O_EXCL): `path` itself, else "<stem>.<n><ext>" for the
/// first n = 1, 2, ... free. Throws std::runtime_error naming the file on an I/O error.
std::string ClaimOutputPath(const std::string& path);

/// Records until stopped (into ClaimOutputPath(options.out_path)); returns the exit code (0 on a clean stop).
int RunRecord(const service::Startup& startup, const RecordOptions& options);

}  // namespace hfv::record
