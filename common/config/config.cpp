#include "config/config.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <utility>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/text_format.h>

#include "hfv/config/options.pb.h"

namespace hfv::config {
namespace {

namespace pb = google::protobuf;

std::string JoinPath(const std::string& prefix, const std::string& name) {
  return prefix.empty() ? name : prefix + "." + name;
}

std::string Indexed(const std::string& path, int index) { return path + "[" + std::to_string(index) + "]"; }

// ----- schema rules ---------------------------------------------------------------------------------------

std::string RangeText(const Range& r) {
  std::string text;
  if (r.has_min() && r.has_max()) {
    text = std::string(r.min_exclusive() ? "(" : "[") + FormatNumber(r.min()) + ", " + FormatNumber(r.max()) +
           (r.max_exclusive() ? ")" : "]");
  } else if (r.has_min()) {
    text = std::string(r.min_exclusive() ? "> " : ">= ") + FormatNumber(r.min());
  } else if (r.has_max()) {
    text = std::string(r.max_exclusive() ? "< " : "<= ") + FormatNumber(r.max());
  }
  if (r.has_unit() && !r.unit().empty()) text += (text.empty() ? "" : " ") + r.unit();
  return text;
}

bool InRange(double v, const Range& r) {
  if (r.has_min() && (r.min_exclusive() ? !(v > r.min()) : !(v >= r.min()))) return false;
  if (r.has_max() && (r.max_exclusive() ? !(v < r.max()) : !(v <= r.max()))) return false;
  return true;
}

// What a field expects, for "missing" messages: its type, range and unit.
std::string Expectation(const pb::FieldDescriptor* f) {
  std::string text = f->type_name();
  if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) text = "section " + f->message_type()->name();
  if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_ENUM) text = "one of the values of " + f->enum_type()->name();
  const pb::FieldOptions& options = f->options();
  if (options.HasExtension(range)) {
    const std::string r = RangeText(options.GetExtension(range));
    if (!r.empty()) text += " in " + r;
  }
  return text;
}

std::string EnumChoices(const pb::EnumDescriptor* e) {
  std::string text;
  for (int i = 0; i < e->value_count(); ++i) {
    if (e->value(i)->number() == 0) continue;
    text += (text.empty() ? "" : ", ") + e->value(i)->name();
  }
  return text;
}

void ValidateMessageAt(const pb::Message& message, const std::string& prefix, IssueList& issues);

// Checks one value of field f (index >= 0 for an element of a repeated field).
void CheckValue(const pb::Message& m, const pb::FieldDescriptor* f, int index, const std::string& path,
                IssueList& issues) {
  const pb::Reflection* refl = m.GetReflection();
  const bool rep = index >= 0;
  const pb::FieldOptions& options = f->options();
  const bool has_range = options.HasExtension(range);
  const Range& r = options.GetExtension(range);
  auto check_number = [&](double v, const std::string& shown) {
    if (!std::isfinite(v)) {
      issues.Add(path, "= " + shown + ": not finite (expected " + Expectation(f) + ")");
    } else if (has_range && !InRange(v, r)) {
      issues.Add(path, "= " + shown + ": out of range " + RangeText(r));
    }
  };
  using CT = pb::FieldDescriptor::CppType;
  switch (f->cpp_type()) {
    case CT::CPPTYPE_MESSAGE:
      ValidateMessageAt(rep ? refl->GetRepeatedMessage(m, f, index) : refl->GetMessage(m, f), path, issues);
      break;
    case CT::CPPTYPE_DOUBLE: {
      const double v = rep ? refl->GetRepeatedDouble(m, f, index) : refl->GetDouble(m, f);
      check_number(v, FormatNumber(v));
      break;
    }
    case CT::CPPTYPE_FLOAT: {
      const double v = rep ? refl->GetRepeatedFloat(m, f, index) : refl->GetFloat(m, f);
      check_number(v, FormatNumber(v));
      break;
    }
    case CT::CPPTYPE_INT32: {
      const auto v = rep ? refl->GetRepeatedInt32(m, f, index) : refl->GetInt32(m, f);
      check_number(static_cast<double>(v), std::to_string(v));
      break;
    }
    case CT::CPPTYPE_INT64: {
      const auto v = rep ? refl->GetRepeatedInt64(m, f, index) : refl->GetInt64(m, f);
      check_number(static_cast<double>(v), std::to_string(v));
      break;
    }
    case CT::CPPTYPE_UINT32: {
      const auto v = rep ? refl->GetRepeatedUInt32(m, f, index) : refl->GetUInt32(m, f);
      check_number(static_cast<double>(v), std::to_string(v));
      break;
    }
    case CT::CPPTYPE_UINT64: {
      const auto v = rep ? refl->GetRepeatedUInt64(m, f, index) : refl->GetUInt64(m, f);
      check_number(static_cast<double>(v), std::to_string(v));
      break;
    }
    case CT::CPPTYPE_ENUM: {
      const pb::EnumValueDescriptor* v = rep ? refl->GetRepeatedEnum(m, f, index) : refl->GetEnum(m, f);
      if (v->number() == 0) {
        issues.Add(path, "= " + v->name() + ": not a valid choice (expected one of " + EnumChoices(f->enum_type()) + ")");
      }
      break;
    }
    case CT::CPPTYPE_STRING: {
      const std::string v = rep ? refl->GetRepeatedString(m, f, index) : refl->GetString(m, f);
      if (v.empty() && !options.GetExtension(may_omit)) issues.Add(path, "= \"\": must not be empty");
      break;
    }
    case CT::CPPTYPE_BOOL:
      break;
  }
}

