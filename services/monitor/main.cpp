// hfv-monitor: list, echo, hz, delay and status of a live hfv system (see monitor.hpp).
#include "monitor/monitor.hpp"

int main(int argc, char** argv) { return hfv::monitor::Main(std::vector<std::string>(argv + 1, argv + argc)); }
