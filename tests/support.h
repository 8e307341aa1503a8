#pragma once
// What the test executables share (tests/support.cpp, linked into each through the test_main
// object): the executor on the selected device, the data folder, scratch files, two PoCL CPU
// devices for the multi-device cases, and the image metrics of host/core/image.h under the names
// the tests use. Global names, so a test file that includes this keeps no copy of its own.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "dispatcher/device.h"
#include "dispatcher/executor.h"
#include "host/core/image.h"
#include "host/scene/scene.h"

/// One executor on the device TIERFLOW_DEVICE selects (PoCL's CPU device under ctest), made on
/// first use and kept for the executable's life, so that each kernel variant builds once.
tierflow::Executor &testExecutor();

/// data/: TIERFLOW_DATA (ctest sets it for every case), else the source tree's.
std::filesystem::path dataFolder();

/// A scene file's text parsed as if the file were in data/scenes, so that the shipped transfer
/// functions resolve as "../transfer-functions/NAME.json".
tierflow::Scene sceneInDataFolder(const std::string &json, const std::vector<std::string> &overrides = {});

/// brainsmall.den (VolPack's 128x128x84 MRI head): in the data folder (data/fetch-volumes.sh),
/// else where libvolpack1-dev installs it; empty when neither has it, and the case skips.
std::filesystem::path brainsmallVolume();

/// `name` in the folder `folder` under the system's temporary directory, which is created and
/// kept (a failed case leaves its files there to look at).
std::filesystem::path scratchFile(const std::string &folder, const std::string &name);

/// The first two CPU devices, after setting POCL_DEVICES to `poclDevices` unless the environment
/// already names some. Fewer than two: the caller skips (another OpenCL implementation).
///
/// PoCL exposes several CPU devices through the POCL_DEVICES variable ("pthread pthread": two on
/// all cores; "pthread basic": one on all cores and one on a single core), which must be set
/// before the OpenCL platform loads. That works because ctest runs every case in its own process;
/// the entries that need a pair either set it in their ENVIRONMENT (tests/CMakeLists.txt) or pass
/// it here before anything touched OpenCL.
std::vector<tierflow::Device> cpuDevicePair(const char *poclDevices = nullptr);

/// Ends the test case, saying so, when `devices` (from cpuDevicePair) holds fewer than two.
#define TF_SKIP_UNLESS_TWO_DEVICES(devices)                                                          \
    do {                                                                                            \
        if ((devices).size() < 2) {                                                                 \
            MESSAGE("fewer than two CPU devices; skipped (POCL_DEVICES=\"pthread pthread\" gives two)"); \
            return;                                                                                 \
        }                                                                                           \
    } while (false)

/// Largest per-channel difference of two images of one size (infinity where a NaN differs).
inline double maxAbsDifference(const tierflow::RgbaImage &a, const tierflow::RgbaImage &b) {
    return tierflow::imageDifference(a, b).maxAbs;
}
/// Root mean square difference over all four channels of every pixel.
inline double rmsDifference(const tierflow::RgbaImage &a, const tierflow::RgbaImage &b) {
    return tierflow::imageDifference(a, b).rms;
}
/// Largest per-channel difference of every pixel from one colour.
inline double maxAbsDifferenceFrom(const tierflow::RgbaImage &image, glm::vec4 colour) {
    double worst = 0.0;
    for (const glm::vec4 &p : image.pixels)
        for (int c = 0; c < 4; ++c) worst = std::max(worst, double(std::abs(p[c] - colour[c])));
    return worst;
}
/// Largest |a[i] - b[i]| over `a`'s entries (`b` at least as long), for solver fields and
/// projections.
double maxAbsDifference(const std::vector<double> &a, const std::vector<double> &b);

/// Whether every channel of every pixel is finite (no NaN or infinity leaked out of a kernel).
bool allFinite(const tierflow::RgbaImage &image);
