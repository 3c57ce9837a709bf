// hfv-replay: publishes an MCAP recording back onto DDS (see replayer.hpp).
#include "replay/replayer.hpp"

int main(int argc, char** argv) { return hfv::replay::Main(argc, argv); }
