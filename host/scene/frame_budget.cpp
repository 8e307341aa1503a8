#include "host/scene/frame_budget.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>
#include <stdexcept>

#include "host/core/input_error.h"
#include "host/raycast/raycaster.h"
#include "host/scene/budget_curves.h"

namespace tierflow {

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

/// The full image size of a view.
std::pair<int, int> viewSize(const Scene &view) {
    return view.mesh ? std::pair{view.pbvr.width, view.pbvr.height} : std::pair{view.raycast.width, view.raycast.height};
}

/// PBVR levels at the scene's own particles and subpixels: their repetitions can be accumulated.
bool fullParticles(const QualityLevel &level) { return level.particleFraction == 1.0 && level.subpixelLevel == 0; }

/// A frame that a deadline can cut into a finished part and a part left to the coarse level:
/// ray casting in tiles (between rings of tiles) and global illumination (along the sweep).
bool cuttable(const Scene &view) {
    return !view.mesh && (view.globalIllumination || view.raycast.layout == PackageLayout::Tiles);
}

int repetitionsOf(const Scene &view, const QualityLevel &level) {
    return level.repetitions > 0 ? level.repetitions : view.pbvr.repetitions;
}

}  // namespace

std::string QualityLevel::describe() const {
    std::string text;
    char part[64];
    const auto add = [&](const char *piece) { text += (text.empty() ? "" : ", ") + std::string(piece); };
    if (imageDivisor > 1) std::snprintf(part, sizeof part, "image 1/%d", imageDivisor), add(part);
    if (stepFactor != 1.0) std::snprintf(part, sizeof part, "step x%g", stepFactor), add(part);
    if (samplesPerBin > 0) std::snprintf(part, sizeof part, "%d samples per shadow bin", samplesPerBin), add(part);
    if (fragmentsPerArray > 0) std::snprintf(part, sizeof part, "%d fragments per shadow array", fragmentsPerArray), add(part);
    if (particleFraction != 1.0) std::snprintf(part, sizeof part, "particles x%g", particleFraction), add(part);
    if (repetitions > 0) std::snprintf(part, sizeof part, "%d repetitions", repetitions), add(part);
    if (subpixelLevel > 0) std::snprintf(part, sizeof part, "subpixel level %d", subpixelLevel), add(part);
    return text.empty() ? "the scene's own" : text;
}

Scene sceneAtLevel(const Scene &view, const QualityLevel &level) {
    Scene scene = view;
    if (scene.mesh) {
        PbvrSettings &pbvr = scene.pbvr;
        pbvr.particleBudget *= level.particleFraction;
        if (level.repetitions > 0) pbvr.repetitions = level.repetitions;
        if (level.subpixelLevel > 0) pbvr.subpixelLevel = level.subpixelLevel;
        return scene;
    }
    RaycastSettings &raycast = scene.raycast;
    if (level.imageDivisor > 1) {
        // Rounded, at least one pixel; the camera's vertical field of view is kept, so the
        // smaller frame sees the same view.
        raycast.width = std::max(1, (raycast.width + level.imageDivisor / 2) / level.imageDivisor);
        raycast.height = std::max(1, (raycast.height + level.imageDivisor / 2) / level.imageDivisor);
    }
    raycast.stepVoxels = std::clamp(raycast.stepVoxels * level.stepFactor, kMinStepVoxels, kMaxStepVoxels);
    if (level.samplesPerBin > 0) scene.global.samplesPerBin = level.samplesPerBin;
    if (level.fragmentsPerArray > 0) scene.global.fragmentsPerArray = level.fragmentsPerArray;
    return scene;
}

