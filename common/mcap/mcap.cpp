#include "mcap/mcap.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <memory>
#include <sstream>

#include <zstd.h>

namespace hfv::mcap {

namespace {

// ----- little-endian encoding -----

class Encoder {
 public:
  explicit Encoder(std::vector<uint8_t>& out) : out_(out) {}
  void U8(uint8_t v) { out_.push_back(v); }
  void U16(uint16_t v) { Le(v, 2); }
  void U32(uint32_t v) { Le(v, 4); }
  void U64(uint64_t v) { Le(v, 8); }
  void Bytes(const void* data, size_t n) {
    const auto* p = static_cast<const uint8_t*>(data);
    out_.insert(out_.end(), p, p + n);
  }
  void String(const std::string& s) {
    U32(static_cast<uint32_t>(s.size()));
    Bytes(s.data(), s.size());
  }
  void StringMap(const std::map<std::string, std::string>& m) {
    std::vector<uint8_t> body;
    Encoder e(body);
    for (const auto& [k, v] : m) {
      e.String(k);
      e.String(v);
    }
    U32(static_cast<uint32_t>(body.size()));
    Bytes(body.data(), body.size());
  }
  void U16U64Map(const std::map<uint16_t, uint64_t>& m) {
    U32(static_cast<uint32_t>(m.size() * 10));
    for (const auto& [k, v] : m) {
      U16(k);
      U64(v);
    }
  }

 private:
  void Le(uint64_t v, int n) {
    for (int i = 0; i < n; ++i) out_.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  std::vector<uint8_t>& out_;
};

const char* OpcodeName(uint8_t op) {
  switch (static_cast<Opcode>(op)) {
    case Opcode::kHeader: return "Header";
    case Opcode::kFooter: return "Footer";
    case Opcode::kSchema: return "Schema";
    case Opcode::kChannel: return "Channel";
    case Opcode::kMessage: return "Message";
    case Opcode::kChunk: return "Chunk";
    case Opcode::kMessageIndex: return "Message Index";
    case Opcode::kChunkIndex: return "Chunk Index";
    case Opcode::kAttachment: return "Attachment";
    case Opcode::kAttachmentIndex: return "Attachment Index";
    case Opcode::kStatistics: return "Statistics";
    case Opcode::kMetadata: return "Metadata";
    case Opcode::kMetadataIndex: return "Metadata Index";
    case Opcode::kSummaryOffset: return "Summary Offset";
    case Opcode::kDataEnd: return "Data End";
  }
  return "unknown";
}

std::string Hex(uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%08x", v);
  return buf;
}

// ----- bounds-checked decoding of one record's content -----

class Decoder {
 public:
  Decoder(const uint8_t* data, size_t size, std::string where) : p_(data), size_(size), where_(std::move(where)) {}
  uint8_t U8(const char* field) { return static_cast<uint8_t>(Le(1, field)); }
  uint16_t U16(const char* field) { return static_cast<uint16_t>(Le(2, field)); }
  uint32_t U32(const char* field) { return static_cast<uint32_t>(Le(4, field)); }
  uint64_t U64(const char* field) { return Le(8, field); }
  std::string String(const char* field) {
    const uint32_t n = U32(field);
    Need(n, field);
    std::string s(reinterpret_cast<const char*>(p_ + pos_), n);
    pos_ += n;
    return s;
  }
  std::map<std::string, std::string> StringMap(const char* field) {
    const uint32_t n = U32(field);
    Need(n, field);
    Decoder sub(p_ + pos_, n, where_ + " " + field);
    pos_ += n;
    std::map<std::string, std::string> m;
    while (sub.Remaining() > 0) {
      std::string k = sub.String("key");
      m[k] = sub.String("value");
    }
    return m;
  }
  std::map<uint16_t, uint64_t> U16U64Map(const char* field) {
    const uint32_t n = U32(field);
    Need(n, field);
    if (n % 10 != 0) Fail(std::string(field) + ": byte length " + std::to_string(n) + " is not a multiple of 10");
    std::map<uint16_t, uint64_t> m;
    for (uint32_t i = 0; i < n / 10; ++i) {
      const uint16_t k = U16(field);
      m[k] = U64(field);
    }
    return m;
  }
  const uint8_t* Take(size_t n, const char* field) {
    Need(n, field);
    const uint8_t* at = p_ + pos_;
    pos_ += n;
    return at;
  }
  size_t Remaining() const { return size_ - pos_; }
  size_t Position() const { return pos_; }
  [[noreturn]] void Fail(const std::string& what) const { throw McapError(where_ + ": " + what); }

 private:
  void Need(size_t n, const char* field) const {
    if (n > size_ - pos_) {
      Fail(std::string("field '") + field + "' needs " + std::to_string(n) + " bytes, " +
           std::to_string(size_ - pos_) + " left in the record");
    }
  }
  uint64_t Le(int n, const char* field) {
    Need(static_cast<size_t>(n), field);
    uint64_t v = 0;
    for (int i = 0; i < n; ++i) v |= static_cast<uint64_t>(p_[pos_ + i]) << (8 * i);
    pos_ += static_cast<size_t>(n);
    return v;
  }
  const uint8_t* p_;
  size_t size_;
  size_t pos_ = 0;
  std::string where_;
};

// ----- the records: one Encode (content bytes, without opcode and length) and one Decode each -----
// The writer and the reader share these, so that a field's order, width and name are stated once. A record
// that only one side handles (the reader skips Metadata Index and Summary Offset) has only that side.

/// Appends a record (opcode, uint64 content length, content) to `out`.
void AppendRecord(std::vector<uint8_t>& out, Opcode op, const std::vector<uint8_t>& content) {
  Encoder e(out);
  e.U8(static_cast<uint8_t>(op));
  e.U64(content.size());
  e.Bytes(content.data(), content.size());
}

struct Header {
  std::string profile;
  std::string library;
};

std::vector<uint8_t> EncodeHeader(const Header& h) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.String(h.profile);
  e.String(h.library);
  return c;
}

Header DecodeHeader(Decoder& d) {
  Header h;
  h.profile = d.String("profile");
  h.library = d.String("library");
  return h;
}

std::vector<uint8_t> EncodeSchema(const Schema& s) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.U16(s.id);
  e.String(s.name);
  e.String(s.encoding);
  e.String(s.data);  // uint32 length-prefixed bytes: the same layout as a string
  return c;
}

Schema DecodeSchema(Decoder& d) {
  Schema s;
  s.id = d.U16("id");
  s.name = d.String("name");
  s.encoding = d.String("encoding");
  s.data = d.String("data");
  return s;
}

std::vector<uint8_t> EncodeChannel(const Channel& ch) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.U16(ch.id);
  e.U16(ch.schema_id);
  e.String(ch.topic);
  e.String(ch.message_encoding);
  e.StringMap(ch.metadata);
  return c;
}

