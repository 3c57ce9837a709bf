// Replays a fuzz target's committed inputs (tests/fuzz/corpus/<target>/ and regressions/<target>/) in the
// normal build: every crash found and fixed stays fixed without a fuzz build. A failing property aborts.
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

TEST(FuzzReplay, CorpusAndRegressions) {
  namespace fs = std::filesystem;
  const fs::path root = fs::path(HFV_SOURCE_DIR) / "tests" / "fuzz";
  int replayed = 0;
  for (const char* kind : {"corpus", "regressions"}) {
    const fs::path dir = root / kind / HFV_FUZZ_TARGET;
    if (!fs::is_directory(dir)) continue;
    for (const auto& entry : fs::directory_iterator(dir)) {
      if (!entry.is_regular_file()) continue;
      std::ifstream in(entry.path(), std::ios::binary);
      const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      SCOPED_TRACE(entry.path().string());
      EXPECT_EQ(LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()), 0);
      ++replayed;
    }
  }
  EXPECT_GT(replayed, 0) << "no inputs under " << root.string() << "/{corpus,regressions}/" << HFV_FUZZ_TARGET;
  std::cout << "replayed " << replayed << " inputs of fuzz target " << HFV_FUZZ_TARGET << "\n";
}

}  // namespace
