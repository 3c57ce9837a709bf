// hfv-force: see force_node.hpp.
#include "entry.hpp"
#include "force_node.hpp"

int hfv::services::ForceMain(int argc, char** argv) {
  return hfv::service::Main(argc, argv, hfv::force_service::Info(), hfv::force_service::ExtraFlags(),
                            [](const hfv::service::Startup& startup) {
                              hfv::force_service::ForceService service(startup);
                              return service.Run();
                            });
}