Channel DecodeChannel(Decoder& d) {
  Channel c;
  c.id = d.U16("id");
  c.schema_id = d.U16("schema_id");
  c.topic = d.String("topic");
  c.message_encoding = d.String("message_encoding");
  c.metadata = d.StringMap("metadata");
  return c;
}

/// Content length of a Message record with `size` payload bytes.
constexpr uint64_t MessageContentLength(size_t size) { return 2 + 4 + 8 + 8 + size; }

/// Appends a Message record's content (no copy of the payload into a Message first: the writer's hot path).
void EncodeMessage(Encoder& e, uint16_t channel_id, uint32_t sequence, uint64_t log_time, uint64_t publish_time,
                   const uint8_t* data, size_t size) {
  e.U16(channel_id);
  e.U32(sequence);
  e.U64(log_time);
  e.U64(publish_time);
  e.Bytes(data, size);
}

/// The payload is the rest of the record.
Message DecodeMessage(Decoder& d) {
  Message m;
  m.channel_id = d.U16("channel_id");
  m.sequence = d.U32("sequence");
  m.log_time = d.U64("log_time");
  m.publish_time = d.U64("publish_time");
  const size_t n = d.Remaining();
  const uint8_t* p = d.Take(n, "data");
  m.data.assign(p, p + n);
  return m;
}

/// A Chunk record; `records` points at the stored (possibly compressed) records, owned by the caller.
struct Chunk {
  uint64_t message_start_time = 0;
  uint64_t message_end_time = 0;
  uint64_t uncompressed_size = 0;
  uint32_t uncompressed_crc = 0;
  std::string compression;
  const uint8_t* records = nullptr;
  uint64_t records_length = 0;
};

std::vector<uint8_t> EncodeChunk(const Chunk& ch) {
  std::vector<uint8_t> c;
  c.reserve(ch.records_length + 64);
  Encoder e(c);
  e.U64(ch.message_start_time);
  e.U64(ch.message_end_time);
  e.U64(ch.uncompressed_size);
  e.U32(ch.uncompressed_crc);
  e.String(ch.compression);
  e.U64(ch.records_length);
  e.Bytes(ch.records, ch.records_length);
  return c;
}

/// `records` points into the decoder's bytes.
Chunk DecodeChunk(Decoder& d) {
  Chunk ch;
  ch.message_start_time = d.U64("message_start_time");
  ch.message_end_time = d.U64("message_end_time");
  ch.uncompressed_size = d.U64("uncompressed_size");
  ch.uncompressed_crc = d.U32("uncompressed_crc");
  ch.compression = d.String("compression");
  ch.records_length = d.U64("records length");
  ch.records = d.Take(ch.records_length, "records");
  return ch;
}

/// (log_time [ns], offset of the Message record in the chunk's uncompressed records) pairs.
using IndexEntries = std::vector<std::pair<uint64_t, uint64_t>>;

struct MessageIndex {
  uint16_t channel_id = 0;
  IndexEntries entries;
};

std::vector<uint8_t> EncodeMessageIndex(const MessageIndex& m) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.U16(m.channel_id);
  e.U32(static_cast<uint32_t>(m.entries.size() * 16));
  for (const auto& [log_time, at] : m.entries) {
    e.U64(log_time);
    e.U64(at);
  }
  return c;
}

/// The entries must fill the rest of the record exactly.
MessageIndex DecodeMessageIndex(Decoder& d) {
  MessageIndex m;
  m.channel_id = d.U16("channel_id");
  const uint32_t n = d.U32("records length");
  if (n % 16 != 0 || n != d.Remaining()) d.Fail("records length " + std::to_string(n) + " is inconsistent");
  for (uint32_t i = 0; i < n / 16; ++i) {
    const uint64_t t = d.U64("log_time");
    m.entries.emplace_back(t, d.U64("offset"));
  }
  return m;
}

std::vector<uint8_t> EncodeChunkIndex(const ChunkIndex& ci) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.U64(ci.message_start_time);
  e.U64(ci.message_end_time);
  e.U64(ci.chunk_start_offset);
  e.U64(ci.chunk_length);
  e.U16U64Map(ci.message_index_offsets);
  e.U64(ci.message_index_length);
  e.String(ci.compression);
  e.U64(ci.compressed_size);
  e.U64(ci.uncompressed_size);
  return c;
}

ChunkIndex DecodeChunkIndex(Decoder& d) {
  ChunkIndex ci;
  ci.message_start_time = d.U64("message_start_time");
  ci.message_end_time = d.U64("message_end_time");
  ci.chunk_start_offset = d.U64("chunk_start_offset");
  ci.chunk_length = d.U64("chunk_length");
  ci.message_index_offsets = d.U16U64Map("message_index_offsets");
  ci.message_index_length = d.U64("message_index_length");
  ci.compression = d.String("compression");
  ci.compressed_size = d.U64("compressed_size");
  ci.uncompressed_size = d.U64("uncompressed_size");
  return ci;
}

std::vector<uint8_t> EncodeStatistics(const Statistics& s) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.U64(s.message_count);
  e.U16(s.schema_count);
  e.U32(s.channel_count);
  e.U32(s.attachment_count);
  e.U32(s.metadata_count);
  e.U32(s.chunk_count);
  e.U64(s.message_start_time);
  e.U64(s.message_end_time);
  e.U16U64Map(s.channel_message_counts);
  return c;
}