std::vector<QualityLevel> qualityLadder(const Scene &scene) {
    std::vector<QualityLevel> ladder;
    const auto addUnique = [&ladder](const QualityLevel &level) {
        if (std::find(ladder.begin(), ladder.end(), level) == ladder.end()) ladder.push_back(level);
    };
    if (scene.mesh) {
        const PbvrSettings &own = scene.pbvr;
        // Fewer particles and coarser subpixels first, then the scene's own particles with the
        // repetitions doubling up to its R (the levels refinement accumulates).
        addUnique({.particleFraction = 0.25, .repetitions = 1, .subpixelLevel = std::max(1, own.subpixelLevel - 1)});
        addUnique({.particleFraction = 0.5, .repetitions = 1});
        for (int r = 1; r < own.repetitions; r *= 2) addUnique({.repetitions = r});
        for (QualityLevel &level : ladder) {
            if (level.repetitions == own.repetitions) level.repetitions = 0;
            if (level.subpixelLevel == own.subpixelLevel) level.subpixelLevel = 0;
        }
        std::erase(ladder, QualityLevel{});
        ladder.push_back(QualityLevel{});
        return ladder;
    }
    // (image divisor, step factor), coarse to fine. A divisor that would leave fewer than 16
    // pixels along an axis is left out.
    const int smallest = std::min(scene.raycast.width, scene.raycast.height);
    const bool global = scene.globalIllumination;
    const int ownBins = scene.global.samplesPerBin, ownMerge = scene.global.fragmentsPerArray;
    struct Rung {
        int divisor;
        double step;
        int shadowCoarsening;  // global illumination: bins and merged fragments times this (capped)
    };
    for (const Rung rung : {Rung{4, 4.0, 4}, Rung{2, 2.0, 2}, Rung{2, 1.0, 1}, Rung{1, 2.0, 2}, Rung{1, 1.5, 1}}) {
        if (smallest / rung.divisor < 16) continue;
        QualityLevel level{.imageDivisor = rung.divisor, .stepFactor = rung.step};
        if (global && rung.shadowCoarsening > 1) {
            level.samplesPerBin = std::min(8, ownBins * rung.shadowCoarsening);
            level.fragmentsPerArray = std::min(4, ownMerge * 2);
            if (level.samplesPerBin == ownBins) level.samplesPerBin = 0;
            if (level.fragmentsPerArray == ownMerge) level.fragmentsPerArray = 0;
        }
        addUnique(level);
    }
    ladder.push_back(QualityLevel{});
    return ladder;
}

RgbaImage upsampleBilinear(const RgbaImage &image, int width, int height) {
    if (image.width == width && image.height == height) return image;
    if (image.width < 1 || image.height < 1) throw std::invalid_argument("upsampleBilinear: an empty image");
    RgbaImage result(width, height);
    const double sx = double(image.width) / width, sy = double(image.height) / height;
    for (int y = 0; y < height; ++y) {
        // The output pixel's centre in the input's pixel coordinates, centres at integers.
        const double v = std::clamp((y + 0.5) * sy - 0.5, 0.0, double(image.height - 1));
        const int y0 = int(v), y1 = std::min(y0 + 1, image.height - 1);
        const float fy = float(v - y0);
        for (int x = 0; x < width; ++x) {
            const double u = std::clamp((x + 0.5) * sx - 0.5, 0.0, double(image.width - 1));
            const int x0 = int(u), x1 = std::min(x0 + 1, image.width - 1);
            const float fx = float(u - x0);
            const glm::vec4 top = glm::mix(image.at(x0, y0), image.at(x1, y0), fx);
            const glm::vec4 bottom = glm::mix(image.at(x0, y1), image.at(x1, y1), fx);
            result.at(x, y) = glm::mix(top, bottom, fy);
        }
    }
    return result;
}

BudgetedRenderer::BudgetedRenderer(SceneRenderer &renderer, const BudgetCurveTable *stored)
    : renderer_(renderer), stored_(stored) {}

BudgetedFrame BudgetedRenderer::renderLevel(const Scene &view, const QualityLevel &level) {
    const auto started = Clock::now();
    BudgetedFrame result;
    result.level = level;
    result.frame = renderer_.renderPixels(sceneAtLevel(view, level));
    const auto [width, height] = viewSize(view);
    result.pixels = upsampleBilinear(result.frame.pixels, width, height);
    result.frame.pixels = RgbaImage();  // the full-size copy is the one kept
    result.seconds = secondsSince(started);
    return result;
}

void BudgetedRenderer::measure(const Scene &view) {
    const std::vector<QualityLevel> ladder = qualityLadder(view);
    // Budgeted ray-cast frames run their tiles in rings against a deadline (another kernel
    // variant, more generations): measure them so, with a deadline that never comes.
    Scene measured = view;
    if (cuttable(view)) measured.raycast.deadline = Clock::now() + std::chrono::hours(24 * 365);
    // Each level twice: a warm-up (buffers of this size, kernels of this variant), then the
    // measured frame. The scene's own level first: its frame is the reference of every error.
    const auto measuredFrame = [&](const QualityLevel &level) {
        (void)renderLevel(measured, level);
        return renderLevel(measured, level);
    };
    const BudgetedFrame own = measuredFrame(QualityLevel{});
    std::vector<CurvePoint> points{{QualityLevel{}, own.seconds, 0.0}};
    for (const QualityLevel &level : ladder) {
        if (level == QualityLevel{}) continue;
        const BudgetedFrame frame = measuredFrame(level);
        points.push_back({level, frame.seconds, imageDifference(frame.pixels, own.pixels).rms});
    }
    // By time; a point no better than a faster one is never the best choice, so it goes.
    std::stable_sort(points.begin(), points.end(),
                     [](const CurvePoint &a, const CurvePoint &b) { return a.seconds < b.seconds; });
    curve_.clear();
    for (const CurvePoint &point : points)
        if (curve_.empty() || point.rmse < curve_.back().rmse) curve_.push_back(point);
    // The scene's own level ends the curve (error 0): refinement ends there.
    if (!(curve_.back().level == QualityLevel{})) {
        const auto own = std::find_if(points.begin(), points.end(),
                                      [](const CurvePoint &p) { return p.level == QualityLevel{}; });
        curve_.push_back(*own);
    }
    timeScale_ = 1.0;
    curveKey_ = budgetCurveKey(view);
    curveSource_ = "measured";
}

