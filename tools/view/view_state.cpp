#include "tools/view/view_state.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <system_error>

#include "host/core/input_error.h"
#include "host/core/transfer_function.h"

namespace tierflow::view {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

[[noreturn]] void refuse(const std::string &message) { throw ViewRequestError("view request: " + message); }

std::string shortDump(const json &value) {
    std::string text = value.dump();
    return text.size() > 60 ? text.substr(0, 57) + "..." : text;
}

double finiteNumber(const json &value, const std::string &key) {
    if (!value.is_number() || !std::isfinite(value.get<double>()))
        refuse("'" + key + "' must be a finite number, got " + shortDump(value));
    return value.get<double>();
}

json vector3(const json &value, const std::string &key) {
    if (!value.is_array() || value.size() != 3)
        refuse("'" + key + "' must be an array of 3 finite numbers, got " + shortDump(value));
    for (const json &component : value)
        if (!component.is_number() || !std::isfinite(component.get<double>()))
            refuse("'" + key + "' must be an array of 3 finite numbers, got " + shortDump(value));
    return value;
}

json imageSide(const json &value, const std::string &key) {
    const double side = finiteNumber(value, key);
    if (side != std::floor(side) || side < 1 || side > kMaxImageSide)
        refuse("'" + key + "' must be an integer in [1, " + std::to_string(kMaxImageSide) + "], got " + shortDump(value));
    return int(side);
}

void requireVolumeScene(const ViewContext &context, const std::string &key) {
    if (context.mesh) refuse("'" + key + "' applies to volume scenes; this scene is a mesh (PBVR)");
}

std::string readText(const fs::path &file) {
    std::ifstream stream(file, std::ios::binary);
    if (!stream) throw InputError(file.string() + ": cannot open scene file");
    std::ostringstream text;
    text << stream.rdbuf();
    return text.str();
}

/// A path key of the scene document, made absolute against the scene's folder.
void makeAbsolute(json &holder, const char *key, const fs::path &folder) {
    if (!holder.is_object() || !holder.contains(key) || !holder[key].is_string()) return;
    const fs::path path = holder[key].get<std::string>();
    if (path.is_relative()) holder[key] = (folder / path).lexically_normal().string();
}

}  // namespace

ViewContext makeViewContext(const fs::path &sceneFile, const fs::path &transferFunctionFolder) {
    ViewContext context;
    context.sceneFile = sceneFile;
    context.sceneText = readText(sceneFile);
    const Scene scene = parseScene(context.sceneText, sceneFile);
    context.mesh = scene.mesh.has_value();
    context.transferFunctions[kSceneTransferFunction] = scene.transferFunctionFile;
    context.unitDistances[kSceneTransferFunction] = loadSceneTransferFunction(scene).unitDistance;
    std::error_code error;
    for (const fs::directory_entry &entry : fs::directory_iterator(transferFunctionFolder, error)) {
        if (entry.path().extension() != ".json") continue;
        const std::string name = entry.path().stem().string();
        context.transferFunctions[name] = fs::absolute(entry.path());
        context.unitDistances[name] = readTransferFunction(entry.path()).unitDistance;
    }
    return context;
}

std::vector<std::string> transferFunctionNames(const ViewContext &context) {
    std::vector<std::string> names{kSceneTransferFunction};
    for (const auto &[name, file] : context.transferFunctions)
        if (name != kSceneTransferFunction) names.push_back(name);
    return names;
}

std::vector<std::string> ViewState::overrides() const {
    std::vector<std::string> result;
    for (const auto &[key, value] : keys) result.push_back(key + "=" + value.dump());
    return result;
}