Statistics DecodeStatistics(Decoder& d) {
  Statistics s;
  s.message_count = d.U64("message_count");
  s.schema_count = d.U16("schema_count");
  s.channel_count = d.U32("channel_count");
  s.attachment_count = d.U32("attachment_count");
  s.metadata_count = d.U32("metadata_count");
  s.chunk_count = d.U32("chunk_count");
  s.message_start_time = d.U64("message_start_time");
  s.message_end_time = d.U64("message_end_time");
  s.channel_message_counts = d.U16U64Map("channel_message_counts");
  return s;
}

std::vector<uint8_t> EncodeMetadata(const Metadata& m) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.String(m.name);
  e.StringMap(m.entries);
  return c;
}

Metadata DecodeMetadata(Decoder& d) {
  Metadata m;
  m.name = d.String("name");
  m.entries = d.StringMap("metadata");
  return m;
}

struct MetadataIndex {
  uint64_t offset = 0;  ///< of the Metadata record in the file
  uint64_t length = 0;  ///< of the whole Metadata record (opcode and length included)
  std::string name;
};

std::vector<uint8_t> EncodeMetadataIndex(const MetadataIndex& m) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.U64(m.offset);
  e.U64(m.length);
  e.String(m.name);
  return c;
}

/// Where the summary's records of one opcode are (file offset and byte length of the group).
struct SummaryOffset {
  Opcode group_opcode = Opcode::kHeader;
  uint64_t group_start = 0;
  uint64_t group_length = 0;
};

std::vector<uint8_t> EncodeSummaryOffset(const SummaryOffset& s) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.U8(static_cast<uint8_t>(s.group_opcode));
  e.U64(s.group_start);
  e.U64(s.group_length);
  return c;
}

std::vector<uint8_t> EncodeDataEnd(uint32_t data_section_crc) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.U32(data_section_crc);
  return c;
}

uint32_t DecodeDataEnd(Decoder& d) { return d.U32("data_section_crc"); }

struct Footer {
  uint64_t summary_start = 0;
  uint64_t summary_offset_start = 0;
  uint32_t summary_crc = 0;
};

/// The summary CRC covers the Footer's opcode, length and the fields before it: this many content bytes.
constexpr size_t kFooterCrcCoveredBytes = 8 + 8;

std::vector<uint8_t> EncodeFooter(const Footer& f) {
  std::vector<uint8_t> c;
  Encoder e(c);
  e.U64(f.summary_start);
  e.U64(f.summary_offset_start);
  e.U32(f.summary_crc);
  return c;
}

Footer DecodeFooter(Decoder& d) {
  Footer f;
  f.summary_start = d.U64("summary_start");
  f.summary_offset_start = d.U64("summary_offset_start");
  f.summary_crc = d.U32("summary_crc");
  return f;
}

bool SameSchema(const Schema& a, const Schema& b) {
  return a.id == b.id && a.name == b.name && a.encoding == b.encoding && a.data == b.data;
}
bool SameChannel(const Channel& a, const Channel& b) {
  return a.id == b.id && a.schema_id == b.schema_id && a.topic == b.topic &&
         a.message_encoding == b.message_encoding && a.metadata == b.metadata;
}

}  // namespace

// ===================================== Writer =====================================

void CheckCompression(const std::string& compression) {
  if (compression != "zstd" && !compression.empty()) {
    throw McapError("chunk compression '" + compression + "': expected zstd or none");
  }
}

Writer::Writer(const std::string& path, const WriterOptions& options) : options_(options), path_(path) {
  CheckCompression(options_.compression);
  file_ = std::fopen(path.c_str(), "wb");
  if (file_ == nullptr) throw McapError("cannot create '" + path + "': " + std::strerror(errno));
  Put(kMagic, sizeof kMagic);
  PutRecord(Opcode::kHeader, EncodeHeader({options_.profile, options_.library}));
  if (std::fflush(file_) != 0) throw McapError("cannot write '" + path_ + "': " + std::strerror(errno));
}

Writer::~Writer() {
  try {
    Close();
  } catch (const std::exception&) {
    // Close() reports errors to callers that call it; a destructor cannot.
  }
}

void Writer::Put(const void* data, size_t n) {
  if (file_ == nullptr) throw McapError("'" + path_ + "' is closed");
  if (n > 0 && std::fwrite(data, 1, n, file_) != n) {
    throw McapError("cannot write '" + path_ + "': " + std::strerror(errno));
  }
  if (!data_ended_) data_crc_.Update(data, n);
  offset_ += n;
}

void Writer::PutRecord(Opcode op, const std::vector<uint8_t>& content) {
  uint8_t prefix[9];
  prefix[0] = static_cast<uint8_t>(op);
  const uint64_t len = content.size();
  for (int i = 0; i < 8; ++i) prefix[1 + i] = static_cast<uint8_t>(len >> (8 * i));
  Put(prefix, sizeof prefix);
  Put(content.data(), content.size());
}

uint16_t Writer::AddSchema(const std::string& name, const std::string& encoding, const std::string& data) {
  if (schemas_.size() >= 0xFFFE) throw McapError("too many schemas");
  Schema s{static_cast<uint16_t>(schemas_.size() + 1), name, encoding, data};
  PutRecord(Opcode::kSchema, EncodeSchema(s));
  schemas_.push_back(s);
  return s.id;
}

uint16_t Writer::AddChannel(uint16_t schema_id, const std::string& topic, const std::string& message_encoding,
                            const std::map<std::string, std::string>& metadata) {
  if (schema_id > schemas_.size()) {
    throw McapError("channel '" + topic + "': schema id " + std::to_string(schema_id) + " was never added");
  }
  if (channels_.size() >= 0xFFFF) throw McapError("too many channels");
  Channel ch{static_cast<uint16_t>(channels_.size()), schema_id, topic, message_encoding, metadata};
  PutRecord(Opcode::kChannel, EncodeChannel(ch));
  channels_.push_back(ch);
  stats_.channel_message_counts[ch.id] = 0;
  return ch.id;
}