void BudgetedRenderer::prepare(const Scene &view) {
    const std::string key = budgetCurveKey(view);
    if (!curve_.empty() && key == curveKey_) return;
    const BudgetCurveTable::Stored *kept = stored_ ? stored_->find(renderer_.tuning().device, key) : nullptr;
    if (!kept) {
        measure(view);
        return;
    }
    curve_ = kept->points;
    curveKey_ = key;
    curveSource_ = kept->file.string();
    timeScale_ = 1.0;
    // One frame of the coarsest level, which every cut frame runs first: its buffers and kernels
    // are made here rather than in the first budgeted frame.
    (void)renderLevel(view, curve_.front().level);
}

void BudgetedRenderer::remember(const BudgetedFrame &frame, size_t curveIndex, double curveSeconds) {
    lastIndex_ = curveIndex;
    done_ = curveIndex + 1 == curve_.size();
    if (done_) lastFrame_ = frame;  // what refine() returns from now on
    // How the frame compared with the curve: predictions follow the view (a zoom costs more
    // pixels) and the machine's load, smoothed so one slow frame does not swing the choice.
    if (curveSeconds > 0.0) timeScale_ = 0.7 * timeScale_ + 0.3 * (frame.seconds / curveSeconds);
}

BudgetedFrame BudgetedRenderer::renderAgainstDeadline(const Scene &view, size_t curveIndex,
                                                      Clock::time_point deadline) {
    const auto started = Clock::now();
    const QualityLevel &level = curve_[curveIndex].level;
    // Coarse before fine: the fastest level, complete, is what a cut leaves in place.
    const SceneFrame coarse = renderer_.renderPixels(sceneAtLevel(view, curve_.front().level));
    Scene fine = sceneAtLevel(view, level);
    fine.raycast.deadline = deadline;
    BudgetedFrame result;
    result.level = level;
    result.frame = renderer_.renderPixels(fine);
    RgbaImage &pixels = result.frame.pixels;
    std::optional<RgbaImage> filler;
    const auto fill = [&](int x, int y) {
        if (!filler) filler = upsampleBilinear(coarse.pixels, pixels.width, pixels.height);
        pixels.at(x, y) = filler->at(x, y);
    };
    if (view.globalIllumination) {
        // The sweep marks the pixels it had not reached as NaN (GlobalIlluminator::render).
        for (int y = 0; y < pixels.height; ++y)
            for (int x = 0; x < pixels.width; ++x)
                if (std::isnan(pixels.at(x, y).a)) fill(x, y), ++result.unfinishedPixels;
    } else {
        const std::vector<UnfinishedTile> unfinished =
            unfinishedTiles(result.frame.report, result.frame.choice.raycast);
        for (const UnfinishedTile &tile : unfinished)
            for (int y = tile.y0; y < tile.y1; ++y)
                for (int x = tile.x0; x < tile.x1; ++x) fill(x, y), ++result.unfinishedPixels;
        result.unfinishedTiles = int(unfinished.size());
    }
    const auto [width, height] = viewSize(view);
    result.pixels = upsampleBilinear(pixels, width, height);
    result.frame.pixels = RgbaImage();
    result.seconds = secondsSince(started);
    return result;
}

BudgetedFrame BudgetedRenderer::render(const Scene &view, double budgetSeconds) {
    if (!(budgetSeconds > 0.0)) throw std::invalid_argument("BudgetedRenderer: the budget must be positive");
    prepare(view);
    const auto started = Clock::now();
    // A frame that can be cut at a deadline also pays for the coarse level.
    const bool cut = cuttable(view);
    const auto predicted = [&](size_t i) {
        return (curve_[i].seconds + (cut && i > 0 ? curve_.front().seconds : 0.0)) * timeScale_;
    };
    size_t chosen = 0;
    for (size_t i = 0; i < curve_.size(); ++i)
        if (predicted(i) <= budgetSeconds) chosen = i;
    // The deadline leaves a fifth of the budget for what follows the last ring: the generation
    // in flight, the readback and the upsampling.
    const auto deadline = started + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(0.8 * budgetSeconds));
    // PBVR ends on time by running fewer repetitions: those done by the deadline are averaged.
    Scene budgetedView = view;
    if (view.mesh) budgetedView.pbvr.deadline = deadline;
    BudgetedFrame frame = cut && chosen > 0 ? renderAgainstDeadline(view, chosen, deadline)
                                                 : renderLevel(budgetedView, curve_[chosen].level);
    frame.budgetSeconds = budgetSeconds;
    frame.predictedSeconds = predicted(chosen);
    frame.predictedRmse = curve_[chosen].rmse;
    lastView_ = view;
    haveView_ = true;
    startEnsemble(frame);
    remember(frame, chosen, predicted(chosen) / timeScale_);
    return frame;
}

