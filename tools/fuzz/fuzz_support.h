#pragma once
// What the libFuzzer targets share: a scratch folder per process for parsers that need a path,
// and the rule that an InputError is the expected way to refuse an input.
//
// Run them through tests/fuzz/run_all.sh or `tools/setup.sh fuzz`, which cap -max_len and
// -rss_limit_mb; anything but a return or an InputError (a crash, another exception, a
// sanitizer report, an allocation over the RSS limit, a hang) is a finding.

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>

namespace tierflow::fuzz {

/// One folder per process, so that parallel jobs (-jobs=N, run_all.sh) never read each other's
/// input; removed when libFuzzer exits normally. File names are reused between inputs.
class ScratchDirectory {
  public:
    ScratchDirectory()
        : path_(std::filesystem::temp_directory_path() / ("tierflow_fuzz_" + std::to_string(::getpid()))) {
        std::filesystem::create_directories(path_);
    }
    ~ScratchDirectory() {
        std::error_code ignored;
        std::filesystem::remove_all(path_, ignored);
    }
    ScratchDirectory(const ScratchDirectory &) = delete;
    ScratchDirectory &operator=(const ScratchDirectory &) = delete;
    const std::filesystem::path &path() const { return path_; }

  private:
    std::filesystem::path path_;
};

inline const std::filesystem::path &scratchDirectory() {
    static const ScratchDirectory directory;
    return directory.path();
}

/// Writes `size` bytes to scratchDirectory()/name (truncating what the last input left) and
/// returns the path.
inline std::filesystem::path writeScratchFile(const std::string &name, const uint8_t *data, size_t size) {
    const std::filesystem::path file = scratchDirectory() / name;
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char *>(data), std::streamsize(size));
    out.close();
    if (!out) __builtin_trap();  // the scratch folder is full or gone: not the parser's fault, stop loudly
    return file;
}

/// Checks that bypass the sanitizers' notice (a result that lies about itself) end the run
/// like a crash, so that libFuzzer saves the input.
inline void require(bool condition) {
    if (!condition) __builtin_trap();
}

/// Called with each InputError: silent, unless TIERFLOW_FUZZ_VERBOSE is set, for checking that
/// the seeds parse (`TIERFLOW_FUZZ_VERBOSE=1 fuzz_npy -runs=0 corpus/`) and for triage.
inline void refused(const std::exception &problem) {
    static const bool verbose = std::getenv("TIERFLOW_FUZZ_VERBOSE") != nullptr;
    if (verbose) std::cerr << "refused: " << problem.what() << "\n";
}

}  // namespace tierflow::fuzz
