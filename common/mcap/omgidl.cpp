#include "mcap/omgidl.hpp"

#include <algorithm>
#include <cctype>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <functional>
#include <set>

namespace hfv::mcap {

namespace {

struct Token {
  std::string text;
  size_t begin = 0, end = 0;  // byte offsets in the source
  int line = 0;
};

std::vector<Token> Tokenize(const std::string& s) {
  std::vector<Token> out;
  int line = 1;
  size_t i = 0;
  while (i < s.size()) {
    const char c = s[i];
    if (c == '\n') {
      ++line;
      ++i;
    } else if (std::isspace(static_cast<unsigned char>(c))) {
      ++i;
    } else if (c == '/' && i + 1 < s.size() && s[i + 1] == '/') {
      while (i < s.size() && s[i] != '\n') ++i;
    } else if (c == '/' && i + 1 < s.size() && s[i + 1] == '*') {
      const size_t close = s.find("*/", i + 2);
      if (close == std::string::npos) throw IdlError("IDL line " + std::to_string(line) + ": unterminated comment");
      line += static_cast<int>(std::count(s.begin() + static_cast<long>(i), s.begin() + static_cast<long>(close), '\n'));
      i = close + 2;
    } else if (std::isalnum(static_cast<unsigned char>(c)) || c == '_') {
      const size_t b = i;
      while (i < s.size() && (std::isalnum(static_cast<unsigned char>(s[i])) || s[i] == '_' || s[i] == '.')) ++i;
      out.push_back({s.substr(b, i - b), b, i, line});
    } else if (c == ':' && i + 1 < s.size() && s[i + 1] == ':') {
      out.push_back({"::", i, i + 2, line});
      i += 2;
    } else if (std::strchr("{};[]=,<>()-@", c) != nullptr) {
      out.push_back({std::string(1, c), i, i + 1, line});
      ++i;
    } else {
      throw IdlError("IDL line " + std::to_string(line) + ": unexpected character '" + std::string(1, c) + "'");
    }
  }
  return out;
}

IdlPrimitive PrimitiveOf(const std::string& t) {
  static const std::map<std::string, IdlPrimitive> kMap = {
      {"boolean", IdlPrimitive::kBool},        {"octet", IdlPrimitive::kOctet},
      {"uint8", IdlPrimitive::kOctet},         {"char", IdlPrimitive::kChar},
      {"short", IdlPrimitive::kInt16},         {"int16", IdlPrimitive::kInt16},
      {"unsigned short", IdlPrimitive::kUint16}, {"uint16", IdlPrimitive::kUint16},
      {"long", IdlPrimitive::kInt32},          {"int32", IdlPrimitive::kInt32},
      {"unsigned long", IdlPrimitive::kUint32}, {"uint32", IdlPrimitive::kUint32},
      {"long long", IdlPrimitive::kInt64},     {"int64", IdlPrimitive::kInt64},
      {"unsigned long long", IdlPrimitive::kUint64}, {"uint64", IdlPrimitive::kUint64},
      {"float", IdlPrimitive::kFloat},         {"double", IdlPrimitive::kDouble},
  };
  auto it = kMap.find(t);
  return it == kMap.end() ? IdlPrimitive::kNone : it->second;
}

size_t SizeOf(IdlPrimitive p) {
  switch (p) {
    case IdlPrimitive::kBool:
    case IdlPrimitive::kOctet:
    case IdlPrimitive::kChar: return 1;
    case IdlPrimitive::kInt16:
    case IdlPrimitive::kUint16: return 2;
    case IdlPrimitive::kInt32:
    case IdlPrimitive::kUint32:
    case IdlPrimitive::kFloat: return 4;
    case IdlPrimitive::kInt64:
    case IdlPrimitive::kUint64:
    case IdlPrimitive::kDouble: return 8;
    case IdlPrimitive::kNone: return 0;
  }
  return 0;
}

std::string Join(const std::vector<std::string>& parts, const std::string& sep) {
  std::string s;
  for (size_t i = 0; i < parts.size(); ++i) s += (i ? sep : "") + parts[i];
  return s;
}

class Parser {
 public:
  Parser(const std::string& text, std::vector<IdlStruct>& structs, std::vector<IdlConst>& consts)
      : text_(text), tokens_(Tokenize(text)), structs_(structs), consts_(consts) {}

  void Run() {
    while (pos_ < tokens_.size()) Definition();
    if (!path_.empty()) Fail("module '" + path_.back() + "' is not closed");
  }

