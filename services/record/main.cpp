// hfv-record: records hfv topics into an MCAP file (see recorder.hpp).
#include "entry.hpp"
#include "record/recorder.hpp"
#include "service/service.hpp"

namespace {

const hfv::service::ServiceInfo kInfo{
    "hfv-record",
    "records hfv topics into an MCAP file (omgidl schemas, CDR messages, chunked with CRCs)",
    "Reads:  every hfv topic (or --topics), QoS class of each in the run's clock mode; camera images only\n"
    "        with --images on or at --snapshot-ticks.\n"
    "Writes: the MCAP file (--out), hfv/heartbeat (\"record\").\n"
    "Stops on SIGINT/SIGTERM or after --duration; prints messages and sequence gaps per topic.\n"
    "Extra flags:\n"
    "  --out FILE.mcap          output file (required; never overwritten: if it exists, FILE.1.mcap, FILE.2.mcap,\n"
    "                           ... is written beside it)\n"
    "  --topics a,b,...         topics to record (default: all hfv topics)\n"
    "  --images on|off          the full camera stream (default off: 27.6 MB per simulated second)\n"
    "  --snapshot-ticks 0,100   keep the first image at or after each of these ticks\n"
    "  --snapshot-events touchdown,done   and the first image after the phase turns CONTACT_DWELL (touchdown)\n"
    "                           or a spot is marked done (needs hfv/task_state among the topics)\n"
    "  --duration S             stop after S seconds of wall time\n"
    "  --chunk-kb N             chunk size (default 1024 KiB)\n"
    "  --chunk-ms N             write the open chunk at least this often (default 500 ms)\n"
    "  --compression zstd|none  chunk compression (default zstd)\n"
    "  --image-schema LIST      hfv and/or foxglove: kept camera frames on ECM/image_raw (hfv CDR, the default)\n"
    "                           and/or on foxglove/image as foxglove.RawImage (JSON) for Foxglove's Image panel\n"};

}  // namespace

int hfv::services::RecordMain(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo,
                            {"--out", "--topics", "--images", "--snapshot-ticks", "--snapshot-events", "--duration", "--chunk-kb",
                             "--chunk-ms", "--compression", "--image-schema"},
                            [](const hfv::service::Startup& startup) {
                              return hfv::record::RunRecord(startup,
                                                            hfv::record::ParseRecordOptions(startup.options.extra));
                            });
}
