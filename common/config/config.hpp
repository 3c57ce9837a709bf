// Loading protobuf text-format configs against their schemas, with validation at load (STYLE item 8).
//
// A config file is parsed with google::protobuf::TextFormat into a message whose schema carries its rules as
// field options (hfv/config/options.proto: ranges with units, element counts, which fields may be left out).
// Loading then runs a generic pass over the descriptor that applies those rules to every field, recursively
// (repeated fields too), and an optional cross-field check written in code. Every problem found is reported
// with the file, the line (and column where known), the full field path, the bad value and what was
// expected, e.g.
//   configs/default.pbtxt:42:3: skin.stiffness_n_per_m = 5: out of range [100, 10000] N/m
// All problems of a file are collected and thrown together as one ConfigError.
//
// Not real-time safe (allocates, throws): call at configure time only.
#pragma once

#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include <google/protobuf/message.h>

namespace hfv::config {

/// One problem in a config. line and column are 1-based; 0 when unknown (e.g. a field built in code).
struct Issue {
  int line = 0;
  int column = 0;
  std::string field_path;  // e.g. "psm.joints[2].upper"; empty for the file as a whole
  std::string message;     // e.g. "= 5: out of range [100, 10000] N/m"
};

/// Formats one issue as "file:line:column: path message" (line and column left out when unknown).
std::string FormatIssue(const std::string& file, const Issue& issue);

/// A config that could not be read, parsed or validated. what() lists every issue, one per line.
class ConfigError : public std::runtime_error {
 public:
  ConfigError(std::string file, std::vector<Issue> issues);
  const std::string& File() const { return file_; }
  const std::vector<Issue>& Issues() const { return issues_; }

 private:
  std::string file_;
  std::vector<Issue> issues_;
};

/// Collects issues of a cross-field check. Add a path and the reason; the loader fills in the line of the
/// deepest part of the path that the file contains.
class IssueList {
 public:
  /// path: full field path ("task.f_d_n", "landmarks.corners[2]"); message: starts with "= value" or ":".
  void Add(std::string field_path, std::string message);
  const std::vector<Issue>& Issues() const { return issues_; }
  std::vector<Issue>& MutableIssues() { return issues_; }
  bool Empty() const { return issues_.empty(); }

 private:
  std::vector<Issue> issues_;
};

/// A check across fields, run after the generic pass succeeded (so every required field is present).
using CrossCheck = std::function<void(const google::protobuf::Message&, IssueList&)>;

/// Applies the schema rules (ranges, counts, presence, finiteness, enums) to a message and its sub-messages.
/// Issues carry paths but no lines. Used by the loader and for messages built or modified in code.
void ValidateAgainstSchema(const google::protobuf::Message& message, IssueList& issues);

/// Parses text (named file_name in messages) into *message (cleared first), then validates it (schema
/// rules, then cross_check when given). Throws ConfigError on any problem.
void ParseTextProto(const std::string& text, const std::string& file_name, google::protobuf::Message* message,
                    const CrossCheck& cross_check = {});

/// Reads the file at path and parses it with ParseTextProto. A missing or unreadable file throws ConfigError.
void LoadTextProto(const std::string& path, google::protobuf::Message* message,
                   const CrossCheck& cross_check = {});

/// Typed form of LoadTextProto.
template <class M>
M LoadTextProto(const std::string& path, const CrossCheck& cross_check = {}) {
  M message;
  LoadTextProto(path, &message, cross_check);
  return message;
}

/// Prints a message as text format (every set field, in schema order): for logging what a service runs with.
std::string ToText(const google::protobuf::Message& message);

/// Renders a double the way messages print it (shortest form that reads back to the same value).
std::string FormatNumber(double value);

}  // namespace hfv::config
