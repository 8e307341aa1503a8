// Global illumination benchmark: time per frame of the packages and sweep methods over image
// widths and heights (the shape of thesis tables 6.1 and 6.2), their ratio per cell, the share
// of the packages frame spent outside kernels (dispatch), and the largest difference between
// the two images. Medians of repeated frames, after one warm-up frame per cell (kernel builds).
//
//   tierflow_bench_illumination [--device D] [--volume FILE --transfer-function TF.json]
//                               [--sizes 64,128,256] [--repeats R] [--step S]
//                               [--pixels-per-package P] [--light x,y,z] [--accuracy]
//
// --accuracy instead prints, per step size, the time per frame and the error (RMSE and PSNR of
// premultiplied RGBA) of each method against a step-0.0625 frame of the same method, and the
// RMSE between the methods, at the first size of --sizes.
//
// Without --volume: a generated 64^3 stand-in for the thesis' dragon (Marschner-Lobb, dense
// ramp), camera on +z, light straight down (the thesis' vertical light, the sweep's best case).

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "dispatcher/executor.h"
#include "host/illumination.h"
#include "host/raycaster.h"
#include "host/transfer_function.h"
#include "host/volume.h"

using namespace tierflow;

namespace {

using Clock = std::chrono::steady_clock;

double median(std::vector<double> values) {
    std::sort(values.begin(), values.end());
    return values[values.size() / 2];
}

std::vector<double> parseList(const std::string &text) {
    std::vector<double> values;
    std::stringstream stream(text);
    std::string item;
    while (std::getline(stream, item, ',')) values.push_back(std::stod(item));
    return values;
}

double rmsDifference(const RgbaImage &a, const RgbaImage &b) {
    double sum = 0.0;
    for (size_t i = 0; i < a.pixels.size(); ++i)
        for (int c = 0; c < 4; ++c) {
            const double d = double(a.pixels[i][c]) - double(b.pixels[i][c]);
            sum += d * d;
        }
    return std::sqrt(sum / double(4 * a.pixels.size()));
}

/// Peak signal-to-noise ratio for values in [0, 1].
double psnr(double rmse) { return rmse > 0.0 ? -20.0 * std::log10(rmse) : INFINITY; }

double maxAbsDifference(const RgbaImage &a, const RgbaImage &b) {
    double worst = 0.0;
    for (size_t i = 0; i < a.pixels.size(); ++i)
        for (int c = 0; c < 4; ++c) worst = std::max(worst, double(std::abs(a.pixels[i][c] - b.pixels[i][c])));
    return worst;
}

struct Timing {
    double seconds = 0.0;
    double dispatchShare = 0.0;  // (wall - setup - device) / wall of the median frame
    size_t generations = 0;
    RgbaImage image;
};

Timing time(GlobalIlluminator &illuminator, const RaycastSettings &settings, const GlobalIlluminationSettings &global,
            int repeats) {
    Timing timing;
    RunReport report;
    timing.image = illuminator.render(settings, global, &report);  // warm-up: builds, allocations
    std::vector<double> seconds, shares;
    for (int r = 0; r < repeats; ++r) {
        const Clock::time_point start = Clock::now();
        illuminator.render(settings, global, &report);
        const double wall = std::chrono::duration<double>(Clock::now() - start).count();
        seconds.push_back(wall);
        shares.push_back(wall > 0.0 ? std::max(0.0, wall - report.setupSeconds - report.deviceSeconds) / wall : 0.0);
        timing.generations = report.generations;
    }
    timing.seconds = median(seconds);
    timing.dispatchShare = median(shares);
    return timing;
}

}  // namespace

