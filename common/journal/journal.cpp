#include "journal/journal.hpp"

#include <errno.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>

#include "journal/crc32.hpp"

namespace hfv::journal {

namespace {

std::string Errno(const std::string& what, const std::string& path) {
  return what + " '" + path + "': " + std::strerror(errno);
}

void PutU32(std::string& out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFFu));
}

uint32_t GetU32(const std::string& in, size_t at) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(static_cast<unsigned char>(in[at + i])) << (8 * i);
  return v;
}

std::string DirName(const std::string& path) {
  const size_t slash = path.rfind('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

// Reads a whole file; false if it does not exist. Throws on other errors.
bool ReadFile(const std::string& path, std::string& out) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) return false;
    throw JournalError(Errno("cannot open", path));
  }
  out.clear();
  char buf[65536];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof(buf));
    if (n < 0) {
      if (errno == EINTR) continue;
      const std::string e = Errno("cannot read", path);
      ::close(fd);
      throw JournalError(e);
    }
    if (n == 0) break;
    out.append(buf, static_cast<size_t>(n));
  }
  ::close(fd);
  return true;
}

bool WriteAll(int fd, const char* data, size_t size) {
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    data += n;
    size -= static_cast<size_t>(n);
  }
  return true;
}

bool AllZero(const std::string& s, size_t from) {
  for (size_t i = from; i < s.size(); ++i) {
    if (s[i] != '\0') return false;
  }
  return true;
}

int64_t WallNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

ReadResult ReadJournal(const std::string& path) {
  std::string data;
  if (!ReadFile(path, data)) return ReadResult{};
  return ParseJournal(data, path);
}

ReadResult ParseJournal(const std::string& data, const std::string& path) {
  ReadResult r;
  r.file_bytes = data.size();
  const auto corrupt = [&](size_t offset, const std::string& why) {
    return JournalError("journal '" + path + "' is corrupt at byte " + std::to_string(offset) + ": " + why +
                        " (refusing to resume from it; records before this offset are intact)");
  };
  if (data.size() < sizeof(kJournalMagic)) {
    // Created, then the process died before the header reached the disk.
    if (std::memcmp(data.data(), kJournalMagic, data.size()) != 0) throw corrupt(0, "not an hfv journal header");
    r.torn_tail = !data.empty();
    if (r.torn_tail) r.torn_reason = "file header incomplete (" + std::to_string(data.size()) + " bytes)";
    return r;
  }
  if (std::memcmp(data.data(), kJournalMagic, sizeof(kJournalMagic)) != 0) {
    throw corrupt(0, "not an hfv journal (bad magic)");
  }
  size_t at = sizeof(kJournalMagic);
  r.valid_bytes = at;
  while (at < data.size()) {
    const size_t remaining = data.size() - at;
    const auto torn = [&](const std::string& why) {
      r.torn_tail = true;
      r.torn_reason = why + " at byte " + std::to_string(at) + " (" + std::to_string(remaining) +
                      " bytes dropped)";
    };
    if (remaining < kFrameHeaderBytes) {
      if (AllZero(data, at)) {
        torn("zero-filled tail");
      } else {
        torn("frame header cut short");
      }
      break;
    }
    const uint32_t length = GetU32(data, at);
    const uint32_t length_crc = GetU32(data, at + 4);
    const uint32_t payload_crc = GetU32(data, at + 8);
    if (Crc32(data.data() + at, 4) != length_crc) {
      if (AllZero(data, at)) {
        torn("zero-filled tail");
        break;
      }
      throw corrupt(at, "frame header CRC mismatch with " + std::to_string(remaining) + " bytes after it");
    }
    if (length > kMaxRecordBytes) throw corrupt(at, "record length " + std::to_string(length) + " too large");
    if (length > remaining - kFrameHeaderBytes) {
      torn("payload cut short (" + std::to_string(remaining - kFrameHeaderBytes) + " of " +
           std::to_string(length) + " bytes)");
      break;
    }
    const char* payload = data.data() + at + kFrameHeaderBytes;
    const size_t end = at + kFrameHeaderBytes + length;
    if (Crc32(payload, length) != payload_crc) {
      if (end == data.size()) {
        torn("payload CRC mismatch of the last record");
        break;
      }
      throw corrupt(at, "payload CRC mismatch with " + std::to_string(data.size() - end) + " bytes after it");
    }
    Record rec;
    if (!rec.ParseFromArray(payload, static_cast<int>(length))) throw corrupt(at, "record does not parse");
    if (rec.seq() != r.records.size()) {
      throw corrupt(at, "seq " + std::to_string(rec.seq()) + ", expected " + std::to_string(r.records.size()));
    }
    r.records.push_back(std::move(rec));
    at = end;
    r.valid_bytes = at;
  }
  return r;
}

