#pragma once
// The budget seam of `tierflow view`: the one place where a requested view becomes the view that
// is rendered. For now it returns the request unchanged; the frame budget and progressive
// refinement (host/scene/frame_budget.h) plug in here, so that the server, the page and the tests
// need no change when they do.

#include "host/scene/scene.h"

namespace tierflow::view {

/// The view to render for `requested`: `interacting` is true while the mouse moves (a coarser
/// frame may do), false for the still; `budgetMilliseconds` is `--budget` (0: none).
Scene frameView(const Scene &requested, bool interacting, double budgetMilliseconds);

}  // namespace tierflow::view