void ValidateMessageAt(const pb::Message& m, const std::string& prefix, IssueList& issues) {
  const pb::Descriptor* d = m.GetDescriptor();
  const pb::Reflection* refl = m.GetReflection();
  for (int i = 0; i < d->oneof_decl_count(); ++i) {
    const pb::OneofDescriptor* oneof = d->oneof_decl(i);
    if (refl->HasOneof(m, oneof)) continue;
    std::string names;
    for (int k = 0; k < oneof->field_count(); ++k) names += (k ? ", " : "") + oneof->field(k)->name();
    issues.Add(JoinPath(prefix, oneof->name()), "missing (required: set one of " + names + ")");
  }
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    const std::string path = JoinPath(prefix, f->name());
    const pb::FieldOptions& options = f->options();
    if (f->is_repeated()) {
      const int n = refl->FieldSize(m, f);
      if (options.HasExtension(count)) {
        const Count& c = options.GetExtension(count);
        const bool low = c.has_min() && n < static_cast<int>(c.min());
        const bool high = c.has_max() && n > static_cast<int>(c.max());
        if (low || high) {
          std::string expected;
          if (c.has_min() && c.has_max() && c.min() == c.max()) {
            expected = "exactly " + std::to_string(c.min());
          } else {
            expected = "between " + std::to_string(c.has_min() ? c.min() : 0) + " and " +
                       (c.has_max() ? std::to_string(c.max()) : std::string("any number of"));
          }
          issues.Add(path, "has " + std::to_string(n) + " elements, expected " + expected);
        }
      }
      for (int k = 0; k < n; ++k) CheckValue(m, f, k, Indexed(path, k), issues);
    } else if (!refl->HasField(m, f)) {
      if (f->real_containing_oneof() == nullptr && !options.GetExtension(may_omit)) {
        issues.Add(path, "missing (required: " + Expectation(f) + ")");
      }
    } else {
      CheckValue(m, f, -1, path, issues);
    }
  }
}

// ----- locations ------------------------------------------------------------------------------------------

struct Location {
  int line = -1;  // 0-based, -1 unknown
  int column = -1;
};

// Line of the deepest part of path ("a.b[2].c") that the parsed file contains.
Location Locate(const pb::Descriptor* root, const pb::TextFormat::ParseInfoTree* tree, const std::string& path) {
  Location best;
  const pb::Descriptor* d = root;
  std::stringstream segments(path);
  std::string segment;
  while (tree != nullptr && d != nullptr && std::getline(segments, segment, '.')) {
    int index = -1;
    const auto bracket = segment.find('[');
    if (bracket != std::string::npos) {
      index = std::atoi(segment.c_str() + bracket + 1);
      segment.resize(bracket);
    }
    const pb::FieldDescriptor* f = d->FindFieldByName(segment);
    if (f == nullptr) break;
    if (f->is_repeated() && index < 0) index = 0;
    if (!f->is_repeated()) index = -1;
    auto loc = tree->GetLocation(f, index);
    if (loc.line < 0 && index > 0) {
      // Elements of a "[a, b, c]" list share one recorded location: use the field's own line.
      loc = tree->GetLocation(f, 0);
      if (loc.line >= 0) best = {loc.line, loc.column};
      break;
    }
    if (loc.line < 0) break;
    best = {loc.line, loc.column};
    if (f->cpp_type() != pb::FieldDescriptor::CPPTYPE_MESSAGE) break;
    tree = tree->GetTreeForNested(f, index);
    d = f->message_type();
  }
  return best;
}

