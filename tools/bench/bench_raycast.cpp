// Ray caster benchmarks on the default scene (the 128 x 128 x 84 MRI head): tiles against
// re-emitting rays over image sizes, and time against error over the step size, the error
// measured against a fine-step render on the same device.

#include "tools/bench/bench_raycast.h"

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <stdexcept>

#include "dispatcher/executor.h"
#include "host/raycast/raycaster.h"
#include "host/scene/device_tuning.h"
#include "host/scene/renderer_choice.h"
#include "host/scene/scene.h"

namespace tierflow::bench {

double rmse(const RgbaImage &a, const RgbaImage &b) {
    if (a.width != b.width || a.height != b.height) throw std::invalid_argument("rmse: images differ in size");
    double sum = 0.0;
    for (size_t i = 0; i < a.pixels.size(); ++i)
        for (int c = 0; c < 4; ++c) {
            const double difference = double(a.pixels[i][c]) - double(b.pixels[i][c]);
            sum += difference * difference;
        }
    return a.pixels.empty() ? 0.0 : std::sqrt(sum / double(a.pixels.size() * 4));
}

double psnr(double rmse) {
    return rmse > 0.0 ? 20.0 * std::log10(1.0 / rmse) : std::numeric_limits<double>::infinity();
}

namespace {

/// Issue 17: the volume as float or as 16-bit samples (RaycastSettings::samples) on the scene as
/// tuned for the device, at two image sizes. Frames alternate between the two formats in one
/// process, so that a drifting load reaches both alike; the RMSE is against renderReference at the
/// same settings (double precision, same step and jitter), which isolates the error of the
/// samples' format and the float arithmetic from the quadrature's.
Table samplesTable(Raycaster &raycaster, const Scene &scene, const Volume &volume,
                   const TransferFunction &transferFunction, const Device &device, const SuiteOptions &options,
                   unsigned repeats) {
    Table table{"samples",
                "Float against 16-bit samples, tiles, " + options.volumeScene.filename().string() + ", step " +
                    std::to_string(scene.raycast.stepVoxels).substr(0, 4) + ", as tuned",
                {"width", "samples", "ms_per_frame", "device_ms", "rmse_vs_double", "psnr_db", "load_1min"},
                {},
                {"median of " + std::to_string(repeats) + " frames per format after a warm-up frame each, the "
                 "formats alternating frame by frame; rmse_vs_double: premultiplied RGBA against "
                 "renderReference at the same settings; load_1min: the host's load average before the row's frames"}};
    const std::vector<int> sizes = options.quick ? std::vector<int>{64, 128} : std::vector<int>{512, 1024};
    const std::vector<SampleFormat> formats{SampleFormat::Float, SampleFormat::Unorm16};
    for (int size : sizes) {
        RaycastSettings settings = chooseRenderer(scene, tuningFor(device)).raycast;
        settings.width = settings.height = size;
        const RgbaImage reference = renderReference(volume, transferFunction, settings);
        double load = 0.0;
        getloadavg(&load, 1);
        std::vector<std::vector<double>> wall(formats.size()), kernels(formats.size());
        std::vector<RgbaImage> images(formats.size());
        for (unsigned r = 0; r <= repeats; ++r)  // r = 0: each format's warm-up (kernel build, uploads)
            for (size_t f = 0; f < formats.size(); ++f) {
                settings.samples = formats[f];
                RunReport report;
                const auto start = std::chrono::steady_clock::now();
                images[f] = raycaster.render(settings, &report);
                const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
                if (r == 0) continue;
                wall[f].push_back(seconds);
                kernels[f].push_back(report.deviceSeconds);
            }
        for (size_t f = 0; f < formats.size(); ++f) {
            const double error = rmse(images[f], reference);
            table.row({int64_t(size), std::string(formats[f] == SampleFormat::Float ? "float" : "unorm16"),
                       median(wall[f]) * 1e3, median(kernels[f]) * 1e3, error, psnr(error), load});
        }
    }
    return table;
}

}  // namespace

SuiteResult runRaycastSuite(const Device &device, const SuiteOptions &options) {
    SuiteResult result;
    result.suite = "raycast";
    Scene scene = loadScene(options.volumeScene);
    Volume volume = loadSceneVolume(scene);
    TransferFunction transferFunction = loadSceneTransferFunction(scene);
    Executor executor({device});
    Raycaster raycaster(executor, volume, transferFunction);
    const unsigned repeats = options.quick ? 2 : 7;

    Table layouts{"layouts",
                  "Local ray caster, tiles vs rays, " + options.volumeScene.filename().string() + " (" + std::to_string(volume.dims[0]) + "x" +
                      std::to_string(volume.dims[1]) + "x" + std::to_string(volume.dims[2]) + ", step " +
                      std::to_string(scene.raycast.stepVoxels).substr(0, 4) + ", shaded)",
                  {"width", "height", "layout", "ms_per_frame", "device_ms", "mrays_per_s"},
                  {},
                  {"median of " + std::to_string(repeats) + " frames after a warm-up frame; ms_per_frame is host wall "
                   "time of render() (readback included), device_ms the kernel time from profiling events"}};
    Table frames = framesTable("Local ray caster, warm frames over the image size (width = height)");
    const std::vector<int> sizes = options.quick ? std::vector<int>{64, 128} : std::vector<int>{128, 256, 512, 1024};
    for (int size : sizes) {
        for (PackageLayout layout : {PackageLayout::Tiles, PackageLayout::Rays}) {
            RaycastSettings settings = chooseRenderer(scene, tuningFor(device)).raycast;
            settings.width = settings.height = size;
            settings.layout = layout;
            RepeatedTiming timing = timeRepeated(repeats, [&] {
                RunReport report;
                raycaster.render(settings, &report);
                return report;
            });
            layouts.row({int64_t(size), int64_t(size), to_string(layout), timing.wallSeconds * 1e3,
                         timing.deviceSeconds * 1e3, double(size) * size / timing.wallSeconds * 1e-6});
            addFrame(frames, "local ray caster", to_string(layout), "image size", size, timing.wallSeconds,
                     timing.deviceSeconds, timing.executorMode);
        }
    }

    const int accuracySize = options.quick ? 64 : 512;
    const double referenceStep = options.quick ? 0.125 : 0.0625;
    const std::vector<double> steps =
        options.quick ? std::vector<double>{0.25, 0.5, 1.0, 2.0} : std::vector<double>{0.125, 0.25, 0.5, 1.0, 2.0, 4.0};
    RaycastSettings referenceSettings = chooseRenderer(scene, tuningFor(device)).raycast;
    referenceSettings.width = referenceSettings.height = accuracySize;
    referenceSettings.stepVoxels = referenceStep;
    referenceSettings.jitter = false;  // the midpoint rule's converged image
    const RgbaImage reference = raycaster.render(referenceSettings);
    Table accuracy{"step_accuracy",
                   "Speed for accuracy over the step, tiles, " + std::to_string(accuracySize) + "x" +
                       std::to_string(accuracySize) + ", against step " + std::to_string(referenceStep).substr(0, 6),
                   {"step", "ms_per_frame", "device_ms", "rmse", "psnr_db"},
                   {},
                   {"error over premultiplied RGBA in [0, 1] against a render at the reference step on the same "
                    "device; opacity is corrected for the step, so the error is the quadrature's"}};
    // The median timing of `repeats` frames and the RMSE of the last against the reference.
    auto timedError = [&](const RaycastSettings &settings, double &error) {
        RgbaImage image;
        RepeatedTiming timing = timeRepeated(repeats, [&] {
            RunReport report;
            image = raycaster.render(settings, &report);
            return report;
        });
        error = rmse(image, reference);
        return timing;
    };
    for (double step : steps) {
        RaycastSettings settings = referenceSettings;
        settings.stepVoxels = step;
        double error = 0.0;
        const RepeatedTiming timing = timedError(settings, error);
        accuracy.row({step, timing.wallSeconds * 1e3, timing.deviceSeconds * 1e3, error, psnr(error)});
    }

    // Issue 17: what empty-space skipping saves (the image is the same) and what jitter does to
    // the error, at the scene's step.
    Table variants{"skipping_jitter",
                   "Empty-space skipping, ray-start jitter and cached gradients, tiles, " + std::to_string(accuracySize) + "x" +
                       std::to_string(accuracySize) + ", step " + std::to_string(scene.raycast.stepVoxels).substr(0, 4) +
                       ", against step " + std::to_string(referenceStep).substr(0, 6),
                   {"skipping", "jitter", "gradients", "ms_per_frame", "device_ms", "rmse", "psnr_db"},
                   {},
                   {"reference: a render at the reference step without jitter on the same device; skipping leaves "
                    "the image as it was (tests/test_empty_space.cpp), jitter moves each ray's first sample "
                    "within one step; `tierflow bench --suite vtk` has the same against the double-precision "
                    "reference beside VTK"}};
    for (bool skipping : {true, false})
        for (bool jitter : {true, false}) {
            RaycastSettings settings = referenceSettings;
            settings.stepVoxels = scene.raycast.stepVoxels;
            settings.emptySpaceSkipping = skipping;
            settings.jitter = jitter;
            double error = 0.0;
            const RepeatedTiming timing = timedError(settings, error);
            variants.row({std::string(skipping ? "on" : "off"), std::string(jitter ? "on" : "off"),
                          std::string("per sample"), timing.wallSeconds * 1e3, timing.deviceSeconds * 1e3, error,
                          psnr(error)});
        }
    {
        RaycastSettings settings = referenceSettings;
        settings.stepVoxels = scene.raycast.stepVoxels;
        settings.gradients = GradientMode::Cached;
        settings.jitter = true;  // referenceSettings has it off
        double error = 0.0;
        const RepeatedTiming timing = timedError(settings, error);
        variants.row({std::string("on"), std::string("on"), std::string("cached"), timing.wallSeconds * 1e3,
                      timing.deviceSeconds * 1e3, error, psnr(error)});
    }
    Table samples = samplesTable(raycaster, scene, volume, transferFunction, device, options, repeats);
    result.tables = {std::move(layouts), std::move(accuracy), std::move(variants), std::move(samples), std::move(frames)};
    return result;
}

}  // namespace tierflow::bench