void Writer::AddMetadata(const Metadata& metadata) {
  const uint64_t at = offset_;
  PutRecord(Opcode::kMetadata, EncodeMetadata(metadata));
  metadata_index_.emplace_back(at, offset_ - at);
  metadata_names_.push_back(metadata.name);
  stats_.metadata_count++;
}

void Writer::WriteMessage(uint16_t channel_id, uint32_t sequence, uint64_t log_time, uint64_t publish_time,
                          const uint8_t* data, size_t size) {
  if (channel_id >= channels_.size()) {
    throw McapError("message on channel " + std::to_string(channel_id) + ", which was never added");
  }
  if (chunk_records_.empty()) {
    chunk_opened_ = std::chrono::steady_clock::now();
    chunk_start_time_ = log_time;
    chunk_end_time_ = log_time;
  }
  const uint64_t at = chunk_records_.size();
  Encoder e(chunk_records_);
  e.U8(static_cast<uint8_t>(Opcode::kMessage));
  e.U64(MessageContentLength(size));
  EncodeMessage(e, channel_id, sequence, log_time, publish_time, data, size);
  chunk_message_index_[channel_id].emplace_back(log_time, at);
  chunk_start_time_ = std::min(chunk_start_time_, log_time);
  chunk_end_time_ = std::max(chunk_end_time_, log_time);
  if (stats_.message_count == 0) {
    stats_.message_start_time = log_time;
    stats_.message_end_time = log_time;
  }
  stats_.message_start_time = std::min(stats_.message_start_time, log_time);
  stats_.message_end_time = std::max(stats_.message_end_time, log_time);
  stats_.message_count++;
  stats_.channel_message_counts[channel_id]++;
  if (chunk_records_.size() >= options_.chunk_size_bytes) FlushChunk();
}

std::chrono::steady_clock::duration Writer::OpenChunkAge() const {
  if (chunk_records_.empty()) return std::chrono::steady_clock::duration::zero();
  return std::chrono::steady_clock::now() - chunk_opened_;
}

