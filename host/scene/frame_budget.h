#pragma once
// Frames under a time budget, and progressive refinement after the last change (issue 16).
//
// The knobs that trade time for error (image scale and step for the ray caster and the global
// illuminator, shadow resolution and fragment merging for the latter, particles, repetitions and
// subpixel level for PBVR) are set together by a quality level. A scene's ladder of levels runs
// from coarse to the scene's own; measure() renders each level once on this device and records
// its warm frame time and its RMSE against the scene's own image: the time-against-error curve.
// A budgeted frame takes the level of least error whose time, predicted from the curve and
// scaled by how the last frames compared with their predictions, fits the budget. After the view
// stops changing, refine() walks the levels of less error, up to the scene's own image; for PBVR
// it accumulates repetitions into the ensemble average instead of starting over.

#include <chrono>
#include <string>
#include <vector>

#include "host/core/image.h"
#include "host/scene/scene_renderer.h"

namespace tierflow {

/// One setting of the knobs, relative to the scene's own values (1 and 0 keep them).
struct QualityLevel {
    int imageDivisor = 1;          ///< ray casting, global illumination: render at size / d, upsampled
    double stepFactor = 1.0;       ///< ray casting, global illumination: the step times this
    int samplesPerBin = 0;         ///< global illumination: shadow samples per bin; 0 keeps the scene's
    int fragmentsPerArray = 0;     ///< global illumination: merged fragments; 0 keeps the scene's
    double particleFraction = 1.0; ///< PBVR: p_max times this
    int repetitions = 0;           ///< PBVR: R; 0 keeps the scene's
    int subpixelLevel = 0;         ///< PBVR: l; 0 keeps the scene's

    bool operator==(const QualityLevel &) const = default;
    /// "image 1/2, step x2" and so on; "the scene's own" for the identity.
    std::string describe() const;
};

/// `view` with a level's knobs applied: what the renderer is asked for.
Scene sceneAtLevel(const Scene &view, const QualityLevel &level);

/// The levels worth measuring for `scene`, coarse first; the last is the scene's own (identity).
std::vector<QualityLevel> qualityLadder(const Scene &scene);

/// `image` resampled bilinearly to width x height, pixel centres aligned (the low-resolution
/// frame and the full one see the same view through the same camera).
RgbaImage upsampleBilinear(const RgbaImage &image, int width, int height);

/// A point of the time-against-error curve.
struct CurvePoint {
    QualityLevel level;
    double seconds = 0.0;  ///< warm frame time on this device, upsampling included
    double rmse = 0.0;     ///< against the scene's own image of the measured view
};

/// One budgeted or refined frame.
struct BudgetedFrame {
    RgbaImage pixels;  ///< premultiplied, the view's full size
    SceneFrame frame;  ///< the renderer's frame at the level's size
    QualityLevel level;
    double budgetSeconds = 0.0;     ///< 0 for a refinement frame
    double predictedSeconds = 0.0;  ///< from the curve, scaled by the recent frames
    double predictedRmse = 0.0;     ///< from the curve
    double seconds = 0.0;           ///< measured: the whole call
    int repetitionsAccumulated = 0; ///< PBVR refinement: repetitions in the ensemble so far
    /// Ray casting: tiles of the chosen level that the deadline cut, filled from the coarsest level.
    int unfinishedTiles = 0;
    /// Ray casting and global illumination: pixels (of the chosen level's size) that the
    /// deadline left to the coarsest level.
    int unfinishedPixels = 0;
};

/// Not thread-safe, like the SceneRenderer it renders through (which must outlive it).
class BudgetCurveTable;

class BudgetedRenderer {
  public:
    using Clock = std::chrono::steady_clock;
    /// `stored`: curves kept from earlier runs (host/scene/budget_curves.h); a view whose curve
    /// it holds for this renderer's device is not measured. Null: every curve is measured.
    explicit BudgetedRenderer(SceneRenderer &renderer, const BudgetCurveTable *stored = nullptr);

    /// Renders every level of `view`'s ladder twice (a warm-up, then the measured frame) and
    /// keeps the curve, levels of more time and no less error dropped. Called by the first
    /// budgeted frame when no curve exists.
    void measure(const Scene &view);
    const std::vector<CurvePoint> &curve() const { return curve_; }
    /// Makes sure a curve for `view` exists: the stored one (then one warm-up frame of its
    /// coarsest level) or else measure(view). render() calls it; callers call it to keep the
    /// measuring out of their first frame's time.
    void prepare(const Scene &view);
    /// Where the curve came from: "measured", or the budget-curve file it was read from.
    const std::string &curveSource() const { return curveSource_; }
    /// What the curve is for (budgetCurveKey of the view).
    const std::string &curveKey() const { return curveKey_; }

    /// The best frame of `view` that fits `budgetSeconds`: the level of least error predicted to
    /// fit, else the fastest. Where no curve exists for this view's key (renderer, image size,
    /// scene content), it is taken from the stored curves or else measured first. Ends any refinement in progress. A ray-cast frame runs the coarsest
    /// level first and then the chosen one against a deadline within the budget, its tiles in
    /// rings from the image centre out; a global-illumination frame does the same, its sweep
    /// cut where the deadline finds it. Where the deadline cuts, the coarse pixels stay, so a
    /// frame cut short is a complete coarser image. A PBVR frame starts no repetition after that
    /// deadline and averages those that ran.
    BudgetedFrame render(const Scene &view, double budgetSeconds);

    /// The next frame of refinement of the view of the last render(): a level of less error than
    /// the last frame's, or for PBVR more repetitions of the scene's own level in the ensemble.
    /// After the scene's own image has been returned, refined() is true and refine() returns it
    /// again without rendering.
    BudgetedFrame refine();
    bool refined() const;

  private:
    BudgetedFrame renderLevel(const Scene &view, const QualityLevel &level);
    BudgetedFrame renderAgainstDeadline(const Scene &view, size_t curveIndex, Clock::time_point deadline);
    BudgetedFrame accumulateRepetitions();
    /// After a frame of lastView_ at `frame.level`: a PBVR frame at the scene's own particles
    /// starts the ensemble that refinement accumulates into; any other frame ends it.
    void startEnsemble(BudgetedFrame &frame);
    void remember(const BudgetedFrame &frame, size_t curveIndex, double curveSeconds);

    SceneRenderer &renderer_;
    std::vector<CurvePoint> curve_;  // by time, ascending; error descending
    std::string curveKey_;           // budgetCurveKey of the view it was measured for
    std::string curveSource_;
    const BudgetCurveTable *stored_ = nullptr;
    Scene lastView_;
    bool haveView_ = false;
    size_t lastIndex_ = 0;            // the curve point of the last frame
    bool done_ = false;
    BudgetedFrame lastFrame_;  // the scene's own frame, once refinement reached it
    double timeScale_ = 1.0;          // measured over predicted, smoothed over the recent frames
    // PBVR refinement: the ensemble sum so far and its repetition count.
    std::vector<glm::vec4> ensembleSum_;
    int ensembleRepetitions_ = 0;
};

/// Parses a budget given as "40ms", "0.04s" or "40" (milliseconds); InputError naming `option`.
double parseBudgetSeconds(const std::string &text, const std::string &option);

}  // namespace tierflow