JournalWriter::JournalWriter(std::string path, const ReadResult& existing) : path_(std::move(path)) {
  fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw JournalError(Errno("cannot open journal", path_));
  struct stat st {};
  if (::fstat(fd_, &st) != 0) throw JournalError(Errno("cannot stat journal", path_));
  const uint64_t size = static_cast<uint64_t>(st.st_size);
  if (size != existing.file_bytes) {
    ::close(fd_);
    throw JournalError("journal '" + path_ + "' changed since it was read (" + std::to_string(size) + " vs " +
                       std::to_string(existing.file_bytes) + " bytes)");
  }
  if (existing.valid_bytes < size) {
    // Keep the torn bytes for inspection, then cut them off.
    std::string data;
    ReadFile(path_, data);
    const std::string torn_path = path_ + ".torn-" + std::to_string(existing.valid_bytes);
    const int tfd = ::open(torn_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (tfd < 0) throw JournalError(Errno("cannot save torn tail to", torn_path));
    const bool ok = WriteAll(tfd, data.data() + existing.valid_bytes, data.size() - existing.valid_bytes) &&
                    ::fsync(tfd) == 0;
    ::close(tfd);
    if (!ok) throw JournalError(Errno("cannot save torn tail to", torn_path));
    if (::ftruncate(fd_, static_cast<off_t>(existing.valid_bytes)) != 0 || ::fsync(fd_) != 0) {
      throw JournalError(Errno("cannot cut the torn tail of", path_));
    }
  }
  if (existing.valid_bytes == 0) {
    if (::ftruncate(fd_, 0) != 0 || !WriteAll(fd_, kJournalMagic, sizeof(kJournalMagic)) || ::fsync(fd_) != 0) {
      throw JournalError(Errno("cannot write the header of", path_));
    }
  }
  SyncDirectory(DirName(path_));
  if (::lseek(fd_, 0, SEEK_END) < 0) throw JournalError(Errno("cannot seek", path_));
  next_seq_ = existing.records.size();
}

JournalWriter::~JournalWriter() {
  if (fd_ >= 0) ::close(fd_);
}

bool JournalWriter::Append(Record& record) {
  if (failed_) return false;
  record.set_seq(next_seq_);
  if (!record.has_wall_time_ns()) record.set_wall_time_ns(WallNowNs());
  const std::string payload = record.SerializeAsString();
  if (payload.size() > kMaxRecordBytes) {
    last_error_ = "record of " + std::to_string(payload.size()) + " bytes exceeds the limit";
    return false;  // nothing written: the journal stays usable
  }
  buffer_.clear();
  PutU32(buffer_, static_cast<uint32_t>(payload.size()));
  PutU32(buffer_, Crc32(buffer_.data(), 4));
  PutU32(buffer_, Crc32(payload.data(), payload.size()));
  buffer_ += payload;
  if (inject_errno_ != 0 && inject_after_-- == 0) {
    // Injected: half the frame reaches the file, then the write fails (a full disk or a failing device).
    const bool half = WriteAll(fd_, buffer_.data(), buffer_.size() / 2) && ::fsync(fd_) == 0;
    errno = half ? inject_errno_ : errno;
    inject_errno_ = 0;
    last_error_ = Errno("cannot append to journal", path_) + " (injected)";
    failed_ = true;
    return false;
  }
  if (!WriteAll(fd_, buffer_.data(), buffer_.size()) || ::fsync(fd_) != 0) {
    last_error_ = Errno("cannot append to journal", path_);
    failed_ = true;
    return false;
  }
  ++next_seq_;
  return true;
}

JournalLock::JournalLock(const std::string& journal_path) : path_(journal_path + ".lock") {
  fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw JournalError(Errno("cannot open the journal's lock file", path_));
  struct flock lock {};
  lock.l_type = F_WRLCK;
  lock.l_whence = SEEK_SET;
  if (::fcntl(fd_, F_SETLK, &lock) != 0) {
    const int err = errno;
    struct flock holder {};
    holder.l_type = F_WRLCK;
    holder.l_whence = SEEK_SET;
    const bool known = ::fcntl(fd_, F_GETLK, &holder) == 0 && holder.l_type != F_UNLCK;
    ::close(fd_);
    fd_ = -1;
    if (err == EACCES || err == EAGAIN) {
      throw JournalError("journal '" + journal_path + "' is in use: its lock '" + path_ + "' is held by pid " +
                         (known ? std::to_string(holder.l_pid) : std::string("(unknown)")) +
                         " (another hfv-supervisor on the same journal); refusing to start");
    }
    errno = err;
    throw JournalError(Errno("cannot lock", path_));
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) != 0 || !WriteAll(fd_, pid.data(), pid.size())) {
    const std::string e = Errno("cannot write the holder's pid to", path_);
    ::close(fd_);
    fd_ = -1;
    throw JournalError(e);
  }
}

