// Regression replay for one fuzz harness, built with the normal compiler (GCC) and run by ctest:
// feeds every file under the given directories (the committed seed corpus and every input that
// ever crashed, tests/fuzz/<harness>/regressions/) through the harness's LLVMFuzzerTestOneInput.
// A violated property aborts (ctest: failed); an empty regressions/ directory is fine.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <vector>

#include "fuzz_check.hpp"

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  std::size_t n = 0;
  for (int i = 1; i < argc; ++i) {
    const fs::path dir = argv[i];
    if (!fs::is_directory(dir)) {
      std::cerr << "replay: " << dir << " is not a directory\n";
      return 2;
    }
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir)) {
      if (e.is_regular_file() && e.path().filename().string()[0] != '.') files.push_back(e.path());
    }
    std::sort(files.begin(), files.end());
    for (const auto& f : files) {
      std::ifstream in(f, std::ios::binary);
      const std::vector<char> bytes{std::istreambuf_iterator<char>(in),
                                    std::istreambuf_iterator<char>()};
      std::cout << "replay: " << f.string() << " (" << bytes.size() << " bytes)\n";
      LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
      ++n;
    }
  }
  std::cout << "replay: " << n << " inputs, all properties held\n";
  return n == 0 ? 1 : 0;  // no input at all means a broken path, not a pass
}
