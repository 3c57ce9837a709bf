// hfv-config: see config_tool_node.hpp.
#include "config_tool_node.hpp"

int main(int argc, char** argv) { return hfv::config_tool::Main(argc, argv); }
