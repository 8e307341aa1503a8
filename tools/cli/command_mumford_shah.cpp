// `tierflow mumford-shah IN.png -o OUT.png [--lambda A] [--alpha C] [--nu B] [--labels L]
//                       [--iterations N] [--tolerance E] [--method cpu|device|lagrange] [--edges EDGES.png]
//                       [--pixel-spacing H] [--sweeps S] [--residual-interval R] [--overlap R] [--device D]
//                       [--stats S.json]`
// Piecewise-smooth approximation of an 8/16-bit gray or colour PNG (each channel on its own) by
// the lifted primal-dual Mumford-Shah solver of host/mumford_shah/mumford_shah.h. OUT keeps IN's channels and
// bit depth; EDGES is an 8-bit gray image, 255 on the jump set of any channel.

#include <nlohmann/json.hpp>

#include <cstdio>
#include <functional>
#include <iostream>
#include <memory>

#include "dispatcher/executor.h"
#include "host/io/channel_png.h"
#include "host/core/input_error.h"
#include "host/mumford_shah/mumford_shah.h"
#include "tools/cli/cli_common.h"
#ifdef TIERFLOW_HAVE_MPI
#include "host/mpi/mpi_mumford_shah.h"
#endif

namespace tierflow::cli {

namespace {

namespace fs = std::filesystem;

struct MumfordShahOptions {
    fs::path input, output, edges, stats;
    MumfordShahParameters parameters;
    MumfordShahSettings settings;
    std::string method = "cpu";
    int labels = 16;
    std::string device;
};

void requirePng(const fs::path &file, const char *option) {
    if (lowercase(file.extension().string()) != ".png")
        throw InputError(std::string(option) + ": " + file.string() + " must be a .png file");
}

/// Estimated before anything is allocated: this implementation's device bytes (the device method
/// checks them against the device) beside the thesis' eq. 6.1 for the projection alone.
nlohmann::json memoryEstimate(int width, int height, size_t labels) {
    const double pixels = double(width) * double(height), L = double(labels);
    return {{"device_bytes_per_pixel", mumfordShahBytesPerPixel(labels)},
            {"device_bytes", pixels * double(mumfordShahBytesPerPixel(labels))},
            {"thesis_eq_6_1_bytes_float", 4.0 * pixels * (7.0 * L + 4.0 * L * (L - 1.0) / 2.0)}};
}

/// The options' checks, before any input is read.
void checkOptions(MumfordShahOptions &options) {
    requirePng(options.output, "-o");
    if (!options.edges.empty()) requirePng(options.edges, "--edges");
    if (options.labels < 2) throw InputError("--labels: must be in [2, 1024], got " + std::to_string(options.labels));
    options.parameters.labels = size_t(options.labels);
    options.parameters.validate();
    options.settings.method = parseMumfordShahMethod(options.method);
    if (options.settings.maxIterations < 1) throw InputError("--iterations: must be at least 1");
    if (!(options.settings.tolerance >= 0.0)) throw InputError("--tolerance: must be >= 0");

    refuseOutputsOverInputs({{"-o", options.output}, {"--edges", options.edges}, {"--stats", options.stats}},
                            {{"the input", options.input}});
}

/// Every channel solved by `solve`, and what the outputs need of them.
struct SolvedChannels {
    ChannelPng result;
    std::vector<uint8_t> edges;
    nlohmann::json channels = nlohmann::json::array();
    double seconds = 0.0;
    std::string deviceName = "host";
};

SolvedChannels solveChannels(const ChannelPng &image, const std::function<MumfordShahResult(const ChannelImage &)> &solve) {
    SolvedChannels solved;
    solved.result = image;
    solved.edges.assign(size_t(image.width) * image.height, 0);
    for (int c = 0; c < image.channels; ++c) {
        const MumfordShahResult channel = solve(ChannelImage{image.width, image.height, image.planes[c]});
        solved.result.planes[c] = channel.u.values;
        // Over MPI ranks only rank 0 holds u and the edges.
        if (channel.edges.size() == solved.edges.size())
            for (size_t p = 0; p < solved.edges.size(); ++p) solved.edges[p] |= channel.edges[p];
        solved.channels.push_back(nlohmann::json::parse(channel.toJson()));
        solved.seconds += channel.seconds;
        solved.deviceName = channel.device;
    }
    return solved;
}

int writeOutputs(const MumfordShahOptions &options, const ChannelPng &image, const SolvedChannels &solved) {
    const ChannelPng &result = solved.result;
    const std::vector<uint8_t> &edges = solved.edges;
    const nlohmann::json &channels = solved.channels;
    const double seconds = solved.seconds;
    const std::string &deviceName = solved.deviceName;
    // Every output is written to its temporary first and renamed into place at the end, the
    // result last: a run that fails writing any of them leaves none.
    OutputBatch outputs;
    if (!options.edges.empty()) {
        ChannelPng edgeImage;
        edgeImage.width = image.width, edgeImage.height = image.height;
        edgeImage.planes.assign(1, std::vector<double>(edges.begin(), edges.end()));
        createParentFolder(options.edges);
        writeChannelPng(edgeImage, options.edges, &outputs);
    }
    const LiftedParameters lifted = liftedParameters(options.parameters, image.width, image.height);
    if (!options.stats.empty()) {
        nlohmann::json json = {
            {"input", options.input.string()},
            {"output", options.output.string()},
            {"method", std::string(to_string(options.settings.method))},
            // The device method enqueues its kernels itself, without the Executor's loop.
            {"executor_mode", options.settings.method == MumfordShahMethod::Device ? "direct" : "host"},
            {"device", deviceName},
            {"image", {{"width", image.width}, {"height", image.height}, {"channels", image.channels},
                       {"bit_depth", image.bitDepth}}},
            {"parameters", {{"lambda", options.parameters.lambda}, {"alpha", options.parameters.alpha},
                            {"nu", options.parameters.nu}, {"labels", options.parameters.labels},
                            {"pixel_spacing", lifted.h}}},
            {"operator", {{"lambda_K", lifted.lambdaK}, {"alpha_K", lifted.alphaK}, {"nu_K", lifted.nuK},
                          {"tau", 1.0 / std::sqrt(12.0)}, {"sigma", 1.0 / std::sqrt(12.0)}}},
            {"settings", {{"max_iterations", options.settings.maxIterations},
                          {"tolerance", options.settings.tolerance},
                          {"residual_interval", options.settings.residualInterval},
                          {"sweeps_per_iteration", options.settings.sweepsPerIteration},
                          {"warm_start", options.settings.warmStart}}},
            {"memory", memoryEstimate(image.width, image.height, options.parameters.labels)},
            {"seconds", seconds},
            {"channels", channels},
        };
        createParentFolder(options.stats);
        writeTextAtomically(options.stats, json.dump(2) + "\n", "statistics", &outputs);
    }
    createParentFolder(options.output);
    writeChannelPng(result, options.output, &outputs);
    outputs.commit();
    int iterations = 0;
    bool converged = true;
    for (const auto &channel : channels) {
        iterations = std::max(iterations, channel["iterations"].get<int>());
        converged = converged && channel["converged"].get<bool>();
    }
    char line[256];
    std::snprintf(line, sizeof line, " (%dx%d, %d channel%s, %zu labels) in %.2f s on %s, %d iterations%s",
                  image.width, image.height, image.channels, image.channels == 1 ? "" : "s",
                  options.parameters.labels, seconds, deviceName.c_str(), iterations,
                  converged ? "" : " (tolerance not reached)");
    std::cout << "wrote " << options.output.string() << line << '\n';
    return 0;
}

#ifdef TIERFLOW_HAVE_MPI
/// Under mpirun (README "Running under MPI"): every rank reads the image and solves its band of
/// each channel with halos exchanged (host/mpi/mpi_mumford_shah.h, the cpu or the device method on
/// the rank's first device); rank 0 writes.
/// A failure anywhere is one line from rank 0 and a quiet non-zero exit elsewhere.
int mumfordShahOverRanks(MumfordShahOptions &options) {
    Ranks ranks;
    try {
        ChannelPng image;
        std::unique_ptr<Executor> executor;
        ranks.phase("reading the input", [&] {
            checkOptions(options);
            if (options.settings.method == MumfordShahMethod::Lagrange)
                throw InputError("--method: only cpu and device are split over MPI ranks (bands with halo exchange)");
            image = readChannelPng(options.input);
            if (options.settings.method == MumfordShahMethod::Device)
                executor = std::make_unique<Executor>(selectDevices(options.device));
        });
        SolvedChannels solved;
        ranks.phase("solving", [&] {
            solved = solveChannels(image, [&](const ChannelImage &f) {
                return solveMumfordShahOverRanks(ranks, f, options.parameters, options.settings, executor.get());
            });
        });
        int status = 0;
        ranks.phase("writing the outputs", [&] {
            if (ranks.root()) status = writeOutputs(options, image, solved);
        });
        return status;
    } catch (const RankFailure &failure) {
        if (failure.reportedHere()) throw std::runtime_error(failure.what());
        return kExitError;
    }
}
#endif

int mumfordShah(MumfordShahOptions options) {
#ifdef TIERFLOW_HAVE_MPI
    if (launchedUnderMpi()) return mumfordShahOverRanks(options);
#endif
    checkOptions(options);
    const ChannelPng image = readChannelPng(options.input);
    std::unique_ptr<Executor> executor;
    if (options.settings.method == MumfordShahMethod::Device)
        executor = std::make_unique<Executor>(selectDevices(options.device));
    const SolvedChannels solved = solveChannels(image, [&](const ChannelImage &f) {
        return solveMumfordShah(f, options.parameters, options.settings, executor.get());
    });
    return writeOutputs(options, image, solved);
}

}  // namespace

Command addMumfordShahCommand(CLI::App &app) {
    return addSubcommand<MumfordShahOptions>(
        app, "mumford-shah", "Piecewise-smooth Mumford-Shah approximation of a PNG image",
        [](CLI::App &sub, MumfordShahOptions &options) {
            sub.add_option("input", options.input, "Image: 8/16-bit gray or colour PNG")->required();
            sub.add_option("-o,--output", options.output, "Result (.png, the input's channels and bit depth)")->required();
            sub.add_option("--lambda", options.parameters.lambda, "Data weight lambda > 0 (default 500)");
            sub.add_option("--alpha", options.parameters.alpha, "Smoothness weight alpha > 0 (default 0.05)");
            sub.add_option("--nu", options.parameters.nu, "Jump-length weight nu > 0 (default 0.5)");
            sub.add_option("--labels", options.labels, "Labels L in [2, 1024] (default 16)");
            sub.add_option("--pixel-spacing", options.parameters.pixelSpacing,
                            "Pixel spacing h; 0 (default): 1 / max(width, height), the image on the unit square");
            sub.add_option("--iterations", options.settings.maxIterations, "Primal-dual iterations at most (default 2000)");
            sub.add_option("--tolerance", options.settings.tolerance,
                            "Stop when both residuals (RMS) are at most E; 0 runs all iterations (default 1e-3)");
            sub.add_option("--residual-interval", options.settings.residualInterval,
                            "Iterations between residual checks (default 10)");
            sub.add_option("--sweeps", options.settings.sweepsPerIteration,
                            "Dykstra sweeps per iteration at most, warm-started (default 4)");
            sub.add_option("--overlap", options.settings.tileOverlap,
                            "device: rows each band (of an image too large for the device, or one band per device with "
                            "several) is extended by on both sides; < 0 refuses images that do not fit (default 16)");
            sub.add_option("--method", options.method, "cpu (double, host; default), device (float, OpenCL) or lagrange (double, host, no inner loop: a cross-check)");
            sub.add_option("--edges", options.edges, "Write the jump set as an 8-bit PNG (255 on edges)");
            addDeviceOption(sub, options.device);
            sub.add_option("--stats", options.stats, "Write statistics (residuals per check) as JSON");
        },
        cli::mumfordShah);
}

}  // namespace tierflow::cli