int main(int argc, char **argv) {
    std::string deviceSpec, volumeFile, tfFile;
    std::vector<double> sizes{64, 128, 256, 512, 1024};
    int repeats = 3, pixelsPerPackage = 8;
    double stepVoxels = 0.5;
    bool accuracy = false;
    glm::dvec3 light(0.0, -1.0, 0.0);
    for (int i = 1; i < argc; ++i) {
        const std::string arg = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "tierflow_bench_illumination: %s needs a value\n", arg.c_str());
                std::exit(2);
            }
            return argv[++i];
        };
        if (arg == "--device") deviceSpec = next();
        else if (arg == "--volume") volumeFile = next();
        else if (arg == "--transfer-function") tfFile = next();
        else if (arg == "--sizes") sizes = parseList(next());
        else if (arg == "--repeats") repeats = std::max(1, std::atoi(next().c_str()));
        else if (arg == "--step") stepVoxels = std::atof(next().c_str());
        else if (arg == "--accuracy") accuracy = true;
        else if (arg == "--pixels-per-package") pixelsPerPackage = std::max(1, std::atoi(next().c_str()));
        else if (arg == "--light") {
            const std::vector<double> v = parseList(next());
            if (v.size() != 3) {
                std::fprintf(stderr, "tierflow_bench_illumination: --light needs x,y,z\n");
                return 2;
            }
            light = glm::dvec3(v[0], v[1], v[2]);
        } else {
            std::fprintf(stderr,
                         "usage: tierflow_bench_illumination [--device D] [--volume FILE --transfer-function TF] "
                         "[--sizes 64,128] [--repeats R] [--step S] [--pixels-per-package P] [--light x,y,z] [--accuracy]\n");
            return 2;
        }
    }
    try {
        Volume volume;
        TransferFunction tf;
        if (volumeFile.empty()) {
            volume = marschnerLobb(64);
            tf.color = {{0.0, glm::dvec3(0.9, 0.8, 0.6)}, {1.0, glm::dvec3(0.8, 0.3, 0.2)}};
            tf.opacity = {{0.0, 0.0}, {0.45, 0.0}, {0.6, 0.8}, {1.0, 1.0}};
            tf.unitDistance = 0.05;
        } else {
            volume = readVolume(volumeFile);
            if (tfFile.empty()) {
                std::fprintf(stderr, "tierflow_bench_illumination: --volume needs --transfer-function\n");
                return 2;
            }
            tf = readTransferFunction(tfFile);
        }
        Executor executor(selectDevices(deviceSpec));
        GlobalIlluminator illuminator(executor, volume, tf);
        const glm::dvec3 centre = 0.5 * (volume.worldMin() + volume.worldMax());
        const double radius = 0.5 * glm::length(volume.worldMax() - volume.worldMin());
        RaycastSettings settings;
        settings.camera.eye = centre + glm::dvec3(0.0, 0.0, 2.2 * radius / std::tan(glm::radians(30.0)));
        settings.camera.target = centre;
        settings.camera.fovYDegrees = 60.0 / 2.0;
        settings.stepVoxels = stepVoxels;
        DirectionalLight key;
        key.direction = glm::normalize(light);
        settings.lights = {key};

        std::printf("device: %s\nvolume: %s (%dx%dx%d), step %.3g voxels, pixels per package %d, light (%.2f, %.2f, %.2f)\n",
                    executor.device(0).caps().name.c_str(), volume.source.c_str(), volume.dims[0], volume.dims[1],
                    volume.dims[2], stepVoxels, pixelsPerPackage, key.direction.x, key.direction.y, key.direction.z);
        if (accuracy) {
            settings.width = settings.height = int(sizes.front());
            GlobalIlluminationSettings packages;
            packages.pixelsPerPackage = pixelsPerPackage;
            GlobalIlluminationSettings sweep = packages;
            sweep.method = IlluminationMethod::Sweep;
            settings.stepVoxels = 0.0625;
            const RgbaImage finePackages = illuminator.render(settings, packages);
            const RgbaImage fineSweep = illuminator.render(settings, sweep);
            std::printf("%dx%d, reference: step 0.0625 of the same method\n", settings.width, settings.height);
            std::printf("%8s | %12s %10s %8s | %12s %10s %8s | %14s\n", "step", "packages ms", "RMSE", "PSNR",
                        "sweep ms", "RMSE", "PSNR", "RMSE p vs s");
            for (double step : {4.0, 2.0, 1.0, 0.5, 0.25, 0.125}) {
                settings.stepVoxels = step;
                const Timing p = time(illuminator, settings, packages, repeats);
                const Timing s = time(illuminator, settings, sweep, repeats);
                const double errorPackages = rmsDifference(p.image, finePackages);
                const double errorSweep = rmsDifference(s.image, fineSweep);
                std::printf("%8.4g | %12.1f %10.2e %8.1f | %12.1f %10.2e %8.1f | %14.2e\n", step, 1e3 * p.seconds,
                            errorPackages, psnr(errorPackages), 1e3 * s.seconds, errorSweep, psnr(errorSweep),
                            rmsDifference(p.image, s.image));
            }
            return 0;
        }
        std::printf("rows: image height (scan-line advances for light from above), columns: width (fragments)\n");
        std::printf("cell: packages ms | sweep ms | sweep/packages | packages dispatch share | max |packages - sweep|\n");
        std::printf("%6s", "h\\w");
        for (double w : sizes) std::printf(" | %-44.0f", w);
        std::printf("\n");
        for (double h : sizes) {
            std::printf("%6.0f", h);
            for (double w : sizes) {
                settings.width = int(w);
                settings.height = int(h);
                GlobalIlluminationSettings packages;
                packages.pixelsPerPackage = pixelsPerPackage;
                GlobalIlluminationSettings sweep = packages;
                sweep.method = IlluminationMethod::Sweep;
                const Timing p = time(illuminator, settings, packages, repeats);
                const Timing s = time(illuminator, settings, sweep, repeats);
                std::printf(" | %9.1f %9.1f %6.2fx %5.1f%% %.1e", 1e3 * p.seconds, 1e3 * s.seconds, s.seconds / p.seconds,
                            100.0 * p.dispatchShare, maxAbsDifference(p.image, s.image));
                std::fflush(stdout);
            }
            std::printf("\n");
        }
    } catch (const std::exception &error) {
        std::fprintf(stderr, "tierflow_bench_illumination: %s\n", error.what());
        return 1;
    }
    return 0;
}
