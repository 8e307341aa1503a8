#include "tools/view/frame_view.h"

namespace tierflow::view {

Scene frameView(const Scene &requested, bool interacting, double budgetMilliseconds) {
    // No budget yet (issue 16 points 1-2 land here): every frame is the requested one.
    (void)interacting;
    (void)budgetMilliseconds;
    return requested;
}

}  // namespace tierflow::view
