#pragma once
// Budget curves kept beside the tuning table (issue 16): the time-against-error curve a
// BudgetedRenderer measured for a scene on a device, so that a later run's first budgeted frame
// chooses from it instead of measuring every level first. `tierflow tune --budget-scene` writes
// them; `tierflow render --budget` and `tierflow view --budget` read them.
//
// Files: <tuning folder>/budget-curves/<device>.json (tuningFileNameFor) (the tuning folder of
// host/scene/device_tuning.h; beside the file where TIERFLOW_TUNING names one):
//
//   {"$comment": "...",
//    "device": "NVIDIA H100 80GB HBM3",
//    "curves": [{"key": "global 1024x1024 3f9c0a7d51e2b864",
//                "points": [{"level": {"image_divisor": 2, "step_factor": 2}, "seconds": 0.004, "rmse": 0.012},
//                           ...,
//                           {"level": {}, "seconds": 0.021, "rmse": 0}]}]}
//
// A curve's key is budgetCurveKey(): the renderer, the image size and a hash of the scene's
// content key (its document without the keys a view changes), so an edited scene, other data or
// other particle counts are measured anew. Points are by time ascending, error descending, the
// scene's own level (an empty "level") last, as BudgetedRenderer::curve() holds them.

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "host/scene/frame_budget.h"

namespace tierflow {

/// What a curve of `view` was measured for: renderer, image size and a hash of its content key.
std::string budgetCurveKey(const Scene &view);

/// The curves of every device found in one folder.
class BudgetCurveTable {
  public:
    struct Stored {
        std::vector<CurvePoint> points;
        std::filesystem::path file;
    };

    /// <folder>/budget-curves for a tuning location (a folder, or a file whose folder is taken).
    static std::filesystem::path folderFor(const std::filesystem::path &tuningLocation);

    /// Reads every *.json of `folder` (absent: no curves); InputError naming the file when one is
    /// malformed, a level's knob is unknown or out of range, or the points are out of order.
    void load(const std::filesystem::path &folder);

    /// The curve of `key` measured on `device`, or null.
    const Stored *find(const std::string &device, const std::string &key) const;

    /// Sets the curve of `key` in `file` (the device's file; created when absent, its other
    /// curves kept), written to a temporary name and renamed; InputError naming the file.
    static void write(const std::filesystem::path &file, const std::string &device, const std::string &key,
                      const std::vector<CurvePoint> &points);

  private:
    std::map<std::pair<std::string, std::string>, Stored> curves_;  // (device, key)
};

/// The process-wide table, read on first use from beside tuningTableLocation() (no location:
/// no curves). A malformed file fails every lookup with the same InputError.
const BudgetCurveTable &budgetCurveTable();

}  // namespace tierflow
