// main() of a service of the loop: its entry point (entry.hpp), named by HFV_SERVICE_ENTRY at build time.
#include "entry.hpp"

int main(int argc, char** argv) { return hfv::services::HFV_SERVICE_ENTRY(argc, argv); }
