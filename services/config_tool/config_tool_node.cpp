#include "config_tool_node.hpp"

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "config/config.hpp"
#include "model/model.hpp"
#include "config/system_config.hpp"

namespace hfv::config_tool {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

class Collector : public google::protobuf::io::ErrorCollector {
 public:
  explicit Collector(std::string file) : file_(std::move(file)) {}
  void AddError(int line, int column, const std::string& message) override {
    errors += file_ + ":" + std::to_string(line + 1) + ":" + std::to_string(column + 1) + ": " + message + "\n";
  }
  std::string errors;

 private:
  std::string file_;
};

/// Overlay semantics: set fields of `over` replace those of `base`; messages recurse; repeated fields replace.
void Overlay(const Message& over, Message* base) {
  const Reflection* ro = over.GetReflection();
  const Reflection* rb = base->GetReflection();
  std::vector<const FieldDescriptor*> fields;
  ro->ListFields(over, &fields);
  for (const FieldDescriptor* f : fields) {
    if (f->is_repeated()) {
      rb->ClearField(base, f);
      for (int i = 0; i < ro->FieldSize(over, f); ++i) {
        switch (f->cpp_type()) {
          case FieldDescriptor::CPPTYPE_MESSAGE: rb->AddMessage(base, f)->CopyFrom(ro->GetRepeatedMessage(over, f, i)); break;
          case FieldDescriptor::CPPTYPE_DOUBLE: rb->AddDouble(base, f, ro->GetRepeatedDouble(over, f, i)); break;
          case FieldDescriptor::CPPTYPE_FLOAT: rb->AddFloat(base, f, ro->GetRepeatedFloat(over, f, i)); break;
          case FieldDescriptor::CPPTYPE_INT32: rb->AddInt32(base, f, ro->GetRepeatedInt32(over, f, i)); break;
          case FieldDescriptor::CPPTYPE_INT64: rb->AddInt64(base, f, ro->GetRepeatedInt64(over, f, i)); break;
          case FieldDescriptor::CPPTYPE_UINT32: rb->AddUInt32(base, f, ro->GetRepeatedUInt32(over, f, i)); break;
          case FieldDescriptor::CPPTYPE_UINT64: rb->AddUInt64(base, f, ro->GetRepeatedUInt64(over, f, i)); break;
          case FieldDescriptor::CPPTYPE_BOOL: rb->AddBool(base, f, ro->GetRepeatedBool(over, f, i)); break;
          case FieldDescriptor::CPPTYPE_ENUM: rb->AddEnum(base, f, ro->GetRepeatedEnum(over, f, i)); break;
          case FieldDescriptor::CPPTYPE_STRING: rb->AddString(base, f, ro->GetRepeatedString(over, f, i)); break;
        }
      }
      continue;
    }
    switch (f->cpp_type()) {
      case FieldDescriptor::CPPTYPE_MESSAGE:
        if (f->containing_oneof() != nullptr) {
          rb->MutableMessage(base, f)->CopyFrom(ro->GetMessage(over, f));
        } else {
          Overlay(ro->GetMessage(over, f), rb->MutableMessage(base, f));
        }
        break;
      case FieldDescriptor::CPPTYPE_DOUBLE: rb->SetDouble(base, f, ro->GetDouble(over, f)); break;
      case FieldDescriptor::CPPTYPE_FLOAT: rb->SetFloat(base, f, ro->GetFloat(over, f)); break;
      case FieldDescriptor::CPPTYPE_INT32: rb->SetInt32(base, f, ro->GetInt32(over, f)); break;
      case FieldDescriptor::CPPTYPE_INT64: rb->SetInt64(base, f, ro->GetInt64(over, f)); break;
      case FieldDescriptor::CPPTYPE_UINT32: rb->SetUInt32(base, f, ro->GetUInt32(over, f)); break;
      case FieldDescriptor::CPPTYPE_UINT64: rb->SetUInt64(base, f, ro->GetUInt64(over, f)); break;
      case FieldDescriptor::CPPTYPE_BOOL: rb->SetBool(base, f, ro->GetBool(over, f)); break;
      case FieldDescriptor::CPPTYPE_ENUM: rb->SetEnum(base, f, ro->GetEnum(over, f)); break;
      case FieldDescriptor::CPPTYPE_STRING: rb->SetString(base, f, ro->GetString(over, f)); break;
    }
  }
}

bool ReadFile(const std::string& path, std::string* out) {
  std::ifstream f(path);
  if (!f) return false;
  std::stringstream ss;
  ss << f.rdbuf();
  *out = ss.str();
  return true;
}

int Usage() {
  std::cerr << "usage: hfv-config check FILE\n"
               "       hfv-config get FILE FIELD\n"
               "       hfv-config merge --base FILE [--overlay FILE]... --out FILE\n";
  return 2;
}

// One singular scalar field's value as text ("true" / "false", numbers, enum names, strings).
std::string ScalarText(const Message& m, const FieldDescriptor* f) {
  const Reflection* r = m.GetReflection();
  switch (f->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE: {
      std::ostringstream os;
      os.precision(17);
      os << r->GetDouble(m, f);
      return os.str();
    }
    case FieldDescriptor::CPPTYPE_FLOAT: return std::to_string(r->GetFloat(m, f));
    case FieldDescriptor::CPPTYPE_INT32: return std::to_string(r->GetInt32(m, f));
    case FieldDescriptor::CPPTYPE_INT64: return std::to_string(r->GetInt64(m, f));
    case FieldDescriptor::CPPTYPE_UINT32: return std::to_string(r->GetUInt32(m, f));
    case FieldDescriptor::CPPTYPE_UINT64: return std::to_string(r->GetUInt64(m, f));
    case FieldDescriptor::CPPTYPE_BOOL: return r->GetBool(m, f) ? "true" : "false";
    case FieldDescriptor::CPPTYPE_ENUM: return r->GetEnum(m, f)->name();
    case FieldDescriptor::CPPTYPE_STRING: return r->GetString(m, f);
    case FieldDescriptor::CPPTYPE_MESSAGE: break;
  }
  return "";
}

// `path` ("ecm_view.enabled"): singular fields joined by dots, the last a scalar. An unset field reads as its
// default (an absent message's fields too), as the services read it. Returns false with `error` set otherwise.
bool GetField(const Message& root, const std::string& path, std::string* value, std::string* error) {
  const Message* m = &root;
  size_t begin = 0;
  for (;;) {
    const size_t dot = path.find('.', begin);
    const std::string name = path.substr(begin, dot == std::string::npos ? std::string::npos : dot - begin);
    const FieldDescriptor* f = m->GetDescriptor()->FindFieldByName(name);
    if (f == nullptr || f->is_repeated()) {
      *error = "'" + path + "': " + m->GetDescriptor()->full_name() + " has no singular field '" + name + "'";
      return false;
    }
    const bool last = dot == std::string::npos;
    if (last != (f->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE)) {
      *error = "'" + path + "': '" + name + (last ? "' is a message, expected a scalar" : "' is not a message");
      return false;
    }
    if (last) {
      *value = ScalarText(*m, f);
      return true;
    }
    m = &m->GetReflection()->GetMessage(*m, f);
    begin = dot + 1;
  }
}

}  // namespace

