#include "support.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#ifndef TIERFLOW_TEST_SOURCE_DATA_DIR
#define TIERFLOW_TEST_SOURCE_DATA_DIR "data"
#endif

tierflow::Executor &testExecutor() {
    static tierflow::Executor executor(tierflow::selectDevices(""));
    return executor;
}

tierflow::Scene sceneInDataFolder(const std::string &json, const std::vector<std::string> &overrides) {
    return tierflow::parseScene(json, dataFolder() / "scenes" / "test-scene.json", overrides);
}

std::filesystem::path dataFolder() {
    if (const char *fromEnvironment = std::getenv("TIERFLOW_DATA"); fromEnvironment && *fromEnvironment)
        return fromEnvironment;
    return TIERFLOW_TEST_SOURCE_DATA_DIR;
}

std::filesystem::path brainsmallVolume() {
    for (const std::filesystem::path &candidate :
         {dataFolder() / "volumes/brainsmall.den",
          std::filesystem::path("/usr/share/doc/libvolpack1-dev/examples/brainsmall.den")})
        if (std::filesystem::exists(candidate)) return candidate;
    return {};
}

std::filesystem::path scratchFile(const std::string &folder, const std::string &name) {
    const std::filesystem::path directory = std::filesystem::temp_directory_path() / folder;
    std::filesystem::create_directories(directory);
    return directory / name;
}

std::vector<tierflow::Device> cpuDevicePair(const char *poclDevices) {
    if (poclDevices) setenv("POCL_DEVICES", poclDevices, 0);
    std::vector<tierflow::Device> devices;
    for (const tierflow::Device &device : tierflow::discoverDevices())
        if (device.caps.type == tierflow::DeviceType::Cpu) devices.push_back(device);
    if (devices.size() > 2) devices.resize(2);
    return devices;
}

double maxAbsDifference(const std::vector<double> &a, const std::vector<double> &b) {
    double worst = 0.0;
    for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, std::abs(a[i] - b[i]));
    return worst;
}

bool allFinite(const tierflow::RgbaImage &image) {
    return std::all_of(image.pixels.begin(), image.pixels.end(), [](const glm::vec4 &p) {
        return std::isfinite(p.r) && std::isfinite(p.g) && std::isfinite(p.b) && std::isfinite(p.a);
    });
}
