# The JSON encodings of Foxglove's own schemas that hfv-foxglove's live channels and hfv-record's image channel
# share (hfv_foxglove_json).
hfv_add_library(hfv_foxglove_json SOURCES foxglove_json.cpp DEPS hfv_msgs nlohmann_json::nlohmann_json)
