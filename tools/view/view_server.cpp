#include "tools/view/view_server.h"

#include <httplib.h>

#include <chrono>
#include <cstdio>
#include <mutex>
#include <optional>
#include <random>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "host/core/input_error.h"
#include "host/io/image_io.h"
#include "host/scene/budget_curves.h"
#include "host/scene/frame_budget.h"
#include "host/scene/scene_renderer.h"
#include "tierflow/view/page.html.h"
#include "tools/view/frame_encoding.h"
#include "tools/view/view_state.h"

namespace tierflow::view {

using nlohmann::json;

std::string randomToken() {
    std::random_device device;
    std::string token;
    char digits[9];
    for (int word = 0; word < 4; ++word) {  // 4 x 32 bits
        std::snprintf(digits, sizeof digits, "%08x", unsigned(device()));
        token += digits;
    }
    return token;
}

namespace {

/// Compares in time independent of where the strings differ, so that the answer's timing tells
/// nothing of the token.
bool sameToken(const std::string &given, const std::string &token) {
    if (given.size() != token.size()) return false;
    unsigned char difference = 0;
    for (size_t i = 0; i < token.size(); ++i) difference |= (unsigned char)(given[i] ^ token[i]);
    return difference == 0;
}

std::string firstLine(const std::string &text) { return text.substr(0, text.find('\n')); }

json vectorJson(const glm::dvec3 &v) { return json::array({v.x, v.y, v.z}); }

std::string formatted(const char *format, double value) {
    char text[64];
    std::snprintf(text, sizeof text, format, value);
    return text;
}

/// The knobs of a frame for the page's status line, from the settings it ran with.
std::string knobsOf(const SceneFrame &frame, const EncodedImage &image, const ViewState &state) {
    const RendererChoice &choice = frame.choice;
    std::ostringstream knobs;
    knobs << image.width << "x" << image.height;
    if (choice.kind == RendererKind::Pbvr) {
        knobs << ", p_max " << formatted("%.3g", choice.pbvr.particleBudget) << ", repetitions "
              << choice.pbvr.repetitions << ", subpixel " << choice.pbvr.subpixelLevel << ", particles "
              << frame.pbvr.particles;
    } else {
        knobs << ", step " << formatted("%g", choice.raycast.stepVoxels) << ", illumination "
              << (choice.kind == RendererKind::GlobalIllumination ? "global" : "local");
    }
    knobs << ", transfer function " << state.transferFunction << ", opacity x" << formatted("%g", state.opacityScale);
    return knobs.str();
}

}  // namespace

struct ViewServer::Impl {
    Executor &executor;
    ViewServerOptions options;
    ViewContext context;
    Scene loaded;
    SceneRenderer renderer;
    // With --budget: interactive frames under it, refinement after (host/scene/frame_budget.h).
    // Its curve is measured on the first interactive frame.
    std::optional<BudgetedRenderer> budgeted;
    std::string budgetedViewKey;  // the overrides of the view being refined
    std::mutex renderMutex;  // httplib serves on a thread pool; the renderer takes one frame at a time
    httplib::Server http;
    int port = 0;

    Impl(Executor &executor_, ViewServerOptions options_)
        : executor(executor_), options(std::move(options_)),
          context(makeViewContext(options.scene, options.transferFunctionFolder)),
          loaded(loadScene(options.scene)), renderer(executor, loaded) {
        if (options.token.empty()) options.token = randomToken();
        if (options.budgetMilliseconds > 0.0) {
            // The curve of the scene's own view, measured before the first request rather than
            // on the first drag (seconds on a CPU); other renderers or sizes are measured when
            // a request asks for them.
            budgeted.emplace(renderer, &budgetCurveTable());
            budgeted->prepare(loaded);
        }
        routes();
        port = options.port == 0 ? http.bind_to_any_port(options.listen)
                                 : (http.bind_to_port(options.listen, options.port) ? options.port : -1);
        if (port < 0)
            throw InputError("--listen " + options.listen + " --port " + std::to_string(options.port) +
                             ": cannot listen there (address in use or not this machine's)");
    }

