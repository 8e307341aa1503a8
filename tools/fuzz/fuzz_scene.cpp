// libFuzzer target for scene files and their `--set key=value` overrides.
//
// An input with a line "--set" is split there: the text before it is the scene, each line after
// it one override. Any other input is parsed twice: as a scene without overrides, and as
// overrides (one a line) over a small valid scene, so that mutations reach the override parser
// with a document it can apply them to. Parsing touches no file, so nothing is written.
//
//   ./fuzz_scene -max_total_time=60 -rss_limit_mb=2048 -max_len=16384 corpus/

#include "host/core/input_error.h"
#include "host/scene/scene.h"
#include "tools/fuzz/fuzz_support.h"

#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

namespace {

constexpr const char *kBaseScene = R"({
  "volume": "volume.den", "transfer_function": "tf.json",
  "camera": {"eye": [0, 0, 4], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 30},
  "image": {"width": 64, "height": 64}, "step": 0.5,
  "lights": [{"direction": [0, 0, -1], "color": [1, 1, 1], "intensity": 1}]
})";

std::vector<std::string> lines(const std::string &text) {
    std::vector<std::string> result;
    std::istringstream stream(text);
    for (std::string line; std::getline(stream, line);)
        if (!line.empty()) result.push_back(line);
    return result;
}

void parse(const std::string &scene, const std::vector<std::string> &overrides) {
    try {
        (void)tierflow::parseScene(scene, "/fuzz/scene.json", overrides);
    } catch (const tierflow::InputError &problem) {
        tierflow::fuzz::refused(problem);  // the expected outcome for bad input
    }
}

}  // namespace

// The base scene must parse, or the override half of this target tests nothing.
extern "C" int LLVMFuzzerInitialize(int *, char ***) {
    (void)tierflow::parseScene(kBaseScene, "/fuzz/scene.json");
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    const std::string input(reinterpret_cast<const char *>(data), size);
    const std::string separator = "\n--set\n";
    const size_t split = input.find(separator);
    if (split != std::string::npos) {
        parse(input.substr(0, split), lines(input.substr(split + separator.size())));
        return 0;
    }
    parse(input, {});
    parse(kBaseScene, lines(input));
    return 0;
}
