#pragma once
// The HTTP server of `tierflow view`: one page (page.html, embedded at build time) and the routes
// it calls, every one behind a random token, as Jupyter's are:
//
//   GET  /               the page
//   GET  /api/info       the scene's view (camera, image, light, illumination, transfer functions)
//   POST /api/frame      a view request (tools/view/view_state.h) -> image/jpeg, or image/png with
//                        ?format=png; headers X-Frame-Ms, X-Kernel-Ms, X-Encode-Ms, X-Budget-Ms, X-Knobs
//   POST /api/save       a view request -> the scene JSON that `tierflow render` reproduces
//
// Without the token (query "token" or header X-Tierflow-Token) a request gets 403; a bad view
// request 400 with one line; a body over the limit 413 (httplib's answer). Anything else is 404:
// nothing is ever served from disk. Frames render one at a time on one SceneRenderer, which
// keeps the scene on the devices for the server's life.

#include <cstddef>
#include <filesystem>
#include <memory>
#include <string>

#include "dispatcher/executor.h"

namespace tierflow::view {

struct ViewServerOptions {
    std::filesystem::path scene;
    /// The presets offered besides the scene's own (data/transfer-functions).
    std::filesystem::path transferFunctionFolder;
    std::string listen = "127.0.0.1";
    int port = 0;  ///< 0: any free port (port() says which)
    double budgetMilliseconds = 0.0;  ///< --budget: interactive frames under it, then refinement (0: none)
    size_t maxBodyBytes = 16 * 1024;  ///< a view request is a few hundred bytes
    std::string token;  ///< empty: randomToken()
};

/// 128 bits from std::random_device, as 32 hex digits.
std::string randomToken();

class ViewServer {
  public:
    /// Reads the scene and the presets (InputError naming the file) and binds the socket
    /// (InputError naming the address when it cannot); nothing renders before the first frame.
    ViewServer(Executor &executor, ViewServerOptions options);
    ~ViewServer();
    ViewServer(const ViewServer &) = delete;
    ViewServer &operator=(const ViewServer &) = delete;

    int port() const;
    const std::string &token() const;
    /// http://ADDRESS:PORT/?token=TOKEN
    std::string url() const;
    /// With a budget: "measured", or the budget-curve file the scene's curve came from.
    std::string budgetCurveSource() const;
    /// Serves until stop(); returns false when the server failed.
    bool serve();
    /// From any thread: ends serve().
    void stop();

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace tierflow::view