int Main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    std::cout << "hfv-config: builds and checks hfv system configs (hfv.config.System, text format)\n\n"
                 "  hfv-config check FILE\n"
                 "  hfv-config get FILE FIELD   (e.g. ecm_view.enabled: prints its value; unset reads as the default)\n"
                 "  hfv-config merge --base FILE [--overlay FILE]... --out FILE\n\n"
                 "An overlay (scenario) is a partial config: its fields replace the base's; sub-messages merge\n"
                 "field by field, a repeated field replaces the whole list. The result is validated.\n";
    return args.empty() ? 2 : 0;
  }
  try {
    if (args[0] == "check") {
      if (args.size() != 2) return Usage();
      hfv::model::LoadScene(args[1]);
      for (const std::string& w : hfv::config::SystemWarnings(hfv::config::LoadSystemConfig(args[1]))) {
        std::cerr << args[1] << ": warning: " << w << "\n";
      }
      std::cout << args[1] << ": ok\n";
      return 0;
    }
    if (args[0] == "get") {
      if (args.size() != 3) return Usage();
      const hfv::config::System system = hfv::config::LoadSystemConfig(args[1]);
      std::string value, error;
      if (!GetField(system, args[2], &value, &error)) {
        std::cerr << "hfv-config: " << error << "\n";
        return 2;
      }
      std::cout << value << "\n";
      return 0;
    }
    if (args[0] != "merge") return Usage();
    std::string base, out;
    std::vector<std::string> overlays;
    for (size_t i = 1; i + 1 < args.size() + 1; ++i) {
      if (i + 1 >= args.size()) return Usage();
      if (args[i] == "--base") base = args[++i];
      else if (args[i] == "--overlay") overlays.push_back(args[++i]);
      else if (args[i] == "--out") out = args[++i];
      else return Usage();
    }
    if (base.empty() || out.empty()) return Usage();
    hfv::config::System merged = hfv::config::LoadSystemConfig(base);
    std::string header = "# Generated by hfv-config merge from " + base;
    for (const std::string& o : overlays) {
      std::string text;
      if (!ReadFile(o, &text)) {
        std::cerr << "hfv-config: cannot read overlay " << o << "\n";
        return 1;
      }
      hfv::config::System overlay;
      google::protobuf::TextFormat::Parser parser;
      Collector collector(o);
      parser.RecordErrorsTo(&collector);
      if (!parser.ParseFromString(text, &overlay)) {
        std::cerr << "hfv-config: bad overlay:\n" << collector.errors;
        return 1;
      }
      Overlay(overlay, &merged);
      header += " + " + o;
    }
    const std::string text = header + "\n" + hfv::config::ToText(merged);
    std::ofstream(out) << text;
    // Validate what was written, so that errors name a file and line the user can open.
    hfv::model::LoadScene(out);
    std::cout << out << "\n";
    return 0;
  } catch (const hfv::config::ConfigError& e) {
    std::cerr << "hfv-config: bad config:\n" << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "hfv-config: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace hfv::config_tool