    void routes() {
        http.set_payload_max_length(options.maxBodyBytes);
        http.set_pre_routing_handler([this](const httplib::Request &request, httplib::Response &response) {
            std::string given = request.get_param_value("token");
            if (given.empty()) given = request.get_header_value("X-Tierflow-Token");
            if (sameToken(given, options.token)) return httplib::Server::HandlerResponse::Unhandled;
            response.status = 403;
            response.set_content("tierflow view: missing or wrong token (use the URL the server printed)\n",
                                 "text/plain");
            return httplib::Server::HandlerResponse::Handled;
        });
        http.Get("/", [](const httplib::Request &, httplib::Response &response) {
            response.set_content(std::string(kPageHtml), "text/html; charset=utf-8");
        });
        http.Get("/api/info", [this](const httplib::Request &, httplib::Response &response) {
            response.set_content(info().dump(), "application/json");
        });
        http.Post("/api/frame", [this](const httplib::Request &request, httplib::Response &response) {
            answer(response, [&] { frame(request, response); });
        });
        http.Post("/api/save", [this](const httplib::Request &request, httplib::Response &response) {
            answer(response, [&] {
                const ViewState state = parseViewState(request.body, context);
                (void)sceneOfView(state, context);  // the scene reader's checks, as for a frame
                response.set_header("Content-Disposition", "attachment; filename=\"view.json\"");
                response.set_content(savedScene(state, context).dump(4) + "\n", "application/json");
            });
        });
    }

    /// Runs a route's work; a bad request is a 400 with its one line, any other failure a 500,
    /// and the server keeps serving either way.
    template <class Work>
    static void answer(httplib::Response &response, Work work) {
        try {
            work();
        } catch (const ViewRequestError &error) {
            response.status = 400;
            response.set_content(firstLine(error.what()) + "\n", "text/plain");
        } catch (const InputError &error) {
            response.status = 400;
            response.set_content(firstLine(error.what()) + "\n", "text/plain");
        } catch (const std::exception &error) {
            response.status = 500;
            response.set_content("tierflow view: " + firstLine(error.what()) + "\n", "text/plain");
        }
    }

    /// What one request renders: the view, or with --budget an interactive frame under the
    /// budget (host/scene/frame_budget.h) or the next refinement of the last one.
    struct RenderedFrame {
        EncodedImage image;
        SceneFrame frame;
        std::string knobs;          // the budget's level and its predicted error, if any
        bool refined = true;        // false while refinement has further frames to give
        double seconds = 0.0;
    };

    RenderedFrame renderRequest(const Scene &view, const ViewState &state, const std::string &viewKey, bool refine) {
        const std::lock_guard<std::mutex> lock(renderMutex);
        RenderedFrame result;
        if (!budgeted || (!state.interacting && !refine)) {
            // The still, or no budget: the requested view as it is.
            result.frame = renderer.render(view, PixelEncoding::Rgba8);
            result.image = std::move(result.frame.image);
            result.seconds = result.frame.frameSeconds;
            return result;
        }
        // A refinement continues the last budgeted view; another view starts with a budgeted frame.
        const BudgetedFrame frame = refine && viewKey == budgetedViewKey ? budgeted->refine()
                                                                   : budgeted->render(view, options.budgetMilliseconds * 1e-3);
        budgetedViewKey = viewKey;
        result.frame = frame.frame;
        result.image = encodeImage(frame.pixels, PixelEncoding::Rgba8);
        result.refined = budgeted->refined();
        result.seconds = frame.seconds;
        result.knobs = "level: " + frame.level.describe() + formatted(", predicted RMSE %.2g", frame.predictedRmse);
        if (frame.repetitionsAccumulated > 0)
            result.knobs += ", " + std::to_string(frame.repetitionsAccumulated) + " repetitions accumulated";
        return result;
    }

