// MCAP (format version 0, the "0x30" major version) records, writer and reader, written from the
// specification (mcap.dev/spec). What hfv uses of it:
//   <magic><Header><Metadata?>{<Schema>|<Channel>|<Chunk><Message Index>*|<Metadata>}*<Data End>
//   <Summary: Schema* Channel* Statistics Chunk Index* Metadata Index*><Summary Offset*><Footer><magic>
// - Schema and Channel records go straight into the data section when they are added (outside chunks), so a
//   file cut anywhere still describes every channel whose messages survive.
// - Messages go into chunks, compressed with zstd by default (WriterOptions::compression; "" stores them as
//   they are); each chunk carries the CRC-32 of its uncompressed records and is followed by one Message Index
//   record per channel in it. The reader takes both. A chunk is written (and the file flushed) when it is full or when
//   the writer is asked to (e.g. every N ms): a crash loses at most the open chunk.
// - Close() writes Data End (CRC-32 of every byte from the file start up to it), the summary (every Schema and
//   Channel again, Statistics, a Chunk Index per chunk, Metadata Index), Summary Offset records, the Footer
//   (with the CRC-32 of the summary) and the trailing magic.
// Times are uint64 nanoseconds; the epoch is the writer's business (hfv: see docs/ARCHITECTURE.md).
// Not real-time safe: file I/O and allocation. Errors throw McapError with the offset and what was expected.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "mcap/crc32.hpp"

namespace hfv::mcap {

class McapError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The 8 magic bytes that open and close a file.
inline constexpr uint8_t kMagic[8] = {0x89, 'M', 'C', 'A', 'P', 0x30, '\r', '\n'};

enum class Opcode : uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kAttachment = 0x09,
  kAttachmentIndex = 0x0A,
  kStatistics = 0x0B,
  kMetadata = 0x0C,
  kMetadataIndex = 0x0D,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};

struct Schema {
  uint16_t id = 0;
  std::string name;      ///< e.g. "hfv::msg::JointState"
  std::string encoding;  ///< e.g. "omgidl"
  std::string data;      ///< the schema text (bytes)
};

struct Channel {
  uint16_t id = 0;
  uint16_t schema_id = 0;
  std::string topic;
  std::string message_encoding;  ///< e.g. "cdr"
  std::map<std::string, std::string> metadata;
};

struct Message {
  uint16_t channel_id = 0;
  uint32_t sequence = 0;
  uint64_t log_time = 0;      ///< ns
  uint64_t publish_time = 0;  ///< ns
  std::vector<uint8_t> data;
};

struct Statistics {
  uint64_t message_count = 0;
  uint16_t schema_count = 0;
  uint32_t channel_count = 0;
  uint32_t attachment_count = 0;
  uint32_t metadata_count = 0;
  uint32_t chunk_count = 0;
  uint64_t message_start_time = 0;
  uint64_t message_end_time = 0;
  std::map<uint16_t, uint64_t> channel_message_counts;
};

struct ChunkIndex {
  uint64_t message_start_time = 0;
  uint64_t message_end_time = 0;
  uint64_t chunk_start_offset = 0;
  uint64_t chunk_length = 0;
  std::map<uint16_t, uint64_t> message_index_offsets;
  uint64_t message_index_length = 0;
  std::string compression;
  uint64_t compressed_size = 0;
  uint64_t uncompressed_size = 0;
};

struct Metadata {
  std::string name;
  std::map<std::string, std::string> entries;
};

struct WriterOptions {
  std::string profile;                       ///< Header.profile ("" or an "x-" custom profile)
  std::string library = "hfv-mcap 0.1";      ///< Header.library
  size_t chunk_size_bytes = 1 << 20;         ///< a chunk is written once its records reach this size
  /// Chunk compression: "zstd" (the default) or "" (none). A chunk that zstd does not make smaller is stored
  /// uncompressed (the spec lets each chunk say its own compression).
  std::string compression = "zstd";
  int zstd_level = 3;                        ///< zstd's own default: fast, and most of the gain
};

/// Throws McapError unless `compression` is "zstd" or "" (for tools that take it from a flag).
void CheckCompression(const std::string& compression);