 private:
  [[noreturn]] void Fail(const std::string& what) const {
    const int line = pos_ < tokens_.size() ? tokens_[pos_].line : (tokens_.empty() ? 1 : tokens_.back().line);
    throw IdlError("IDL line " + std::to_string(line) + ": " + what);
  }
  const Token& Peek() const {
    if (pos_ >= tokens_.size()) Fail("unexpected end of the IDL text");
    return tokens_[pos_];
  }
  const Token& Next() {
    const Token& t = Peek();
    ++pos_;
    return t;
  }
  void Expect(const std::string& s) {
    if (Peek().text != s) Fail("expected '" + s + "', found '" + Peek().text + "'");
    ++pos_;
  }
  std::string Identifier() {
    const Token& t = Next();
    if (t.text.empty() || !(std::isalpha(static_cast<unsigned char>(t.text[0])) || t.text[0] == '_')) {
      --pos_;
      Fail("expected a name, found '" + t.text + "'");
    }
    return t.text;
  }
  std::string Qualified(const std::string& name) const { return Join(path_, "::") + (path_.empty() ? "" : "::") + name; }

  /// The definition's text: from the comment lines right above its first token to the end of the line of its
  /// last token (a trailing comment included).
  std::string Source(size_t first_token, size_t last_token) const {
    size_t b = text_.rfind('\n', tokens_[first_token].begin);
    b = b == std::string::npos ? 0 : b + 1;
    for (;;) {
      if (b == 0) break;
      const size_t prev_end = b - 1;  // the '\n' ending the previous line
      size_t prev_begin = text_.rfind('\n', prev_end == 0 ? 0 : prev_end - 1);
      prev_begin = (prev_begin == std::string::npos || prev_end == 0) ? 0 : prev_begin + 1;
      std::string line = text_.substr(prev_begin, prev_end - prev_begin);
      const size_t nb = line.find_first_not_of(" \t");
      if (nb == std::string::npos || line.compare(nb, 2, "//") != 0) break;
      b = prev_begin;
    }
    size_t e = text_.find('\n', tokens_[last_token].end);
    if (e == std::string::npos) e = text_.size();
    return text_.substr(b, e - b);
  }

  void Definition() {
    const std::string& kw = Peek().text;
    if (kw == "module") {
      Next();
      path_.push_back(Identifier());
      Expect("{");
      while (Peek().text != "}") Definition();
      Expect("}");
      Expect(";");
      path_.pop_back();
    } else if (kw == "const") {
      Const();
    } else if (kw == "struct") {
      Struct();
    } else if (kw == ";") {
      Next();
    } else {
      Fail("unsupported definition '" + kw + "' (hfv's IDL uses modules, consts and structs only)");
    }
  }

  void Const() {
    const size_t first = pos_;
    Next();  // const
    std::vector<std::string> words;
    while (Peek().text != "=") words.push_back(Next().text);
    if (words.size() < 2) Fail("a const needs a type and a name");
    IdlConst c;
    c.name = Qualified(words.back());
    c.module_path = path_;
    Expect("=");
    std::string value;
    while (Peek().text != ";") value += Next().text;
    const size_t last = pos_;
    Expect(";");
    char* end = nullptr;
    const long long v = std::strtoll(value.c_str(), &end, 0);
    if (end != value.c_str() && *end == '\0') c.value = v;
    c.source = Source(first, last);
    const_values_[c.name] = c.value;
    consts_.push_back(std::move(c));
  }

  uint32_t ArraySize() {
    const std::string t = Next().text;
    char* end = nullptr;
    const unsigned long long v = std::strtoull(t.c_str(), &end, 0);
    if (end != t.c_str() && *end == '\0') return static_cast<uint32_t>(v);
    for (size_t depth = path_.size() + 1; depth-- > 0;) {
      std::vector<std::string> scope(path_.begin(), path_.begin() + static_cast<long>(depth));
      auto it = const_values_.find(Join(scope, "::") + (scope.empty() ? "" : "::") + t);
      if (it != const_values_.end()) return static_cast<uint32_t>(it->second);
    }
    --pos_;
    Fail("array size '" + t + "' is neither a number nor a known constant");
  }

  std::string ResolveStruct(const std::string& name) const {
    for (size_t depth = path_.size() + 1; depth-- > 0;) {
      std::vector<std::string> scope(path_.begin(), path_.begin() + static_cast<long>(depth));
      const std::string q = Join(scope, "::") + (scope.empty() ? "" : "::") + name;
      if (known_structs_.count(q) != 0) return q;
    }
    if (known_structs_.count(name) != 0) return name;
    return "";
  }

