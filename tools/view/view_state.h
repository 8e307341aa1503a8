#pragma once
// A view request of `tierflow view` (the page's JSON body), checked key by key and turned into
// scene overrides, so that the scene reader (host/scene/scene.h) validates the values as it
// validates `tierflow render --set`. The request's keys:
//
//   "camera"             {"eye": [3], "target": [3], "up": [3], "fov_y": n}, any subset
//   "image"              {"width": w, "height": h}, integers in [1, kMaxImageSide]
//   "light_direction"    [3]: the first light's direction (volume scenes)
//   "illumination"       "local" | "global" (volume scenes)
//   "transfer_function"  a name of transferFunctionNames(), or kSceneTransferFunction
//   "opacity_scale"      n in [1e-3, 1e3]: opacities apply per (the function's own unit distance / n)
//   "pbvr_particles"     PBVR's "pbvr.p_max" (mesh scenes)
//   "interacting"        true while the mouse moves; false (the default) for a still
//
// Anything else, a wrong type or a number that is not finite is a ViewRequestError, one line
// naming the key, which the server answers as a 400.

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "host/scene/scene.h"

namespace tierflow::view {

/// The largest image side a view request may ask for: 2048^2 frames already take seconds on a CPU.
constexpr int kMaxImageSide = 2048;
/// The name of the scene's own transfer function in "transfer_function".
inline constexpr const char *kSceneTransferFunction = "(scene)";

class ViewRequestError : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

/// The loaded scene, against which requests are checked and to which they apply.
struct ViewContext {
    std::filesystem::path sceneFile;
    std::string sceneText;  ///< the file as read, parsed again with each request's overrides
    bool mesh = false;
    /// The presets of the transfer-function folder by name (file stem), and the scene's own.
    std::map<std::string, std::filesystem::path> transferFunctions;
    /// Each preset's own unit distance (the scene's "opacity_unit_distance" for its own).
    std::map<std::string, double> unitDistances;
};

/// Reads the scene file and the *.json presets of `transferFunctionFolder` (a missing folder
/// lists none). InputError naming the file for a scene or preset that does not read.
ViewContext makeViewContext(const std::filesystem::path &sceneFile, const std::filesystem::path &transferFunctionFolder);
/// The names a request may give as "transfer_function", the scene's own first.
std::vector<std::string> transferFunctionNames(const ViewContext &context);

/// A checked request: the scene keys it sets, as dotted paths with their JSON values.
struct ViewState {
    std::vector<std::pair<std::string, nlohmann::json>> keys;
    bool interacting = false;
    std::string transferFunction = kSceneTransferFunction;
    double opacityScale = 1.0;
    /// The keys as `--set` overrides ("camera.eye=[1,2,3]").
    std::vector<std::string> overrides() const;
};

/// ViewRequestError for malformed JSON, an unknown key or a bad value.
ViewState parseViewState(const std::string &body, const ViewContext &context);
/// The loaded scene with the request applied; InputError (from the scene reader) for a value it
/// refuses (a camera looking along its up vector, too many particles).
Scene sceneOfView(const ViewState &state, const ViewContext &context);
/// The scene file of this view: the loaded scene's JSON with the request's keys written in and
/// its paths made absolute, so that `tierflow render` renders the same image from anywhere.
nlohmann::json savedScene(const ViewState &state, const ViewContext &context);

}  // namespace tierflow::view