JournalLock::~JournalLock() {
  if (fd_ >= 0) ::close(fd_);  // closing releases the lock
}

std::string EncodeSnapshot(const Snapshot& snapshot) {
  const std::string payload = snapshot.SerializeAsString();
  std::string out(kSnapshotMagic, sizeof(kSnapshotMagic));
  PutU32(out, static_cast<uint32_t>(payload.size()));
  PutU32(out, Crc32(payload.data(), payload.size()));
  out += payload;
  return out;
}

void WriteSnapshot(const std::string& path, const Snapshot& snapshot) {
  const std::string bytes = EncodeSnapshot(snapshot);
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw JournalError(Errno("cannot create", tmp));
  const bool ok = WriteAll(fd, bytes.data(), bytes.size()) && ::fsync(fd) == 0;
  const std::string e = ok ? "" : Errno("cannot write", tmp);
  ::close(fd);
  if (!ok) throw JournalError(e);
  if (::rename(tmp.c_str(), path.c_str()) != 0) throw JournalError(Errno("cannot rename over", path));
  SyncDirectory(DirName(path));
}

std::optional<Snapshot> ReadSnapshot(const std::string& path) {
  std::string data;
  if (!ReadFile(path, data)) return std::nullopt;
  return ParseSnapshot(data, path);
}

Snapshot ParseSnapshot(const std::string& data, const std::string& path) {
  const auto bad = [&](const std::string& why) { return JournalError("snapshot '" + path + "' is damaged: " + why); };
  if (data.size() < sizeof(kSnapshotMagic) + 8) throw bad("too short (" + std::to_string(data.size()) + " bytes)");
  if (std::memcmp(data.data(), kSnapshotMagic, sizeof(kSnapshotMagic)) != 0) throw bad("bad magic");
  const uint32_t length = GetU32(data, 8);
  const uint32_t crc = GetU32(data, 12);
  if (length != data.size() - 16) {
    throw bad("length " + std::to_string(length) + " but " + std::to_string(data.size() - 16) + " payload bytes");
  }
  if (Crc32(data.data() + 16, length) != crc) throw bad("CRC mismatch");
  Snapshot s;
  if (!s.ParseFromArray(data.data() + 16, static_cast<int>(length))) throw bad("does not parse");
  return s;
}

void SyncDirectory(const std::string& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) throw JournalError(Errno("cannot open directory", dir));
  const int rc = ::fsync(fd);
  const std::string e = rc == 0 ? "" : Errno("cannot fsync directory", dir);
  ::close(fd);
  if (rc != 0) throw JournalError(e);
}

void MakeDirectories(const std::string& dir) {
  if (dir.empty()) return;
  std::string partial;
  std::stringstream ss(dir);
  std::string part;
  if (dir[0] == '/') partial = "/";
  while (std::getline(ss, part, '/')) {
    if (part.empty()) continue;
    partial += part;
    if (::mkdir(partial.c_str(), 0755) != 0 && errno != EEXIST) throw JournalError(Errno("cannot create", partial));
    partial += "/";
  }
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) throw JournalError("'" + dir + "' is not a directory");
}

}  // namespace hfv::journal