    void frame(const httplib::Request &request, httplib::Response &response) {
        const std::string format = request.has_param("format") ? request.get_param_value("format") : "jpeg";
        if (format != "jpeg" && format != "png")
            throw ViewRequestError("view request: 'format' must be jpeg or png, got \"" + format + "\"");
        const std::string refineParameter = request.has_param("refine") ? request.get_param_value("refine") : "0";
        if (refineParameter != "0" && refineParameter != "1")
            throw ViewRequestError("view request: 'refine' must be 0 or 1, got \"" + refineParameter + "\"");
        const ViewState state = parseViewState(request.body, context);
        // The request's scene overrides name the view (not its "interacting" flag, spelling or
        // key order): a refinement of another view starts that view with a budgeted frame.
        std::string viewKey;
        for (const std::string &override : state.overrides()) viewKey += override + "\n";
        const RenderedFrame rendered = renderRequest(sceneOfView(state, context), state, viewKey, refineParameter == "1");
        const auto encodeStart = std::chrono::steady_clock::now();
        const std::vector<uint8_t> bytes = format == "png" ? encodePng(rendered.image) : encodeJpeg(rendered.image);
        const double encodeSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - encodeStart).count();
        response.set_header("X-Frame-Ms", formatted("%.1f", rendered.seconds * 1e3));
        response.set_header("X-Kernel-Ms", formatted("%.1f", rendered.frame.kernelSeconds() * 1e3));
        response.set_header("X-Encode-Ms", formatted("%.1f", encodeSeconds * 1e3));
        response.set_header("X-Budget-Ms", formatted("%g", options.budgetMilliseconds));
        response.set_header("X-Knobs", knobsOf(rendered.frame, rendered.image, state) +
                                           (rendered.knobs.empty() ? "" : "; " + rendered.knobs));
        response.set_header("X-Refined", rendered.refined ? "done" : "more");
        response.set_header("Cache-Control", "no-store");
        response.set_content(std::string(bytes.begin(), bytes.end()), format == "png" ? "image/png" : "image/jpeg");
    }

    /// What the page starts from: the loaded scene's view and the choices it offers.
    json info() const {
        const RaycastSettings &view = loaded.raycast;
        json result = {
            {"scene", options.scene.filename().string()},
            {"mesh", context.mesh},
            {"camera", {{"eye", vectorJson(view.camera.eye)}, {"target", vectorJson(view.camera.target)},
                        {"up", vectorJson(view.camera.up)}, {"fov_y", view.camera.fovYDegrees}}},
            {"image", {{"width", view.width}, {"height", view.height}}},
            {"max_image_side", kMaxImageSide},
            {"illumination", loaded.globalIllumination ? "global" : "local"},
            {"light_direction", view.lights.empty() ? json() : vectorJson(view.lights.front().direction)},
            {"transfer_functions", transferFunctionNames(context)},
            {"pbvr_particles", context.mesh ? json(loaded.pbvr.particleBudget) : json()},
            {"budget_ms", options.budgetMilliseconds},
        };
        return result;
    }
};

ViewServer::ViewServer(Executor &executor, ViewServerOptions options)
    : impl_(std::make_unique<Impl>(executor, std::move(options))) {}
ViewServer::~ViewServer() { stop(); }

int ViewServer::port() const { return impl_->port; }
const std::string &ViewServer::token() const { return impl_->options.token; }
std::string ViewServer::budgetCurveSource() const {
    return impl_->budgeted ? impl_->budgeted->curveSource() : std::string("none (no budget)");
}

std::string ViewServer::url() const {
    const std::string &host = impl_->options.listen;
    const bool ipv6 = host.find(':') != std::string::npos;
    return "http://" + (ipv6 ? "[" + host + "]" : host) + ":" + std::to_string(impl_->port) + "/?token=" + token();
}
bool ViewServer::serve() { return impl_->http.listen_after_bind(); }
void ViewServer::stop() { impl_->http.stop(); }

}  // namespace tierflow::view