void Writer::FlushChunk() {
  if (file_ == nullptr || chunk_records_.empty()) return;
  ChunkIndex index;
  index.message_start_time = chunk_start_time_;
  index.message_end_time = chunk_end_time_;
  index.chunk_start_offset = offset_;
  index.uncompressed_size = chunk_records_.size();
  // zstd when asked and when it helps; otherwise the records as they are.
  Chunk chunk{chunk_start_time_, chunk_end_time_, chunk_records_.size(),
              ComputeCrc32(chunk_records_.data(), chunk_records_.size()), "", chunk_records_.data(),
              chunk_records_.size()};
  if (options_.compression == "zstd") {
    compressed_.resize(ZSTD_compressBound(chunk_records_.size()));
    const size_t n = ZSTD_compress(compressed_.data(), compressed_.size(), chunk_records_.data(),
                                   chunk_records_.size(), options_.zstd_level);
    if (ZSTD_isError(n)) throw McapError("'" + path_ + "': zstd: " + ZSTD_getErrorName(n));
    if (n < chunk_records_.size()) {
      chunk.compression = "zstd";
      chunk.records = compressed_.data();
      chunk.records_length = n;
    }
  }
  index.compression = chunk.compression;
  index.compressed_size = chunk.records_length;
  chunk_bytes_uncompressed_ += chunk_records_.size();
  chunk_bytes_stored_ += chunk.records_length;
  PutRecord(Opcode::kChunk, EncodeChunk(chunk));
  index.chunk_length = offset_ - index.chunk_start_offset;

  const uint64_t indexes_start = offset_;
  for (auto& [channel_id, entries] : chunk_message_index_) {
    std::stable_sort(entries.begin(), entries.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
    index.message_index_offsets[channel_id] = offset_;
    PutRecord(Opcode::kMessageIndex, EncodeMessageIndex({channel_id, std::move(entries)}));
  }
  index.message_index_length = offset_ - indexes_start;
  chunk_indexes_.push_back(index);
  stats_.chunk_count++;
  chunk_records_.clear();
  chunk_message_index_.clear();
  if (std::fflush(file_) != 0) throw McapError("cannot write '" + path_ + "': " + std::strerror(errno));
}

void Writer::Close() {
  if (file_ == nullptr) return;
  FlushChunk();
  const std::vector<uint8_t> data_end = EncodeDataEnd(data_crc_.Value());
  data_ended_ = true;  // the Data End record itself is not in the data section's CRC
  PutRecord(Opcode::kDataEnd, data_end);
  WriteSummary();
  std::FILE* f = file_;
  file_ = nullptr;
  if (std::fclose(f) != 0) throw McapError("cannot close '" + path_ + "': " + std::strerror(errno));
}

void Writer::WriteSummary() {
  // Summary: records grouped by opcode, each group remembered for its Summary Offset record.
  const uint64_t summary_start = offset_;
  std::vector<uint8_t> summary;
  std::vector<SummaryOffset> groups;
  auto group = [&](Opcode op, const std::vector<std::vector<uint8_t>>& records) {
    if (records.empty()) return;
    const uint64_t start = summary_start + summary.size();
    for (const auto& content : records) AppendRecord(summary, op, content);
    groups.push_back({op, start, summary_start + summary.size() - start});
  };
  stats_.schema_count = static_cast<uint16_t>(schemas_.size());
  stats_.channel_count = static_cast<uint32_t>(channels_.size());
  std::vector<std::vector<uint8_t>> schemas, channels, chunk_indexes, metadata_indexes;
  for (const Schema& s : schemas_) schemas.push_back(EncodeSchema(s));
  for (const Channel& ch : channels_) channels.push_back(EncodeChannel(ch));
  for (const ChunkIndex& ci : chunk_indexes_) chunk_indexes.push_back(EncodeChunkIndex(ci));
  for (size_t i = 0; i < metadata_index_.size(); ++i) {
    metadata_indexes.push_back(
        EncodeMetadataIndex({metadata_index_[i].first, metadata_index_[i].second, metadata_names_[i]}));
  }
  group(Opcode::kSchema, schemas);
  group(Opcode::kChannel, channels);
  group(Opcode::kStatistics, {EncodeStatistics(stats_)});
  group(Opcode::kChunkIndex, chunk_indexes);
  group(Opcode::kMetadataIndex, metadata_indexes);
  Crc32 summary_crc;
  Put(summary.data(), summary.size());
  summary_crc.Update(summary.data(), summary.size());

  const uint64_t summary_offset_start = offset_;
  std::vector<uint8_t> offsets;
  for (const SummaryOffset& g : groups) AppendRecord(offsets, Opcode::kSummaryOffset, EncodeSummaryOffset(g));
  Put(offsets.data(), offsets.size());
  summary_crc.Update(offsets.data(), offsets.size());

  // The summary CRC ends inside the Footer: encoded once to take the CRC of its start, then with the CRC.
  Footer footer{summary_start, summary_offset_start, 0};
  std::vector<uint8_t> record;
  AppendRecord(record, Opcode::kFooter, EncodeFooter(footer));
  summary_crc.Update(record.data(), 9 + kFooterCrcCoveredBytes);
  footer.summary_crc = summary_crc.Value();
  record.clear();
  AppendRecord(record, Opcode::kFooter, EncodeFooter(footer));
  Put(record.data(), record.size());
  Put(kMagic, sizeof kMagic);
}

// ===================================== Reader =====================================

namespace {

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

/// One record read from the file: opcode, offset and content.
struct RawRecord {
  uint8_t opcode = 0;
  uint64_t offset = 0;
  uint64_t length = 0;  // content length
  uint8_t prefix[9] = {};  // opcode and length as the file holds them
  std::vector<uint8_t> content;
};

class Truncated : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ChunkSeen {
  uint64_t offset = 0, length = 0;
  std::map<uint16_t, IndexEntries> index;             // from its messages
  std::map<uint16_t, uint64_t> index_record_offsets;  // Message Index records after it
  uint64_t index_records_length = 0;
};

/// One pass over a file from its start (see ReadStream): one method per record kind, each checking what the
/// record says against what came before; Read() ends with the summary checked against the data section.
class StreamReader {
 public:
  using MessageCallback = std::function<void(const Message&, const Channel&)>;

  StreamReader(std::FILE* file, const std::string& name, const ReadOptions& options, const MessageCallback& on_message)
      : file_(file), name_(name), options_(options), on_message_(on_message) {}

  ReadSummary Read();

 private:
  size_t ReadExact(void* dst, size_t n);
  RawRecord ReadRecord();
  std::string Where(const RawRecord& r) const {
    return "'" + name_ + "': " + OpcodeName(r.opcode) + " record at offset " + std::to_string(r.offset);
  }
  void OnRecord(const RawRecord& r);

  void OnHeader(Decoder& d);
  void OnSchema(const RawRecord& r, Decoder& d);
  void OnChannel(const RawRecord& r, Decoder& d);
  void OnMessage(Decoder& d);
  void OnChunk(const RawRecord& r, Decoder& d);
  void OnMessageIndex(const RawRecord& r, Decoder& d);
  void OnMetadata(Decoder& d) { out_.metadata.push_back(DecodeMetadata(d)); }
  void OnDataEnd(const RawRecord& r, Decoder& d);
  void OnStatistics(Decoder& d);
  void OnChunkIndex(Decoder& d) { out_.chunk_indexes.push_back(DecodeChunkIndex(d)); }
  void OnFooter(const RawRecord& r, Decoder& d);

  /// A zstd chunk's records, into inflated_. Fails on anything but one whole frame of `uncompressed_size` bytes.
  void Inflate(Decoder& d, const Chunk& chunk);
  /// Decodes a chunk's (uncompressed) records; delivers its messages once all of them decoded.
  void ReadChunkRecords(const RawRecord& r, const uint8_t* records, uint64_t length, ChunkSeen& seen);

  void Deliver(const Message& m);
  void AddSchema(const Schema& s, const std::string& at);
  void AddChannel(const Channel& c, const std::string& at);

  [[noreturn]] void SummaryFails(const std::string& what) const {
    throw McapError("'" + name_ + "': summary disagrees with the data: " + what);
  }
  void CheckSummary() const;
  void CheckSummaryCopies() const;
  void CheckStatistics() const;
  void CheckChunkIndexes() const;

  std::FILE* file_;
  const std::string& name_;
  const ReadOptions& options_;
  const MessageCallback& on_message_;

  ReadSummary out_;
  uint64_t offset_ = 0;
  Crc32 data_crc_, summary_crc_;
  Crc32 data_crc_before_, summary_crc_before_;  // of every byte before the current record
  bool in_summary_ = false;  // after Data End
  uint64_t data_end_at_ = 0;
  std::vector<ChunkSeen> chunks_;
  bool after_chunk_ = false;      // Message Index records may follow only a chunk (and each other)
  std::vector<uint8_t> inflated_;  // a zstd chunk's records
  std::map<uint16_t, Schema> summary_schemas_;
  std::map<uint16_t, Channel> summary_channels_;
  bool saw_data_end_ = false, saw_header_ = false;
};

size_t StreamReader::ReadExact(void* dst, size_t n) {
  const size_t got = std::fread(dst, 1, n, file_);
  data_crc_.Update(dst, got);
  if (in_summary_) summary_crc_.Update(dst, got);
  offset_ += got;
  return got;
}

RawRecord StreamReader::ReadRecord() {
  RawRecord r;
  r.offset = offset_;
  data_crc_before_ = data_crc_;
  summary_crc_before_ = summary_crc_;
  const size_t got = ReadExact(r.prefix, 9);
  if (got == 0) throw Truncated("ends at offset " + std::to_string(offset_) + " without a Footer");
  if (got < 9) throw Truncated("ends inside the opcode/length of a record at offset " + std::to_string(r.offset));
  r.opcode = r.prefix[0];
  for (int i = 0; i < 8; ++i) r.length |= static_cast<uint64_t>(r.prefix[1 + i]) << (8 * i);
  // Guard against absurd lengths before allocating (a corrupted length field).
  if (r.length > (uint64_t{1} << 34)) {
    throw McapError(Where(r) + ": record length " + std::to_string(r.length) + " is implausible");
  }
  // Read the content in pieces of at most 1 MiB, so that a corrupted length (or a file cut short) never
  // allocates more than the file holds.
  uint64_t body = 0;
  while (body < r.length) {
    const size_t piece = static_cast<size_t>(std::min<uint64_t>(r.length - body, uint64_t{1} << 20));
    r.content.resize(static_cast<size_t>(body) + piece);
    const size_t read = ReadExact(r.content.data() + body, piece);
    body += read;
    if (read < piece) break;
  }
  if (body < r.length) {
    throw Truncated(std::string(OpcodeName(r.opcode)) + " record at offset " + std::to_string(r.offset) +
                    " needs " + std::to_string(r.length) + " bytes, only " + std::to_string(body) + " remain");
  }
  return r;
}

ReadSummary StreamReader::Read() {
  try {
    uint8_t magic[8];
    if (ReadExact(magic, 8) != 8) throw Truncated("shorter than the 8-byte magic");
    if (std::memcmp(magic, kMagic, 8) != 0) throw McapError("'" + name_ + "' is not an MCAP file (bad magic)");
    while (!out_.complete) OnRecord(ReadRecord());
  } catch (const Truncated& t) {
    const std::string msg = "'" + name_ + "' is truncated: " + t.what();
    if (!options_.allow_truncated) throw McapError(msg);
    out_.truncation = msg;
    return out_;
  }
  CheckSummary();
  return out_;
}

void StreamReader::OnRecord(const RawRecord& r) {
  Decoder d(r.content.data(), r.content.size(), Where(r));
  const Opcode op = static_cast<Opcode>(r.opcode);
  if (op != Opcode::kMessageIndex) after_chunk_ = false;
  if (!saw_header_ && op != Opcode::kHeader) d.Fail("the first record must be a Header");
  switch (op) {
    case Opcode::kHeader: OnHeader(d); break;
    case Opcode::kSchema: OnSchema(r, d); break;
    case Opcode::kChannel: OnChannel(r, d); break;
    case Opcode::kMessage: OnMessage(d); break;
    case Opcode::kChunk: OnChunk(r, d); break;
    case Opcode::kMessageIndex: OnMessageIndex(r, d); break;
    case Opcode::kMetadata: OnMetadata(d); break;
    case Opcode::kDataEnd: OnDataEnd(r, d); break;
    case Opcode::kStatistics: OnStatistics(d); break;
    case Opcode::kChunkIndex: OnChunkIndex(d); break;
    case Opcode::kFooter: OnFooter(r, d); break;
    default:
      break;  // Attachments, their indexes, Metadata Index, Summary Offset and unknown records: skipped
  }
}

void StreamReader::OnHeader(Decoder& d) {
  if (saw_header_) d.Fail("a second Header record");
  saw_header_ = true;
  Header h = DecodeHeader(d);
  out_.profile = std::move(h.profile);
  out_.library = std::move(h.library);
}

void StreamReader::OnSchema(const RawRecord& r, Decoder& d) {
  const Schema s = DecodeSchema(d);
  if (s.id == 0) return;  // invalid by the spec; ignored
  if (in_summary_) {
    summary_schemas_[s.id] = s;  // compared with the data section's once the summary CRC checked out
  } else {
    AddSchema(s, Where(r));
  }
}

void StreamReader::OnChannel(const RawRecord& r, Decoder& d) {
  const Channel c = DecodeChannel(d);
  if (in_summary_) {
    summary_channels_[c.id] = c;
  } else {
    AddChannel(c, Where(r));
  }
}

void StreamReader::OnMessage(Decoder& d) {
  if (in_summary_) d.Fail("Message records are not allowed in the summary");
  Deliver(DecodeMessage(d));
}

void StreamReader::OnChunk(const RawRecord& r, Decoder& d) {
  if (in_summary_) d.Fail("Chunk records are not allowed in the summary");
  const Chunk chunk = DecodeChunk(d);
  const uint8_t* records = chunk.records;
  uint64_t records_length = chunk.records_length;
  if (chunk.compression == "zstd") {
    Inflate(d, chunk);
    records = inflated_.data();
    records_length = inflated_.size();
  } else if (!chunk.compression.empty()) {
    d.Fail("compression '" + chunk.compression + "' is not supported (only zstd and none)");
  }
  if (records_length != chunk.uncompressed_size) {
    d.Fail("records are " + std::to_string(records_length) + " bytes, uncompressed_size says " +
           std::to_string(chunk.uncompressed_size));
  }
  if (options_.validate_crcs && chunk.uncompressed_crc != 0) {
    const uint32_t actual = ComputeCrc32(records, records_length);
    if (actual != chunk.uncompressed_crc) {
      d.Fail("CRC mismatch: the CRC-32 of the chunk's records is " + Hex(actual) + ", the chunk says " +
             Hex(chunk.uncompressed_crc) + " (the chunk is corrupted)");
    }
  }
  ChunkSeen seen;
  seen.offset = r.offset;
  seen.length = 9 + r.length;
  ReadChunkRecords(r, records, records_length, seen);
  chunks_.push_back(std::move(seen));
  out_.chunks++;
  after_chunk_ = true;
}

void StreamReader::Inflate(Decoder& d, const Chunk& chunk) {
  const uint64_t uncompressed_size = chunk.uncompressed_size;
  // One zstd frame that states its content size, equal to the chunk's uncompressed_size.
  const unsigned long long frame_size = ZSTD_getFrameContentSize(chunk.records, chunk.records_length);
  if (frame_size == ZSTD_CONTENTSIZE_ERROR || frame_size == ZSTD_CONTENTSIZE_UNKNOWN) {
    d.Fail("the zstd frame of the chunk is invalid or does not state its size");
  }
  if (frame_size != uncompressed_size) {
    d.Fail("the zstd frame holds " + std::to_string(frame_size) + " bytes, uncompressed_size says " +
           std::to_string(uncompressed_size));
  }
  // Streamed in pieces of at most 1 MiB, so that what is allocated never runs ahead of what the frame
  // really holds (a frame header can claim any size).
  ZSTD_DStream* stream = ZSTD_createDStream();
  if (stream == nullptr) d.Fail("zstd: out of memory");
  std::unique_ptr<ZSTD_DStream, size_t (*)(ZSTD_DStream*)> guard(stream, ZSTD_freeDStream);
  // A window of at most 16 MiB (zstd's levels 1-19 use at most 8 MiB): a corrupted window descriptor
  // is an error instead of a 128 MiB allocation.
  ZSTD_DCtx_setParameter(stream, ZSTD_d_windowLogMax, 24);
  inflated_.clear();
  ZSTD_inBuffer in{chunk.records, static_cast<size_t>(chunk.records_length), 0};
  size_t last = 1;
  while (inflated_.size() < uncompressed_size) {
    const size_t have = inflated_.size();
    const size_t piece = static_cast<size_t>(std::min<uint64_t>(uncompressed_size - have, uint64_t{1} << 20));
    inflated_.resize(have + piece);
    ZSTD_outBuffer sink{inflated_.data() + have, piece, 0};
    while (sink.pos < sink.size) {
      const size_t before_in = in.pos, before_out = sink.pos;
      last = ZSTD_decompressStream(stream, &sink, &in);
      if (ZSTD_isError(last)) d.Fail(std::string("zstd: ") + ZSTD_getErrorName(last));
      if (last == 0 || (in.pos == before_in && sink.pos == before_out)) break;
    }
    inflated_.resize(have + sink.pos);
    if (sink.pos < piece) break;
  }
  const size_t n = inflated_.size();
  if (n != uncompressed_size || last != 0 || in.pos != in.size) {
    d.Fail("the zstd frame decompressed to " + std::to_string(n) + " bytes (uncompressed_size says " +
           std::to_string(uncompressed_size) + ")" + (last != 0 ? ", the frame is incomplete" : "") +
           (in.pos != in.size ? ", bytes follow the frame" : ""));
  }
}

void StreamReader::ReadChunkRecords(const RawRecord& r, const uint8_t* records, uint64_t length, ChunkSeen& seen) {
  // Validate the whole chunk before delivering any of its messages.
  std::vector<Message> msgs;
  Decoder inner(records, length, Where(r) + " (inside)");
  while (inner.Remaining() > 0) {
    const uint64_t at = inner.Position();
    const uint8_t iop = inner.U8("opcode");
    const uint64_t ilen = inner.U64("length");
    const uint8_t* ip = inner.Take(ilen, "record content");
    Decoder id(ip, ilen, Where(r) + ": inner " + OpcodeName(iop) + " record at chunk offset " + std::to_string(at));
    switch (static_cast<Opcode>(iop)) {
      case Opcode::kSchema: {
        const Schema s = DecodeSchema(id);
        if (s.id != 0) AddSchema(s, Where(r));
        break;
      }
      case Opcode::kChannel: AddChannel(DecodeChannel(id), Where(r)); break;
      case Opcode::kMessage: {
        Message m = DecodeMessage(id);
        seen.index[m.channel_id].emplace_back(m.log_time, at);
        msgs.push_back(std::move(m));
        break;
      }
      default: id.Fail("this record type is not allowed inside a chunk");
    }
  }
  for (const Message& m : msgs) Deliver(m);
}

void StreamReader::OnMessageIndex(const RawRecord& r, Decoder& d) {
  if (!after_chunk_ || chunks_.empty()) d.Fail("a Message Index record must follow a Chunk");
  ChunkSeen& c = chunks_.back();
  MessageIndex index = DecodeMessageIndex(d);
  auto expected = c.index[index.channel_id];
  std::sort(expected.begin(), expected.end());
  std::sort(index.entries.begin(), index.entries.end());
  if (index.entries != expected) {
    d.Fail("the index of channel " + std::to_string(index.channel_id) + " does not match the " +
           std::to_string(expected.size()) + " messages of the chunk before it");
  }
  c.index_record_offsets[index.channel_id] = r.offset;
  c.index_records_length += 9 + r.length;
}

void StreamReader::OnDataEnd(const RawRecord& r, Decoder& d) {
  const uint32_t crc = DecodeDataEnd(d);
  if (saw_data_end_) d.Fail("a second Data End record");
  // The data-section CRC covers every byte from the file start up to this record.
  if (options_.validate_crcs && crc != 0 && data_crc_before_.Value() != crc) {
    d.Fail("data section CRC mismatch: computed " + Hex(data_crc_before_.Value()) + ", Data End says " + Hex(crc));
  }
  saw_data_end_ = true;
  data_end_at_ = r.offset;
  in_summary_ = true;
}

void StreamReader::OnStatistics(Decoder& d) {
  if (out_.has_statistics) d.Fail("a second Statistics record");
  out_.statistics = DecodeStatistics(d);
  out_.has_statistics = true;
}

void StreamReader::OnFooter(const RawRecord& r, Decoder& d) {
  const Footer footer = DecodeFooter(d);
  if (!saw_data_end_) d.Fail("Footer without a Data End record before it");
  uint8_t tail[8];
  if (ReadExact(tail, 8) != 8) throw Truncated("ends inside the trailing magic");
  if (std::memcmp(tail, kMagic, 8) != 0) d.Fail("the trailing magic is wrong");
  uint8_t extra;
  if (std::fread(&extra, 1, 1, file_) != 0) d.Fail("bytes after the trailing magic");
  const uint64_t data_end_next = data_end_at_ + 9 + 4;
  if (footer.summary_start != 0 && footer.summary_start != data_end_next) {
    d.Fail("summary_start " + std::to_string(footer.summary_start) + " is not the record after Data End (" +
           std::to_string(data_end_next) + ")");
  }
  if (footer.summary_offset_start > r.offset) d.Fail("summary_offset_start points past the Footer");
  if (options_.validate_crcs && footer.summary_crc != 0 && footer.summary_start != 0) {
    // From the summary start up to and including summary_offset_start: the Footer's opcode, length and
    // first two fields on top of what came before the Footer.
    Crc32 crc = summary_crc_before_;
    crc.Update(r.prefix, 9);
    crc.Update(r.content.data(), kFooterCrcCoveredBytes);
    if (crc.Value() != footer.summary_crc) {
      d.Fail("summary CRC mismatch: computed " + Hex(crc.Value()) + ", the Footer says " + Hex(footer.summary_crc));
    }
  }
  out_.complete = true;
}

void StreamReader::Deliver(const Message& m) {
  const auto channel = out_.channels.find(m.channel_id);
  if (channel == out_.channels.end()) {
    throw McapError("'" + name_ + "': message on channel " + std::to_string(m.channel_id) +
                    " before its Channel record");
  }
  out_.messages++;
  out_.messages_per_channel[m.channel_id]++;
  if (on_message_) on_message_(m, channel->second);
}

void StreamReader::AddSchema(const Schema& s, const std::string& at) {
  auto it = out_.schemas.find(s.id);
  if (it != out_.schemas.end() && !SameSchema(it->second, s)) {
    throw McapError(at + ": schema " + std::to_string(s.id) + " differs from an earlier record of the same id");
  }
  out_.schemas[s.id] = s;
}

void StreamReader::AddChannel(const Channel& c, const std::string& at) {
  auto it = out_.channels.find(c.id);
  if (it != out_.channels.end() && !SameChannel(it->second, c)) {
    throw McapError(at + ": channel " + std::to_string(c.id) + " differs from an earlier record of the same id");
  }
  if (c.schema_id != 0 && out_.schemas.count(c.schema_id) == 0) {
    throw McapError(at + ": channel '" + c.topic + "' refers to schema " + std::to_string(c.schema_id) +
                    ", which no earlier record defines");
  }
  out_.channels[c.id] = c;
}

void StreamReader::CheckSummary() const {
  // A complete file: the summary must agree with what the data section holds.
  CheckSummaryCopies();
  if (out_.has_statistics) CheckStatistics();
  if (!out_.chunk_indexes.empty() || out_.has_statistics) CheckChunkIndexes();
}

void StreamReader::CheckSummaryCopies() const {
  for (const auto& [id, s] : summary_schemas_) {
    const auto it = out_.schemas.find(id);
    if (it == out_.schemas.end() || !SameSchema(it->second, s)) SummaryFails("schema " + std::to_string(id) + " differs");
  }
  for (const auto& [id, c] : summary_channels_) {
    const auto it = out_.channels.find(id);
    if (it == out_.channels.end() || !SameChannel(it->second, c)) {
      SummaryFails("channel " + std::to_string(id) + " differs");
    }
  }
  if (out_.has_statistics && summary_channels_.size() != out_.channels.size()) {
    SummaryFails("the summary holds " + std::to_string(summary_channels_.size()) + " of " +
                 std::to_string(out_.channels.size()) + " channels");
  }
}

void StreamReader::CheckStatistics() const {
  const Statistics& s = out_.statistics;
  if (s.message_count != out_.messages) {
    SummaryFails("Statistics counts " + std::to_string(s.message_count) + " messages, the file holds " +
                 std::to_string(out_.messages));
  }
  if (s.chunk_count != out_.chunks) SummaryFails("Statistics counts " + std::to_string(s.chunk_count) + " chunks");
  if (s.channel_count != out_.channels.size()) SummaryFails("channel_count");
  if (s.schema_count != out_.schemas.size()) SummaryFails("schema_count");
  if (s.metadata_count != out_.metadata.size()) SummaryFails("metadata_count");
  for (const auto& [id, n] : s.channel_message_counts) {
    const auto it = out_.messages_per_channel.find(id);
    const uint64_t have = it == out_.messages_per_channel.end() ? 0 : it->second;
    if (have != n) {
      SummaryFails("channel " + std::to_string(id) + ": Statistics says " + std::to_string(n) +
                   " messages, the file holds " + std::to_string(have));
    }
  }
}

void StreamReader::CheckChunkIndexes() const {
  if (out_.chunk_indexes.size() != chunks_.size()) {
    SummaryFails(std::to_string(out_.chunk_indexes.size()) + " chunk indexes for " + std::to_string(chunks_.size()) +
                 " chunks");
  }
  for (size_t i = 0; i < chunks_.size(); ++i) {
    const ChunkIndex& ci = out_.chunk_indexes[i];
    if (ci.chunk_start_offset != chunks_[i].offset || ci.chunk_length != chunks_[i].length) {
      SummaryFails("chunk index " + std::to_string(i) + " points at offset " + std::to_string(ci.chunk_start_offset) +
                   ", the chunk is at " + std::to_string(chunks_[i].offset));
    }
    if (ci.message_index_offsets != chunks_[i].index_record_offsets ||
        ci.message_index_length != chunks_[i].index_records_length) {
      SummaryFails("chunk index " + std::to_string(i) +
                   ": message index offsets do not match the records after the chunk");
    }
  }
}

}  // namespace

ReadSummary ReadFile(const std::string& path, const ReadOptions& options,
                     const std::function<void(const Message&, const Channel&)>& on_message) {
  std::unique_ptr<std::FILE, FileCloser> file(std::fopen(path.c_str(), "rb"));
  if (!file) throw McapError("cannot open '" + path + "': " + std::strerror(errno));
  return ReadStream(file.get(), path, options, on_message);
}

ReadSummary ReadStream(std::FILE* file, const std::string& name, const ReadOptions& options,
                       const std::function<void(const Message&, const Channel&)>& on_message) {
  return StreamReader(file, name, options, on_message).Read();
}

std::vector<Message> ReadAllMessages(const std::string& path, const ReadOptions& options, ReadSummary* summary) {
  std::vector<Message> messages;
  ReadSummary s = ReadFile(path, options, [&](const Message& m, const Channel&) { messages.push_back(m); });
  if (summary != nullptr) *summary = std::move(s);
  return messages;
}

}  // namespace hfv::mcap