struct ErrorSite {
  std::string path;  // full field path of the offending field
  int line;          // 0-based position of the offending token
  int column;
};

// Reconstructs the field path at a parse error (0-based line / column) by re-tokenising the text up to the
// error and following the schema: the parser itself reports only the innermost name. Some errors (an unknown
// enum value) are reported at the token after the offending value; those are moved back onto the value.
ErrorSite FindErrorSite(const std::string& text, const pb::Descriptor* root, int error_line, int error_column,
                        const std::string& message) {
  struct Frame {
    const pb::Descriptor* descriptor;
    std::string path;
    bool in_list;  // this message is an element of a "[ {...}, {...} ]" list
    std::map<std::string, int> counts;
  };
  struct Silent : pb::io::ErrorCollector {
    void AddError(int, pb::io::ColumnNumber, const std::string&) override {}
  } silent;
  pb::io::ArrayInputStream input(text.data(), static_cast<int>(text.size()));
  pb::io::Tokenizer tokenizer(&input, &silent);
  tokenizer.set_comment_style(pb::io::Tokenizer::SH_COMMENT_STYLE);

  enum class State { kName, kAfterName, kValue, kList };
  State state = State::kName;
  std::vector<Frame> stack{{root, "", false, {}}};
  std::string last_path;                        // path of the field being parsed
  const pb::FieldDescriptor* last_field = nullptr;
  std::string list_base;                        // in a list: the field path without index
  int list_index = 0;

  auto push = [&](const std::string& path, bool in_list) {
    const pb::Descriptor* d =
        last_field != nullptr && last_field->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE
            ? last_field->message_type()
            : nullptr;
    stack.push_back({d, path, in_list, {}});
  };

  ErrorSite site{"", error_line, error_column};
  int previous_line = error_line, previous_column = error_column;
  while (tokenizer.Next()) {
    const pb::io::Tokenizer::Token& t = tokenizer.current();
    if (t.line > error_line || (t.line == error_line && t.column > error_column)) break;
    const std::string& s = t.text;
    if (t.line == error_line && t.column == error_column && state == State::kName &&
        message.find("no field named \"" + s + "\"") == std::string::npos) {
      // The parser had finished the previous field when it complained: the error is about its value.
      site.line = previous_line;
      site.column = previous_column;
      break;
    }
    previous_line = t.line;
    previous_column = t.column;
    switch (state) {
      case State::kName:
        if (t.type == pb::io::Tokenizer::TYPE_IDENTIFIER) {
          Frame& frame = stack.back();
          last_field = frame.descriptor != nullptr ? frame.descriptor->FindFieldByName(s) : nullptr;
          const int index = frame.counts[s]++;
          last_path = JoinPath(frame.path, last_field != nullptr && last_field->is_repeated() ? Indexed(s, index) : s);
          list_base = JoinPath(frame.path, s);
          list_index = index;
          state = State::kAfterName;
        } else if ((s == "}" || s == ">") && stack.size() > 1) {
          const bool was_in_list = stack.back().in_list;
          last_path = stack.back().path;
          stack.pop_back();
          if (was_in_list) state = State::kList;
        }
        break;
      case State::kAfterName:
        if (s == ":") {
          state = State::kValue;
        } else if (s == "{" || s == "<") {
          push(last_path, false);
          state = State::kName;
        } else {
          state = State::kName;
        }
        break;
      case State::kValue:
        if (s == "{" || s == "<") {
          push(last_path, false);
          state = State::kName;
        } else if (s == "[") {
          state = State::kList;
        } else if (s != "-") {
          state = State::kName;
        }
        break;
      case State::kList:
        if (s == "]") {
          state = State::kName;
        } else if (s == ",") {
          ++list_index;
        } else if (s == "{" || s == "<") {
          last_path = Indexed(list_base, list_index);
          push(last_path, true);
          state = State::kName;
        } else if (s != "-") {
          last_path = Indexed(list_base, list_index);
        }
        break;
    }
  }
  site.path = last_path;
  return site;
}

