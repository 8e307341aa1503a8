// PBVR regrouping benchmark on the graded mesh (thesis table 6.5 in miniature): time per frame
// (best of 3, after a warm-up that builds the kernels) with regrouping off, in chunks of K
// particles and flat, same seed, checking that every variant gives the same image.
// Usage: tierflow_bench_pbvr [cells-per-axis=16] [p_max=2e6] [volume-ratio=1000]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "dispatcher/executor.h"
#include "host/pbvr.h"

using namespace tierflow;

int main(int argc, char **argv) {
    const int n = argc > 1 ? std::atoi(argv[1]) : 16;
    const double budget = argc > 2 ? std::atof(argv[2]) : 2e6;
    const double ratio = argc > 3 ? std::atof(argv[3]) : 1000.0;
    Executor executor(selectDevices(""));
    const TetraMesh mesh = makeGradedMesh({n, n, n}, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, ratio,
                                          [](glm::dvec3 p) { return std::exp(-8.0 * glm::dot(p + 0.5, p + 0.5)); });
    TransferFunction tf;
    tf.color = {{0.0, glm::dvec3(0.1, 0.2, 1.0)}, {1.0, glm::dvec3(1.0, 0.4, 0.0)}};
    tf.opacity = {{0.0, 0.02}, {1.0, 0.8}};
    PbvrRenderer renderer(executor, mesh, tf);
    PbvrSettings settings;
    settings.camera.eye = {1.2, 1.0, 2.5};
    settings.width = settings.height = 256;
    settings.subpixelLevel = 2;
    settings.particleBudget = budget;
    std::printf("cells %zu, p_max %.3g, volume ratio %.0f, %dx%d l=%d\n", mesh.cellCount(), budget, ratio,
                settings.width, settings.height, settings.subpixelLevel);
    RgbaImage first;
    for (int variant = -1; variant < 8; ++variant) {
        const uint32_t ks[] = {0, 64, 256, 1024, 4096, 64, 256, 1024};
        settings.regrouping = variant <= 0 ? PbvrRegrouping::Off : variant < 5 ? PbvrRegrouping::Chunks : PbvrRegrouping::Flat;
        settings.chunkParticles = variant <= 0 ? 256 : ks[variant];
        RunReport report;
        PbvrStatistics stats;
        double best = 1e30;
        RgbaImage image;
        for (int trial = 0; trial < 3; ++trial) {
            image = renderer.render(settings, &report, &stats);
            best = std::min(best, stats.seconds);
        }
        if (variant < 0) continue;  // warm-up (kernel build)
        if (variant == 0) first = image;
        const bool same = image.pixels == first.pixels;
        std::printf("%-8s K=%-5u %8.4f s  generations %5zu  particles %llu  %s\n",
                    std::string(to_string(settings.regrouping)).c_str(), variant == 0 ? 0u : settings.chunkParticles,
                    best, report.generations, (unsigned long long)stats.particles, same ? "same image" : "IMAGE DIFFERS");
    }
}
