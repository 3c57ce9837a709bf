// A small OMG IDL model for hfv's wire types (idl/hfv.idl): enough to
// - cut out the definitions one type needs, as the "omgidl" schema text of its MCAP channel, and
// - decode a CDR payload of that type into named fields (hfv-monitor echo, tests) without generated code.
// Supported: nested modules, `const <type> NAME = <literal>;`, structs whose members are primitives
// (boolean, octet, char, [unsigned] short/long/long long, float, double), other structs, or fixed arrays of
// those (`T name[N]`, N a literal or a const). Anything else (sequences, strings, enums, unions, typedefs)
// throws IdlError naming the line, since hfv's types are fixed-size by design.
// CDR: the XCDR1 "plain CDR" of Fast DDS 2.9 (4-byte encapsulation header, then each primitive aligned to its
// size, at most 8, relative to the end of the header; little or big endian per the header).
// Not real-time safe (allocates).
#pragma once

#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace hfv::mcap {

class IdlError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class IdlPrimitive { kNone, kBool, kOctet, kChar, kInt16, kUint16, kInt32, kUint32, kInt64, kUint64, kFloat, kDouble };

struct IdlMember {
  std::string name;
  std::string type;           ///< as written: "double", "unsigned long long", "MsgHeader"
  IdlPrimitive primitive = IdlPrimitive::kNone;  ///< kNone: a struct (qualified name in struct_type)
  std::string struct_type;    ///< fully qualified ("hfv::msg::MsgHeader") when primitive == kNone
  uint32_t array_size = 0;    ///< 0: not an array
};

struct IdlStruct {
  std::string name;              ///< fully qualified, "hfv::msg::JointState"
  std::vector<std::string> module_path;  ///< {"hfv", "msg"}
  std::vector<IdlMember> members;
  std::string source;            ///< the definition's text with the comment lines right above it
};

struct IdlConst {
  std::string name;  ///< fully qualified
  std::vector<std::string> module_path;
  std::string source;
  int64_t value = 0;  ///< integer constants only (others keep 0)
};

/// The parsed definitions of one IDL text, in source order.
class IdlModel {
 public:
  /// Parses `text` (throws IdlError with the line number and what was expected).
  explicit IdlModel(const std::string& text);

  const IdlStruct* FindStruct(const std::string& qualified_name) const;
  const std::vector<IdlStruct>& structs() const { return structs_; }
  const std::vector<IdlConst>& consts() const { return consts_; }

  /// Self-contained IDL text for `qualified_name`: every constant, then the structs it needs (members' types,
  /// transitively) in dependency order, the type itself last, each inside its modules. Throws IdlError if the
  /// type is unknown.
  std::string SchemaFor(const std::string& qualified_name) const;

 private:
  std::vector<IdlStruct> structs_;
  std::vector<IdlConst> consts_;
};

/// One decoded leaf field: "header.tick", "position[2]", "header.frame_id" (char arrays become one string
/// field), with its value printed (integers exactly, doubles with 17 significant digits, booleans as
/// true/false, strings quoted in `text`). Large octet arrays become one field "data" = "<N octets>".
struct CdrField {
  std::string path;
  std::string text;
  double number = 0.0;  ///< numeric value (0 for strings)
  bool is_string = false;
};

/// Decodes a CDR payload (with its 4-byte encapsulation header) of struct `qualified_name`. Throws IdlError
/// if the payload is too short or the encapsulation is not plain CDR. `octet_array_limit`: octet arrays longer
/// than this are summarised rather than expanded.
std::vector<CdrField> DecodeCdr(const IdlModel& model, const std::string& qualified_name, const uint8_t* data,
                                size_t size, uint32_t octet_array_limit = 64);

}  // namespace hfv::mcap