  void Struct() {
    const size_t first = pos_;
    Next();  // struct
    IdlStruct s;
    s.name = Qualified(Identifier());
    s.module_path = path_;
    Expect("{");
    while (Peek().text != "}") {
      // type words (with :: for scoped names) then one or more declarators
      std::string type;
      std::vector<std::string> words;
      while (true) {
        words.push_back(Next().text);
        if (Peek().text == "::") {
          Next();
          words.back() += "::" + Next().text;
          continue;
        }
        // The next token after the type is the member name, followed by ';', ',' or '['.
        if (pos_ + 1 < tokens_.size() && (tokens_[pos_ + 1].text == ";" || tokens_[pos_ + 1].text == "," ||
                                          tokens_[pos_ + 1].text == "[")) {
          break;
        }
      }
      type = Join(words, " ");
      if (type == "string" || type.rfind("sequence", 0) == 0 || type == "wstring") {
        Fail("member type '" + type + "' is not fixed-size (unsupported)");
      }
      for (;;) {
        IdlMember m;
        m.type = type;
        m.name = Identifier();
        m.primitive = PrimitiveOf(type);
        if (m.primitive == IdlPrimitive::kNone) {
          m.struct_type = ResolveStruct(type);
          if (m.struct_type.empty()) Fail("unknown member type '" + type + "' (structs must be defined before use)");
        }
        if (Peek().text == "[") {
          Next();
          m.array_size = ArraySize();
          Expect("]");
          if (Peek().text == "[") Fail("multi-dimensional arrays are not supported");
        }
        s.members.push_back(m);
        if (Peek().text == ",") {
          Next();
          continue;
        }
        Expect(";");
        break;
      }
    }
    Expect("}");
    const size_t last = pos_;
    Expect(";");
    s.source = Source(first, last);
    known_structs_.insert(s.name);
    structs_.push_back(std::move(s));
  }

  const std::string& text_;
  std::vector<Token> tokens_;
  size_t pos_ = 0;
  std::vector<std::string> path_;
  std::vector<IdlStruct>& structs_;
  std::vector<IdlConst>& consts_;
  std::map<std::string, int64_t> const_values_;
  std::set<std::string> known_structs_;
};

void EmitInModules(std::string& out, std::vector<std::string>& open, const std::vector<std::string>& path,
                   const std::string& source) {
  if (open != path) {
    for (size_t i = open.size(); i-- > 0;) out += "};  // module " + open[i] + "\n";
    for (const auto& m : path) out += "module " + m + " {\n";
    open = path;
  }
  out += source + "\n";
}

}  // namespace

IdlModel::IdlModel(const std::string& text) { Parser(text, structs_, consts_).Run(); }

const IdlStruct* IdlModel::FindStruct(const std::string& qualified_name) const {
  for (const auto& s : structs_) {
    if (s.name == qualified_name) return &s;
  }
  return nullptr;
}

std::string IdlModel::SchemaFor(const std::string& qualified_name) const {
  const IdlStruct* top = FindStruct(qualified_name);
  if (top == nullptr) throw IdlError("IDL: no struct named '" + qualified_name + "'");
  std::vector<const IdlStruct*> order;
  std::set<std::string> seen;
  std::function<void(const IdlStruct&)> visit = [&](const IdlStruct& s) {
    if (!seen.insert(s.name).second) return;
    for (const auto& m : s.members) {
      if (m.primitive == IdlPrimitive::kNone) visit(*FindStruct(m.struct_type));
    }
    order.push_back(&s);
  };
  visit(*top);
  std::string out;
  std::vector<std::string> open;
  for (const auto& c : consts_) EmitInModules(out, open, c.module_path, c.source);
  for (const IdlStruct* s : order) EmitInModules(out, open, s->module_path, s->source);
  for (size_t i = open.size(); i-- > 0;) out += "};  // module " + open[i] + "\n";
  return out;
}

// ----- CDR -----

namespace {

class CdrDecoder {
 public:
  CdrDecoder(const IdlModel& model, const uint8_t* data, size_t size, uint32_t octet_limit)
      : model_(model), data_(data), size_(size), octet_limit_(octet_limit) {
    if (size < 4) throw IdlError("CDR payload of " + std::to_string(size) + " bytes has no encapsulation header");
    if (data[0] != 0 || (data[1] != 0 && data[1] != 1)) {
      char buf[64];
      std::snprintf(buf, sizeof buf, "encapsulation 0x%02x%02x is not plain CDR (0x0000 or 0x0001)", data[0], data[1]);
      throw IdlError(buf);
    }
    little_ = data[1] == 1;
  }