/// Append-only MCAP writer (see the file comment). Not thread-safe: one thread writes.
class Writer {
 public:
  /// Creates (truncates) `path` and writes the magic and Header. Throws McapError.
  Writer(const std::string& path, const WriterOptions& options = {});
  /// Closes the file if Close() was not called (errors are swallowed there: call Close() to see them).
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  /// Writes a Schema record now; returns its id (1, 2, ...).
  uint16_t AddSchema(const std::string& name, const std::string& encoding, const std::string& data);
  /// Writes a Channel record now; returns its id (0, 1, ...). `schema_id` must come from AddSchema (or 0).
  uint16_t AddChannel(uint16_t schema_id, const std::string& topic, const std::string& message_encoding,
                      const std::map<std::string, std::string>& metadata = {});
  /// Writes a Metadata record now (outside chunks).
  void AddMetadata(const Metadata& metadata);
  /// Appends a Message to the open chunk; writes the chunk when it is full. `channel_id` must exist.
  void WriteMessage(uint16_t channel_id, uint32_t sequence, uint64_t log_time, uint64_t publish_time,
                    const uint8_t* data, size_t size);
  /// Writes the open chunk (if it holds anything) and its message indexes, then flushes the file to the OS.
  void FlushChunk();
  /// Wall-clock age of the open chunk's first record (zero if no chunk is open).
  std::chrono::steady_clock::duration OpenChunkAge() const;
  /// Writes the last chunk, Data End, summary, summary offsets, footer and magic; closes the file. Idempotent.
  void Close();

  const Statistics& statistics() const { return stats_; }
  uint64_t BytesWritten() const { return offset_; }
  /// Bytes of chunk records before and after compression, over every chunk written so far.
  uint64_t ChunkBytesUncompressed() const { return chunk_bytes_uncompressed_; }
  uint64_t ChunkBytesStored() const { return chunk_bytes_stored_; }

 private:
  void Put(const void* data, size_t n);  // to the file, counted in offset_ and (before Data End) the data CRC
  void PutRecord(Opcode op, const std::vector<uint8_t>& content);
  void WriteSummary();  // after Data End: the summary, summary offsets, footer and trailing magic

  WriterOptions options_;
  std::string path_;
  std::FILE* file_ = nullptr;
  uint64_t offset_ = 0;
  Crc32 data_crc_;
  bool data_ended_ = false;
  std::vector<Schema> schemas_;
  std::vector<Channel> channels_;
  std::vector<ChunkIndex> chunk_indexes_;
  std::vector<std::pair<uint64_t, uint64_t>> metadata_index_;  // offset, length
  std::vector<std::string> metadata_names_;
  Statistics stats_;
  uint64_t chunk_bytes_uncompressed_ = 0, chunk_bytes_stored_ = 0;
  std::vector<uint8_t> compressed_;  // scratch for one chunk
  // The open chunk.
  std::vector<uint8_t> chunk_records_;
  std::map<uint16_t, std::vector<std::pair<uint64_t, uint64_t>>> chunk_message_index_;  // log_time, offset
  uint64_t chunk_start_time_ = 0, chunk_end_time_ = 0;
  std::chrono::steady_clock::time_point chunk_opened_{};
};

struct ReadOptions {
  /// Check chunk, data-section and summary CRCs (a mismatch throws McapError naming the record and offset).
  bool validate_crcs = true;
  /// A file that ends early (a crashed writer): return what the complete records hold instead of throwing.
  /// CRC mismatches still throw.
  bool allow_truncated = false;
};

/// What a full read of a file found besides the messages.
struct ReadSummary {
  std::string profile, library;
  std::map<uint16_t, Schema> schemas;
  std::map<uint16_t, Channel> channels;
  std::vector<Metadata> metadata;
  uint64_t messages = 0;
  uint64_t chunks = 0;
  std::map<uint16_t, uint64_t> messages_per_channel;
  /// True when the file ended properly (Data End, Footer, trailing magic); false for a truncated file.
  bool complete = false;
  /// Why reading stopped early (allow_truncated), empty if complete.
  std::string truncation;
  bool has_statistics = false;
  Statistics statistics;  ///< from the summary (complete files)
  std::vector<ChunkIndex> chunk_indexes;
};

/// Reads a whole file from the start, record by record, calling `on_message` for every message in file order
/// (also those inside chunks) with its channel. A complete file's summary is cross-checked against what was read (statistics,
/// chunk indexes, message indexes, channel and schema copies): any disagreement throws McapError.
ReadSummary ReadFile(const std::string& path, const ReadOptions& options,
                     const std::function<void(const Message&, const Channel&)>& on_message);

/// ReadFile on an open stream positioned at the file start (e.g. fmemopen over bytes in memory); `name` names
/// it in errors. The stream stays open.
ReadSummary ReadStream(std::FILE* file, const std::string& name, const ReadOptions& options,
                       const std::function<void(const Message&, const Channel&)>& on_message);

/// Convenience: every message of the file in memory.
std::vector<Message> ReadAllMessages(const std::string& path, const ReadOptions& options = {},
                                     ReadSummary* summary = nullptr);

}  // namespace hfv::mcap