ViewState parseViewState(const std::string &body, const ViewContext &context) {
    json request;
    try {
        request = json::parse(body);
    } catch (const json::exception &error) {  // parse_error, and out_of_range for 1e999
        refuse(std::string("malformed JSON: ") + error.what());
    }
    if (!request.is_object()) refuse("the body must be a JSON object, got " + shortDump(request));

    ViewState state;
    for (const auto &[key, value] : request.items()) {
        if (key == "camera") {
            if (!value.is_object()) refuse("'camera' must be an object, got " + shortDump(value));
            for (const auto &[part, partValue] : value.items()) {
                const std::string dotted = "camera." + part;
                if (part == "eye" || part == "target" || part == "up")
                    state.keys.emplace_back(dotted, vector3(partValue, dotted));
                else if (part == "fov_y")
                    state.keys.emplace_back(dotted, finiteNumber(partValue, dotted));
                else
                    refuse("unknown key '" + dotted + "' (known: eye, target, up, fov_y)");
            }
        } else if (key == "image") {
            if (!value.is_object()) refuse("'image' must be an object, got " + shortDump(value));
            for (const auto &[part, partValue] : value.items()) {
                const std::string dotted = "image." + part;
                if (part != "width" && part != "height") refuse("unknown key '" + dotted + "' (known: width, height)");
                state.keys.emplace_back(dotted, imageSide(partValue, dotted));
            }
        } else if (key == "light_direction") {
            requireVolumeScene(context, key);
            state.keys.emplace_back("lights.0.direction", vector3(value, key));
        } else if (key == "illumination") {
            requireVolumeScene(context, key);
            if (!value.is_string()) refuse("'illumination' must be \"local\" or \"global\", got " + shortDump(value));
            state.keys.emplace_back("illumination", value);
        } else if (key == "transfer_function") {
            if (!value.is_string() || !context.transferFunctions.contains(value.get<std::string>()))
                refuse("'transfer_function' must be one of the listed names, got " + shortDump(value));
            state.transferFunction = value.get<std::string>();
        } else if (key == "opacity_scale") {
            state.opacityScale = finiteNumber(value, key);
            if (state.opacityScale < 1e-3 || state.opacityScale > 1e3)
                refuse("'opacity_scale' must be in [0.001, 1000], got " + shortDump(value));
        } else if (key == "pbvr_particles") {
            if (!context.mesh) refuse("'pbvr_particles' applies to mesh scenes; this scene is a volume");
            state.keys.emplace_back("pbvr.p_max", finiteNumber(value, key));
        } else if (key == "interacting") {
            if (!value.is_boolean()) refuse("'interacting' must be true or false, got " + shortDump(value));
            state.interacting = value.get<bool>();
        } else {
            refuse("unknown key '" + key + "' (known: camera, image, light_direction, illumination, "
                   "transfer_function, opacity_scale, pbvr_particles, interacting)");
        }
    }
    // The opacity scale is stored the way a scene file can say it: the function's own unit
    // distance divided by the scale (a larger scale makes a shorter distance, a denser look).
    if (state.transferFunction != kSceneTransferFunction)
        state.keys.emplace_back("transfer_function", context.transferFunctions.at(state.transferFunction).string());
    if (state.transferFunction != kSceneTransferFunction || state.opacityScale != 1.0)
        state.keys.emplace_back("opacity_unit_distance",
                                context.unitDistances.at(state.transferFunction) / state.opacityScale);
    return state;
}

Scene sceneOfView(const ViewState &state, const ViewContext &context) {
    return parseScene(context.sceneText, context.sceneFile, state.overrides());
}

json savedScene(const ViewState &state, const ViewContext &context) {
    json scene = json::parse(context.sceneText);
    const fs::path folder = fs::absolute(context.sceneFile).parent_path();
    for (const char *key : {"volume", "mesh", "transfer_function"}) {
        makeAbsolute(scene, key, folder);
        if (scene.contains(key)) makeAbsolute(scene[key], "file", folder);
    }
    for (const auto &[key, value] : state.keys) {
        std::string pointer = "/" + key;
        std::replace(pointer.begin(), pointer.end(), '.', '/');
        scene[json::json_pointer(pointer)] = value;
    }
    scene["$comment"] = "Saved by tierflow view from " + fs::absolute(context.sceneFile).lexically_normal().string() +
                        "; render it with: tierflow render THIS.json -o view.png";
    return scene;
}

}  // namespace tierflow::view