class Collector : public pb::io::ErrorCollector {
 public:
  struct Error {
    int line;
    int column;
    std::string message;
  };
  void AddError(int line, pb::io::ColumnNumber column, const std::string& message) override {
    errors.push_back({line, column, message});
  }
  void AddWarning(int, pb::io::ColumnNumber, const std::string&) override {}
  std::vector<Error> errors;
};

std::string BuildWhat(const std::string& file, const std::vector<Issue>& issues) {
  std::string what;
  for (const Issue& issue : issues) what += (what.empty() ? "" : "\n") + FormatIssue(file, issue);
  if (what.empty()) what = file + ": invalid config";
  return what;
}

}  // namespace

std::string FormatNumber(double value) {
  if (!std::isfinite(value)) return std::isnan(value) ? "nan" : (value > 0 ? "inf" : "-inf");
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);  // shortest round-trip form
  return std::string(buffer, result.ptr);
}

std::string FormatIssue(const std::string& file, const Issue& issue) {
  std::string out = file;
  if (issue.line > 0) {
    out += ":" + std::to_string(issue.line);
    if (issue.column > 0) out += ":" + std::to_string(issue.column);
  }
  out += ": ";
  if (issue.field_path.empty()) return out + issue.message;
  out += issue.field_path;
  out += (!issue.message.empty() && issue.message[0] == '=') ? " " : ": ";
  return out + issue.message;
}

ConfigError::ConfigError(std::string file, std::vector<Issue> issues)
    : std::runtime_error(BuildWhat(file, issues)), file_(std::move(file)), issues_(std::move(issues)) {}

void IssueList::Add(std::string field_path, std::string message) {
  issues_.push_back({0, 0, std::move(field_path), std::move(message)});
}

void ValidateAgainstSchema(const google::protobuf::Message& message, IssueList& issues) {
  ValidateMessageAt(message, "", issues);
}

void ParseTextProto(const std::string& text, const std::string& file_name, google::protobuf::Message* message,
                    const CrossCheck& cross_check) {
  message->Clear();
  pb::TextFormat::Parser parser;
  Collector collector;
  pb::TextFormat::ParseInfoTree tree;
  parser.RecordErrorsTo(&collector);
  parser.WriteLocationsTo(&tree);
  const bool parsed = parser.ParseFromString(text, message);
  if (!parsed || !collector.errors.empty()) {
    std::vector<Issue> issues;
    for (const auto& e : collector.errors) {
      const ErrorSite site = FindErrorSite(text, message->GetDescriptor(), e.line, e.column, e.message);
      issues.push_back({site.line + 1, site.column + 1, site.path, e.message});
    }
    if (issues.empty()) issues.push_back({0, 0, "", "text format parse error"});
    throw ConfigError(file_name, std::move(issues));
  }

  IssueList issues;
  ValidateAgainstSchema(*message, issues);
  if (issues.Empty() && cross_check) cross_check(*message, issues);
  if (issues.Empty()) return;
  for (Issue& issue : issues.MutableIssues()) {
    if (issue.line > 0) continue;
    const Location loc = Locate(message->GetDescriptor(), &tree, issue.field_path);
    issue.line = loc.line + 1;
    issue.column = loc.column + 1;
  }
  throw ConfigError(file_name, issues.Issues());
}

void LoadTextProto(const std::string& path, google::protobuf::Message* message, const CrossCheck& cross_check) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    const int err = errno;
    throw ConfigError(path, {{0, 0, "", std::string("cannot open the config file: ") + std::strerror(err) +
                                            " (expected a text-format " + message->GetDescriptor()->full_name() +
                                            "; relative paths are from the working directory)"}});
  }
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw ConfigError(path, {{0, 0, "", "error while reading the config file"}});
  ParseTextProto(text.str(), path, message, cross_check);
}

std::string ToText(const google::protobuf::Message& message) {
  pb::TextFormat::Printer printer;
  printer.SetUseShortRepeatedPrimitives(true);
  std::string out;
  printer.PrintToString(message, &out);
  return out;
}

}  // namespace hfv::config