void BudgetedRenderer::startEnsemble(BudgetedFrame &frame) {
    ensembleSum_.clear();
    ensembleRepetitions_ = 0;
    if (!lastView_.mesh || !fullParticles(frame.level)) return;
    // The frame is the mean of repetitions 0 .. r - 1 of the scene's own ensemble: keep its sum.
    ensembleRepetitions_ = frame.frame.pbvr.repetitions > 0 ? frame.frame.pbvr.repetitions
                                                              : repetitionsOf(lastView_, frame.level);
    ensembleSum_.resize(frame.pixels.pixels.size());
    for (size_t i = 0; i < ensembleSum_.size(); ++i) ensembleSum_[i] = frame.pixels.pixels[i] * float(ensembleRepetitions_);
    frame.repetitionsAccumulated = ensembleRepetitions_;
}

BudgetedFrame BudgetedRenderer::accumulateRepetitions() {
    const auto started = Clock::now();
    const int total = lastView_.pbvr.repetitions;
    // Doubling: each frame adds as many repetitions as the ensemble holds, so the error falls
    // by about the same factor every frame.
    const int chunk = std::min(ensembleRepetitions_, total - ensembleRepetitions_);
    Scene next = lastView_;
    next.pbvr.repetitions = chunk;
    next.pbvr.firstRepetition = ensembleRepetitions_;
    BudgetedFrame frame;
    frame.frame = renderer_.renderPixels(next);
    const RgbaImage &part = frame.frame.pixels;
    for (size_t i = 0; i < ensembleSum_.size(); ++i) ensembleSum_[i] += part.pixels[i] * float(chunk);
    ensembleRepetitions_ += chunk;
    frame.pixels = RgbaImage(part.width, part.height);
    const float inverse = 1.0f / float(ensembleRepetitions_);
    for (size_t i = 0; i < ensembleSum_.size(); ++i) frame.pixels.pixels[i] = ensembleSum_[i] * inverse;
    frame.frame.pixels = RgbaImage();
    frame.level = QualityLevel{.repetitions = ensembleRepetitions_ == total ? 0 : ensembleRepetitions_};
    frame.repetitionsAccumulated = ensembleRepetitions_;
    frame.seconds = secondsSince(started);
    // The curve point of the same repetitions (or the next one up) predicts its error.
    size_t index = lastIndex_;
    while (index + 1 < curve_.size() && repetitionsOf(lastView_, curve_[index].level) < ensembleRepetitions_ &&
           fullParticles(curve_[index + 1].level))
        ++index;
    frame.predictedRmse = curve_[index].rmse;
    lastIndex_ = index;
    done_ = ensembleRepetitions_ == total;
    if (done_) lastFrame_ = frame;
    return frame;
}

BudgetedFrame BudgetedRenderer::refine() {
    if (!haveView_) throw std::logic_error("BudgetedRenderer::refine: no frame rendered yet");
    if (done_) return lastFrame_;
    if (lastView_.mesh && ensembleRepetitions_ > 0 && ensembleRepetitions_ < lastView_.pbvr.repetitions)
        return accumulateRepetitions();
    const size_t next = lastIndex_ + 1;
    BudgetedFrame frame = renderLevel(lastView_, curve_[next].level);
    frame.predictedSeconds = curve_[next].seconds * timeScale_;
    frame.predictedRmse = curve_[next].rmse;
    startEnsemble(frame);
    remember(frame, next, curve_[next].seconds);
    return frame;
}

bool BudgetedRenderer::refined() const { return done_; }

double parseBudgetSeconds(const std::string &text, const std::string &option) {
    std::string number = text;
    double unit = 1e-3;  // a bare number is milliseconds
    if (number.size() > 2 && number.compare(number.size() - 2, 2, "ms") == 0) {
        number.resize(number.size() - 2);
    } else if (number.size() > 1 && number.back() == 's') {
        number.pop_back();
        unit = 1.0;
    }
    size_t used = 0;
    double value = 0.0;
    try {
        value = std::stod(number, &used);
    } catch (const std::exception &) {
        used = 0;
    }
    if (used == 0 || used != number.size() || !std::isfinite(value) || value <= 0.0 || value * unit > 3600.0)
        throw InputError(option + ": expected a time such as 40ms or 0.04s (at most an hour), got '" + text + "'");
    return value * unit;
}

}  // namespace tierflow