  void Struct(const IdlStruct& s, const std::string& prefix, std::vector<CdrField>& out) {
    for (const auto& m : s.members) {
      const std::string path = prefix + m.name;
      if (m.primitive == IdlPrimitive::kNone) {
        const IdlStruct& sub = *model_.FindStruct(m.struct_type);
        if (m.array_size == 0) {
          Struct(sub, path + ".", out);
        } else {
          for (uint32_t i = 0; i < m.array_size; ++i) Struct(sub, path + "[" + std::to_string(i) + "].", out);
        }
      } else if (m.array_size == 0) {
        out.push_back(Primitive(m.primitive, path));
      } else if (m.primitive == IdlPrimitive::kChar) {
        const uint8_t* p = Take(m.array_size, 1, path);
        const size_t n = static_cast<size_t>(std::find(p, p + m.array_size, 0) - p);
        CdrField f;
        f.path = path;
        f.text = std::string(reinterpret_cast<const char*>(p), n);
        f.is_string = true;
        out.push_back(f);
      } else if (m.primitive == IdlPrimitive::kOctet && m.array_size > octet_limit_) {
        Take(m.array_size, 1, path);
        CdrField f;
        f.path = path;
        f.text = "<" + std::to_string(m.array_size) + " octets>";
        f.is_string = true;
        out.push_back(f);
      } else {
        for (uint32_t i = 0; i < m.array_size; ++i) {
          out.push_back(Primitive(m.primitive, path + "[" + std::to_string(i) + "]"));
        }
      }
    }
  }
  size_t Consumed() const { return 4 + pos_; }

 private:
  const uint8_t* Take(size_t n, size_t align, const std::string& path) {
    pos_ = (pos_ + align - 1) / align * align;
    if (4 + pos_ + n > size_) {
      throw IdlError("CDR payload of " + std::to_string(size_) + " bytes ends before field '" + path + "'");
    }
    const uint8_t* p = data_ + 4 + pos_;
    pos_ += n;
    return p;
  }
  uint64_t Unsigned(const uint8_t* p, size_t n) const {
    uint64_t v = 0;
    for (size_t i = 0; i < n; ++i) v |= static_cast<uint64_t>(p[little_ ? i : n - 1 - i]) << (8 * i);
    return v;
  }
  CdrField Primitive(IdlPrimitive t, const std::string& path) {
    const size_t n = SizeOf(t);
    const uint64_t raw = Unsigned(Take(n, n, path), n);
    CdrField f;
    f.path = path;
    char buf[48];
    switch (t) {
      case IdlPrimitive::kBool:
        f.number = raw != 0 ? 1.0 : 0.0;
        f.text = raw != 0 ? "true" : "false";
        return f;
      case IdlPrimitive::kChar:
        f.text = std::string(1, static_cast<char>(raw));
        f.is_string = true;
        return f;
      case IdlPrimitive::kOctet:
      case IdlPrimitive::kUint16:
      case IdlPrimitive::kUint32:
      case IdlPrimitive::kUint64:
        std::snprintf(buf, sizeof buf, "%" PRIu64, raw);
        f.number = static_cast<double>(raw);
        break;
      case IdlPrimitive::kInt16: {
        const int64_t v = static_cast<int16_t>(raw);
        std::snprintf(buf, sizeof buf, "%" PRId64, v);
        f.number = static_cast<double>(v);
        break;
      }
      case IdlPrimitive::kInt32: {
        const int64_t v = static_cast<int32_t>(raw);
        std::snprintf(buf, sizeof buf, "%" PRId64, v);
        f.number = static_cast<double>(v);
        break;
      }
      case IdlPrimitive::kInt64: {
        const int64_t v = static_cast<int64_t>(raw);
        std::snprintf(buf, sizeof buf, "%" PRId64, v);
        f.number = static_cast<double>(v);
        break;
      }
      case IdlPrimitive::kFloat: {
        float v;
        const uint32_t r32 = static_cast<uint32_t>(raw);
        std::memcpy(&v, &r32, 4);
        std::snprintf(buf, sizeof buf, "%.9g", static_cast<double>(v));
        f.number = v;
        break;
      }
      case IdlPrimitive::kDouble: {
        double v;
        std::memcpy(&v, &raw, 8);
        std::snprintf(buf, sizeof buf, "%.17g", v);
        f.number = v;
        break;
      }
      case IdlPrimitive::kNone: break;
    }
    f.text = buf;
    return f;
  }

  const IdlModel& model_;
  const uint8_t* data_;
  size_t size_;
  uint32_t octet_limit_;
  size_t pos_ = 0;
  bool little_ = true;
};

}  // namespace

std::vector<CdrField> DecodeCdr(const IdlModel& model, const std::string& qualified_name, const uint8_t* data,
                                size_t size, uint32_t octet_array_limit) {
  const IdlStruct* s = model.FindStruct(qualified_name);
  if (s == nullptr) throw IdlError("IDL: no struct named '" + qualified_name + "'");
  CdrDecoder d(model, data, size, octet_array_limit);
  std::vector<CdrField> out;
  d.Struct(*s, "", out);
  return out;
}

}  // namespace hfv::mcap
